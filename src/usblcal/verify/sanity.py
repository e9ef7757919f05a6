"""Sanity checks: what a surveyor can get wrong in the inputs, and results that are not a
calibration, said in words that name the option to fix it.

Before estimating (:func:`check_inputs`), on the survey, the transponder and the lever arm
(frames of docs/conventions.md: n = ENU grid, U up; b = starboard, forward, up; t =
transceiver, fixes r_t):

- ``transponder-above-transceiver``: the transponder's height U is not below the
  transceiver's mean height (between the antenna and the transceiver, or a lever arm's z
  of the wrong sign): the fit's depth below the transceiver would be zero or negative.
- ``fixes-point-up``: the fixes, turned into n with the attitude (no misalignment), point
  up while the transponder is below the transceiver: z positive down, or depths.
- ``transponder-above-antenna``: the transponder's height U is above the GNSS antenna (a
  depth given as a height, or a sign slipped).
- ``angles-look-like-radians``: the headings never leave [-2 pi, 2 pi] while the track turns
  through more than 30 degrees (radians); pitch and roll too small to be degrees (a warning).
- ``range-mismatch``: the fixes' ranges against the distance from the transceiver to the
  transponder, median ratio outside [1/k, k] (default k = 1.2): a wrong transponder,
  units, or lever arm.
- ``lever-arm-not-given``: none was given (0, 0, 0 assumed).
- ``heading-reference``: a projection is known and the grid convergence there is not
  negligible, but nobody said whether the headings are true or grid.

After estimating (:func:`check_result`): ``no-line-converged``, ``lines-disagree`` (the
per-line estimates spread far beyond what the noise allows), ``worse-after`` (DRMS after
the calibration is worse than before); and a warning ``not-consistent`` (a least-squares fit
whose residuals fail the chi-square test of the stated noise). Any error makes the output
NOT A CALIBRATION: ``usblcal calibrate`` says so at the top and exits with status 3
(docs/verify.md).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .._check import Range
from .._types import Vector
from ..estimate.line import LineMethodResult
from ..frames import rotate
from ..geometry import circular_stats_deg, transceiver_track
from ..read.survey import Survey
from .thresholds import USBLCAL, check_settings, setting

if TYPE_CHECKING:
    from ..calibration import Calibration
    from ..geometry import PositioningStats


class CalibrationRun(Protocol):
    """What :func:`check_result` reads of a fit (:class:`usblcal.api.CalibrationRun` has it;
    named here, not imported: the API is a room above this one)."""

    result: Any
    calibration: Calibration
    before: PositioningStats
    after: PositioningStats

__all__ = ["Finding", "SanityThresholds", "check_inputs", "check_result", "errors", "NOT_A_CALIBRATION_EXIT"]

#: Exit status of ``usblcal calibrate`` when the result is not a calibration.
NOT_A_CALIBRATION_EXIT = 3


@dataclass(frozen=True)
class SanityThresholds:
    """The limits of the sanity checks (module docstring), each settable; all usblcal's
    choices (docs/verify.md): they catch inputs and results that cannot be right, far
    beyond what noise does."""

    range_factor: float = setting(1.2, Range(1.0, 100.0, lo_open=True), USBLCAL,
                                  "refuse fixes whose median range differs from the distance to the transponder by "
                                  "more than this factor")
    lines_disagree_factor: float = setting(10.0, Range(1.0, 1e6, lo_open=True), USBLCAL,
                                           "line method: lines disagree when their SD exceeds this many times what "
                                           "the noise allows")
    lines_disagree_floor_deg: float = setting(0.5, Range(0.0, 180.0, unit="deg"), USBLCAL,
                                              "line method: lines never disagree below this between-line SD, deg")
    lines_noise_deg: float = setting(0.25, Range(0.0, 90.0, lo_open=True, unit="deg"),
                                     f"{USBLCAL}: the angular noise of a TrackLink-class USBL",
                                     "line method: the angular noise of one fix the lines-disagree limit assumes, deg")
    worse_after_factor: float = setting(1.01, Range(1.0, 100.0), USBLCAL,
                                        "worse after: DRMS after above this factor times DRMS before ...")
    worse_after_margin_m: float = setting(0.005, Range(0.0, 1000.0, unit="m"), USBLCAL,
                                          "... plus this margin, m (rounding and noise)")
    convergence_warn_deg: float = setting(0.05, Range(0.0, 90.0, unit="deg"), USBLCAL,
                                          "warn of an unstated heading reference above this grid convergence, deg")
    radians_turn_deg: float = setting(30.0, Range(0.0, 180.0, lo_open=True, unit="deg"), USBLCAL,
                                      "headings within +-2 pi while the track's course spreads (SD) more than this "
                                      "are radians, deg")
    radians_attitude_sd: float = setting(0.02, Range(0.0, 10.0, lo_open=True), USBLCAL,
                                         "warn that pitch and roll are radians when both vary (SD) less than this ...")
    radians_attitude_max: float = setting(0.3, Range(0.0, 10.0, lo_open=True), USBLCAL,
                                          "... and never exceed this in size")

    def __post_init__(self):
        check_settings(self)

    def to_dict(self) -> dict:
        """The thresholds as plain values, as the result JSON's ``thresholds.sanity``."""
        return asdict(self)


