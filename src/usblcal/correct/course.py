"""Reference course, heading deviation (Chen 2013 eq 1) and cross-track correction (Chen 2013 eq 8).

For one line survey, from the antenna track, the attitude and the lever arm, compute the
per-fix quantities the line-method estimator needs (steps 1-6 of conventions.md):

- the transceiver track p_tr,i = p_i + C_nb,i l_b (frame n);
- the reference course, the straight line fitted to the horizontal transceiver track by
  orthogonal (total) least squares; theta is the direction of travel, clockwise from grid
  north; course axes in n: y_c = (sin theta, cos theta, 0), x_c = (cos theta, -sin theta, 0);
- the heading deviation dtheta_i = heading_i - theta wrapped to (-180, 180] (eq 1 matrix
  Rz(-dtheta_i));
- the cross-track error e_i = (h_i - B) . x_c (transceiver to starboard of the course
  positive; eq 8 adds it to X) and the heave w_i = z_tr,i - mean(z_tr) (added to Z);
- d = (B - T_h) . x_c (positive: the transponder lies to port) and P_Tz = T_z - mean(z_tr).

The "levelling + course" matrix A_i = Rz(-dtheta_i) Rx(pitch_i) Ry(roll_i) maps a vector
resolved in b to the course frame c, so the corrected fix is q_i = A_i C_bt r_t,i + o_i
with o_i = (e_i, 0, w_i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import ModuleType
from typing import overload

import numpy as np

from .._types import Vector
from ..frames import attitude2C_nb9, course2C_nc, rot_z_compose9, rotate, wrap_deg
from ..geometry import TrackAxis, axis_direction, principal_axis

__all__ = ["LineGeometry", "LinePass", "fit_course", "line_geometry", "line_pass", "corrected_fixes",
           "compiled_available"]

_cpass: ModuleType | None      # the compiled per-fix loops (_linepass.c), None when not built
try:  # built at install; optional (the numpy path gives the same numbers)
    from . import _linepass
    _cpass = _linepass
except ImportError:  # pragma: no cover - depends on the installation
    _cpass = None


def compiled_available() -> bool:
    """Whether the compiled per-fix loops of the line geometry and the line-method estimator's
    moments (``_linepass.c``) were built at installation (else the numpy path is used)."""
    return _cpass is not None


def fit_course(h_n: np.ndarray, time: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Total-least-squares line through horizontal points h_n (N, 2) in n (E, N).

    Returns (B, theta_deg): B the centroid (a point on the line, in n), theta the
    direction of travel in degrees clockwise from grid north, in [0, 360): the principal
    axis of :func:`usblcal.geometry.principal_axis`, oriented so that the points advance
    with ``time`` (row order when None). Unlike regressing N on E (Chen's (2013)
    Y = X cot(theta) + b) it works for north-south tracks.
    """
    ax = principal_axis(h_n, time)
    return ax.centroid_n, ax.course_deg


@dataclass
class _Later:
    """A per-fix matrix field of :class:`LineGeometry` not stored yet: made on first read.
    With ``attitude`` (heading, pitch, roll in degrees, (N,) each) the body -> n matrices
    (:func:`~usblcal.frames.attitude2C_nb9`, the compiled loop's doubles), else the body ->
    course matrices Rz(theta_deg) C_nb of the geometry's own ``C_nb9``
    (:func:`~usblcal.frames.rot_z_compose9`, the compiled loop's operations)."""

    attitude: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    theta_deg: float = 0.0

    def make(self, g: LineGeometry) -> np.ndarray:
        if self.attitude is not None:
            return attitude2C_nb9(*self.attitude)
        C9 = g.C_nb9
        assert C9 is not None
        return rot_z_compose9(self.theta_deg, C9)


class _PerFixMatrices:
    """The ``A9`` and ``C_nb9`` fields of :class:`LineGeometry`: the array given, or one
    made on first read (then kept) where :func:`line_pass` was asked not to store it."""

    def __init__(self, required: bool):
        self.required = required

    def __set_name__(self, owner: type, name: str) -> None:
        self.key = "_" + name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> None: ...
    @overload
    def __get__(self, obj: LineGeometry, owner: type | None = None) -> np.ndarray: ...

    def __get__(self, obj: LineGeometry | None, owner: type | None = None) -> np.ndarray | None:
        if obj is None:             # the dataclass asks for the field's default
            if self.required:
                raise AttributeError(self.key[1:])
            return None
        v = obj.__dict__[self.key]
        if isinstance(v, _Later):
            v = obj.__dict__[self.key] = v.make(obj)
        return v

    def __set__(self, obj: LineGeometry, value: np.ndarray | _Later | None) -> None:
        obj.__dict__[self.key] = value


