"""Interpolating navigation streams to USBL epochs, refusing epochs in gaps.

Positions are interpolated linearly in the projected grid. Heading alone is unwrapped
before linear interpolation. Full attitude (or pitch and roll alone) is interpolated on
the rotation (spherical linear interpolation of C_nb), never per Euler angle, so a
heading through north or a roll through zero is interpolated on the shortest arc.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..frames import C_nb2attitude, attitude2C_nb

__all__ = ["bracket", "interp_linear", "interp_previous", "interp_heading", "interp_attitude"]


def bracket(t_src: np.ndarray, t: np.ndarray, max_gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Which epochs ``t`` can be interpolated from samples ``t_src`` (strictly increasing).

    Returns (ok, why) with why 0 = ok, 1 = outside the stream's time span, 2 = the two
    bracketing samples are more than ``max_gap`` seconds apart.
    """
    t_src = np.asarray(t_src, float)
    t = np.asarray(t, float)
    why = np.zeros(t.shape, np.int8)
    if t_src.size < 2:
        why[:] = 1
        return why == 0, why
    j = np.searchsorted(t_src, t, side="right")
    exact = (j > 0) & (t_src[np.maximum(j - 1, 0)] == t)
    outside = ((j == 0) | (j == t_src.size)) & ~exact
    jj = np.clip(j, 1, t_src.size - 1)
    gap = (t_src[jj] - t_src[jj - 1]) > max_gap
    why[gap & ~exact] = 2
    why[outside] = 1
    return why == 0, why


def interp_linear(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of ``values`` (N,) or (N, k) at ``t``."""
    values = np.asarray(values, float)
    if values.ndim == 1:
        return np.interp(t, t_src, values)
    return np.column_stack([np.interp(t, t_src, values[:, k]) for k in range(values.shape[1])])


def interp_previous(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The value of the last sample at or before each epoch ``t`` (the first sample's before
    it): a quality figure such as GGA's HDOP or satellite count, which holds until the next
    record and is not interpolated."""
    values = np.asarray(values, float)
    j = np.clip(np.searchsorted(np.asarray(t_src, float), np.asarray(t, float), side="right") - 1, 0,
                max(len(values) - 1, 0))
    return values[j] if len(values) else np.full(np.shape(t), np.nan)


def interp_heading(t_src: np.ndarray, heading: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Heading (degrees) at ``t``: unwrapped, interpolated linearly, wrapped to [0, 360)."""
    u = np.rad2deg(np.unwrap(np.deg2rad(np.asarray(heading, float))))
    return np.mod(np.interp(t, t_src, u), 360.0)


def interp_attitude(t_src: np.ndarray, heading: np.ndarray | None, pitch: np.ndarray, roll: np.ndarray,
                    t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heading, pitch, roll) at ``t`` by slerp of C_nb = Rz(-heading) Rx(pitch) Ry(roll).

    With ``heading=None`` only the levelling rotation Rx(pitch) Ry(roll) is interpolated
    (heading then comes from another stream). ``t`` must lie within ``t_src``'s span.
    """
    t_src = np.asarray(t_src, float)
    h = np.zeros_like(t_src) if heading is None else np.asarray(heading, float)
    C = attitude2C_nb(h, pitch, roll)
    rot = Rotation.from_matrix(C)
    tq = np.clip(np.asarray(t, float), t_src[0], t_src[-1])
    Ci = Slerp(t_src, rot)(tq).as_matrix()
    hh, pp, rr = C_nb2attitude(Ci)
    return hh, pp, rr