@dataclass(frozen=True)
class Finding:
    """One sanity finding: ``code`` (stable, e.g. ``fixes-point-up``), ``severity``
    ('error': the input or result cannot be trusted; 'warning': check it), the ``message``
    in a surveyor's words, and the ``option`` that fixes it (None when there is none)."""

    code: str
    severity: str
    message: str
    option: str | None = None

    def to_dict(self) -> dict:
        """The finding as plain JSON-able values (code, severity, message, option)."""
        return asdict(self)

    def __str__(self) -> str:
        return f"{self.severity.upper()} [{self.code}]: {self.message}"


#: The input findings whose geometry no fit can use: the fit's depth of the transponder below
#: the transceiver would be zero or negative (``usblcal.api.calibrate`` refuses them too).
IMPOSSIBLE_GEOMETRY = ("transponder-above-antenna", "transponder-above-transceiver")


def errors(findings: list[Finding]) -> list[Finding]:
    """The findings of severity 'error'."""
    return [f for f in findings if f.severity == "error"]


def check_inputs(survey: Survey, transponder_n: Vector, lever_arm_b: Vector = (0.0, 0.0, 0.0), *,
                 lever_arm_given: bool = True,
                 range_factor: float | None = None, convergence_deg: float | None = None,
                 heading_reference: str | None = None, thresholds: SanityThresholds | None = None) -> list[Finding]:
    """The input checks of the module docstring, with the limits of ``thresholds``
    (:class:`SanityThresholds`). ``range_factor`` k (default the thresholds'): the median
    ratio of fix range to geometric distance must lie in [1/k, k]; ``convergence_deg``: the
    grid convergence at the survey when a projection is known (None: unknown);
    ``heading_reference``: 'grid' or 'true' when the user said which the headings are."""
    th = thresholds or SanityThresholds()
    if range_factor is not None:
        if not (isinstance(range_factor, (int, float)) and math.isfinite(range_factor) and range_factor > 1.0):
            raise ValueError(f"range_factor must be a number above 1, got {range_factor!r}")
        th = replace(th, range_factor=float(range_factor))
    range_factor = th.range_factor
    out: list[Finding] = []
    T = np.asarray(transponder_n, dtype=float).reshape(3)
    p_tr = transceiver_track(survey, lever_arm_b)
    d_n = rotate(survey.C_nb, survey.r_t)                  # each fix in n, from the transceiver
    z_tr = float(np.mean(p_tr[:, 2]))
    below = T[2] - z_tr                                     # the transponder's height above the transceiver
    antenna_u = float(np.mean(survey.p_n[:, 2]))
    if T[2] > antenna_u:
        looks = " (it looks like a depth)" if abs(T[2] + np.median(d_n[:, 2])) < 0.2 * abs(T[2]) or \
            abs(T[2] - np.median(np.abs(d_n[:, 2]))) < 0.2 * abs(T[2]) else ""
        out.append(Finding("transponder-above-antenna", "error",
                           f"the transponder's height U = {T[2]:+.2f} m is above the GNSS antenna (mean height "
                           f"{antenna_u:+.2f} m){looks}; U is positive up, so a transponder {abs(T[2]):.0f} m down has "
                           f"U = {-abs(T[2]):.2f}: give --transponder E,N,{-abs(T[2]):g} (or its depth with "
                           f"--transponder-depth)", "--transponder"))
    elif below >= 0.0:
        out.append(Finding("transponder-above-transceiver", "error",
                           f"the transponder's height U = {T[2]:+.2f} m is not below the transceiver (mean height "
                           f"{z_tr:+.2f} m, the antenna's plus the lever arm): a USBL transponder lies below its "
                           f"transceiver, and the fit's geometry (its depth below the transceiver) would not be "
                           f"finite; check the transponder's U (positive up) and the lever arm's z (up)",
                           "--transponder"))
    elif below < -1.0:
        up = d_n[:, 2] > 0
        if up.mean() > 0.5:
            out.append(Finding("fixes-point-up", "error",
                               f"{int(up.sum())} of {len(up)} fixes point up (z > 0 once turned level with the "
                               f"attitude) while the transponder is {-below:.0f} m below the transceiver: the fixes' z "
                               f"axis is probably positive down (or the values are depths); read them with --fix-axes "
                               f"(docs/survey-table.md) or give z up", "--fix-axes"))
    out += _radians(survey, p_tr, th)
    dist = np.linalg.norm(T - p_tr, axis=1)
    rho = np.linalg.norm(survey.r_t, axis=1)
    ok = dist > 0
    if ok.any():
        ratio = float(np.median(rho[ok] / dist[ok]))
        if not (1.0 / range_factor <= ratio <= range_factor):
            out.append(Finding("range-mismatch", "error",
                               f"the fixes' ranges are {ratio:.2f} times the distance from the transceiver to the "
                               f"given transponder (median over {int(ok.sum())} fixes; allowed 1/{range_factor:g} to "
                               f"{range_factor:g}): the transponder position, the units of x, y, z (feet?) or the "
                               f"lever arm is wrong", "--transponder"))
    if not lever_arm_given:
        out.append(Finding("lever-arm-not-given", "warning",
                           "no lever arm given: 0, 0, 0 assumed (the GNSS antenna at the transceiver); a lever arm "
                           "left out biases the roll and pitch and the transponder height", "--lever-arm"))
    if convergence_deg is not None and heading_reference is None and abs(convergence_deg) > th.convergence_warn_deg:
        out.append(Finding("heading-reference", "warning",
                           f"the grid convergence here is {convergence_deg:+.3f} deg, and it is not said whether the "
                           f"headings are grid or true: true headings taken as grid turn every fix by that much (alpha "
                           f"off by {abs(convergence_deg):.3f} deg)", "--heading-reference"))
    return out


