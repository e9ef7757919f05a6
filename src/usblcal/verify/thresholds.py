"""Every acceptance threshold of the checks, as settings with a default, a range and a source.

A threshold is a field of a frozen dataclass made with :func:`setting`: its default, the
range a value must lie in (``usblcal._check.Range``), one line of help and the ``source``
of the default in words (the practitioners' criteria, IMCA S 017 as quoted in
procedure notes, or usblcal's own choice; docs/verify.md lists them). :func:`sources`,
:func:`ranges` and :func:`helps` read them back, so that the CLI makes an option of each
(``cli._args.add_threshold_args``) and the report prints each check's source.

:class:`CalibrationThresholds` are the calibration QC on the calibration itself (residual
SD, misalignment, scale factor) and the report's data-quality marks;
:class:`~usblcal.verify.checks.VerifyThresholds` the spin and transit checks;
:class:`~usblcal.verify.sanity.SanityThresholds` the sanity checks of inputs and results.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .._check import Range

__all__ = ["IMCA", "USBLCAL", "setting", "sources", "ranges", "helps", "check_settings", "CalibrationThresholds",
           "from_mapping"]

#: The source of a practitioners' criterion.
IMCA = "IMCA S 017 as quoted in practitioners' procedure notes (docs/verify.md)"
#: The source of a default usblcal chose itself.
USBLCAL = "usblcal's choice (docs/verify.md)"


def setting(default, rng: Range | None, source: str, help: str):   # noqa: A002 (the argparse word)
    """A dataclass field of a threshold: default, allowed range (None: a choice, checked by
    the class), the default's source and a line of help."""
    return dataclasses.field(default=default, metadata={"range": rng, "source": source, "help": help})


def _fields(cls_or_obj: Any) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls_or_obj) if "source" in f.metadata]


def sources(cls_or_obj: Any) -> dict[str, str]:
    """{threshold: the source of its default}."""
    return {f.name: f.metadata["source"] for f in _fields(cls_or_obj)}


def ranges(cls_or_obj: Any) -> dict[str, Range]:
    """{threshold: its allowed range} (numeric thresholds only)."""
    return {f.name: f.metadata["range"] for f in _fields(cls_or_obj) if f.metadata["range"] is not None}


def helps(cls_or_obj: Any) -> dict[str, str]:
    """{threshold: one line of help}."""
    return {f.name: f.metadata["help"] for f in _fields(cls_or_obj)}


def check_settings(obj) -> None:
    """Refuse a numeric threshold outside its range (ValueError naming it)."""
    for name, rng in ranges(obj).items():
        rng.check(name, getattr(obj, name))


def from_mapping(cls, d: dict | None, where: str = "thresholds"):
    """``cls`` from a dict of its fields (a result JSON's ``thresholds`` block); keys it does
    not know are refused, naming them."""
    d = dict(d or {})
    known = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(d) - known)
    if bad:
        raise ValueError(f"{where}: unknown threshold(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    return cls(**d)


@dataclass(frozen=True)
class CalibrationThresholds:
    """Calibration QC: the acceptance criteria on the calibration itself (run on the
    calibration survey: QC, not a verification), and the report's data-quality marks."""

    residual_sd_m: float = setting(
        0.5, Range(0.0, 1000.0, lo_open=True, unit="m"),
        f"calibration residual SD under 0.5 m: {IMCA}; a shallow-water length: the limit is the larger of this "
        "and residual_sd_pct of the mean slant range",
        "calibration QC: largest horizontal SD (E or N) of the calibrated fixes, m (or residual_sd_pct of the "
        "mean slant range, whichever is larger)")
    residual_sd_pct: float = setting(
        0.5, Range(0.0, 100.0, unit="%"),
        "usblcal: a USBL's angle noise moves fixes in proportion to slant range, so a fixed 0.5 m cannot be met "
        "in deep water by any calibration; 0.5 % of slant range is the scatter of 0.29 deg (1-sigma) of angle "
        "noise, a general-purpose USBL's class (docs/verify.md); 0 keeps the fixed length only",
        "calibration QC: residual SD limit as % of the mean slant range, when larger than residual_sd_m")
    misalignment_deg: float = setting(
        2.0, Range(0.0, 180.0, lo_open=True, unit="deg"),
        f"misalignment under 2 deg: {IMCA}; an installation advisory (check the mounting), not a failure of the "
        "calibration",
        "calibration QC: largest misalignment angle before the mounting should be checked, deg")
    scale_min: float = setting(0.95, Range(0.0, 10.0, lo_open=True, unit=""), f"scale factor 0.95-1.05: {IMCA}",
                               "calibration QC: smallest acceptable estimated scale factor")
    scale_max: float = setting(1.05, Range(0.0, 10.0, lo_open=True, unit=""), f"scale factor 0.95-1.05: {IMCA}",
                               "calibration QC: largest acceptable estimated scale factor")
    gap_factor: float = setting(3.0, Range(1.0, 1e6, lo_open=True, unit=""), USBLCAL,
                                "data quality: a fix interval over this many times the median is a gap")
    correlation_flag: float = setting(0.9, Range(0.0, 1.0, lo_open=True, unit=""), USBLCAL,
                                      "least squares: mark correlations above this (poorly separated parameters)")

    residual_variance_p_min: float = setting(
        0.001, Range(0.0, 1.0, unit=""),
        f"{USBLCAL}: a false alarm in 1,000 calibrations; an advisory (the data's noise, not the calibration)",
        "diagnostics: smallest p-value of the equal-spread test of the residuals between heading sectors and "
        "between lines")
    min_fixes_per_group: int = setting(20, Range(2, 10 ** 9, integer=True), USBLCAL,
                                       "diagnostics: fewest fixes of a heading sector, line or time block tested")
    solved_vs_given_sigmas: float = setting(
        3.0, Range(0.0, 1e6, lo_open=True, unit="sigma"), f"{USBLCAL}: 3 sigma, a false alarm in about 370",
        "diagnostics: largest difference of a solved lever arm, range scale or face speed from its given value, "
        "in sigmas of the solved value")
    gnss_height_drift_m_per_h: float = setting(
        0.5, Range(0.0, 1e6, lo_open=True, unit="m/h"),
        f"{USBLCAL}: half a metre an hour, under a spring tide's fastest rate in most waters; an advisory",
        "diagnostics: largest drift of the GNSS height (less the tide when a table is given), m per hour")
    gnss_height_sd_m: float = setting(
        1.0, Range(0.0, 1e6, lo_open=True, unit="m"),
        f"{USBLCAL}: heave of a metre's swell and a GNSS vertical fix; an advisory",
        "diagnostics: largest SD of the GNSS height about its drift, m")
    misalignment_constancy_p_min: float = setting(
        0.001, Range(0.0, 1.0, unit=""), f"{USBLCAL}: a false alarm in 1,000 calibrations",
        "diagnostics: smallest p-value of the chi-square test that the angles refitted per leg or hour agree")

    def __post_init__(self):
        check_settings(self)
        if not self.scale_min < self.scale_max:
            raise ValueError(f"scale_min ({self.scale_min:g}) must be below scale_max ({self.scale_max:g})")

    def to_dict(self) -> dict:
        """The thresholds as plain values, as the result JSON's ``thresholds.calibration``."""
        return dataclasses.asdict(self)