@dataclass
class LineGeometry:
    """Per-line reference course and per-fix corrections, all in frame n or c as named.

    - B_n: point on the course (centroid of the horizontal transceiver track), (2,) in n.
    - theta_deg: course direction of travel, clockwise from grid north.
    - heading_deg: vessel heading per fix (grid), (N,).
    - cross_track_m: e_i, transceiver offset to starboard of the course, (N,).
    - heave_m: w_i, transceiver height minus its line mean, (N,).
    - d_m: signed offset of the course from the transponder (positive: transponder to port).
    - P_Tz_m: transponder height relative to the mean transceiver height (negative below).
    - A9: the body -> course matrices A_i = Rz(-dtheta_i) Rx(pitch_i) Ry(roll_i) stored
      entry-major, (9, N): A9[3 a + b] is entry (a, b) of every fix (contiguous rows).
    - p_tr_n: transceiver positions in n, (N, 3) (column-major: each coordinate contiguous).
    - axis: the principal axis of the horizontal transceiver track (its extents along and
      across the course).
    - C_nb9: the body -> n matrices of every fix, entry-major (9, N).

    (From the line-method estimator, ``A9`` and ``C_nb9`` are made on first read: its fit needs
    only their sums, :func:`line_pass` with ``matrices=False``; the same doubles.)
    """

    B_n: np.ndarray
    theta_deg: float
    heading_deg: np.ndarray
    cross_track_m: np.ndarray
    heave_m: np.ndarray
    d_m: float
    P_Tz_m: float
    A9: _PerFixMatrices = _PerFixMatrices(required=True)    # a descriptor field: required (no default)
    p_tr_n: np.ndarray  # type: ignore[misc]  # (mypy takes A9's descriptor for a default)
    axis: TrackAxis | None = None
    C_nb9: _PerFixMatrices = _PerFixMatrices(required=False)

    @property
    def dtheta_deg(self) -> np.ndarray:
        """Heading deviation per fix, heading - theta wrapped to (-180, 180] (eq 1)."""
        return wrap_deg(self.heading_deg - self.theta_deg)

    @property
    def A_cb(self) -> np.ndarray:
        """Body -> course rotation of every fix, (N, 3, 3)."""
        return self.A9.T.reshape(-1, 3, 3)

    @property
    def offset_c(self) -> np.ndarray:
        """o_i = (e_i, 0, w_i) in frame c, (N, 3): the eq 8 shift and its vertical twin."""
        return np.column_stack([self.cross_track_m, np.zeros_like(self.cross_track_m), self.heave_m])

    @property
    def x_c_n(self) -> np.ndarray:
        """Course x axis (starboard of the course) resolved in n."""
        return course2C_nc(self.theta_deg)[:, 0]

    @property
    def y_c_n(self) -> np.ndarray:
        """Course y axis (direction of travel) resolved in n."""
        return course2C_nc(self.theta_deg)[:, 1]