def _radians(survey: Survey, p_tr: np.ndarray, th: SanityThresholds) -> list[Finding]:
    turn_deg, small, most = th.radians_turn_deg, th.radians_attitude_sd, th.radians_attitude_max
    out = []
    h = survey.heading
    step = np.diff(p_tr[:, :2], axis=0)
    moving = np.hypot(step[:, 0], step[:, 1]) > 0.1
    if moving.sum() > 10:
        cog = np.degrees(np.arctan2(step[moving, 0], step[moving, 1]))
        _, sd = circular_stats_deg(cog)
        turns = sd > turn_deg
    else:
        turns = False
    if np.all(np.abs(h) <= 2 * math.pi + 1e-6) and turns and np.ptp(h) > 0.5:
        out.append(Finding("angles-look-like-radians", "error",
                           f"every heading lies within +-{2 * math.pi:.2f} while the track turns through more than "
                           f"{turn_deg:g} degrees: the headings (and probably pitch and roll) are in radians; read "
                           f"them with --angle-units rad", "--angle-units"))
    elif len(h) > 100 and np.std(survey.pitch) < small and np.std(survey.roll) < small \
            and np.max(np.abs(survey.pitch)) < most and np.max(np.abs(survey.roll)) < most:
        out.append(Finding("angles-look-like-radians", "warning",
                           f"pitch and roll vary by less than {small:g} (SD {np.std(survey.pitch):.4f}, "
                           f"{np.std(survey.roll):.4f}) over {len(h)} fixes: if they are radians, read them with "
                           f"--angle-units rad", "--angle-units"))
    return out


