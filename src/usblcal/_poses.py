"""Poses between the rows of a track: the cubic curve the ship-motion model interpolates
with (transmit poses of the fixes, receive poses of a ping table), and the two-way time of a
fix. Pure numpy, so the box-in imports it without the survey's geometry; re-exported by
:mod:`usblcal.geometry`. Frames: positions in n (E, N, U, m), attitude in degrees."""

from __future__ import annotations

import numpy as np

__all__ = ["NOMINAL_SOUND_SPEED_MPS", "MAX_POSE_GAP_FACTOR", "NO_POSE_REASONS", "two_way_time", "interpolate_poses"]


#: The speed (m/s) that turns a fix's slant range into its two-way travel time when the fixes'
#: sound-speed model gives none (the simulator and the ship-motion model use the same one).
NOMINAL_SOUND_SPEED_MPS = 1500.0
#: A pose is interpolated between two rows at most this many times the median row interval of
#: their line (or table) apart; across a longer gap there is none (docs/limits.md).
MAX_POSE_GAP_FACTOR = 3.0
#: Why :func:`interpolate_poses` has no pose for an epoch.
NO_POSE_REASONS = ("", "before_first_pose", "after_last_pose", "pose_gap", "no_track")


def two_way_time(r_t: np.ndarray, speed_mps: float | None = None) -> np.ndarray:
    """Two-way travel times (N,) in s of fixes r_t (N, 3): 2 ‖r_t‖ / speed
    (default :data:`NOMINAL_SOUND_SPEED_MPS`)."""
    c = NOMINAL_SOUND_SPEED_MPS if speed_mps is None else float(speed_mps)
    return 2.0 * np.linalg.norm(np.asarray(r_t, dtype=float), axis=1) / c


def interpolate_poses(time: np.ndarray, p_n: np.ndarray, hpr_deg: np.ndarray, query: np.ndarray,
                      max_gap_factor: float = MAX_POSE_GAP_FACTOR
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Antenna positions and attitudes at the epochs ``query`` (M,), a cubic Hermite curve
    between the rows whose slopes are the central differences (Catmull-Rom; one-sided at the
    ends and beside a gap), so that waves sampled at a few rows a period keep their shape (``time`` (N,)
    increasing, s; ``p_n`` (N, 3) in n, m; ``hpr_deg`` (N, 3) heading, pitch, roll in deg,
    heading unwrapped through its shortest turns).

    An epoch at most one median row interval before the first row (or after the last) is
    extrapolated along the end row's slope; an epoch further out, or between two rows more than
    ``max_gap_factor`` median intervals apart, has no pose; so has every epoch when there
    are fewer than two rows ("no_track"). Returns (p (M, 3), hpr (M, 3),
    code (M,) uint8): the index of the reason in :data:`NO_POSE_REASONS` (0: a pose; the
    others' p and hpr are NaN)."""
    t = np.asarray(time, dtype=float)
    q = np.asarray(query, dtype=float)
    m = len(q)
    p_out, a_out = np.full((m, 3), np.nan), np.full((m, 3), np.nan)
    code = np.zeros(m, dtype=np.uint8)
    if len(t) < 2:
        code[:] = 4
        return p_out, a_out, code
    dt = np.diff(t)
    step = float(np.median(dt))
    j = np.clip(np.searchsorted(t, q, side="right") - 1, 0, len(t) - 2)
    before, after = q < t[0] - step, q > t[-1] + step
    gap = dt[j] > max_gap_factor * step
    code[gap] = 3
    code[before] = 1
    code[after] = 2
    ok = code == 0
    y = np.column_stack([np.asarray(p_n, dtype=float), np.asarray(hpr_deg, dtype=float)])
    y[:, 3] = np.unwrap(y[:, 3], period=360.0)
    seg = np.diff(y, axis=0) / dt[:, None]                # each interval's own slope
    wide = dt > max_gap_factor * step
    left, right = np.vstack([seg[:1], seg]), np.vstack([seg, seg[-1:]])
    lw, rw = np.r_[True, wide], np.r_[wide, True]         # no usable interval on that side
    slope = np.where((lw | rw)[:, None], np.where(lw[:, None], right, left), np.gradient(y, t, axis=0))
    j, qo = j[ok], q[ok]
    h = dt[j][:, None]
    f = ((qo - t[j])[:, None] / h)
    inside = ((f >= 0) & (f <= 1))[:, 0]
    f2, f3 = f * f, f * f * f
    cubic = ((2 * f3 - 3 * f2 + 1) * y[j] + (f3 - 2 * f2 + f) * h * slope[j] + (-2 * f3 + 3 * f2) * y[j + 1]
             + (f3 - f2) * h * slope[j + 1])
    end = np.where(f < 0, 0, 1)[:, 0] + j          # the end row an extrapolated epoch leans on
    line = y[end] + (qo - t[end])[:, None] * slope[end]
    out = np.where(inside[:, None], cubic, line)
    out[:, 3] = np.mod(out[:, 3], 360.0)
    p_out[ok], a_out[ok] = out[:, :3], out[:, 3:]
    return p_out, a_out, code
