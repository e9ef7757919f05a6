"""The Python API behind the CLI: calibrate a survey, apply a calibration, load results.

>>> from usblcal import read_survey, calibrate
>>> cal = calibrate(read_survey("survey.csv"), transponder_n=(163780.57, 2489603.35, -297.09))
>>> cal.result.alpha_deg, cal.after.drms_m

Angles are the misalignment of conventions.md (C_bt = Rz(alpha) Rx(beta) Ry(gamma),
transceiver -> body, degrees); positions are in the survey's grid (frame n, U up).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace

import numpy as np

from . import _check
from .correct.refraction import FixModel, straight_line_survey
from .estimate.lsq import LsqCalibrator, LsqResult
from .estimate.seed import SeedEstimator, SeedResult
from .frames import CONVENTION, misalignment2C_bt
from .read.survey import Survey
from .report.positioning import PositioningStats, positioning_stats

__all__ = ["Calibration", "calibrate", "apply_calibration", "load_calibration"]


@dataclass
class Calibration:
    """A fitted calibration with positioning before and after (fixes georeferenced with
    no calibration, and with the estimate)."""

    result: SeedResult | LsqResult
    estimator: SeedEstimator | LsqCalibrator
    before: PositioningStats
    after: PositioningStats

    def to_dict(self) -> dict:
        d = self.result.to_dict()
        d["positioning"] = {"before": self.before.to_dict(), "after": self.after.to_dict()}
        return d


def calibrate(survey: Survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0), *, roll_from: str | None = None,
              tol_deg: float | None = None, max_iter: int = 50, method: str = "seed", refraction: FixModel | None = None,
              **lsq_options) -> Calibration:
    """Estimate the misalignment of ``survey`` with the seed's line method (eqs 9-13), or with
    ``method="lsq"`` the joint least squares (``lsq_options``: :class:`LsqCalibrator` settings;
    ``transponder_n`` is then the starting value unless the transponder is fixed).

    ``roll_from`` (default 'x') and ``tol_deg`` (default 1e-3) are the seed method's; giving
    them with ``method="lsq"`` is an error, as is an lsq option with the seed method.
    transponder_n (E, N, U in the survey's grid) and lever_arm_b (body frame, m) must be
    finite and plausible (``usblcal._check``).
    ``refraction``: how the USBL formed its fixes through the water column (a
    :class:`~usblcal.correct.refraction.FixModel` with the sound-velocity profile;
    docs/sound-speed.md), for either method; with ``method="lsq"`` and ``pings`` but no
    ``svp``, its profile serves the travel times too."""
    _check.choice("method", method, ("seed", "lsq"))
    transponder_n = _check.vector("transponder_n", transponder_n, _check.POSITION_N)
    lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
    if method == "lsq":
        given = [k for k, v in (("roll_from", roll_from), ("tol_deg", tol_deg)) if v is not None]
        if given:
            raise ValueError(f"{' and '.join(given)} apply to method='seed' only (the least squares' stop "
                             "criterion is its option tol)")
        return _calibrate_lsq(survey, transponder_n, lever_arm_b, max_iter=max_iter, refraction=refraction,
                              **lsq_options)
    if lsq_options:
        raise TypeError(f"options {sorted(lsq_options)} apply to method='lsq' only")
    est = SeedEstimator(roll_from="x" if roll_from is None else roll_from, tol_deg=1e-3 if tol_deg is None else tol_deg,
                        max_iter=max_iter, refraction=refraction).fit(survey, transponder_n, lever_arm_b)
    if refraction is None:
        before = positioning_stats(survey, transponder_n, lever_arm_b, None)
        after = positioning_stats(survey, transponder_n, lever_arm_b, est.C_bt_)
    else:   # both through the profile: the fixes' straight-line equivalents, without and with the estimate
        straight, sl = straight_line_survey(refraction, survey, transponder_n, lever_arm_b, None)
        before = positioning_stats(straight, transponder_n, lever_arm_b, None, mask=sl.ok)
        straight, sl = straight_line_survey(refraction, survey, transponder_n, lever_arm_b, est.C_bt_)
        after = positioning_stats(straight, transponder_n, lever_arm_b, est.C_bt_, mask=sl.ok)
    return Calibration(result=est.result_, estimator=est, before=before, after=after)


def _calibrate_lsq(survey: Survey, transponder_n, lever_arm_b, pings=None, svp=None, surface_height: float = 0.0,
                   transponder_id: str | None = None, **options) -> Calibration:
    """Joint least squares; positioning after uses the solved transponder, lever arm and
    range scale, over the fixes it kept. With ``pings`` (and ``svp``), the travel times of
    transponder ``transponder_id`` enter the fit too (:class:`~usblcal.estimate.joint.JointCalibrator`;
    its ping settings go in ``options``)."""
    if pings is not None:
        from .estimate.joint import JointCalibrator
        model = options.get("refraction")
        est = JointCalibrator(**options).fit(survey, transponder_n, lever_arm_b, pings=pings,
                                             svp=svp if svp is not None or model is None else model.profile,
                                             surface_height=surface_height, transponder_id=transponder_id)
    else:
        est = LsqCalibrator(**options).fit(survey, transponder_n, lever_arm_b)
    r = est.result_
    scaled = replace(survey, r_t=survey.r_t / r.range_scale)
    if est.fix_model_ is None:
        before = positioning_stats(survey, transponder_n, lever_arm_b, None)
        after = positioning_stats(scaled, r.transponder_n, r.lever_arm_b, est.C_bt_, mask=r.used_mask)
    else:   # both through the profile (as the seed method's): the fixes' straight-line equivalents
        straight, sl = straight_line_survey(est.fix_model_, survey, transponder_n, lever_arm_b, None)
        before = positioning_stats(straight, transponder_n, lever_arm_b, None, mask=sl.ok)
        straight, sl = straight_line_survey(est.fix_model_, scaled, r.transponder_n, r.lever_arm_b, est.C_bt_)
        after = positioning_stats(straight, r.transponder_n, r.lever_arm_b, est.C_bt_, mask=r.used_mask & sl.ok)
    return Calibration(result=r, estimator=est, before=before, after=after)


def apply_calibration(survey: Survey, misalignment_deg, lever_arm_b=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Georeference every fix with the misalignment (alpha, beta, gamma) in degrees: the
    transponder position of each fix in n, (N, 3)."""
    from .report.positioning import georeference_survey
    misalignment_deg = _check.vector("misalignment_deg", misalignment_deg, _check.ANGLE_DEG)
    lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
    return georeference_survey(survey, lever_arm_b, misalignment2C_bt(*misalignment_deg))


def load_calibration(path: str | os.PathLike) -> tuple[float, float, float]:
    """(alpha, beta, gamma) in degrees from a result JSON written by ``usblcal calibrate``.

    Refuses a file written in another convention, and angles that are not finite or not
    plausible (``usblcal._check.ANGLE_DEG``)."""
    with open(path, encoding="utf-8") as fh:
        try:
            d = json.load(fh)
        except ValueError as exc:
            raise ValueError(f"{path}: not a JSON file ({exc})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: not a usblcal result (a JSON object with alpha_deg, beta_deg, gamma_deg)")
    try:
        angles = (float(d["alpha_deg"]), float(d["beta_deg"]), float(d["gamma_deg"]))
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: not a usblcal result (needs numeric alpha_deg, beta_deg, gamma_deg)") from None
    for k, v in zip(("alpha_deg", "beta_deg", "gamma_deg"), angles):
        why = _check.ANGLE_DEG.problem(v)
        if why is not None:
            raise ValueError(f"{path}: {k} {why}, got {v!r}")
    if d.get("convention", CONVENTION) != CONVENTION:
        raise ValueError(f"{path}: written in convention {d.get('convention')!r}, expected {CONVENTION!r}")
    return angles