def check_result(run: CalibrationRun, *, spread_factor: float | None = None, spread_floor_deg: float | None = None,
                 thresholds: SanityThresholds | None = None) -> list[Finding]:
    """The result checks of the module docstring, on a :class:`~usblcal.api.CalibrationRun`,
    with the limits of ``thresholds`` (:class:`SanityThresholds`).

    lines-disagree: a per-line standard deviation (line method) above the larger of
    ``spread_floor_deg`` and ``spread_factor`` times what the noise allows (the angular
    noise ``lines_noise_deg`` over the square root of a line's fixes); the two keywords
    override the thresholds' ``lines_disagree_floor_deg`` and ``lines_disagree_factor``."""
    th = thresholds or SanityThresholds()
    spread_factor = th.lines_disagree_factor if spread_factor is None else spread_factor
    spread_floor_deg = th.lines_disagree_floor_deg if spread_floor_deg is None else spread_floor_deg
    out: list[Finding] = []
    r = run.result
    if isinstance(r, LineMethodResult):
        if not any(ln.converged for ln in r.lines):
            out.append(Finding("no-line-converged", "error",
                               f"no line converged in {r.max_iter} iterations: the mean over all lines is not a "
                               f"calibration (check the fixes' axes, the transponder and the attitude signs)", None))
        stds = {"alpha": r.alpha_std_deg, "beta": r.beta_std_deg, "gamma": r.gamma_std_deg}
        n_line = float(np.median([ln.n_fixes for ln in r.lines])) if r.lines else 1.0
        allowed = max(spread_floor_deg, spread_factor * th.lines_noise_deg / math.sqrt(max(n_line, 1.0)))
        bad = {k: v for k, v in stds.items() if v is not None and v > allowed}
        if bad:
            out.append(Finding("lines-disagree", "error",
                               "the lines disagree: between-line SD " + ", ".join(f"{k} {v:.3f} deg" for k, v in
                                                                                 bad.items())
                               + f", where the noise allows about {allowed:.3f} deg: a sign or axis slipped in the "
                               f"inputs, a wrong transponder, or a mounting the method did not find", None))
    vt = getattr(r, "variance_test", None)
    if isinstance(vt, dict) and vt.get("verdict") == "too_large":
        p = vt.get("p_upper")
        out.append(Finding("not-consistent", "warning",
                           "the residuals are larger than the stated noise allows (chi-square test of the variance "
                           "factor" + (f", P = {p:.2g}" if isinstance(p, (int, float)) else "") + "): a model is "
                           "missing (refraction, a range scale, latency, a lever arm) or the noise is understated; "
                           "the sigmas are scaled by the data, the angles may be biased (see the warnings)", None))
    if run.after.drms_m > th.worse_after_factor * run.before.drms_m + th.worse_after_margin_m:
        out.append(Finding("worse-after", "error",
                           f"positioning is worse after the calibration (DRMS {run.after.drms_m:.2f} m) than before "
                           f"({run.before.drms_m:.2f} m): do not enter it", None))
    return out
