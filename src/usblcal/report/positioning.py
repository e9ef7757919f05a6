"""Positioning statistics: the scatter of georeferenced fixes around the known transponder.

Every fix is georeferenced with a calibration (none, or an estimate):
T_i = p_i + C_nb,i (l_b + C_bt r_t,i) in frame n, and compared with the known
transponder T. Reported per axis E, N, U: the bias (mean error), the standard
deviation about the mean (SD, ddof=1) and the RMS error about the known transponder;
horizontally DRMS = sqrt(rms_E^2 + rms_N^2) and 2DRMS, both about the known transponder
(bias included, as a crew checks a calibration); and each as a percentage of the mean
slant range.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..frames import georeference
from ..read.survey import Survey

__all__ = ["PositioningStats", "positioning_stats", "georeference_survey"]


@dataclass
class PositioningStats:
    """Scatter of georeferenced fixes (m, frame n: E, N, U) about the known transponder."""

    n_fixes: int
    bias_enu_m: tuple[float, float, float]
    sd_enu_m: tuple[float, float, float]
    rms_enu_m: tuple[float, float, float]
    drms_m: float
    two_drms_m: float
    mean_slant_range_m: float
    sd_pct_of_range: tuple[float, float, float]
    drms_pct_of_range: float

    def to_dict(self) -> dict:
        return asdict(self)


def georeference_survey(survey: Survey, lever_arm_b, C_bt: np.ndarray | None = None) -> np.ndarray:
    """Transponder position of every fix in n, (N, 3), with calibration C_bt (None: none)."""
    return georeference(survey.p_n, survey.C_nb, survey.r_t, np.asarray(lever_arm_b, dtype=float), C_bt)


def positioning_stats(survey: Survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0),
                      C_bt: np.ndarray | None = None, mask: np.ndarray | None = None) -> PositioningStats:
    """Scatter of the fixes of ``survey`` (those in ``mask``) georeferenced with ``C_bt``."""
    T_i = georeference_survey(survey, lever_arm_b, C_bt)
    rho = np.linalg.norm(survey.r_t, axis=1)
    if mask is not None:
        T_i, rho = T_i[mask], rho[mask]
    err = T_i - np.asarray(transponder_n, dtype=float)
    bias = err.mean(axis=0)
    sd = err.std(axis=0, ddof=1) if len(err) > 1 else np.zeros(3)
    rms = np.sqrt((err ** 2).mean(axis=0))
    drms = float(np.hypot(rms[0], rms[1]))
    r = float(rho.mean()) if len(rho) else 0.0
    if not r > 0:
        raise ValueError(f"no fix to measure: the mean slant range of the {len(rho)} fixes is {r:g} m (every x, y, z "
                         f"zero?); positioning statistics are relative to it")
    return PositioningStats(n_fixes=int(len(err)), bias_enu_m=tuple(map(float, bias)), sd_enu_m=tuple(map(float, sd)),
                            rms_enu_m=tuple(map(float, rms)), drms_m=drms, two_drms_m=2 * drms, mean_slant_range_m=r,
                            sd_pct_of_range=tuple(float(100 * v / r) for v in sd), drms_pct_of_range=100 * drms / r)
