"""The line-method estimator (Chen 2013, Part II, eqs 9-13).

Per line (conventions.md, "The line-method estimator in this convention"):
the fixes are levelled, turned onto the reference course (eq 1) and moved onto it
(eq 8 and its vertical twin) by :mod:`usblcal.correct.course`; then, from
alpha = beta = gamma = 0, each iteration takes

- Delta alpha = arctan(dX/dY) = arccot(m_xy)                         (eq 10)
- Delta beta  = -arctan(dZ/dY) = -arctan(m_yz)                        (eq 11)
- Delta gamma from mean X (eq 12), mean Z (eq 13) or both,            (eqs 12, 13)

each step using the fixes corrected with every estimate so far, and adds the
increments (eq 9) until all three are below the tolerance (0.001 deg, as in Chen (2013)).

Speed: the corrected fix q_i = A_i C_bt r_i + o_i is linear in the nine entries of
C_bt, so the means and (co)variances an iteration needs are quadratic forms of per-line
moments gathered in a single pass over the fixes (:func:`line_moments`, one BLAS
product). Each iteration then costs the same whatever the number of fixes. Where the
compiled loops were built (``correct/_linepass.c``, :func:`usblcal.correct.course.line_pass`),
a line's geometry, moments and the start's and geometry check's sums come from two loops
over its fixes instead (the same numbers to a few units in the last place). Through a
sound-velocity profile the fix is not linear in C_bt (its straight-line equivalent
depends on it): :class:`RefractedLine` then evaluates every fix in every iteration.

Angles are the misalignment of conventions.md: C_bt = Rz(alpha) Rx(beta) Ry(gamma),
transceiver -> body, in degrees.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Self

import numpy as np

from .. import _check
from .._check import finite_or_none
from .._text import printable
from .._types import Vector
from ..correct import course
from ..correct.course import LineGeometry, line_geometry, line_pass
from ..correct.refraction import FixModel, GeometryCheck, geometry_check, geometry_check_of, straight_line_fixes
from ..frames import CONVENTION, C_bt2misalignment, attitude2C_nb, misalignment2C_bt, rotate, rotate9_T, rotate_T
from ..read.survey import Survey, SurveyError

__all__ = ["ROLL_FROM", "LineMoments", "DirectLine", "RefractedLine", "LineResult", "LineMethodResult",
           "LineMethodEstimator",
           "line_moments", "moments_from_sums", "moments_of_sums", "roll_increment"]

log = logging.getLogger(__name__)

ROLL_FROM = ("x", "z", "both")
#: the ``method`` of a result of this estimator in its JSON (``seed-iterative`` up to 0.1.0: still read)
METHOD = "line-iterative"
#: old ``method`` values of :func:`usblcal.api.calibrate` and the CLI -> the new ones
OLD_METHODS = {"seed": "line"}
#: about this many fixes of each line enter the closed-form start (every k-th, k = N // this)
_START_FIXES = 500


#: Rows of the per-line feature matrix F of :func:`line_moments` (each a product of the fix
#: arrays, N long): X block A_xb r_c, Z block A_zb r_c, the offsets e and w, the Y block
#: A_yb r_c centred on its mean, and a row of ones (it gives the sums).
_FX, _FZ, _FE, _FW, _FY, _F1 = slice(0, 9), slice(9, 18), 18, 19, slice(20, 29), 29


@dataclass
class LineMoments:
    """Sufficient statistics of one line's fixes for eqs 9-13.

    The corrected fix q = A C_bt r + o (conventions.md) is linear in the nine entries of
    C = C_bt: with u = (C.ravel(), 1), q_a = f_a . u for the features f_a = (A_a. (x) r, o_a)
    of each fix (A_a. row a of A; o = (e, 0, w)). So, for any C,

    - mean q_a = mean[a] . u,
    - cov(q_a, q_y) = u . (cov[a] @ C.ravel()),

    with mean (3, 10) the feature means and cov (3, 10, 9) the covariances of the features
    of axis a with those of Y (population, divided by n), their 9 x 9 part symmetrised
    (entries (j, k) and (k, j) both the mean of the two: a quadratic form sees nothing
    else, and the compiled loops gather only that, :func:`moments_of_sums`). Every
    iteration then costs the same whatever the number of fixes.
    """

    n: int
    mean: np.ndarray
    cov: np.ndarray
    #: the five statistics as quadratic forms u^T Q u (cov X-Y, var Y, cov Z-Y, mean X, mean Z),
    #: (50, 10): made from ``mean`` and ``cov`` when not given (:func:`_quadratic_forms`)
    _Q: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self._Q is None:
            self._Q = _quadratic_forms(self.mean[None], self.cov[None])[0]

    def stats(self, C: np.ndarray) -> tuple[float, float, float, float, float]:
        """(mean X, mean Z, dX/dY, dZ/dY, var Y) of the fixes corrected with C = C_bt."""
        u = np.ones(10)
        u[:9] = np.ravel(C)
        assert self._Q is not None
        cxy, cyy, czy, mx, mz = ((self._Q @ u).reshape(5, 10) @ u).tolist()
        return _slopes(mx, mz, cxy, czy, cyy)


def _quadratic_forms(mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """The :class:`LineMoments` quadratic forms (L, 50, 10) of L lines' means (L, 3, 10) and
    covariances (L, 3, 10, 9)."""
    Q = np.zeros((len(mean), 5, 10, 10))
    Q[:, 0:3, :, :9] = cov
    Q[:, 3, 9], Q[:, 4, 9] = mean[:, 0], mean[:, 2]
    return Q.reshape(-1, 50, 10)


def _slopes(mx: float, mz: float, cxy: float, czy: float, var_y: float) -> tuple[float, float, float, float, float]:
    if not var_y > 0:
        raise ValueError("the corrected fixes do not spread along the course (variance of Y is "
                         f"{var_y:g} m^2): all fixes are one point (every x, y, z zero?), so eqs 10-11 have no "
                         "slope to fit")
    return mx, mz, cxy / var_y, czy / var_y, var_y


def line_moments(geom: LineGeometry, r_t: np.ndarray) -> LineMoments:
    """Gather the moments of one line in one pass over its fixes (:class:`LineMoments`).

    The 30 feature rows (:data:`_FX` ...) are formed once, N long and contiguous, and one
    BLAS product with the centred Y block and the ones row gives every covariance and sum
    needed: 300 multiply-adds a fix, then nothing more per fix in any iteration. Where the
    compiled loops were built, one of them gathers the same sums (:func:`moments_from_sums`).
    """
    n = len(r_t)
    if course._cpass is not None and n:                                # the compiled loop
        M = np.empty(course._cpass.M_SIZE)
        course._cpass.moments(n, np.ascontiguousarray(geom.A9), np.ascontiguousarray(geom.cross_track_m, dtype=float),
                              np.ascontiguousarray(geom.heave_m, dtype=float),
                              np.ascontiguousarray(r_t, dtype=float), M)
        return moments_from_sums(n, M)
    rT = np.ascontiguousarray(np.asarray(r_t, dtype=float).T)          # (3, N)
    A = geom.A9
    F = np.empty((30, n))
    np.multiply(A[0:3, None, :], rT[None, :, :], out=F[_FX].reshape(3, 3, n))
    np.multiply(A[6:9, None, :], rT[None, :, :], out=F[_FZ].reshape(3, 3, n))
    F[_FE] = geom.cross_track_m
    F[_FW] = geom.heave_m
    np.multiply(A[3:6, None, :], rT[None, :, :], out=F[_FY].reshape(3, 3, n))
    F[_F1] = 1.0
    mean_y = (F[_FY] @ F[_F1]) / n                                      # means of A_yb r_c
    F[_FY] -= mean_y[:, None]                                           # centred: the product below is n cov
    G = F @ F[20:30].T                                                  # (30, 10): sum F_j (Y_k - mean), sum F_j
    mean_j = G[:29, 9] / n
    mean_j[_FY] = mean_y
    cov = np.concatenate([G[:29, :9] / n, np.zeros((1, 9))])[_AXIS_ROWS]  # (3, 10, 9)
    cov[:, :9] = 0.5 * (cov[:, :9] + cov[:, :9].transpose(0, 2, 1))     # symmetrised: as the quadratic forms see it
    return _line_moments([n], mean_j[None], cov[None])[0]


def moments_from_sums(n: int, M: np.ndarray) -> LineMoments:
    """:class:`LineMoments` from the compiled loop's sums of one line of ``n`` fixes
    (:attr:`~usblcal.correct.course.LinePass.moment_sums`): :func:`moments_of_sums` of one."""
    return moments_of_sums([n], np.asarray(M)[None])[0]


def moments_of_sums(ns, M: np.ndarray) -> list[LineMoments]:
    """:class:`LineMoments` of many lines from the compiled loop's sums: ``ns`` their numbers
    of fixes, ``M`` (L, M_SIZE) their sums, one row a line (the same doubles as one line at a
    time: every step is taken entry by entry).

    A row holds the sums of the 29 features (:data:`_FX` ...), of e and w times the 9 Y
    features, and of the pair products U (3 x 6 x 6: X, Y, Z with Y; ``_linepass.c``): for each
    unordered pair {b, b'} of entries of a row of A (body -> course, frame c) and {k, k'} of
    entries of r (the fix, frame t) the sum of
    (A_ab A_yb' + A_ab' A_yb) r_k r_k' (once, A_ab A_yb r_k r_k', where b = b'; for Y with Y
    A_yb A_yb' r_k r_k'). Half of that is the sum of the products of features (b, k) and
    (b', k') symmetrised, which is all a quadratic form in the entries of C_bt sees; the
    covariances are those sums / n less the products of the means (:class:`LineMoments`)."""
    n = np.asarray(ns, dtype=float)
    M = np.asarray(M, dtype=float)
    L = len(n)
    mean_j = M[:, :29] / n[:, None]
    ey, wy = M[:, 29:38] / n[:, None], M[:, 38:47] / n[:, None]
    U = M[:, 47:155].reshape(L, 3, 36)
    second = U[:, :, _PAIR_OF] * _PAIR_WEIGHT / n[:, None, None, None]     # (L, 3, 9, 9): sums / n
    mean_y = mean_j[:, _FY]
    cov = np.zeros((L, 3, 10, 9))
    for ax, rows in enumerate((_FX, _FY, _FZ)):
        m_a = mean_j[:, rows]
        outer = m_a[:, :, None] * mean_y[:, None, :]
        cov[:, ax, :9] = second[:, ax] - 0.5 * (outer + outer.transpose(0, 2, 1))
    cov[:, 0, 9] = ey - mean_j[:, _FE, None] * mean_y
    cov[:, 2, 9] = wy - mean_j[:, _FW, None] * mean_y
    return _line_moments(ns, mean_j, cov)


def _pairs() -> tuple[np.ndarray, np.ndarray]:
    """For features j = 3 b + k and j' = 3 b' + k' (9 x 9): the index p q of their pair sums in
    U's 36 (p of {b, b'}, q of {k, k'}, pairs 00 01 02 11 12 22), and the weight that makes
    those sums the symmetrised sums of products (1/2 where b != b', for X and Z with Y; 1 for Y)."""
    pair = {(0, 0): 0, (0, 1): 1, (0, 2): 2, (1, 1): 3, (1, 2): 4, (2, 2): 5}
    of = np.empty((9, 9), dtype=np.intp)
    half = np.ones((3, 9, 9))
    for j in range(9):
        for jj in range(9):
            (b, k), (bb, kk) = divmod(j, 3), divmod(jj, 3)
            of[j, jj] = 6 * pair[min(b, bb), max(b, bb)] + pair[min(k, kk), max(k, kk)]
            if b != bb:
                half[0, j, jj] = half[2, j, jj] = 0.5
    return of, half


_PAIR_OF, _PAIR_WEIGHT = _pairs()
#: the feature rows of :class:`LineMoments`' axes X, Y and Z (features 0-9; 29: none, a zero)
_AXIS_ROWS = np.array([[*range(0, 9), _FE], [*range(20, 29), 29], [*range(9, 18), _FW]])


def _line_moments(ns, mean_j: np.ndarray, cov: np.ndarray) -> list[LineMoments]:
    """:class:`LineMoments` of L lines from their feature means (L, 29: the rows of
    :data:`_FX` ...) and the covariances of each axis' features with Y's (L, 3, 10, 9)."""
    L = len(mean_j)
    mean = np.concatenate([mean_j[:, :29], np.zeros((L, 1))], axis=1)[:, _AXIS_ROWS]
    Q = _quadratic_forms(mean, cov)
    return [LineMoments(n=int(ns[i]), mean=mean[i], cov=cov[i], _Q=Q[i]) for i in range(L)]


class DirectLine:
    """The statistics of :meth:`LineMoments.stats` evaluated on the fixes themselves: each call
    forms every corrected fix q_i = A_i C_bt r_i + o_i with the C_bt given and takes the means
    and (co)variances of those (O(N) a call; the moments' reference, and the base of
    :class:`RefractedLine`)."""

    def __init__(self, geom: LineGeometry, r_t: np.ndarray):
        self.geom, self.r_t = geom, np.asarray(r_t, dtype=float)
        self.n = len(r_t)
        self._A = geom.A_cb
        self._o = geom.offset_c
        self.rejected: dict[str, int] = {}

    def corrected(self, C: np.ndarray) -> np.ndarray:
        """q_i (N, 3) in c."""
        return np.einsum("nij,nj->ni", self._A, self.r_t @ C.T) + self._o

    def stats(self, C: np.ndarray) -> tuple[float, float, float, float, float]:
        """(mean X, mean Z, dX/dY, dZ/dY, var Y), as :meth:`LineMoments.stats`."""
        q = self.corrected(C)
        if len(q) < 2:
            raise ValueError(self._too_few())
        mean = q.mean(axis=0)
        dq = q - mean
        m = len(q)
        return _slopes(float(mean[0]), float(mean[2]), float(dq[:, 0] @ dq[:, 1]) / m, float(dq[:, 2] @ dq[:, 1]) / m,
                       float(dq[:, 1] @ dq[:, 1]) / m)

    def _too_few(self) -> str:
        return f"the line has {self.n} fix(es): eqs 10-11 need at least 2"


class RefractedLine(DirectLine):
    """The statistics of :meth:`LineMoments.stats` for fixes formed through a water column
    (:class:`~usblcal.correct.refraction.FixModel`): each call turns every fix into its
    straight-line equivalent with the C_bt given (the correction depends on it, so the fix is
    not linear in C_bt and no moment matrix can be gathered once) and forms
    q_i = A_i C_bt r_i + o_i from those.

    Fixes without a straight-line equivalent are left out of that call's statistics;
    ``rejected`` holds the counts by reason of the latest call.
    """

    def __init__(self, geom: LineGeometry, r_t: np.ndarray, C_nb: np.ndarray, transponder_n, model: FixModel,
                 time_s: np.ndarray | None = None):
        super().__init__(geom, r_t)
        self.C_nb, self.model, self.time_s = C_nb, model, time_s
        self.T = np.asarray(transponder_n, dtype=float)

    def _too_few(self) -> str:
        return (f"fewer than 2 fixes of {self.n} have a straight-line equivalent through the profile "
                f"({self.rejected}): the profile, depths or options do not fit these fixes")

    def corrected(self, C: np.ndarray) -> np.ndarray:
        """q_i (N_ok, 3) in c of the fixes that have a straight-line equivalent under C."""
        sl = straight_line_fixes(self.model, self.r_t, self.T, self.geom.p_tr_n, self.C_nb, C, time_s=self.time_s)
        self.rejected = sl.rejected()
        ok = sl.ok
        return np.einsum("nij,nj->ni", self._A[ok], sl.r_t[ok] @ C.T) + self._o[ok]


def _length(idx: slice | np.ndarray, n: int) -> int:
    """The number of rows a line selector (:meth:`Survey.line_selectors`) picks of n."""
    return len(range(*idx.indices(n))) if isinstance(idx, slice) else len(idx)


def _C_bt(a: float, b: float, g: float) -> np.ndarray:
    """C_bt = Rz(a) Rx(b) Ry(g) for radians (frames.misalignment2C_bt)."""
    return misalignment2C_bt(a, b, g, degrees=False)


_Stats = tuple[float, float, float, float, float]    # (mean X, mean Z, dX/dY, dZ/dY, var Y)


def _stats_of(line: LineMoments | DirectLine) -> Callable[[float, float, float], _Stats]:
    """``line.stats`` as a function of the angles of C_bt (radians); for moments through the
    compiled loops' quadratic forms where they were built (the same C_bt, the sums in another
    order)."""
    if isinstance(line, LineMoments) and course._cpass is not None:
        forms, Q = course._cpass.stats, line._Q

        def compiled(a: float, b: float, g: float) -> _Stats:
            cxy, cyy, czy, mx, mz = forms(Q, a, b, g)
            return _slopes(mx, mz, cxy, czy, cyy)
        return compiled
    return lambda a, b, g: line.stats(_C_bt(a, b, g))


def _nearest_zero(p: float, c: float) -> float:
    """Of the roots p + arccos(c) and p - arccos(c) (wrapped to [-pi, pi]) the one nearest
    zero (the first on a tie)."""
    a = math.acos(c)
    r0, r1 = math.remainder(p + a, 2 * math.pi), math.remainder(p - a, 2 * math.pi)
    return r0 if abs(r0) <= abs(r1) else r1


def roll_increment(mean_x: float, mean_z: float, d: float, P_Tz: float, roll_from: str) -> tuple[float, float, bool]:
    """Delta gamma (radians) from eq 12 (X), eq 13 (Z) or both; returns (dg, ratio, clipped).

    eq 12: X = -d cos g - P_Tz sin g, g = p +- arccos(X/R), p = atan2(-P_Tz, -d);
    eq 13: Z = -d sin g + P_Tz cos g, g = -p +- arccos(Z/R), p = atan2(d, P_Tz);
    both:  g = atan2(Z, X) - atan2(P_Tz, -d). The root nearest zero is taken.
    ``ratio`` is X/R or Z/R (nan for both); ``clipped`` says it was outside [-1, 1] and
    was clipped to the nearest bound (the caller reports it: it is never silent).
    """
    R = math.hypot(d, P_Tz)
    if roll_from == "both":
        return math.remainder(math.atan2(mean_z, mean_x) - math.atan2(P_Tz, -d), 2 * math.pi), float("nan"), False
    if roll_from == "x":
        ratio, p = mean_x / R, math.atan2(-P_Tz, -d)
    elif roll_from == "z":
        ratio, p = mean_z / R, -math.atan2(d, P_Tz)
    else:
        raise ValueError(f"roll_from must be one of {ROLL_FROM}, got {roll_from!r}")
    clipped = not (-1.0 <= ratio <= 1.0)
    return _nearest_zero(p, min(1.0, max(-1.0, ratio))), ratio, clipped


@dataclass
class LineResult:
    """The line-method estimator's result on one line (angles in degrees, conventions.md).

    history: one dict per iteration (k = 0 is the start) with the increments, the
    running estimates and the statistics they came from (Chen's (2013) Table 2).
    """

    line: str
    alpha_deg: float
    beta_deg: float
    gamma_deg: float
    iterations: int
    converged: bool
    course_deg: float
    d_m: float
    P_Tz_m: float
    n_fixes: int
    roll_from: str
    history: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    gamma_sensitivity_deg_per_m: float = float("nan")

    def __repr__(self) -> str:
        return (f"LineResult({printable(self.line, 30)}: alpha={self.alpha_deg:.4f}, beta={self.beta_deg:.4f}, "
                f"gamma={self.gamma_deg:.4f} deg, {self.n_fixes} fixes, {self.iterations} iterations"
                + ("" if self.converged else ", NOT converged") + ")")

    def to_dict(self) -> dict:
        """The line's estimate as plain JSON-able values (angles in deg, d and P_Tz in m; a
        non-finite sensitivity is None)."""
        d = asdict(self)
        d["gamma_sensitivity_deg_per_m"] = finite_or_none(self.gamma_sensitivity_deg_per_m)
        return d


@dataclass
class LineMethodResult:
    """Per-line results and their combination (Chen's (2013) Tables 3 and 4).

    alpha_deg, beta_deg, gamma_deg: mean over the lines used; ``*_std_deg``: their sample
    standard deviation (None with one line); lines_used: labels in the mean.
    """

    alpha_deg: float
    beta_deg: float
    gamma_deg: float
    alpha_std_deg: float | None
    beta_std_deg: float | None
    gamma_std_deg: float | None
    lines: list[LineResult]
    lines_used: list[str]
    roll_from: str
    tol_deg: float
    max_iter: int
    transponder_n: tuple[float, float, float]
    lever_arm_b: tuple[float, float, float]
    warnings: list[str] = field(default_factory=list)
    method: str = METHOD
    convention: str = CONVENTION
    #: the fix model used (:meth:`FixModel.describe`, None: straight lines) and the
    #: refraction geometry check (:meth:`GeometryCheck.to_dict`); docs/sound-speed.md
    sound_speed: dict | None = None

    @property
    def C_bt(self) -> np.ndarray:
        """The combined estimate as a matrix, transceiver -> body."""
        return misalignment2C_bt(self.alpha_deg, self.beta_deg, self.gamma_deg)

    def __repr__(self) -> str:
        return (f"LineMethodResult(alpha={self.alpha_deg:.4f}, beta={self.beta_deg:.4f}, "
                f"gamma={self.gamma_deg:.4f} deg, "
                f"roll from {printable(self.roll_from, 10)}, {len(self.lines_used)} of {len(self.lines)} lines, "
                f"{len(self.warnings)} warnings)")

    def to_dict(self) -> dict:
        """The public JSON contract (docs/json-result.md)."""
        from .. import __version__
        return {
            "alpha_deg": self.alpha_deg, "beta_deg": self.beta_deg, "gamma_deg": self.gamma_deg,
            "method": self.method, "convention": self.convention, "roll_from": self.roll_from,
            "std_deg": {"alpha": self.alpha_std_deg, "beta": self.beta_std_deg, "gamma": self.gamma_std_deg},
            "lines_used": self.lines_used, "tol_deg": self.tol_deg, "max_iter": self.max_iter,
            "transponder_n": list(self.transponder_n), "lever_arm_b": list(self.lever_arm_b),
            "warnings": list(self.warnings), "usblcal_version": __version__,
            "lines": [ln.to_dict() for ln in self.lines], "sound_speed": self.sound_speed,
        }


class LineMethodEstimator:
    """The line-method estimator of heading, pitch and roll misalignment.

    Parameters: ``roll_from`` 'x' (eq 12, the default as in Chen (2013)), 'z' (eq 13) or
    'both'; ``tol_deg`` the stop criterion on all three increments; ``max_iter``;
    ``ill_conditioned_ratio``: with roll from Z, a line where ``|P_Tz|`` exceeds this many
    times ``|d|`` is reported as ill-conditioned (Chen's (2013) Table 4 finding); ``min_aspect``:
    the method needs line surveys, so a leg whose transceiver track is less than this many
    times longer than it is wide (a spin, a circle, a station) is refused with its label
    (least squares, ``method="lsq"``, takes any pattern).

    ``refraction``: a :class:`~usblcal.correct.refraction.FixModel` when the fixes were formed
    through a water column (a profile given): each fix is then turned into its straight-line
    equivalent with the current misalignment inside the iteration (:class:`RefractedLine`);
    None (default): the fixes are straight lines and the one-pass moments are used.

    Fitted attributes: ``result_`` (:class:`LineMethodResult`), ``misalignment_`` (alpha, beta,
    gamma in degrees), ``C_bt_``, ``geometry_`` (label -> :class:`LineGeometry`),
    ``geometry_check_`` (:class:`~usblcal.correct.refraction.GeometryCheck`: when ray bending
    can bias the result; its warnings join the result's when no profile is given).
    """

    def __init__(self, *, roll_from: str = "x", tol_deg: float = 1e-3, max_iter: int = 50,
                 ill_conditioned_ratio: float = 5.0, min_aspect: float = 3.0, refraction: FixModel | None = None):
        self.roll_from = _check.choice("roll_from", roll_from, ROLL_FROM)
        self.tol_deg = _check.number("tol_deg", tol_deg, _check.TOL_DEG)
        self.max_iter = _check.integer("max_iter", max_iter, _check.ITERATIONS)
        self.ill_conditioned_ratio = _check.number("ill_conditioned_ratio", ill_conditioned_ratio, _check.RATIO)
        self.min_aspect = _check.number("min_aspect", min_aspect, _check.ASPECT)
        if refraction is not None and not isinstance(refraction, FixModel):
            raise ValueError("refraction must be a usblcal.correct.refraction.FixModel (or None)")
        self.refraction = refraction

    def fit_line(self, label: str, geom: LineGeometry, moments: LineMoments | RefractedLine) -> LineResult:
        """Iterate eqs 9-13 on one line's moments (or its :class:`RefractedLine`)."""
        a = b = g = 0.0   # radians
        stats_at = _stats_of(moments)
        d, P_Tz = geom.d_m, geom.P_Tz_m
        history = [dict(k=0, d_alpha=None, d_beta=None, d_gamma=None, alpha=0.0, beta=0.0, gamma=0.0)]
        warnings: list[str] = []
        tol = math.radians(self.tol_deg)
        converged = False
        clipped_any = 0
        k = 0
        for k in range(1, self.max_iter + 1):
            _, _, m_xy_inv, _, _ = stats_at(a, b, g)
            da = math.atan(m_xy_inv)                      # eq 10: arccot(dY/dX) = arctan(dX/dY)
            a += da
            _, _, _, m_yz, _ = stats_at(a, b, g)
            db = -math.atan(m_yz)                         # eq 11
            b += db
            mx, mz, _, _, _ = stats_at(a, b, g)
            dg, ratio, clipped = roll_increment(mx, mz, d, P_Tz, self.roll_from)   # eq 12 / 13
            clipped_any += clipped
            g += dg
            # estimates stay in (-180, 180]
            a, b, g = math.remainder(a, 2 * math.pi), math.remainder(b, 2 * math.pi), math.remainder(g, 2 * math.pi)
            history.append({"k": k, "d_alpha": math.degrees(da), "d_beta": math.degrees(db),
                            "d_gamma": math.degrees(dg), "alpha": math.degrees(a), "beta": math.degrees(b),
                            "gamma": math.degrees(g), "m_xy": (1.0 / m_xy_inv if m_xy_inv != 0 else math.inf),
                            "m_yz": m_yz, "mean_x": mx, "mean_z": mz,
                            "ratio": finite_or_none(ratio), "clipped": bool(clipped)})
            if max(abs(da), abs(db), abs(dg)) < tol:
                converged = True
                break
        if clipped_any:
            comp = "Z/R" if self.roll_from == "z" else "X/R"
            eq = "13" if self.roll_from == "z" else "12"
            warnings.append(f"line {label}: eq {eq} has no real root in {clipped_any} iteration(s): mean {comp} fell "
                            f"outside [-1, 1] (noise, or a poor current estimate) and was clipped to the bound; "
                            f"gamma on this line is unreliable")
        R = math.hypot(d, P_Tz)
        mx, mz, _, _, _ = stats_at(a, b, g)
        # d gamma / d(mean component), rad per m: eq 12 from X, eq 13 from Z
        sens_x = 1.0 / math.sqrt(max(R * R - mx * mx, 1e-300))
        sens = {"x": sens_x, "z": 1.0 / math.sqrt(max(R * R - mz * mz, 1e-300)), "both": 1.0 / R}[self.roll_from]
        if self.roll_from == "z" and abs(P_Tz) > self.ill_conditioned_ratio * abs(d):
            warnings.append(
                f"line {label}: roll from Z (eq 13) is ill-conditioned: |d| = {abs(d):.2f} m is small against "
                f"|P_Tz| = {abs(P_Tz):.2f} m, so 1 cm of error in mean Z moves gamma by "
                f"{math.degrees(sens) * 0.01:.3f} deg (roll from X: {math.degrees(sens_x) * 0.01:.4f} deg); "
                f"prefer roll from X (eq 12)")
        if not converged:
            warnings.append(f"line {label}: did not converge to {self.tol_deg:g} deg in {self.max_iter} iterations")
        for w in warnings:
            log.info(w)
        return LineResult(line=label, alpha_deg=math.degrees(a), beta_deg=math.degrees(b), gamma_deg=math.degrees(g),
                          iterations=k, converged=converged, course_deg=geom.theta_deg, d_m=d, P_Tz_m=P_Tz,
                          n_fixes=moments.n, roll_from=self.roll_from, history=history, warnings=warnings,
                          gamma_sensitivity_deg_per_m=math.degrees(sens))

    def fit(self, survey: Survey, transponder_n: Vector, lever_arm_b: Vector = (0.0, 0.0, 0.0)) -> Self:
        """Estimate the misalignment from every line of ``survey``.

        transponder_n: the known transponder position (E, N, U) in n, U up (negative
        below the surface); lever_arm_b: antenna -> transceiver in b.
        """
        T = np.array(_check.vector("transponder_n", transponder_n, _check.POSITION_N))
        lever = np.array(_check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M))
        results, geoms = [], {}
        selectors = survey.line_selectors()
        passes = {}         # the compiled loops' sums of each line (straight lines only)
        compiled = self.refraction is None and course.compiled_available()
        # the loops' scratch between their two passes over a line (one for every line), and one
        # store for every line's per-fix arrays (one mapping, in large pages)
        lengths = [_length(idx, len(survey)) for idx in selectors.values()]
        scratch = np.empty(9 * max(lengths, default=0)) if compiled else None
        store, at = (np.empty(8 * sum(lengths)) if compiled else None), 0
        for (label, idx), n in zip(selectors.items(), lengths):
            args = (survey.p_n[idx], survey.heading[idx], survey.pitch[idx], survey.roll[idx], T, lever)
            if compiled and n:
                lp = passes[label] = line_pass(*args, time=survey.time[idx], r_t=survey.r_t[idx],
                                               kstep=max(1, n // _START_FIXES), matrices=False, scratch=scratch,
                                               store=None if store is None else store[at:at + 8 * n])
                at += 8 * n
                geom = lp.geometry
            else:
                geom = line_geometry(*args, time=survey.time[idx])
            geoms[label] = geom
            self._check_line_shape(survey, label, geom)
        if passes and len(passes) == len(selectors):
            C0 = self._closed_form(sum((lp.start_sum for lp in passes.values()), np.zeros((3, 3))))
        else:
            passes = {}
            C0 = self.start_(survey, T, lever, geoms, selectors)
        r_t = survey.r_t if C0 is None else rotate(C0, survey.r_t)   # turned by the closed form: a small rest
        if C0 is not None and self.refraction is not None:
            raise ValueError(f"{self.start_note_}; through a sound-velocity profile the face-speed model needs the "
                             f"array's own axes, so the line method cannot run from there: use --method lsq, or "
                             f"enter the mounting's nominal rotation and calibrate what is left")
        moments = {}    # the compiled loops' moments of every line, assembled at once
        if passes and C0 is None:
            moments = dict(zip(passes, moments_of_sums([len(geoms[k].cross_track_m) for k in passes],
                                                       np.array([lp.moment_sums for lp in passes.values()]))))
        for label, idx in selectors.items():
            geom = geoms[label]
            try:
                if self.refraction is None:
                    mom = moments[label] if label in moments else line_moments(geom, r_t[idx])
                    results.append(self.fit_line(label, geom, mom))
                    continue
                C_nb = attitude2C_nb(survey.heading[idx], survey.pitch[idx], survey.roll[idx])
                line = RefractedLine(geom, survey.r_t[idx], C_nb, T, self.refraction, time_s=survey.time[idx])
                res = self.fit_line(label, geom, line)
            except ValueError as exc:
                raise ValueError(f"line {printable(label)}: {exc}") from None
            if line.rejected:
                res.warnings.append(f"line {printable(label)}: {sum(line.rejected.values())} of {line.n} fixes have no "
                                    f"straight-line equivalent through the profile and were left out of its estimate ("
                                    + "; ".join(f"{v}: {k}" for k, v in line.rejected.items()) + ")")
            results.append(res)
        self.geometry_ = geoms
        self.result_ = combine_lines(results, self, tuple(T), tuple(lever))
        if C0 is not None:
            _compose(self.result_, C0)
            self.result_.warnings.insert(0, self.start_note_)
        self.geometry_check_: GeometryCheck = (geometry_check_of({k: lp.balance for k, lp in passes.items()}, geoms)
                                               if passes else geometry_check(geoms, T))
        self.result_.warnings.extend(self.geometry_check_.warnings(profile_given=self.refraction is not None))
        self.result_.warnings.extend([] if self.refraction is None else
                                     self.refraction.notes())
        self.result_.sound_speed = {"model": None if self.refraction is None else self.refraction.describe(),
                                    "geometry": self.geometry_check_.to_dict()}
        self.misalignment_ = (self.result_.alpha_deg, self.result_.beta_deg, self.result_.gamma_deg)
        self.C_bt_ = self.result_.C_bt
        return self


    def start_(self, survey: Survey, T: np.ndarray, lever: np.ndarray, geoms: dict | None = None,
               selectors: dict | None = None) -> np.ndarray | None:
        """The closed-form estimate, when the mounting is far from nominal (else None).

        The closed form is the rotation C0 that best aligns every fix r_t with the geometric
        vector to the transponder in b, g = C_nb^T (T - p) - l (Kabsch, by SVD); it holds for
        any mounting (a transceiver turned round reads alpha near 180 deg). Chen's (2013)
        increments assume a misalignment near zero (near 180 deg of heading, its pitch and
        roll steps change sign and the iteration runs away), so when an angle of C0 is more
        than 10 deg from zero the fixes are first turned by C0 and the iteration
        estimates the small rest C_res, C_bt = C_res C0; else (the usual case) None: the
        iteration starts at zero, as Chen's (2013) does. (At most about 500 fixes of each line
        enter the closed form: it decides the start, the iteration the estimate.)"""
        if geoms is None or selectors is None:
            H = survey.r_t.T @ (rotate_T(survey.C_nb, T - survey.p_n) - lever)
        else:                   # from each line's body -> n matrices (already made for its geometry)
            H = np.zeros((3, 3))
            for label, idx in selectors.items():      # every k-th fix is plenty to find the mounting
                rows = np.arange(idx.start, idx.stop) if isinstance(idx, slice) else np.asarray(idx)
                k = max(1, len(rows) // _START_FIXES)
                g = rotate9_T(geoms[label].C_nb9[:, ::k], T - survey.p_n[rows[::k]]) - lever   # geometric vector, b
                H += survey.r_t[rows[::k]].T @ g                                          # sum r_i g_i^T
        return self._closed_form(H)

    def _closed_form(self, H: np.ndarray) -> np.ndarray | None:
        """:meth:`start_` from H = sum r_i g_i^T (r in t, g in b)."""
        U, _, Vt = np.linalg.svd(H)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        C0 = Vt.T @ D @ U.T                                         # g ~ C0 r: transceiver -> body
        closed = tuple(float(v) for v in C_bt2misalignment(C0))
        self.closed_form_deg_ = closed
        if max(abs(v) for v in closed) <= 10.0:
            return None
        self.start_note_ = (f"the closed-form estimate (the rotation that best aligns the fixes with the geometric "
                            f"vectors, by SVD) is alpha {closed[0]:.2f}, beta {closed[1]:.2f}, gamma {closed[2]:.2f} "
                            f"deg, far from zero: the mounting is not the nominal one (turned round?), so the fixes "
                            f"were turned by it first and each line's iteration (its history) estimates the small "
                            f"rest; the angles reported are the whole misalignment")
        return C0

    def _check_line_shape(self, survey: Survey, label: str, geom: LineGeometry) -> None:
        """The line method fits one straight course per line: refuse a leg that is not a line."""
        ax = geom.axis
        if ax is not None and (ax.along_m == 0.0 or ax.along_m < self.min_aspect * ax.across_m):
            raise SurveyError(
                f"not a line survey: the transceiver track runs {ax.along_m:.2f} m along its course and spreads "
                f"{ax.across_m:.2f} m across it (less than {self.min_aspect:g} times); the line method needs "
                f"straight-ish lines over the transponder. Spins, circles and stations calibrate with least "
                f"squares (method 'lsq', usblcal calibrate --method lsq), or give this leg another label",
                path=survey.source, line=label)


def _compose(result: LineMethodResult, C0: np.ndarray) -> None:
    """Turn a result estimated on fixes pre-turned by C0 into the whole misalignment:
    C_bt = C_res C0, per line and for the mean (the mean and spread are those of the small
    rests, so angles near +-180 deg cannot average to nonsense)."""
    for ln in result.lines:
        ln.alpha_deg, ln.beta_deg, ln.gamma_deg = (float(v) for v in C_bt2misalignment(
            misalignment2C_bt(ln.alpha_deg, ln.beta_deg, ln.gamma_deg) @ C0))
    result.alpha_deg, result.beta_deg, result.gamma_deg = (float(v) for v in C_bt2misalignment(
        misalignment2C_bt(result.alpha_deg, result.beta_deg, result.gamma_deg) @ C0))


def combine_lines(results: list[LineResult], est: LineMethodEstimator, T: tuple, lever: tuple) -> LineMethodResult:
    """Mean and sample standard deviation over the converged lines (Tables 3 and 4)."""
    warnings = [w for r in results for w in r.warnings]
    used = [r for r in results if r.converged]
    if not used:
        used = results
        warnings.append("no line converged: the mean is over all lines and is not a calibration")
    elif len(used) < len(results):
        warnings.append("lines left out of the mean (not converged): "
                        + ", ".join(r.line for r in results if not r.converged))
    A = np.array([[r.alpha_deg, r.beta_deg, r.gamma_deg] for r in used])
    mean = A.mean(axis=0)
    std = A.std(axis=0, ddof=1) if len(used) > 1 else [None, None, None]
    return LineMethodResult(alpha_deg=float(mean[0]), beta_deg=float(mean[1]), gamma_deg=float(mean[2]),
                      alpha_std_deg=finite_or_none(std[0]), beta_std_deg=finite_or_none(std[1]),
                      gamma_std_deg=finite_or_none(std[2]), lines=results, lines_used=[r.line for r in used],
                      roll_from=est.roll_from, tol_deg=est.tol_deg, max_iter=est.max_iter,
                      transponder_n=_check.triple(T), lever_arm_b=_check.triple(lever),
                      warnings=warnings)