def line_geometry(p_n: np.ndarray, heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                  T_n: np.ndarray, lever_arm_b: Vector = (0.0, 0.0, 0.0), time: np.ndarray | None = None,
                  matrices: bool = True) -> LineGeometry:
    """Reference course and per-fix corrections of one line (conventions.md steps 1-6).

    p_n: antenna positions in n (N, 3); heading/pitch/roll in degrees (conventions.md);
    T_n: transponder in n (3,); lever_arm_b: antenna -> transceiver in b (3,).
    The body -> course matrices are kept entry-major (contiguous per entry): this is the
    estimator's hot path. ``matrices=False``: the course, offsets and transceiver track only
    (``A9`` empty, ``C_nb9`` None; the same values of the rest), for checks of the geometry.
    """
    if _cpass is not None and len(heading):
        g = line_pass(p_n, heading, pitch, roll, T_n, lever_arm_b, time, matrices=matrices).geometry
        return g if matrices else replace(g, A9=np.empty((9, 0)), C_nb9=None)
    lever = np.asarray(lever_arm_b, dtype=float)
    heading = np.asarray(heading, dtype=float)
    C9 = attitude2C_nb9(heading, pitch, roll) if matrices or np.any(lever) else None     # body -> n, entry-major
    p3 = np.array(np.asarray(p_n, dtype=float).T, order="C")             # (3, N): E, N, U rows
    if np.any(lever):
        assert C9 is not None
        p3 += lever @ C9.reshape(3, 3, -1)                               # C_nb l, row a = sum_b C_ab l_b
    p_tr = p3.T                                                          # (N, 3), each coordinate contiguous
    axis = principal_axis(p_tr[:, :2], time)
    B, theta = axis.centroid_n, axis.course_deg
    x_c = _course_axes(theta)[:2]
    e = (p3[0] - B[0]) * x_c[0]
    e += (p3[1] - B[1]) * x_c[1]                                         # (h - B) . x_c
    z_mean = float(p3[2].mean())
    w = p3[2] - z_mean
    T_n = np.asarray(T_n, dtype=float)
    d = _offset(float(B[0]), float(B[1]), float(T_n[0]), float(T_n[1]), x_c)
    P_Tz = float(T_n[2] - z_mean)
    # A = Rz(-dtheta) Rx(pitch) Ry(roll) with dtheta = heading - theta, = Rz(theta) C_nb
    A9 = rot_z_compose9(theta, C9) if matrices and C9 is not None else np.empty((9, 0))
    return LineGeometry(B_n=B, theta_deg=theta, heading_deg=heading, cross_track_m=e, heave_m=w, d_m=d,
                        P_Tz_m=P_Tz, A9=A9, p_tr_n=p_tr, axis=axis, C_nb9=C9 if matrices else None)


@dataclass
class LinePass:
    """What the compiled loops (:func:`line_pass`) give of one line besides its geometry.

    moment_sums: the raw sums of the line-method estimator's moments (``_linepass.c``; None without
    fixes), assembled by :func:`usblcal.estimate.line.line_moments`; start_sum (3, 3): the
    closed-form start's sum of r g^T over every ``kstep``-th fix (r in t, g in b; zeros without
    fixes); balance: the refraction geometry check's sums of the line (fixes past the closest
    approach, the largest and smallest distance past it, fixes with the transponder to port,
    the sum of the transponder's offsets to starboard, the largest horizontal distance to it).
    """

    geometry: LineGeometry
    moment_sums: np.ndarray | None
    start_sum: np.ndarray
    balance: tuple[int, float, float, int, float, float]


def _course_axes(theta_deg: float) -> tuple[float, float, float, float]:
    """The course axes x_c and y_c (their E and N components) in n, as the columns of
    :func:`~usblcal.frames.course2C_nc` (C_nc = Rz(-theta)): x_c = (cos, -sin), y_c = (sin, cos)
    of theta, the same doubles (cosine and sine of -theta in radians), as plain floats."""
    r = math.radians(-theta_deg)
    c, s = math.cos(r), math.sin(r)
    return c, s, -s, c


