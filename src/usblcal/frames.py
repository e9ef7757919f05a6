"""Frames, rotations and the USBL measurement model: the one convention of usblcal.

This module implements ``docs/conventions.md`` and nothing else does: every other
module that rotates a vector calls these functions.

Frames
    n  navigation: x East, y North, z Up (ENU) in a projected grid.
    b  vessel body: x starboard, y forward (bow), z up; origin at the GNSS antenna.
    t  transceiver: nominally b's axes, rotated by the misalignment C_bt.
    c  course: x starboard of the reference course, y along it, z up.

Rotations are right-handed and *active* (``rot_z(a) @ v`` turns v counter-clockwise
about z by a). Names carry frames in the navlie style: ``C_nb`` maps a vector resolved
in b to the same vector resolved in n; ``r_tb_n`` would be t relative to b, resolved in n.

All functions are vectorised: angles of shape (N,) give matrices of shape (N, 3, 3),
vectors of shape (N, 3); a scalar angle gives a single (3, 3) matrix. No Python loop runs
over fixes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CONVENTION",
    "rot_x",
    "rot_y",
    "rot_z",
    "attitude2C_nb",
    "attitude_sincos",
    "sincos2C_nb9",
    "C_nb2attitude",
    "misalignment2C_bt",
    "C_bt2misalignment",
    "misalignment_derivatives",
    "attitude_derivatives",
    "georeference",
    "predict_fix",
    "levelled2raw",
    "raw2levelled",
    "northup2raw",
    "raw2northup",
    "wrap_deg",
    "rotate",
    "rotate_T",
    "rotate9",
    "rotate9_T",
    "rot_z_compose9",
    "sincos_deg",
    "attitude2C_nb9",
    "course2C_nc",
    "misalignment_rate_matrix",
    "compose_misalignment",
    "composition_jacobian",
]

#: One-line statement of the convention, written into every result and report.
CONVENTION = (
    "usblcal-1: n=ENU grid, b=(starboard, forward, up) at the GNSS antenna; "
    "C_nb = Rz(-heading) Rx(pitch) Ry(roll), heading clockwise from grid north, "
    "pitch bow-up +, roll starboard-down +; C_bt = Rz(alpha) Rx(beta) Ry(gamma) "
    "(transceiver -> body), alpha counter-clockwise about up (opposite to heading), "
    "beta bow-up +, gamma starboard-down +; fix r_t = C_bt^T (C_nb^T (T - p) - l_b)"
)

Array = NDArray[np.float64]


def _basic(a: ArrayLike, degrees: bool) -> tuple[Array, Array, tuple[int, ...]]:
    arr = np.asarray(a, dtype=float)
    if degrees:
        arr = np.deg2rad(arr)
    return np.cos(arr), np.sin(arr), arr.shape


def rot_x(a: ArrayLike, degrees: bool = False) -> Array:
    """Active right-handed rotation about x by ``a``: [[1,0,0],[0,c,-s],[0,s,c]].

    ``a`` scalar gives (3, 3); shape (N,) gives (N, 3, 3).
    """
    c, s, shape = _basic(a, degrees)
    R = np.zeros(shape + (3, 3))
    R[..., 0, 0] = 1.0
    R[..., 1, 1] = c
    R[..., 1, 2] = -s
    R[..., 2, 1] = s
    R[..., 2, 2] = c
    return R


def rot_y(a: ArrayLike, degrees: bool = False) -> Array:
    """Active right-handed rotation about y by ``a``: [[c,0,s],[0,1,0],[-s,0,c]]."""
    c, s, shape = _basic(a, degrees)
    R = np.zeros(shape + (3, 3))
    R[..., 1, 1] = 1.0
    R[..., 0, 0] = c
    R[..., 0, 2] = s
    R[..., 2, 0] = -s
    R[..., 2, 2] = c
    return R


def rot_z(a: ArrayLike, degrees: bool = False) -> Array:
    """Active right-handed rotation about z by ``a``: [[c,-s,0],[s,c,0],[0,0,1]]."""
    c, s, shape = _basic(a, degrees)
    R = np.zeros(shape + (3, 3))
    R[..., 2, 2] = 1.0
    R[..., 0, 0] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 1, 1] = c
    return R


def _zxy_entries(a_z: ArrayLike, a_x: ArrayLike, a_y: ArrayLike, degrees: bool) -> list:
    """The nine entries of Rz(a_z) Rx(a_x) Ry(a_y), row by row, written out (no matrix products)."""
    cz, sz, _ = _basic(a_z, degrees)
    cx, sx, _ = _basic(a_x, degrees)
    cy, sy, _ = _basic(a_y, degrees)
    return _zxy_from_sincos(cz, sz, cx, sx, cy, sy)


def _zxy_from_sincos(cz, sz, cx, sx, cy, sy) -> list:
    """The nine entries of Rz Rx Ry, row by row, from the cosines and sines of its angles."""
    return [cz * cy - sz * sx * sy, -sz * cx, cz * sy + sz * sx * cy,
            sz * cy + cz * sx * sy, cz * cx, sz * sy - cz * sx * cy,
            -cx * sy, sx, cx * cy]


def attitude_sincos(heading: ArrayLike, pitch: ArrayLike, roll: ArrayLike, degrees: bool = True) -> Array:
    """(cos, sin) of the three angles of C_nb = Rz(-heading) Rx(pitch) Ry(roll), stacked
    (6, N): cos(-heading), sin(-heading), cos(pitch), sin(pitch), cos(roll), sin(roll). Six
    numbers a fix instead of nine, from which :func:`sincos2C_nb9` forms the matrices
    without trigonometry (estimators that keep every fix's rotation between passes)."""
    h = -np.asarray(heading, dtype=float)
    out = []
    for a in (h, pitch, roll):
        c, s, _ = _basic(a, degrees)
        out += [c, s]
    return np.stack(np.broadcast_arrays(*out))


def sincos2C_nb9(sc: ArrayLike) -> Array:
    """The entry-major matrices C_nb (9, N) (entry (a, b) at row 3 a + b) of the cosines and
    sines :func:`attitude_sincos` (6, N): the same doubles as ``attitude2C_nb(...,
    entry_major=True)`` of those angles (the same products, in the same order)."""
    cz, sz, cx, sx, cy, sy = np.asarray(sc, dtype=float)
    R9 = np.empty((9,) + np.shape(cz))
    t = np.empty(np.shape(cz))
    szsx, czsx = sz * sx, cz * sx           # (the left-to-right products of _zxy_from_sincos)
    np.multiply(cz, cy, out=R9[0])
    R9[0] -= np.multiply(szsx, sy, out=t)
    np.negative(np.multiply(sz, cx, out=R9[1]), out=R9[1])
    np.multiply(cz, sy, out=R9[2])
    R9[2] += np.multiply(szsx, cy, out=t)
    np.multiply(sz, cy, out=R9[3])
    R9[3] += np.multiply(czsx, sy, out=t)
    np.multiply(cz, cx, out=R9[4])
    np.multiply(sz, sy, out=R9[5])
    R9[5] -= np.multiply(czsx, cy, out=t)
    np.negative(np.multiply(cx, sy, out=R9[6]), out=R9[6])
    R9[7] = sx
    np.multiply(cx, cy, out=R9[8])
    return R9


def _zxy(a_z: ArrayLike, a_x: ArrayLike, a_y: ArrayLike, degrees: bool, entry_major: bool = False) -> Array:
    """Rz(a_z) Rx(a_x) Ry(a_y) as (..., 3, 3), or entry-major (9, ...) when ``entry_major``
    (entry (a, b) of every matrix contiguous at row 3 a + b)."""
    if (not entry_major and isinstance(a_z, (float, int)) and isinstance(a_x, (float, int))
            and isinstance(a_y, (float, int))):   # one matrix: no arrays
        f = math.radians if degrees else float
        cz, sz, cx, sx = math.cos(f(a_z)), math.sin(f(a_z)), math.cos(f(a_x)), math.sin(f(a_x))
        cy, sy = math.cos(f(a_y)), math.sin(f(a_y))
        return np.array([[cz * cy - sz * sx * sy, -sz * cx, cz * sy + sz * sx * cy],
                         [sz * cy + cz * sx * sy, cz * cx, sz * sy - cz * sx * cy],
                         [-cx * sy, sx, cx * cy]])
    e = _zxy_entries(a_z, a_x, a_y, degrees)
    shape = np.broadcast_shapes(*(np.shape(v) for v in e))
    if entry_major:
        R9 = np.empty((9,) + shape)
        for k, v in enumerate(e):
            R9[k] = v
        return R9
    R = np.empty(shape + (3, 3))
    for k, v in enumerate(e):
        R[..., k // 3, k % 3] = v
    return R


def _zxy_angles(R: ArrayLike) -> tuple[Array, Array, Array]:
    """Inverse of :func:`_zxy`: (a_z, a_x, a_y) in radians, a_x in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=float)
    a_x = np.arcsin(np.clip(R[..., 2, 1], -1.0, 1.0))
    a_y = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
    a_z = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    return a_z, a_x, a_y


def attitude2C_nb(heading: ArrayLike, pitch: ArrayLike, roll: ArrayLike, degrees: bool = True,
                  entry_major: bool = False) -> Array:
    """Body -> navigation rotation: C_nb = Rz(-heading) Rx(pitch) Ry(roll).

    heading clockwise from grid north, pitch bow-up positive, roll starboard-down
    positive (b: starboard, forward, up; n: ENU). Angles in degrees unless
    ``degrees=False``. ``entry_major``: the (9, N) layout of :func:`_zxy` (contiguous
    entries, for estimators' hot loops) instead of (N, 3, 3).
    """
    h = -np.asarray(heading, dtype=float)
    return _zxy(h, pitch, roll, degrees, entry_major)


def C_nb2attitude(C_nb: ArrayLike, degrees: bool = True) -> tuple[Array, Array, Array]:
    """(heading, pitch, roll) of C_nb = Rz(-heading) Rx(pitch) Ry(roll); heading in [0, 360)."""
    a_z, a_x, a_y = _zxy_angles(C_nb)
    h = np.mod(-a_z, 2 * np.pi)
    if degrees:
        return np.mod(np.rad2deg(h), 360.0), np.rad2deg(a_x), np.rad2deg(a_y)
    return h, a_x, a_y


def misalignment2C_bt(alpha: ArrayLike, beta: ArrayLike, gamma: ArrayLike, degrees: bool = True) -> Array:
    """Transceiver -> body rotation: C_bt = Rz(alpha) Rx(beta) Ry(gamma).

    alpha about up, counter-clockwise seen from above (opposite to heading's sense);
    beta about starboard, bow up positive; gamma about forward, starboard down positive.
    """
    return _zxy(alpha, beta, gamma, degrees)


def C_bt2misalignment(C_bt: ArrayLike, degrees: bool = True) -> tuple[Array, Array, Array]:
    """(alpha, beta, gamma) of C_bt = Rz(alpha) Rx(beta) Ry(gamma); beta in [-90, 90]."""
    a, b, g = _zxy_angles(C_bt)
    if degrees:
        return np.rad2deg(a), np.rad2deg(b), np.rad2deg(g)
    return a, b, g


#: Generators of rot_x, rot_y, rot_z: d rot_k(a) / da = K_k rot_k(a) = rot_k(a) K_k.
_KX = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_KY = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_KZ = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def misalignment_derivatives(alpha: ArrayLike, beta: ArrayLike, gamma: ArrayLike, degrees: bool = True) -> Array:
    """d C_bt / d(alpha, beta, gamma) per radian, stacked on the first axis: (3, 3, 3) for
    scalar angles. C_bt = Rz(alpha) Rx(beta) Ry(gamma) (transceiver -> body), so
    dC/dalpha = K_z C, dC/dbeta = Rz(alpha) K_x Rx(beta) Ry(gamma), dC/dgamma = C K_y
    with K the rotation generators. Angles in degrees unless ``degrees=False``."""
    C = misalignment2C_bt(alpha, beta, gamma, degrees)
    Rz = rot_z(alpha, degrees)
    return np.stack([_KZ @ C, Rz @ _KX @ Rz.T @ C, C @ _KY])


def misalignment_rate_matrix(alpha: ArrayLike, beta: ArrayLike, gamma: ArrayLike, degrees: bool = True) -> Array:
    """S (3, 3): a small change d = (d alpha, d beta, d gamma) of the misalignment turns C_bt
    by the small rotation vector w = S d (radians, resolved in b), C_bt(x + d) = (I + [w]x) C_bt(x)
    to first order. C_bt = Rz(alpha) Rx(beta) Ry(gamma), so S's columns are the up axis,
    Rz(alpha)'s starboard axis and Rz(alpha) Rx(beta)'s forward axis. Singular at beta = +-90 deg.
    Angles in degrees unless ``degrees=False``; S is per radian."""
    Rz = rot_z(alpha, degrees)
    return np.column_stack([[0.0, 0.0, 1.0], Rz[:, 0], (Rz @ rot_x(beta, degrees))[:, 1]])


def compose_misalignment(residual_deg: ArrayLike, current_deg: ArrayLike) -> tuple[float, float, float]:
    """The misalignment a system must hold so that its fixes show none, (alpha, beta, gamma) in
    degrees: C_new = C_res C_cur, with C_cur = C_bt(current_deg) the alignment the system applied
    to its raw fixes (it outputs C_cur r_t) and C_res = C_bt(residual_deg) what a calibration of
    those output fixes estimated (docs/conventions.md, "Composing with the alignment already in
    the system"). Both in usblcal's convention, transceiver -> body; never the sum of the angles."""
    C = misalignment2C_bt(*np.asarray(residual_deg, dtype=float)) @ misalignment2C_bt(*np.asarray(current_deg,
                                                                                                   dtype=float))
    a, b, g = C_bt2misalignment(C)
    return float(a), float(b), float(g)


def composition_jacobian(residual_deg: ArrayLike, current_deg: ArrayLike) -> Array:
    """d new / d residual (3, 3) of :func:`compose_misalignment` (the current alignment is what
    was typed in: exact). A change d of the residual turns C_new by w = S(residual) d (as C_res),
    and w = S(new) d_new, so J = S(new)^-1 S(residual) (:func:`misalignment_rate_matrix`)."""
    new = compose_misalignment(residual_deg, current_deg)
    S_res = misalignment_rate_matrix(*np.asarray(residual_deg, dtype=float))
    return np.asarray(np.linalg.solve(misalignment_rate_matrix(*new), S_res), dtype=np.float64)


def attitude_derivatives(heading: ArrayLike, pitch: ArrayLike, roll: ArrayLike, degrees: bool = True) -> Array:
    """d C_nb / d(heading, pitch, roll) per radian, stacked on the first axis: (3, ..., 3, 3).

    C_nb = Rz(-heading) Rx(pitch) Ry(roll) (body -> navigation), so dC/dheading = -K_z C,
    dC/dpitch = Rz(-heading) K_x Rx(pitch) Ry(roll), dC/droll = C K_y. Angles in degrees
    unless ``degrees=False``."""
    C = attitude2C_nb(heading, pitch, roll, degrees)
    d_pitch = rot_z(-np.asarray(heading, dtype=float), degrees) @ _KX @ rot_x(pitch, degrees) @ rot_y(roll, degrees)
    return np.stack([-(_KZ @ C), d_pitch, C @ _KY])


def rotate(C: ArrayLike, v: ArrayLike) -> Array:
    """C @ v for stacks: C (..., 3, 3), v (..., 3) broadcast against each other.

    With ``C = C_nb`` it resolves in n a vector given in b (``r_n = C_nb r_b``)."""
    return np.einsum("...ij,...j->...i", np.asarray(C, dtype=float), np.asarray(v, dtype=float))


def rotate_T(C: ArrayLike, v: ArrayLike) -> Array:
    """C^T @ v for stacks: the inverse of :func:`rotate` (``r_b = C_nb^T r_n``)."""
    return np.einsum("...ji,...j->...i", np.asarray(C, dtype=float), np.asarray(v, dtype=float))



def rotate9(C9: ArrayLike, v: ArrayLike) -> Array:
    """:func:`rotate` for entry-major matrices: C9 (9, N) (entry (a, b) at row 3 a + b, as
    ``attitude2C_nb(..., entry_major=True)`` gives), v (N, 3) or (3,); returns C v, (N, 3)."""
    C9 = np.asarray(C9, dtype=float)
    v = np.asarray(v, dtype=float)
    vx, vy, vz = (v[..., k] for k in range(3))
    return np.stack([C9[3 * a] * vx + C9[3 * a + 1] * vy + C9[3 * a + 2] * vz for a in range(3)], axis=-1)


def rotate9_T(C9: ArrayLike, v: ArrayLike) -> Array:
    """:func:`rotate_T` for entry-major matrices: C^T v, (N, 3)."""
    C9 = np.asarray(C9, dtype=float)
    v = np.asarray(v, dtype=float)
    vx, vy, vz = (v[..., k] for k in range(3))
    return np.stack([C9[b] * vx + C9[3 + b] * vy + C9[6 + b] * vz for b in range(3)], axis=-1)


def rot_z_compose9(a: float, C9: ArrayLike, degrees: bool = True) -> Array:
    """Entry-major Rz(a) C for entry-major C9 (9, N): the same matrices turned about z by a
    (e.g. Rz(theta) C_nb = Rz(-(heading - theta)) Rx(pitch) Ry(roll), body -> course frame)."""
    C9 = np.asarray(C9, dtype=float)
    c, s = (math.cos(math.radians(a)), math.sin(math.radians(a))) if degrees else (math.cos(a), math.sin(a))
    out = np.empty_like(C9)
    out[0:3] = c * C9[0:3] - s * C9[3:6]
    out[3:6] = s * C9[0:3] + c * C9[3:6]
    out[6:9] = C9[6:9]
    return out


# The polynomial of sin on [-pi/4, pi/4] (fdlibm's __kernel_sin, as in musl): below one unit
# in the last place there, as the C library's.
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)


def _sincos_kernel(x: Array) -> tuple[Array, Array]:
    """(sin x, cos x) for |x| <= pi/4 (radians), elementwise, in a few in-place passes:
    sin x = x + x^3 P(x^2) (Horner), cos x = sqrt(1 - sin^2 x) (>= 0.707 there, so as
    accurate: within about one unit in the last place)."""
    z = x * x
    p = z * _S[5]
    for coef in _S[4::-1]:
        p += coef
        p *= z
    p *= x                          # x^3 P(z) (the last factor z of the loop is x^2)
    p += x
    c = p * p
    np.subtract(1.0, c, out=c)
    np.sqrt(c, out=c)
    return p, c


def sincos_deg(a: ArrayLike) -> tuple[Array, Array]:
    """(sin a, cos a) of angles in degrees, elementwise, as numpy.sin/cos of numpy.deg2rad(a)
    to within one unit in the last place (often closer: the reduction to [-45, 45] degrees is
    exact, a = 90 k + r, before the one rounding of the conversion to radians).

    Several times faster than the two library calls on arrays (the estimators' attitude
    matrices): a polynomial evaluated in a few vectorised passes, no branch per element.
    A scalar, NaN, infinite or huge (above 1e9 degrees) angle goes to numpy.sin/cos.
    """
    a = np.asarray(a, dtype=float)
    top = float(np.abs(a).max()) if a.size else 0.0
    if a.ndim == 0 or a.size == 0 or not top <= 1e9:     # one angle, NaN, inf or huge: the library's
        r = np.deg2rad(a)
        return np.sin(r), np.cos(r)
    if top <= 45.0:                      # pitch and roll, usually: no reduction needed
        return _sincos_kernel(a * (math.pi / 180.0))
    k = np.rint(a * (1.0 / 90.0))
    r = k * -90.0
    r += a                               # exact (Sterbenz): a and 90 k are within a factor 2 of each other
    r *= math.pi / 180.0
    s, c = _sincos_kernel(r)
    q = k.astype(np.int64)
    q &= 3                               # a = 90 q + r (mod 360): (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s)
    if (q == q.flat[0]).all():           # one quadrant (a line's heading, usually)
        q0 = int(q.flat[0])
        sa, ca = (s, c) if q0 % 2 == 0 else (c, s)
        return (-sa if q0 >= 2 else sa), (-ca if q0 in (1, 2) else ca)
    odd = (q & 1).astype(bool)
    sa, ca = np.where(odd, c, s), np.where(odd, s, c)
    sa *= 1 - (q & 2)
    q += 1
    ca *= 1 - (q & 2)
    return sa, ca


def attitude2C_nb9(heading: ArrayLike, pitch: ArrayLike, roll: ArrayLike) -> Array:
    """:func:`attitude2C_nb` entry-major ((9, N), entry (a, b) at row 3 a + b), angles in
    degrees, from :func:`sincos_deg`: the same matrices to within a unit in the last place,
    for the estimators' hot paths."""
    sh, ch = sincos_deg(heading)          # Rz(-heading): c = cos h, s = -sin h
    sx, cx = sincos_deg(pitch)
    sy, cy = sincos_deg(roll)
    sz = -sh
    sxsy = sx * sy
    sxcy = sx * cy
    R9 = np.empty((9,) + np.shape(sh))
    np.multiply(ch, cy, out=R9[0])
    R9[0] -= sz * sxsy
    np.multiply(sh, cx, out=R9[1])        # -sz cx
    np.multiply(ch, sy, out=R9[2])
    R9[2] += sz * sxcy
    np.multiply(sz, cy, out=R9[3])
    R9[3] += ch * sxsy
    np.multiply(ch, cx, out=R9[4])
    np.multiply(sz, sy, out=R9[5])
    R9[5] -= ch * sxcy
    np.multiply(cx, sy, out=R9[6])
    np.negative(R9[6], out=R9[6])
    R9[7] = sx
    np.multiply(cx, cy, out=R9[8])
    return R9


def course2C_nc(theta: ArrayLike, degrees: bool = True) -> Array:
    """Course -> navigation rotation: C_nc = Rz(-theta).

    theta: the course (direction of travel) clockwise from grid north. The course frame c
    has x starboard of the course, y along it, z up; the columns of C_nc are those axes
    resolved in n: x_c = (cos theta, -sin theta, 0), y_c = (sin theta, cos theta, 0).
    """
    return rot_z(-np.asarray(theta, dtype=float), degrees)


def georeference(
    p_n: ArrayLike, C_nb: ArrayLike, r_t: ArrayLike, lever_arm_b: ArrayLike = (0.0, 0.0, 0.0),
    C_bt: ArrayLike | None = None,
) -> Array:
    """Transponder position in n from a fix: T_n = p_n + C_nb (l_b + C_bt r_t).

    p_n: antenna position in n (N, 3); C_nb (N, 3, 3); r_t: fix in t (N, 3);
    lever_arm_b: antenna -> transceiver in b (3,); C_bt: transceiver -> body (3, 3),
    identity when None (no calibration applied).
    """
    r_t = np.asarray(r_t, dtype=float)
    r_b = r_t if C_bt is None else rotate(np.asarray(C_bt, dtype=float), r_t)
    return np.asarray(p_n, dtype=float) + rotate(np.asarray(C_nb, dtype=float),
                                                 r_b + np.asarray(lever_arm_b, dtype=float))


def predict_fix(
    T_n: ArrayLike, p_n: ArrayLike, C_nb: ArrayLike, lever_arm_b: ArrayLike = (0.0, 0.0, 0.0),
    C_bt: ArrayLike | None = None,
) -> Array:
    """The fix a transceiver measures, in t: r_t = C_bt^T (C_nb^T (T_n - p_n) - l_b).

    T_n: transponder in n (3,) or (N, 3); p_n: antenna in n (N, 3); C_nb (N, 3, 3);
    lever_arm_b (3,) in b; C_bt (3, 3) or identity when None.
    """
    d_n = np.asarray(T_n, dtype=float) - np.asarray(p_n, dtype=float)
    r_b = rotate_T(np.asarray(C_nb, dtype=float), d_n) - np.asarray(lever_arm_b, dtype=float)
    return r_b if C_bt is None else rotate_T(np.asarray(C_bt, dtype=float), r_b)


def raw2levelled(r_t: ArrayLike, pitch: ArrayLike, roll: ArrayLike, degrees: bool = True) -> Array:
    """Motion-compensate a raw fix: r_level = Rx(pitch) Ry(roll) r_t (head-up, levelled).

    Resolves a transceiver-frame fix in the heading-aligned horizontal frame (x
    starboard-horizontal, y forward-horizontal, z up), as USBL systems output with
    "head-up" Cartesian fixes. pitch bow-up +, roll starboard-down +.
    """
    return rotate(_zxy(0.0, pitch, roll, degrees), np.asarray(r_t, dtype=float))


def levelled2raw(r_level: ArrayLike, pitch: ArrayLike, roll: ArrayLike, degrees: bool = True) -> Array:
    """Undo :func:`raw2levelled`: r_t = (Rx(pitch) Ry(roll))^T r_level."""
    return rotate_T(_zxy(0.0, pitch, roll, degrees), np.asarray(r_level, dtype=float))


def raw2northup(r_t: ArrayLike, heading: ArrayLike, pitch: ArrayLike, roll: ArrayLike,
                degrees: bool = True) -> Array:
    """A raw fix as a north-up fix: r_north = Rz(-heading) Rx(pitch) Ry(roll) r_t = C_nb r_t.

    The levelled fix (:func:`raw2levelled`) turned by the row's heading: the vector from the
    transceiver to the transponder resolved in n (grid east, grid north, up), as USBL systems
    output "north-up" Cartesian fixes. heading clockwise from grid north."""
    return rotate(attitude2C_nb(heading, pitch, roll, degrees), np.asarray(r_t, dtype=float))


def northup2raw(r_north: ArrayLike, heading: ArrayLike, pitch: ArrayLike, roll: ArrayLike,
                degrees: bool = True) -> Array:
    """Undo :func:`raw2northup`: r_t = C_nb^T r_north (east, north, up -> transceiver frame t)."""
    return rotate_T(attitude2C_nb(heading, pitch, roll, degrees), np.asarray(r_north, dtype=float))


def wrap_deg(a: ArrayLike) -> Array:
    """Wrap angles in degrees to (-180, 180]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + 180.0, 360.0) - 180.0
    return np.where(w == -180.0, 180.0, w)
