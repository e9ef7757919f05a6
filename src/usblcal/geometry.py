"""Survey geometry: the transceiver's track, a track's principal axis, where each fix puts the
transponder, how those positions scatter, and statistics of angles on a circle.

Below every room that needs them (correct, estimate, verify, report), above the readers and
the convention (:mod:`usblcal.frames`, which does every rotation). Frames as in
docs/conventions.md: n = ENU grid, b = (starboard, forward, up) at the GNSS antenna,
t = transceiver.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ._check import triple
from ._poses import MAX_POSE_GAP_FACTOR, NO_POSE_REASONS, NOMINAL_SOUND_SPEED_MPS, interpolate_poses, two_way_time
from .frames import georeference, rotate
from .read.survey import Survey

__all__ = ["TrackAxis", "principal_axis", "axis_direction", "transceiver_track", "motion_rates", "shifted_by_latency",
           "NOMINAL_SOUND_SPEED_MPS", "MAX_POSE_GAP_FACTOR", "NO_POSE_REASONS", "two_way_time", "interpolate_poses",
           "transmit_poses",
           "georeference_survey", "PositioningStats", "positioning_stats", "circular_stats_deg"]


@dataclass(frozen=True)
class TrackAxis:
    """The principal axis of a horizontal track (frame n, E and N).

    centroid_n (2,): mean position; direction_n (2,): unit vector along the axis, oriented
    so that the points advance along it in time (row order unless a time was given);
    course_deg: that direction clockwise from grid north, in [0, 360); along_m: extent
    (max - min) of the points along the axis; across_m: their extent across it.
    """

    centroid_n: np.ndarray
    direction_n: np.ndarray
    course_deg: float
    along_m: float
    across_m: float

    @property
    def aspect(self) -> float:
        """along_m / across_m (inf for points exactly on a line, 0 for one point)."""
        if self.across_m > 0:
            return self.along_m / self.across_m
        return math.inf if self.along_m > 0 else 0.0


def principal_axis(h_n: np.ndarray, time: np.ndarray | None = None) -> TrackAxis:
    """Orthogonal (total least squares) line through horizontal points h_n (N, 2) in n.

    Unlike regressing northing on easting (Chen's (2013) Y = X cot(theta) + b), it works for
    north-south tracks. The direction is oriented so that the points advance with ``time``
    (row order when None).
    """
    h = np.asarray(h_n, dtype=float)
    B = h.mean(axis=0)
    dh = h - B
    t = np.arange(len(h), dtype=float) if time is None else np.asarray(time, dtype=float)
    u, course = axis_direction(dh.T @ dh, dh.T @ (t - t.mean()))
    s = dh @ u
    across = dh @ np.array([u[1], -u[0]])
    return TrackAxis(centroid_n=B, direction_n=u, course_deg=course,
                     along_m=float(np.ptp(s)) if len(s) else 0.0, across_m=float(np.ptp(across)) if len(s) else 0.0)


def axis_direction(scatter: np.ndarray, with_time: np.ndarray) -> tuple[np.ndarray, float]:
    """The principal axis of :func:`principal_axis` from the centred sums of a horizontal track
    (frame n, E and N): ``scatter`` (2, 2), sum dh dh^T, and ``with_time`` (2,), sum dh (t - mean t).
    Returns (u, course_deg): the unit direction in n, oriented so that the points advance with
    time (s = dh . u grows with t), and that direction clockwise from grid north in [0, 360)."""
    a, b, c = float(scatter[0][0]), float(scatter[0][1]), float(scatter[1][1])
    h = math.hypot(0.5 * (a - c), b)            # the larger eigenvalue is (a + c) / 2 + h
    # its eigenvector, from the larger diagonal entry (no cancellation); (0, 1) for a round cloud
    ux, uy = ((0.5 * (a - c) + h, b) if a > c or (a == c and b != 0) else (b, 0.5 * (c - a) + h))
    norm = math.hypot(ux, uy)
    ux, uy = (ux / norm, uy / norm) if norm > 0 else (0.0, 1.0)
    if ux * float(with_time[0]) + uy * float(with_time[1]) < 0:   # sum (s - mean s)(t - mean t), as mean s is 0
        ux, uy = -ux, -uy
    return np.array([ux, uy]), math.degrees(math.atan2(ux, uy)) % 360.0


def transceiver_track(survey: Survey, lever_arm_b) -> np.ndarray:
    """Transceiver positions in n, (N, 3): p_n + C_nb l_b (antenna plus the lever arm in b)."""
    return survey.p_n + rotate(survey.C_nb, np.asarray(lever_arm_b, dtype=float))


def motion_rates(survey: Survey) -> tuple[np.ndarray, np.ndarray]:
    """Per-line finite-difference rates at the fix epochs (numpy.gradient within each line).

    Returns (v_n, att_rate): the antenna velocity in n (N, 3), m/s, and the rates of
    (heading, pitch, roll) (N, 3) in deg/s (heading unwrapped first). A line of one fix
    has zero rates.
    """
    n = len(survey)
    v = np.zeros((n, 3))
    w = np.zeros((n, 3))
    for _, idx in survey.iter_line_indices():
        if len(idx) < 2:
            continue
        t = survey.time[idx]
        v[idx] = np.gradient(survey.p_n[idx], t, axis=0)
        att = np.column_stack([np.unwrap(survey.heading[idx], period=360.0), survey.pitch[idx], survey.roll[idx]])
        w[idx] = np.gradient(att, t, axis=0)
    return v, w


def shifted_by_latency(survey: Survey, latency_s: float) -> Survey:
    """The survey with its navigation and attitude taken ``latency_s`` seconds after each fix's
    stamp: p(t + tau) = p + tau v, attitude(t + tau) = attitude + tau * rate, linearised within
    each line with :func:`motion_rates` (the least-squares latency model, docs/least-squares.md)."""
    if not math.isfinite(latency_s):
        raise ValueError(f"latency_s must be finite, got {latency_s!r}")
    if latency_s == 0.0:
        return survey
    v, w = motion_rates(survey)
    tau = float(latency_s)
    from dataclasses import replace
    return replace(survey, p_n=survey.p_n + tau * v, heading=survey.heading + tau * w[:, 0],
                   pitch=survey.pitch + tau * w[:, 1], roll=survey.roll + tau * w[:, 2])


def transmit_poses(survey: Survey, two_way_s: np.ndarray,
                   max_gap_factor: float = MAX_POSE_GAP_FACTOR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The antenna position (N, 3) in n and attitude (N, 3) in deg at each fix's transmit
    epoch, ``time - two_way_s``, interpolated within the fix's line from the survey's own
    rows (:func:`interpolate_poses`; a fix's own row is its reception pose). Returns
    (p_tx, hpr_tx, code): code as :func:`interpolate_poses` (0: a pose)."""
    n = len(survey)
    p_tx, a_tx = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    code = np.full(n, 4, dtype=np.uint8)       # "no_track" unless the line has two ordered rows
    hpr = np.column_stack([survey.heading, survey.pitch, survey.roll])
    tw = np.asarray(two_way_s, dtype=float)
    for _, idx in survey.iter_line_indices():
        t = survey.time[idx]
        good = np.isfinite(t) & np.all(np.isfinite(survey.p_n[idx]), axis=1) & np.all(np.isfinite(hpr[idx]), axis=1)
        rows = idx[good]
        if len(rows) < 2 or np.any(np.diff(survey.time[rows]) <= 0):
            continue
        p_tx[idx], a_tx[idx], code[idx] = interpolate_poses(survey.time[rows], survey.p_n[rows], hpr[rows],
                                                            t - tw[idx], max_gap_factor)
    return p_tx, a_tx, code


def georeference_survey(survey: Survey, lever_arm_b, C_bt: np.ndarray | None = None) -> np.ndarray:
    """Transponder position of every fix in n, (N, 3): T_i = p_i + C_nb,i (l_b + C_bt r_t,i).

    C_bt: transceiver -> body (None: no calibration). The whole calibration (range scale,
    latency, the fixes' sound-speed model) is :meth:`usblcal.calibration.Calibration.georeference`.
    """
    return georeference(survey.p_n, survey.C_nb, survey.r_t, np.asarray(lever_arm_b, dtype=float), C_bt)


@dataclass
class PositioningStats:
    """Scatter of georeferenced fixes (m, frame n: E, N, U) about the known transponder.

    Per axis: bias (mean error), SD about the mean (ddof=1) and RMS about the known
    transponder; DRMS = sqrt(rms_E^2 + rms_N^2) about the known transponder (bias
    included, as a crew checks a calibration) and 2DRMS; each also as % of the mean slant
    range of the fixes.
    """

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


def positioning_stats(survey: Survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0),
                      C_bt: np.ndarray | None = None, mask: np.ndarray | None = None, *,
                      positions_n: np.ndarray | None = None) -> PositioningStats:
    """Scatter of the fixes of ``survey`` (those in ``mask``) georeferenced with ``C_bt``
    about ``transponder_n`` (n, U up). ``positions_n`` (N, 3): positions already
    georeferenced (e.g. by :meth:`usblcal.calibration.Calibration.georeference`) instead."""
    T_i = georeference_survey(survey, lever_arm_b, C_bt) if positions_n is None else np.asarray(positions_n)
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
    return PositioningStats(n_fixes=int(len(err)), bias_enu_m=triple(bias), sd_enu_m=triple(sd),
                            rms_enu_m=triple(rms), drms_m=drms, two_drms_m=2 * drms, mean_slant_range_m=r,
                            sd_pct_of_range=triple(100 * sd / r), drms_pct_of_range=100 * drms / r)


def circular_stats_deg(angles_deg) -> tuple[float, float]:
    """(circular mean in [0, 360), circular standard deviation) of angles in degrees, e.g.
    headings; the SD is sqrt(-2 ln R), R the mean resultant length."""
    r = np.radians(np.asarray(angles_deg, dtype=float))
    c, s = float(np.cos(r).mean()), float(np.sin(r).mean())
    R = min(1.0, math.hypot(c, s))
    mean = float(np.mod(np.degrees(math.atan2(s, c)), 360.0))
    return mean, (float(np.degrees(math.sqrt(-2.0 * math.log(R)))) if R > 0 else 180.0)
