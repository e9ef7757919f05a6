"""Verification checks crews run before deciding whether to recalibrate.

Both checks georeference every fix with the calibration under test,
T_i = p_i + C_nb,i (l_b + C_bt r_t,i) in frame n (E, N, U), and look only at the
horizontal position (E, N) the system would report for the transponder.

Spin check (a station over the transponder, turning through several headings): a
residual roll or pitch misalignment moves every fix by about depth x error in the
vessel's own frame, so the fixes of each heading land on a circle around the true
position. Measured: the share of fixes within ``spin_radius_pct`` % of their own slant
range (plus ``surface_error_m``) of the spin's centre, and each heading's mean offset from
that centre as % of slant range. The centre is the mean of the heading means (``reference
="mean"``: the check does not need a surveyed transponder) or the transponder position of
the calibration (``reference="known"``).

Transit check (reciprocal lines over the transponder): per pair of lines run on opposite
courses,
- *lines agree*: the mean positions from the two directions; a roll or pitch error shifts
  them in opposite directions;
- *two sides agree*: the mean position from the fixes taken with the vessel on one side of
  the transponder (along the first line's course) against those from the other side, both
  lines pooled on each side so that roll and pitch errors cancel. A heading error turns the
  fix about the transceiver by the error, whichever way the vessel is going, so it shifts
  the fixes of the two sides across the track in opposite directions (a spin over the
  transponder cannot see it: its horizontal offset is near zero).
Each difference is measured as % of the mean slant range.

Thresholds default to the practitioners' criteria quoted in docs/field-reference.md (IMCA S 017,
as quoted in procedure notes) where it gives one; see :class:`VerifyThresholds` and docs/verify.md.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .._check import Range, triple
from .._types import Vector
from ..frames import CONVENTION, course2C_nc, wrap_deg
from ..geometry import circular_stats_deg, principal_axis, transceiver_track
from ..read.survey import Survey
from .thresholds import IMCA, USBLCAL, CalibrationThresholds, check_settings, ranges, setting, sources

if TYPE_CHECKING:
    from ..calibration import Calibration

__all__ = ["THRESHOLD_RANGES", "VerifyThresholds", "CheckResult", "VerifyResult", "verify", "calibration_checks",
           "survey_fingerprint", "same_survey",
           "classify_legs", "heading_groups", "reciprocal_pairs", "spin_check", "transit_check"]

KNOT = 1852.0 / 3600.0


_PCT = Range(0.0, 100.0, lo_open=True, unit="%")


@dataclass(frozen=True)
class VerifyThresholds:
    """Acceptance criteria (and data selection) of the checks. Percentages are of slant range.

    Defaults: spin_share_pct 95 and spin_radius_pct 0.3 (95 % of fixes within 0.3 % of
    slant range plus the surface error) and spin_heading_mean_pct 0.2 (each heading's mean
    within 0.2 %) are IMCA S 017 as quoted in docs/field-reference.md; transit_min_extent_pct_depth
    50 and transit_max_speed_kn 2 are its transit-line geometry (+-50 % of depth at <= 2 kn;
    a shorter or faster line gives a warning, not a failure). transit_agree_pct 0.2 is
    usblcal's choice (the notes give no transit tolerance): the heading-mean criterion.
    Data selection: heading_gap_deg and min_fixes_per_heading group a spin's fixes by
    heading; reciprocal_tol_deg pairs lines; station_max_extent_pct_depth and
    line_min_aspect tell stations and lines apart (:func:`classify_legs`).
    surface_error_m 0: no allowance for the surface (GNSS, lever arm) error unless set.
    Each field's source and help: :func:`usblcal.verify.thresholds.sources`, ``helps``.
    """

    spin_share_pct: float = setting(95.0, _PCT, f"95 % of fixes within the radius: {IMCA}",
                                    "spin: share of fixes that must lie within the radius, %")
    spin_radius_pct: float = setting(0.3, _PCT, f"0.3 % of slant range plus the surface error: {IMCA}",
                                     "spin: radius, % of each fix's slant range")
    surface_error_m: float = setting(0.0, Range(0.0, 1000.0, unit="m"),
                                     f"{USBLCAL}: no allowance unless the GNSS and lever-arm error is set",
                                     "spin: surface (GNSS, lever arm) error added to the radius, m")
    spin_heading_mean_pct: float = setting(0.2, _PCT, f"each heading's mean within 0.2 %: {IMCA}",
                                           "spin: largest heading-mean offset, % of slant range")
    transit_agree_pct: float = setting(0.2, _PCT, f"{USBLCAL}: the notes give no transit tolerance; the "
                                       "heading-mean figure is used",
                                       "transit: largest difference of mean positions, % of slant range")
    transit_min_extent_pct_depth: float = setting(50.0, Range(0.0, 10000.0, unit="%"),
                                                  f"transit lines at +-50 % of depth: {IMCA}",
                                                  "transit: warn when a line reaches less than this % of depth "
                                                  "either side")
    transit_max_speed_kn: float = setting(2.0, Range(0.0, 100.0, lo_open=True, unit="kn"),
                                          f"transit lines at <= 2 kn: {IMCA}", "transit: warn above this speed, kn")
    heading_gap_deg: float = setting(10.0, Range(0.0, 360.0, lo_open=True, unit="deg"), USBLCAL,
                                     "spin: a new heading group starts at a heading gap wider than this")
    min_fixes_per_heading: int = setting(10, Range(1, 10 ** 9, integer=True), USBLCAL,
                                         "spin: fewest fixes for a heading mean")
    reciprocal_tol_deg: float = setting(20.0, Range(0.0, 90.0, lo_open=True, unit="deg"), USBLCAL,
                                        "transit: courses 180 deg apart within this tolerance pair up")
    station_max_extent_pct_depth: float = setting(10.0, Range(0.0, 10000.0, lo_open=True, unit="%"), USBLCAL,
                                                  "a leg spanning less than this % of depth is a spin station")
    line_min_aspect: float = setting(3.0, Range(0.0, 1e6, unit=""), USBLCAL,
                                     "a leg this many times longer than wide is a line")
    reference: str = setting("mean", None, f"{USBLCAL}: the spin check then needs no surveyed transponder",
                             "spin centre: mean of the heading means, or the known transponder")

    def __post_init__(self):
        if self.reference not in ("mean", "known"):
            raise ValueError(f"reference must be 'mean' or 'known', got {self.reference!r}")
        check_settings(self)

    def to_dict(self) -> dict:
        """The thresholds as plain JSON-able values (each in the unit its name ends in)."""
        return asdict(self)


#: The allowed range of each numeric threshold of :class:`VerifyThresholds`.
THRESHOLD_RANGES = ranges(VerifyThresholds)


@dataclass
class CheckResult:
    """One row of the pass/fail table: the measured figure against its threshold.

    ``source``: where the threshold comes from (:mod:`usblcal.verify.thresholds`);
    ``advisory``: a failure asks for a look (e.g. at the mounting) but does not fail the
    calibration (the report shows it amber, not red)."""

    check: str
    subject: str
    measured: float
    threshold: float
    unit: str
    passed: bool
    criterion: str
    detail: dict = field(default_factory=dict)
    source: str = ""
    advisory: bool = False

    def to_dict(self) -> dict:
        """The row as plain JSON-able values (measured and threshold in ``unit``)."""
        return asdict(self)


@dataclass
class VerifyResult:
    """All checks of one verification; ``passed`` when every check passed (and there was one)."""

    checks: list[CheckResult]
    misalignment_deg: tuple[float, float, float]
    transponder_n: tuple[float, float, float]
    lever_arm_b: tuple[float, float, float]
    thresholds: VerifyThresholds
    legs: dict[str, str]
    warnings: list[str] = field(default_factory=list)
    range_scale: float = 1.0
    convention: str = CONVENTION
    same_survey: str | None = None

    @property
    def passed(self) -> bool:
        """Whether there were checks and every one passed."""
        return bool(self.checks) and all(c.passed for c in self.checks)

    def __repr__(self) -> str:
        n_pass = sum(c.passed for c in self.checks)
        return (f"VerifyResult({'PASSED' if self.passed else 'FAILED'}: {n_pass} of {len(self.checks)} checks passed "
                f"on {len(self.legs)} legs, {len(self.warnings)} warnings)")

    def to_dict(self) -> dict:
        """The verification as plain JSON-able values: the verdict, every check, the angles
        (deg), transponder (n) and lever arm (b) in m, thresholds, legs and warnings."""
        return {"passed": self.passed, "checks": [c.to_dict() for c in self.checks],
                "alpha_deg": self.misalignment_deg[0], "beta_deg": self.misalignment_deg[1],
                "gamma_deg": self.misalignment_deg[2], "transponder_n": list(self.transponder_n),
                "lever_arm_b": list(self.lever_arm_b), "range_scale": self.range_scale,
                "thresholds": self.thresholds.to_dict(), "legs": self.legs,
                "warnings": list(self.warnings), "convention": self.convention,
                "same_survey_as_calibration": self.same_survey}

    def table(self) -> str:
        """Plain-text pass/fail table."""
        rows = ["Verification checks",
                f"{'check':<26} {'leg(s)':<14} {'measured':>10} {'limit':>10} {'unit':<16} result"]
        for c in self.checks:
            rows.append(f"{c.check:<26} {c.subject:<14} {c.measured:>10.3f} {c.threshold:>10.3f} {c.unit:<16} "
                        f"{'PASS' if c.passed else 'FAIL'}")
        if not self.checks:
            rows.append("(no spin station and no reciprocal line pair found: nothing to check)")
        rows.append(f"overall: {'PASS' if self.passed else 'FAIL'}")
        rows += [f"warning: {w}" for w in self.warnings]
        return "\n".join(rows)


def _src(th, *names: str) -> str:
    """The sources of the thresholds ``names`` of ``th``, each once, in words."""
    src = sources(th)
    return "; ".join(dict.fromkeys(src[n] for n in names))


def classify_legs(survey: Survey, transponder_n: Vector, lever_arm_b: Vector, th: VerifyThresholds) -> dict[str, str]:
    """{leg label: 'station', 'line' or 'other'}: a leg whose transceiver track spans less than
    ``station_max_extent_pct_depth`` % of the water depth is a station (spin); a leg whose
    along-track extent is at least ``line_min_aspect`` times its across-track spread is a
    line; anything else (a circle, a box sailed as one leg) is neither and is not checked."""
    T = np.asarray(transponder_n, dtype=float)
    out = {}
    p_tr = transceiver_track(survey, lever_arm_b)
    for lab, idx in survey.iter_line_indices():
        ax = principal_axis(p_tr[idx, :2])
        along, across = ax.along_m, ax.across_m
        depth = float(abs(T[2] - p_tr[idx, 2].mean()))
        if along < th.station_max_extent_pct_depth / 100.0 * depth:
            out[lab] = "station"
        else:
            out[lab] = "line" if along >= th.line_min_aspect * across else "other"
    return out


def heading_groups(heading_deg: np.ndarray, gap_deg: float) -> np.ndarray:
    """Group fixes by heading: sorted around the circle, a new group starts at each gap wider
    than ``gap_deg``. Returns a group number per fix (0, 1, ... in order of mean heading)."""
    h = np.mod(np.asarray(heading_deg, dtype=float), 360.0)
    order = np.argsort(h)
    hs = h[order]
    cut_after = np.diff(np.concatenate([hs, hs[:1] + 360.0])) > gap_deg   # gap after sorted position k
    groups = np.zeros(len(h), dtype=int)
    if not cut_after.any():   # a continuous turn: one group
        return groups
    start = (int(np.flatnonzero(cut_after)[-1]) + 1) % len(hs)
    rolled = np.roll(np.arange(len(hs)), -start)
    groups[order[rolled]] = np.concatenate([[0], np.cumsum(cut_after[rolled][:-1])])
    return groups


def spin_check(survey: Survey, label: str, P_n: np.ndarray, transponder_n, th: VerifyThresholds
               ) -> tuple[list[CheckResult], list[str]]:
    """Spin check on one station leg; P_n: georeferenced fixes of the whole survey (N, 3)."""
    idx = survey.line_indices()[label]
    P = P_n[idx, :2]
    rho = np.linalg.norm(survey.r_t[idx], axis=1)
    groups = heading_groups(survey.heading[idx], th.heading_gap_deg)
    warnings = []
    heads = []
    for g in np.unique(groups):
        m = groups == g
        if m.sum() < th.min_fixes_per_heading:
            warnings.append(f"spin {label}: {int(m.sum())} fixes near heading "
                            f"{circular_stats_deg(survey.heading[idx][m])[0]:.0f} "
                            f"deg are fewer than {th.min_fixes_per_heading}: left out of the heading means")
            continue
        heads.append((circular_stats_deg(survey.heading[idx][m])[0], m))
    heads.sort(key=lambda x: x[0])
    if len(heads) < 2:
        warnings.append(f"spin {label}: fewer than two headings with {th.min_fixes_per_heading}+ fixes; "
                        f"not a spin, skipped")
        return [], warnings
    means = np.array([P[m].mean(axis=0) for _, m in heads])
    centre = means.mean(axis=0) if th.reference == "mean" else np.asarray(transponder_n, dtype=float)[:2]
    radial = np.linalg.norm(P - centre, axis=1)
    limit = th.spin_radius_pct / 100.0 * rho + th.surface_error_m
    share = 100.0 * float(np.mean(radial <= limit))
    per_head = []
    for (hdg, m), mu in zip(heads, means):
        off = mu - centre
        pct = 100.0 * float(np.hypot(*off)) / float(rho[m].mean())
        per_head.append({"heading_deg": hdg, "n_fixes": int(m.sum()), "offset_e_m": float(off[0]),
                         "offset_n_m": float(off[1]), "offset_m": float(np.hypot(*off)), "offset_pct": pct})
    worst = max(per_head, key=lambda d: d["offset_pct"])
    ref = "the mean of the heading means" if th.reference == "mean" else "the known transponder"
    checks = [
        CheckResult("spin: fixes within limit", label, share, th.spin_share_pct, "% of fixes",
                    share >= th.spin_share_pct,
                    f">= {th.spin_share_pct:g} % of fixes within {th.spin_radius_pct:g} % of slant range"
                    + (f" + {th.surface_error_m:g} m" if th.surface_error_m else "") + f" of {ref}",
                    {"n_fixes": int(len(idx)), "mean_slant_range_m": float(rho.mean()),
                     "radius_95pct_m": float(np.percentile(radial, 95)), "centre_e_n": [float(c) for c in centre]},
                    _src(th, "spin_share_pct", "spin_radius_pct")),
        CheckResult("spin: heading means", label, worst["offset_pct"], th.spin_heading_mean_pct, "% of slant range",
                    worst["offset_pct"] <= th.spin_heading_mean_pct,
                    f"every heading's mean within {th.spin_heading_mean_pct:g} % of slant range of {ref}",
                    {"headings": per_head, "worst_heading_deg": worst["heading_deg"]},
                    _src(th, "spin_heading_mean_pct")),
    ]
    return checks, warnings


def reciprocal_pairs(courses: dict[str, float], tol_deg: float) -> list[tuple[str, str]]:
    """Pair lines run on opposite courses (within ``tol_deg`` of 180 deg apart), closest first;
    each line is used once. Pairs are returned in the order of their first line."""
    cand = []
    labels = list(courses)
    for i, a in enumerate(labels):
        for b in labels[i + 1:]:
            dev = abs(float(wrap_deg(courses[a] - courses[b] - 180.0)))
            if dev <= tol_deg:
                cand.append((dev, a, b))
    used: set[str] = set()
    pairs = []
    for _, a, b in sorted(cand):
        if a not in used and b not in used:
            pairs.append((a, b))
            used |= {a, b}
    return sorted(pairs, key=lambda p: labels.index(p[0]))


def transit_check(survey: Survey, pair: tuple[str, str], P_n: np.ndarray, transponder_n, lever_arm_b,
                  th: VerifyThresholds) -> tuple[list[CheckResult], list[str]]:
    """Transit check on one pair of reciprocal lines."""
    T = np.asarray(transponder_n, dtype=float)
    ind = survey.line_indices()
    p_tr = transceiver_track(survey, lever_arm_b)
    warnings, means, rhos, side_a, side_b, info = [], [], [], [], [], {}
    y_ref = None
    for lab in pair:
        idx = ind[lab]
        h = p_tr[idx, :2]
        theta = principal_axis(h, survey.time[idx]).course_deg
        y_c = course2C_nc(theta)[:2, 1]
        s = (h - T[:2]) @ y_c                     # along-course position of the transceiver past the transponder
        y_ref = y_c if y_ref is None else y_ref
        s_ref = (h - T[:2]) @ y_ref               # the same along the first line's course: the side
        means.append(P_n[idx, :2].mean(axis=0))
        rhos.append(np.linalg.norm(survey.r_t[idx], axis=1))
        side_a.append(idx[s_ref < 0])
        side_b.append(idx[s_ref > 0])
        depth = float(abs(T[2] - p_tr[idx, 2].mean()))
        reach = float(min(-s.min(), s.max()))
        dt = np.diff(survey.time[idx])
        speed = float(np.median(np.linalg.norm(np.diff(h, axis=0), axis=1) / dt)) if len(dt) else 0.0
        info[lab] = {"course_deg": theta, "n_fixes": int(len(idx)), "reach_m": reach, "depth_m": depth,
                     "speed_kn": speed / KNOT}
        if reach < th.transit_min_extent_pct_depth / 100.0 * depth:
            warnings.append(f"transit {lab}: runs only {reach:.0f} m either side of the transponder, less than "
                            f"{th.transit_min_extent_pct_depth:g} % of the {depth:.0f} m depth")
        if speed / KNOT > th.transit_max_speed_kn:
            warnings.append(f"transit {lab}: median speed {speed / KNOT:.1f} kn exceeds {th.transit_max_speed_kn:g} kn")
    rho = float(np.concatenate(rhos).mean())
    if not rho > 0:
        raise ValueError(f"transit {pair[0]}/{pair[1]}: the mean slant range of the fixes is {rho:g} m (every x, y, "
                         f"z zero?); the transit check is relative to it")
    d_lines = means[0] - means[1]
    pct_lines = 100.0 * float(np.hypot(*d_lines)) / rho
    subject = f"{pair[0]}/{pair[1]}"
    checks = [CheckResult("transit: lines agree", subject, pct_lines, th.transit_agree_pct, "% of slant range",
                          pct_lines <= th.transit_agree_pct,
                          f"mean positions of the two directions within {th.transit_agree_pct:g} % of slant range",
                          {"difference_e_m": float(d_lines[0]), "difference_n_m": float(d_lines[1]),
                           "difference_m": float(np.hypot(*d_lines)), "mean_slant_range_m": rho, "lines": info},
                          _src(th, "transit_agree_pct"))]
    i_ahead, i_astern = np.concatenate(side_a), np.concatenate(side_b)
    if min(len(i_ahead), len(i_astern)) >= th.min_fixes_per_heading:
        d_aa = P_n[i_ahead, :2].mean(axis=0) - P_n[i_astern, :2].mean(axis=0)
        pct_aa = 100.0 * float(np.hypot(*d_aa)) / rho
        checks.append(CheckResult("transit: two sides agree", subject, pct_aa, th.transit_agree_pct,
                                  "% of slant range", pct_aa <= th.transit_agree_pct,
                                  f"mean positions from either side of the transponder (both directions pooled) within "
                                  f"{th.transit_agree_pct:g} % of slant range",
                                  {"difference_e_m": float(d_aa[0]), "difference_n_m": float(d_aa[1]),
                                   "difference_m": float(np.hypot(*d_aa)), "n_side_a": int(len(i_ahead)),
                                   "n_side_b": int(len(i_astern))}, _src(th, "transit_agree_pct")))
    else:
        warnings.append(f"transit {subject}: too few fixes on one side of the transponder ({len(i_ahead)} and "
                        f"{len(i_astern)}): the lines do not pass over it; two-sides check skipped")
    return checks, warnings


def survey_fingerprint(survey: Survey) -> dict:
    """What tells a survey again, as the result JSON's ``survey_fingerprint`` holds it
    (docs/json-result.md): its fixes, first and last times, the SHA-256 of its table (times,
    positions, attitude and fixes as float64), that of its times and vessel positions alone,
    and its file (resolved)."""
    def digest(*arrays) -> str:
        h = hashlib.sha256()
        for a in arrays:
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        return h.hexdigest()
    src = str(survey.source)
    path = os.path.realpath(src) if src and not src.startswith("<") and os.path.exists(src) else None
    return {"n_fixes": int(len(survey)), "first_time": float(survey.time[0]) if len(survey) else None,
            "last_time": float(survey.time[-1]) if len(survey) else None,
            "sha256": digest(survey.time, survey.p_n, survey.heading, survey.pitch, survey.roll, survey.r_t),
            "sha256_time_position": digest(survey.time, survey.p_n), "path": path}


def same_survey(survey: Survey, calibration_survey: dict | None) -> str | None:
    """Why ``survey`` is the calibration's own survey (``calibration_survey``: its
    :func:`survey_fingerprint`), or None when it is not (or nothing is known of it): the
    same table (hash), the same file, or the same epochs and vessel positions (the same
    survey read with other settings, or its attitude or fixes edited)."""
    if not isinstance(calibration_survey, dict):
        return None
    fp = survey_fingerprint(survey)
    c = calibration_survey
    if c.get("sha256") and c.get("sha256") == fp["sha256"]:
        return "the same fixes (the same table content)"
    if c.get("path") and fp["path"] and c["path"] == fp["path"]:
        return f"the same file ({fp['path']})"
    if c.get("sha256_time_position") and c["sha256_time_position"] == fp["sha256_time_position"]:
        return (f"the same {fp['n_fixes']} epochs from {fp['first_time']:.3f} to {fp['last_time']:.3f} s with the "
                f"same vessel positions: the same survey, read or processed otherwise")
    return None


def verify(survey: Survey, calibration: Calibration, thresholds: VerifyThresholds | None = None,
           spin_legs: list[str] | None = None, transit_pairs: list[tuple[str, str]] | None = None,
           calibration_survey: dict | None = None) -> VerifyResult:
    """Run the spin and transit checks on ``survey`` with the calibration under test.

    ``calibration_survey``: the :func:`survey_fingerprint` of the survey the calibration
    was made from (a result JSON's ``survey_fingerprint``): when ``survey`` is that survey,
    a warning says this is calibration QC, not a verification, and ``same_survey`` says why.

    calibration: a :class:`~usblcal.calibration.Calibration` with its transponder (n, U up);
    every fix is georeferenced with all of it (:meth:`Calibration.georeference`: angles,
    lever arm, range scale, latency, sound-speed model), exactly as ``apply`` and the
    report do. Legs are found automatically (stations are spins, lines on opposite courses
    are transit pairs) unless ``spin_legs`` / ``transit_pairs`` name them. A calibration with
    a map grid is checked in true metres, in its local plane about the survey
    (:meth:`Calibration.in_plane`): every distance and spread is true metres.
    """
    same = same_survey(survey, calibration_survey)      # of the survey as given, before the plane
    T_given = calibration.transponder_n                 # the result says it as given (in the grid)
    grid = calibration.survey_grid() if "grid" not in survey.meta else None
    calibration, survey = calibration.in_plane(survey)
    if calibration.transponder_n is None:
        raise ValueError("verification needs the transponder's position (the calibration has none: give it)")
    th = thresholds or VerifyThresholds()
    T = triple(calibration.transponder_n, "transponder_n")
    lever = triple(calibration.lever_arm_b, "lever_arm_b")
    ang = triple(calibration.misalignment_deg, "misalignment_deg")
    range_scale = calibration.range_scale
    P, ok = calibration.georeference(survey)
    warnings_pre: list[str] = []
    if same:
        warnings_pre.append(f"the verification survey is the calibration survey ({same}): these checks are "
                            f"calibration QC on the data that made the calibration, not an independent verification; "
                            f"verify with a separate survey")
    if not ok.all():
        warnings_pre.append(f"{int((~ok).sum())} fixes have no position through the calibration's sound-velocity "
                            f"profile and are not checked")
        survey, P = survey.subset(np.flatnonzero(ok)), P[ok]
    if range_scale != 1.0:
        survey = replace(survey, r_t=survey.r_t / range_scale)
    legs = classify_legs(survey, T, lever, th)
    for lab in list(spin_legs or []) + [x for p in (transit_pairs or []) for x in p]:
        if lab not in legs:
            raise ValueError(f"{survey.source}: no leg {lab!r} in the survey (legs: {', '.join(legs)})")
    checks: list[CheckResult] = []
    warnings: list[str] = list(warnings_pre)
    for lab in spin_legs if spin_legs is not None else [k for k, v in legs.items() if v == "station"]:
        c, w = spin_check(survey, lab, P, T, th)
        checks += c
        warnings += w
    if transit_pairs is None:
        p_tr = transceiver_track(survey, lever)
        ind = survey.line_indices()
        courses = {lab: principal_axis(p_tr[ind[lab], :2], survey.time[ind[lab]]).course_deg
                   for lab, kind in legs.items() if kind == "line"}
        transit_pairs = reciprocal_pairs(courses, th.reciprocal_tol_deg)
    for pair in transit_pairs:
        c, w = transit_check(survey, (pair[0], pair[1]), P, T, lever, th)
        checks += c
        warnings += w
    checked = {x for c in checks for x in c.subject.split("/")}
    unchecked = [lab for lab in legs if lab not in checked]
    if unchecked and checks:
        warnings.append("legs not used by any check: " + ", ".join(f"{lab} ({legs[lab]}"
                        + (", no reciprocal line" if legs[lab] == "line" else "") + ")" for lab in unchecked))
    if not checks:
        warnings.append("no spin station and no reciprocal line pair found: nothing was checked")
    if grid is not None:          # a position goes back in the grid; radii and offsets stay true metres
        for chk in checks:
            centre = chk.detail.get("centre_e_n")
            if centre is not None:
                chk.detail["centre_e_n"] = [float(v) for v in grid.to_grid(np.array(centre, dtype=float))[:2]]
    return VerifyResult(checks=checks, misalignment_deg=ang, transponder_n=triple(T_given or T), lever_arm_b=lever,
                        thresholds=th, legs=legs, warnings=warnings, range_scale=float(range_scale), same_survey=same)


def _form_row(form: dict) -> CheckResult:
    """The QC row of the result's ``fixes_form`` block (usblcal.verify.fixes_form): measured,
    the declared form's residual RMS over the best other form's; a wrong form fails, forms the
    data cannot tell apart are amber (advisory)."""
    figs = form.get("figures") or {}
    mine = float((figs.get(form["declared"]) or {}).get("rms_m", float("nan")))
    other = min((float(v["rms_m"]) for k, v in figs.items() if k != form["declared"]), default=float("nan"))
    limit = float((form.get("thresholds") or {}).get("form_worse_factor", float("nan")))
    return CheckResult("fixes: form", str(form["declared"]), mine / other if other > 0 else float("nan"), limit, "",
                       form["verdict"] == "consistent",
                       f"declared {form['declared']}: {form['verdict']}: {form.get('message', '')}",
                       {"verdict": form["verdict"], "fits_form": form.get("fits_form")},
                       "usblcal's choice (docs/survey-table.md)", advisory=form["verdict"] == "cannot tell apart")


def calibration_checks(result: dict, after_sd_enu_m: Vector | None = None,
                       thresholds: CalibrationThresholds | None = None,
                       mean_slant_range_m: float | None = None) -> list[CheckResult]:
    """Calibration QC: acceptance criteria on the calibration itself (defaults: IMCA S 017
    as quoted in procedure notes, docs/verify.md; each settable, :class:`CalibrationThresholds`):
    residual SD under ``residual_sd_m`` or ``residual_sd_pct`` of ``mean_slant_range_m``
    (m), whichever is larger (the larger horizontal SD of the fixes georeferenced with the
    estimate; without a slant range, the fixed length only), misalignment under
    ``misalignment_deg`` (an installation advisory: a larger one suggests checking the
    mounting) and any estimated scale factor within ``scale_min``-``scale_max``."""
    th = thresholds or CalibrationThresholds()
    src = sources(th)
    checks = []
    if after_sd_enu_m is not None:
        sd = float(max(after_sd_enu_m[0], after_sd_enu_m[1]))
        limit, what = th.residual_sd_m, f"{th.residual_sd_m:g} m"
        if mean_slant_range_m is not None and np.isfinite(mean_slant_range_m) and th.residual_sd_pct > 0:
            by_range = th.residual_sd_pct / 100.0 * float(mean_slant_range_m)
            what += (f" or {th.residual_sd_pct:g} % of the mean slant range {float(mean_slant_range_m):.1f} m "
                     f"({by_range:.2f} m), whichever is larger")
            limit = max(limit, by_range)
        checks.append(CheckResult("calibration: residual SD", "all", sd, limit, "m", sd < limit,
                                  f"horizontal SD (larger of E, N) of the calibrated fixes under {what}",
                                  {"sd_enu_m": [float(v) for v in after_sd_enu_m],
                                   "mean_slant_range_m": None if mean_slant_range_m is None
                                   else float(mean_slant_range_m)},
                                  src["residual_sd_m"] + "; " + src["residual_sd_pct"]))
    worst = max(abs(float(result[k])) for k in ("alpha_deg", "beta_deg", "gamma_deg"))
    checks.append(CheckResult("installation: misalignment", "all", worst, th.misalignment_deg, "deg",
                              worst < th.misalignment_deg,
                              f"largest misalignment angle under {th.misalignment_deg:g} deg (else check the mounting)",
                              {}, src["misalignment_deg"], advisory=True))
    form = result.get("fixes_form")
    if isinstance(form, dict) and form.get("verdict") in ("consistent", "cannot tell apart", "wrong form"):
        checks.append(_form_row(form))
    for name in ("range_scale", "sound_speed_scale"):
        v = (result.get("parameters") or {}).get(name)
        if v is not None:
            checks.append(CheckResult(f"calibration: {name}", "all", float(v), th.scale_max, "",
                                      th.scale_min <= float(v) <= th.scale_max,
                                      f"scale factor within {th.scale_min:g}-{th.scale_max:g}",
                                      {"min": th.scale_min, "max": th.scale_max}, src["scale_min"]))
    return checks