def _offset(B_e: float, B_n: float, T_e: float, T_n: float, x_c) -> float:
    """d = (B - T_h) . x_c, the course's signed offset from the transponder (positive: the
    transponder to port), both paths' one formula."""
    return (B_e - T_e) * x_c[0] + (B_n - T_n) * x_c[1]


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def line_pass(p_n: np.ndarray, heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray, T_n: np.ndarray,
              lever_arm_b: Vector = (0.0, 0.0, 0.0), time: np.ndarray | None = None, r_t: np.ndarray | None = None,
              kstep: int = 1, matrices: bool = True, scratch: np.ndarray | None = None,
              store: np.ndarray | None = None) -> LinePass:
    """:func:`line_geometry` through the compiled loops (:func:`compiled_available` must be
    true), and with the fixes r_t (N, 3) in t also the sums the line-method estimator takes of them
    (:class:`LinePass`), in two loops over the line's fixes (docs/method.md, Speed).
    ``matrices=False``: the loops do not store the per-fix matrices (18 of the 23 doubles a
    fix); the geometry's ``C_nb9`` and ``A9`` are made on first read, the same doubles.
    ``scratch``: with ``matrices=False``, a contiguous float64 array of at least 9 N doubles the
    loops may overwrite (the body -> n matrices between the two loops), so that a caller
    going through many lines allocates it once; None: the loops allocate their own.
    ``store``: a contiguous float64 array of exactly 8 N doubles (23 N with ``matrices``) for the
    geometry's per-fix arrays, so that a caller going through many lines can place them all
    in one allocation (one large block is mapped in large pages: far fewer page faults than
    a block a line); None: a new array."""
    if _cpass is None:
        raise RuntimeError("the compiled per-fix loops were not built (is a C compiler installed?)")
    heading = np.asarray(heading, dtype=float)
    n = len(heading)
    lever = np.asarray(lever_arm_b, dtype=float).reshape(3)
    T = np.asarray(T_n, dtype=float).reshape(3)
    t = np.arange(n, dtype=float) if time is None else time
    r = None if r_t is None else _f64(r_t)
    size = (23 if matrices else 8) * n
    if store is None:
        out = np.empty(size)                         # the geometry's per-fix arrays, one allocation
    elif store.dtype == np.float64 and store.flags.c_contiguous and store.size == size:
        out = store.reshape(size)
    else:
        raise ValueError(f"store: a contiguous float64 array of {size} doubles expected, got {store.dtype} "
                         f"{store.shape}")
    p3, e, w = out[:3 * n].reshape(3, n), out[3 * n:4 * n], out[4 * n:5 * n]
    if matrices:
        C9 = out[5 * n:14 * n].reshape(9, n)
    elif scratch is not None and scratch.dtype == np.float64 and scratch.flags.c_contiguous and scratch.size >= 9 * n:
        C9 = scratch.reshape(-1)[:9 * n].reshape(9, n)                    # the caller's scratch
    else:
        C9 = np.empty((9, n))                                            # the loops' own scratch
    A9 = out[14 * n:].reshape(9, n) if matrices else None
    # without the matrices, the attitude they are made from on first read: a copy the loop writes
    # (the caller's arrays may change)
    keep = None if matrices else out[5 * n:].reshape(3, n)
    B_e, B_n, z_mean, sxx, sxy, syy, sxt, syt, *H = _cpass.attitude(
        _f64(heading), _f64(pitch), _f64(roll), _f64(p_n), _f64(t), r, tuple(lever.tolist()), tuple(T.tolist()),
        int(kstep), C9, p3, keep)
    B = np.array([B_e, B_n])
    u, theta = axis_direction(np.array([[sxx, sxy], [sxy, syy]]), np.array([sxt, syt]))
    xc0, xc1, yc0, yc1 = _course_axes(theta)
    T0, T1, T2 = T.tolist()
    d = _offset(B_e, B_n, T0, T1, (xc0, xc1))
    c, s = math.cos(math.radians(theta)), math.sin(math.radians(theta))    # as rot_z_compose9
    M = None if r is None else np.empty(_cpass.M_SIZE)
    s_lo, s_hi, a_lo, a_hi, n_past, past_hi, past_lo, n_port, side, off2 = _cpass.course(
        n, C9, p3, r, (B_e, B_n, z_mean, float(u[0]), float(u[1]), c, s, xc0, xc1, yc0, yc1, T0, T1, d), A9, e, w, M)
    axis = TrackAxis(centroid_n=B, direction_n=u, course_deg=theta, along_m=s_hi - s_lo, across_m=a_hi - a_lo)
    geom = LineGeometry(B_n=B, theta_deg=theta, heading_deg=heading, cross_track_m=e, heave_m=w, d_m=d,
                        P_Tz_m=T2 - z_mean, A9=_Later(theta_deg=theta) if A9 is None else A9,
                        p_tr_n=p3.T, axis=axis, C_nb9=C9 if keep is None else _Later((keep[0], keep[1], keep[2])))
    return LinePass(geometry=geom, moment_sums=M, start_sum=np.array(H).reshape(3, 3),
                    balance=(int(n_past), past_hi, past_lo, int(n_port), side, math.sqrt(off2)))


def corrected_fixes(geom: LineGeometry, r_t: np.ndarray, C_bt: np.ndarray | None = None,
                    cross_track: bool = True) -> np.ndarray:
    """Corrected fixes in frame c: q_i = A_i C_bt r_t,i (+ o_i when ``cross_track``), (N, 3).

    With ``C_bt=None`` no misalignment is applied (identity); with ``cross_track=False``
    only levelling and the heading-deviation correction (eq 1) are applied.
    """
    r_b = r_t if C_bt is None else rotate(C_bt, r_t)
    q = rotate(geom.A_cb, r_b)
    return q + geom.offset_c if cross_track else q
