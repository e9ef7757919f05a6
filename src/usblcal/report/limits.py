"""The limits of the checks as the report shows them: the value in force with its unit and
sensible digits, and where it came from.

A limit at its default reads "default 0.3 % after IMCA S 017" (or "usblcal's choice"); a
limit the job changed reads "set by the job file: 1.2 %, default 0.3 % after IMCA S 017",
in the checks' source column, and the spin figure's caption and circle use the limit in
force. Where a limit was set is the result's ``thresholds.set_by`` (``{"verify.spin_radius_pct":
"the job file"}``, written by ``calibrate`` and ``report``); a limit that differs from its
default with no record of where it was set reads "set by the job settings".

Which thresholds a check uses is :data:`CHECK_LIMITS`, by the check's name.
"""

from __future__ import annotations

import dataclasses
import math

from ..verify.checks import VerifyThresholds
from ..verify.diagnostics import GIVEN_PARAMETERS
from ..verify.thresholds import CalibrationThresholds, from_mapping, ranges, sources

__all__ = ["CHECK_LIMITS", "Limits", "limit_number", "limit_text", "default_basis"]

#: {check name: (thresholds group, the thresholds it uses)}; groups: 'calibration'
#: (:class:`CalibrationThresholds`), 'verify' (:class:`VerifyThresholds`).
CHECK_LIMITS: dict[str, tuple[str, tuple[str, ...]]] = {
    "calibration: residual SD": ("calibration", ("residual_sd_m", "residual_sd_pct")),
    "installation: misalignment": ("calibration", ("misalignment_deg",)),
    "calibration: range_scale": ("calibration", ("scale_min", "scale_max")),
    "calibration: sound_speed_scale": ("calibration", ("scale_min", "scale_max")),
    "spin: fixes within limit": ("verify", ("spin_share_pct", "spin_radius_pct", "surface_error_m")),
    "spin: heading means": ("verify", ("spin_heading_mean_pct",)),
    "transit: lines agree": ("verify", ("transit_agree_pct",)),
    "transit: two sides agree": ("verify", ("transit_agree_pct",)),
    "residual noise: heading sectors": ("calibration", ("residual_variance_p_min", "min_fixes_per_group")),
    "residual noise: lines": ("calibration", ("residual_variance_p_min", "min_fixes_per_group")),
    **{f"solved: {words}": ("calibration", ("solved_vs_given_sigmas",)) for _, words in GIVEN_PARAMETERS.values()},
    "GNSS height: drift": ("calibration", ("gnss_height_drift_m_per_h",)),
    "GNSS height: spread": ("calibration", ("gnss_height_sd_m",)),
    "misalignment: constant": ("calibration", ("misalignment_constancy_p_min", "min_fixes_per_group")),
}

def limit_number(v: float) -> str:
    """A limit with sensible digits: at most three significant (1.69412 -> 1.69), whole
    numbers as they are (95, 1000), never in exponent form."""
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    if v == round(v) or abs(v) >= 100:
        return f"{v:.0f}"
    digits = max(0, 2 - int(math.floor(math.log10(abs(v)))))
    return f"{v:.{digits}f}".rstrip("0").rstrip(".")


def _with_unit(v: float, unit: str) -> str:
    return limit_number(v) + (f" {unit}" if unit else "")


def limit_text(check: dict) -> str:
    """The limit of a check row (``CheckResult.to_dict()``) with its unit: a scale
    factor's range ("0.95-1.05"), otherwise the threshold ("1.69 m", "95 % of fixes")."""
    d = check.get("detail")
    if isinstance(d, dict) and "min" in d and "max" in d:
        return f"{limit_number(d['min'])}-{limit_number(d['max'])}"
    return _with_unit(check["threshold"], str(check.get("unit") or ""))


def default_basis(cls, name: str) -> str:
    """Where a threshold's default comes from, for a reader: "after IMCA S 017" (the
    practitioners' criterion, as quoted in procedure notes) or "(usblcal's choice)"."""
    return "after IMCA S 017" if "IMCA S 017" in sources(cls)[name] else "(usblcal's choice)"


@dataclasses.dataclass(frozen=True)
class Limits:
    """The thresholds in force for the checks of one table, and where each was set.

    calibration, verify: the thresholds; set_by: {"group.name": where it was set, e.g.
    "the job file", "the command line"}; unknown: the words for a changed limit with no
    record of where it was set."""

    calibration: CalibrationThresholds = dataclasses.field(default_factory=CalibrationThresholds)
    verify: VerifyThresholds = dataclasses.field(default_factory=VerifyThresholds)
    set_by: dict = dataclasses.field(default_factory=dict)
    unknown: str = "the job settings"
    #: False when the thresholds in force are not known (a verification file without them):
    #: the rows then keep their own source text.
    known: bool = True

    @classmethod
    def of(cls, calibration: CalibrationThresholds | None, verify: VerifyThresholds | dict | None,
           set_by: dict | None = None, unknown: str = "the job settings") -> Limits:
        """From the thresholds objects (or a verification's ``thresholds`` dict; one that
        cannot be read gives Limits that are not ``known``)."""
        th = verify
        if isinstance(verify, dict):
            try:
                th = from_mapping(VerifyThresholds, verify, "the verification's thresholds")
            except (TypeError, ValueError):
                return cls(known=False)
        assert th is None or isinstance(th, VerifyThresholds)
        return cls(calibration or CalibrationThresholds(), th or VerifyThresholds(),
                   {str(k): str(v) for k, v in (set_by or {}).items()}, unknown)

    def _group(self, group: str):
        return self.calibration if group == "calibration" else self.verify

    def default(self, group: str, name: str):
        """The default of a threshold."""
        return {f.name: f.default for f in dataclasses.fields(self._group(group))}[name]

    def changed(self, group: str, name: str) -> bool:
        """Whether the threshold in force differs from its default."""
        return getattr(self._group(group), name) != self.default(group, name)

    def where(self, group: str, name: str) -> str | None:
        """Where a changed threshold was set ("the job file", ...), None at its default."""
        if not self.changed(group, name):
            return None
        return self.set_by.get(f"{group}.{name}") or self.unknown

    def describe(self, group: str, name: str) -> str:
        """One threshold in words: "default 0.3 % after IMCA S 017", or "set by the job
        file: 1.2 %, default 0.3 % after IMCA S 017"."""
        th = self._group(group)
        unit = ranges(th)[name].unit if name in ranges(th) else ""
        default = self.default(group, name)
        basis = default_basis(type(th), name)
        where = self.where(group, name)
        if where is None:
            return f"default {_with_unit(default, unit)} {basis}"
        return f"set by {where}: {_with_unit(getattr(th, name), unit)}, default {_with_unit(default, unit)} {basis}"

    def source(self, check: dict) -> str | None:
        """The source column of a check row; None for a check this table does not know."""
        known = CHECK_LIMITS.get(str(check.get("check")))
        if known is None or not self.known:
            return None
        group, names = known
        if check.get("check") == "spin: fixes within limit" and not self.verify.surface_error_m:
            names = names[:2]
        return "; ".join(self.describe(group, n) for n in names)
