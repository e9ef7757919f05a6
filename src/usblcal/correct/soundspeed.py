"""Sound-speed models for acoustic travel times: constant, harmonic mean, ray tracing.

Each model gives the one-way travel time between a transducer A and a transponder B
(both in n: ENU grid, U up) and its gradient with respect to both points, for N pairs
at once. Depth is positive down from the sea surface: z = surface_height - U.

- :class:`ConstantSpeed`: straight line at one speed, tau = ``|B - A|`` / c.
- :class:`HarmonicMean`: straight line at the harmonic mean speed of the water between
  the two depths, c_h = (z_b - z_a) / integral(dz / c). Exact for a vertical ray.
- :class:`RayTrace`: the eigenray through the layered profile (Snell's law, p = sin(theta)/c
  constant along the ray), each layer with a constant gradient c(z) = c0 + g (z - z0), where
  the ray is an arc of a circle of radius 1 / (p g) and distance and time are closed-form:

      x = (cos a - cos b) / (p g) = p h (c_a + c_b) / (cos a + cos b)
      t = ln(c_b (1 + cos a) / (c_a (1 + cos b))) / g
        = 2 h / (c_a + c_b) S(u) + 2 p^2 h (c_a + c_b) / ((cos a + cos b)(2 + cos a + cos b)) S(v)

  with S(u) = atanh(u) / u, u = g h / (c_a + c_b), v = (cos a - cos b) / (2 + cos a + cos b).
  The second forms are the ones evaluated: they hold with no division by g or p, so
  zero-gradient layers and vertical rays need no special case. The ray parameter for a
  given horizontal distance (the eigenray) is found per ping by safeguarded Newton
  iteration on X(p), vectorised over pings. The gradient of the travel time is exact at
  the eigenray: d tau / d X = p horizontally and d tau / d z = cos(theta) / c at either end.

The profile is linear between samples and constant above the first and below the last.
A profile of more than :data:`usblcal.read.svp.MAX_LAYERS` samples is traced through its
thinned form (:attr:`~usblcal.read.svp.SoundSpeedProfile.modelled`, made once), and every
per-ping array over the layers is formed in blocks of :data:`BLOCK` pings: memory and time
grow with pings x at most that many layers, never with pings x samples (docs/sound-speed.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..read.svp import SoundSpeedProfile

__all__ = ["OneWay", "ConstantSpeed", "HarmonicMean", "RayTrace", "RayTable", "MODELS", "make_model", "layers_of",
           "ray_distance_time", "eigenray", "mean_slowness", "straight_time", "speed_gradient",
           "mean_slowness_gradient"]

MODELS = ("constant", "harmonic", "raytrace")
_PAD_M = 1.0e5   # the constant-speed extensions above the first and below the last sample


@dataclass(frozen=True)
class Layers:
    """Constant-gradient layers: top (L,), bottom (L,) depths, speed at the top (L,),
    gradient (L,) in 1/s, covering (-1e5 m, +1e5 m)."""

    top: np.ndarray
    bottom: np.ndarray
    c_top: np.ndarray
    grad: np.ndarray


def layers_of(profile: SoundSpeedProfile) -> Layers:
    """The profile as constant-gradient layers, padded with constant-speed layers: the
    profile's :attr:`~usblcal.read.svp.SoundSpeedProfile.modelled` form (itself up to
    :data:`~usblcal.read.svp.MAX_LAYERS` samples, else thinned once)."""
    profile = profile.modelled
    z, c = profile.depth_m, profile.speed_mps
    top = np.concatenate([[min(-_PAD_M, z[0] - 1.0)], z])
    bottom = np.concatenate([z, [max(_PAD_M, z[-1] + 1.0)]])
    c_top = np.concatenate([[c[0]], c])
    grad = np.concatenate([[0.0], np.diff(c) / np.diff(z), [0.0]])
    return Layers(top, bottom, c_top, grad)


def _speed(lay: Layers, z: np.ndarray) -> np.ndarray:
    """Sound speed at depths z (the layered profile, constant beyond its ends)."""
    k = np.clip(np.searchsorted(lay.top, z, side="right") - 1, 0, len(lay.top) - 1)
    return lay.c_top[k] + lay.grad[k] * (np.clip(z, lay.top[k], lay.bottom[k]) - lay.top[k])


def speed_gradient(profile_or_layers, z) -> tuple[np.ndarray, np.ndarray]:
    """Sound speed (m/s) and its depth gradient dc/dz (1/s) at depths z (positive down), (N,)
    each: the layered profile, constant beyond its ends (gradient 0 there). At a sample depth
    the gradient is the one of the layer below it."""
    lay = _as_layers(profile_or_layers)
    z = np.atleast_1d(np.asarray(z, dtype=float))
    k = np.clip(np.searchsorted(lay.top, z, side="right") - 1, 0, len(lay.top) - 1)
    return _speed(lay, z), lay.grad[k]


def _spanned(lay: Layers, z1: np.ndarray, z2: np.ndarray) -> Layers:
    """Only the layers that some depth interval [z1, z2] reaches."""
    if z1.size == 0:
        return lay
    keep = (lay.bottom > z1.min()) & (lay.top < z2.max())
    if not keep.any():
        keep = (lay.top <= z1.min()) & (lay.bottom >= z1.min())
        keep[np.flatnonzero(keep)[1:]] = False
    return Layers(lay.top[keep], lay.bottom[keep], lay.c_top[keep], lay.grad[keep])


def _boundaries(lay: Layers, z1: np.ndarray, z2: np.ndarray):
    """Each layer's part between depths z1 <= z2 (N,): thicknesses h (N, L) and the speeds at
    the L + 1 layer boundaries clipped to [z1, z2], c (N, L + 1)."""
    knots = np.append(lay.top, lay.bottom[-1])
    c_knot = np.append(lay.c_top, lay.c_top[-1] + lay.grad[-1] * (lay.bottom[-1] - lay.top[-1]))
    b = np.clip(knots, z1[:, None], z2[:, None])
    c = np.where(knots < z1[:, None], _speed(lay, z1)[:, None],
                 np.where(knots > z2[:, None], _speed(lay, z2)[:, None], c_knot))
    return np.diff(b, axis=1), c


def _atanh_ratio(u: np.ndarray) -> np.ndarray:
    """S(u) = atanh(u) / u, 1 at u = 0 (series for small |u|)."""
    small = np.abs(u) < 1e-4
    safe = np.where(small, 0.5, u)
    u2 = u * u
    return np.where(small, 1.0 + u2 / 3.0 + u2 * u2 / 5.0, np.arctanh(safe) / safe)


def _slowness_integral(h: np.ndarray, c: np.ndarray) -> np.ndarray:
    """integral(dz / c) = ln(c_b / c_a) / g through each layer part, summed: (N,)."""
    s = c[:, :-1] + c[:, 1:]
    return (2.0 * h / s * _atanh_ratio((c[:, 1:] - c[:, :-1]) / s)).sum(axis=1)


class _Path:
    """Per-ping layer geometry for repeated evaluation of X(p), T(p) and dX/dp."""

    def __init__(self, h: np.ndarray, c: np.ndarray):
        self.h, self.c = h, c
        self.c2 = c * c
        self.s = c[:, :-1] + c[:, 1:]
        self.hs = h * self.s
        self.dead = h <= 0

    def take(self, idx) -> _Path:
        return _Path(self.h[idx], self.c[idx])

    def sums(self, p: np.ndarray, derivative: bool = False, time: bool = False):
        """X(p), and T(p) and dX/dp when asked, summed over the layers: (N,) each (or None)."""
        return tuple(None if v is None else v.sum(axis=1) for v in self.terms(p, derivative, time))

    def terms(self, p: np.ndarray, derivative: bool = False, time: bool = False):
        """Each layer's part of X(p), T(p) and dX/dp: (N, L) each (None when not asked)."""
        pp = p[:, None]
        q = np.sqrt(np.maximum(1.0 - pp * pp * self.c2, 1e-300))
        Q = q[:, :-1] + q[:, 1:]
        Q[self.dead] = 1.0
        w = self.hs / Q
        x = pp * w
        t = dx = None
        if derivative:
            r = self.c2 / q
            dx = w + pp * pp * w * (r[:, :-1] + r[:, 1:]) / Q
        if time:
            k = pp * pp * w / (2.0 + Q)              # v = (cos a - cos b) / (2 + cos a + cos b) = g k
            dc = self.c[:, 1:] - self.c[:, :-1]
            t = (2.0 * self.h / self.s * _atanh_ratio(dc / self.s)
                 + 2.0 * k * _atanh_ratio(pp * pp * dc * self.s / (Q * (2.0 + Q))))
        return x, t, dx


def _as_layers(profile_or_layers) -> Layers:
    return profile_or_layers if isinstance(profile_or_layers, Layers) else layers_of(profile_or_layers)


def ray_distance_time(profile_or_layers, z_a, z_b, p, derivative: bool = False):
    """Horizontal distance X (m) and travel time T (s) of the ray with parameter p (s/m)
    between depths z_a and z_b (positive down, either order), and dX/dp when asked.

    Valid for p below 1 / (the largest speed between the depths): a ray that does not turn.
    """
    lay = _as_layers(profile_or_layers)
    z_a, z_b, p = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float)).ravel() for v in (z_a, z_b, p)))

    def block(za, zb, pb):
        x, t, dx = _Path(*_boundaries(lay, np.minimum(za, zb), np.maximum(za, zb))).sums(pb, derivative, True)
        return (x, t, dx) if derivative else (x, t)
    return _in_blocks(block, _block_rows(lay), z_a, z_b, p)


def _block_rows(lay: Layers) -> int:
    """Pings per block for the layers ``lay``: :data:`BLOCK`, fewer for many layers, so that
    a (block, layers) array holds at most :data:`BLOCK_CELLS` values (at least 256 rows)."""
    return max(256, min(BLOCK, BLOCK_CELLS // max(len(lay.top), 1)))


def _in_blocks(fn, rows: int, *arrays: np.ndarray):
    """``fn(*arrays)`` (a tuple of (N,) arrays) evaluated on blocks of ``rows`` rows and
    joined: the (block, layers) arrays inside stay bounded whatever N is."""
    n = arrays[0].size
    if n <= rows:
        return fn(*arrays)
    parts = [fn(*(a[i:i + rows] for a in arrays)) for i in range(0, n, rows)]
    return tuple(np.concatenate([part[k] for part in parts]) for k in range(len(parts[0])))


def mean_slowness(profile_or_layers, z_a, z_b) -> np.ndarray:
    """Mean slowness (s/m) over depth between z_a and z_b: integral(dz / c) / ``|z_b - z_a|``,
    1 / c(z) where the depths are within 1 mm. Its inverse is the harmonic mean speed."""
    lay = _as_layers(profile_or_layers)
    z_a, z_b = np.broadcast_arrays(np.atleast_1d(np.asarray(z_a, dtype=float)),
                                   np.atleast_1d(np.asarray(z_b, dtype=float)))
    z1, z2 = np.minimum(z_a, z_b).ravel(), np.maximum(z_a, z_b).ravel()
    z2e = np.where(z2 - z1 < 1e-3, z1 + 1e-3, z2)
    return _in_blocks(lambda a, b: (_slowness_integral(*_boundaries(lay, a, b)) / (b - a),), _block_rows(lay),
                      z1, z2e)[0]


def mean_slowness_gradient(profile_or_layers, z_a, z_b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean slowness m of :func:`mean_slowness` and its derivatives dm/dz_a, dm/dz_b (s/m^2):
    m = (I(z_b) - I(z_a)) / (z_b - z_a) with I the slowness integral, so dm/dz_b =
    (1/c(z_b) - m) / (z_b - z_a) and dm/dz_a = (m - 1/c(z_a)) / (z_b - z_a); 0 where the depths
    are within 1 mm."""
    lay = _as_layers(profile_or_layers)
    z_a, z_b = np.broadcast_arrays(np.atleast_1d(np.asarray(z_a, dtype=float)),
                                   np.atleast_1d(np.asarray(z_b, dtype=float)))
    m = mean_slowness(lay, z_a, z_b)
    dz = z_b - z_a
    thick = np.abs(dz) >= 1e-3
    safe = np.where(thick, dz, 1.0)
    dm_dzb = np.where(thick, (1.0 / _speed(lay, z_b) - m) / safe, 0.0)
    dm_dza = np.where(thick, (m - 1.0 / _speed(lay, z_a)) / safe, 0.0)
    return m, dm_dza, dm_dzb


#: pings per block in :func:`eigenray` (keeps the (block, layers) arrays in cache)
BLOCK = 4096
#: the most values of one (block, layers) array: blocks have fewer pings for many layers
BLOCK_CELLS = 1 << 20


def eigenray(profile_or_layers: SoundSpeedProfile | Layers, z_a: ArrayLike, z_b: ArrayLike, X: ArrayLike, *,
             tol_m: float = 1e-9, max_iter: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The direct ray between depths z_a, z_b (N,) (m, positive down) at horizontal
    distance X (N,) >= 0 (m), through a profile or its layers. Defaults: ``tol_m`` 1e-9 m,
    ``max_iter`` 60.

    Returns (p, T, ok, iterations): ray parameter (s/m), travel time (s), ok False where no
    direct (non-turning) ray reaches X (a shadow zone, or two points at the same depth),
    where p and T are those of the limiting ray. Safeguarded Newton on X(p) - X = 0 in the
    bracket [0, 1 / c_max), vectorised over pings (in blocks of :data:`BLOCK`, fewer when
    the layers are many: at most :data:`BLOCK_CELLS` values per array); stops when
    ``|X(p) - X|`` <= tol_m (1 + X / 1000 m).
    """
    lay = _as_layers(profile_or_layers)
    z_a, z_b, X = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float)) for v in (z_a, z_b, X)))
    n, rows = z_a.size, _block_rows(lay)
    if n > rows:
        out = [eigenray(lay, z_a[i:i + rows], z_b[i:i + rows], X[i:i + rows], tol_m=tol_m, max_iter=max_iter)
               for i in range(0, n, rows)]
        return (np.concatenate([o[0] for o in out]), np.concatenate([o[1] for o in out]),
                np.concatenate([o[2] for o in out]), max(o[3] for o in out))
    z1, z2 = np.minimum(z_a, z_b), np.maximum(z_a, z_b)
    lay = _spanned(lay, z1, z2)
    path = _Path(*_boundaries(lay, z1, z2))
    cmax = path.c.max(axis=1)
    hi = (1.0 - 1e-13) / cmax
    lo = np.zeros_like(hi)
    H = z2 - z1
    x_hi = path.sums(hi)[0]
    ok = ((x_hi >= X) & (H > 0)) | (X == 0)
    # start: the straight line at the harmonic mean speed
    sin0 = X / np.maximum(np.hypot(X, H), 1e-300)
    m = np.where(H > 0, _slowness_integral(path.h, path.c) / np.maximum(H, 1e-300), 1.0 / cmax)
    p = np.where(ok, np.clip(sin0 * m, 0.0, hi), hi)
    tol = tol_m * (1.0 + X / 1000.0)
    active = np.flatnonzero(ok & (X > 0))
    sub = path.take(active)
    it = 0
    while active.size and it < max_iter:
        it += 1
        pa = p[active]
        x, _, dx = sub.sums(pa, derivative=True)
        f = x - X[active]
        done = np.abs(f) <= tol[active]
        lo_a = np.where(f < 0, pa, lo[active])
        hi_a = np.where(f > 0, pa, hi[active])
        step = pa - f / np.where(dx > 0, dx, np.inf)
        new = np.where((step > lo_a) & (step < hi_a), step, 0.5 * (lo_a + hi_a))
        p[active] = np.where(done, pa, new)
        lo[active], hi[active] = lo_a, hi_a
        keep = ~done
        active = active[keep]
        if not keep.all():
            sub = sub.take(keep)
    T = path.sums(p, time=True)[1]
    return p, T, ok, it


#: incidence limit of the ray table, at the profile's largest speed (a ray steeper than this,
#: at the largest speed, is traced exactly); and the table's interpolation targets
TABLE_MAX_ANGLE_DEG = 80.0
TABLE_TOL_S = 1e-9
TABLE_TOL_M = 1e-6


class RayTable:
    """The eigenray by table: cumulative horizontal distance F and travel time G of the ray
    with parameter p from the first profile sample down to every sample depth, tabulated
    once per profile on a grid uniform in the incidence angle u at the profile's largest
    speed c_max (p = sin(u) / c_max, 0 <= u <= :data:`TABLE_MAX_ANGLE_DEG`), with dF/du and
    dG/du = p dF/du, and interpolated by cubic Hermite polynomials in u.

    A ray between depths z_a and z_b is then X(p) = F(p, z_b) - F(p, z_a) and T(p) =
    G(p, z_b) - G(p, z_a), where F(p, z) is the tabulated value at the sample depth next
    to z plus the closed-form part of z's own layer: the depths need no table, only p does.
    The eigenray's p is found by safeguarded Newton iteration on that X(p), vectorised over
    pings, a handful of operations per ping and iteration whatever the number of samples.

    Error bound: the grid is doubled until the largest difference between the interpolated
    and the exact F and G, at the midpoints of the grid cells (where the cubic Hermite error
    peaks) and at every sample depth, is below :data:`TABLE_TOL_M` and :data:`TABLE_TOL_S`.
    A one-way time then errs by at most ``error_bound_s`` = 2 (eps_G + p_max eps_F) (the two
    ends; the time's error at a fixed X is dG - p dF). Pings whose ray is steeper than the
    table, or whose ends are at one depth, are not interpolated: :meth:`eigenray` traces
    them exactly (:func:`eigenray`); ``n_exact`` counts them.
    """

    def __init__(self, lay: Layers, max_angle_deg: float = TABLE_MAX_ANGLE_DEG, tol_s: float = TABLE_TOL_S,
                 tol_m: float = TABLE_TOL_M, max_nodes: int = 1 << 14):
        self.layers = lay
        # sample depths only (the pads' outer ends are not knots); knot 0 is the first sample
        self.knots = lay.top[1:]
        self.c_knots = lay.c_top[1:]
        self.c_max = float(self.c_knots.max())
        self.u_max = float(np.radians(max_angle_deg))
        self.p_max = float(np.sin(self.u_max) / self.c_max)
        n = 64
        nodes = self._nodes(np.linspace(0.0, self.u_max, n + 1))
        while True:
            mid = self._nodes((np.arange(n) + 0.5) * (self.u_max / n))
            self.du, (self.F, self.dF, self.G, self.dG) = self.u_max / n, nodes
            i, half = np.arange(n), np.full(n, 0.5)
            eF = float(np.max(np.abs(self._hermite(self.F, self.dF, i, half) - mid[0])))
            eG = float(np.max(np.abs(self._hermite(self.G, self.dG, i, half) - mid[2])))
            if (eF <= tol_m and eG <= tol_s) or 2 * n > max_nodes:
                break
            # the next grid: these nodes and their midpoints, interleaved
            both = []
            for a, b in zip(nodes, mid):
                c = np.empty((2 * n + 1, a.shape[1]))
                c[0::2], c[1::2] = a, b
                both.append(c)
            nodes = tuple(both)
            n *= 2
        self.n_nodes = n + 1
        self.error_m, self.error_s = eF, eG
        #: the largest error of one interpolated one-way time (s), from the midpoint check
        self.error_bound_s = 2.0 * (eG + self.p_max * eF)
        self.n_exact = 0

    def _nodes(self, u: np.ndarray):
        """F, dF/du, G, dG/du at angles u (M,) and every knot: (M, K) each."""
        p = np.sin(u) / self.c_max
        dp_du = np.cos(u) / self.c_max
        c, h = self.c_knots, np.diff(self.knots)
        m = len(u)
        x, t, dx = _Path(np.broadcast_to(h, (m, len(h))), np.broadcast_to(c, (m, len(c)))).terms(p, True, True)
        zero = np.zeros((len(u), 1))
        F = np.hstack([zero, np.cumsum(x, axis=1)])
        dF = np.hstack([zero, np.cumsum(dx, axis=1)]) * dp_du[:, None]
        G = np.hstack([zero, np.cumsum(t, axis=1)])
        return F, dF, G, p[:, None] * dF

    def _hermite(self, V, dV, i, t):
        """The cubic Hermite interpolant of V (nodes, knots), with dV/du, in cells i at
        fractions t (N,), at every knot: (N, knots)."""
        t = t[:, None]
        du, t2 = self.du, t * t
        return ((1 + 2 * t) * (1 - t) ** 2 * V[i] + t * (1 - t) ** 2 * du * dV[i] + t2 * (3 - 2 * t) * V[i + 1]
                + t2 * (t - 1) * du * dV[i + 1])

    def _ends(self, z):
        """Per depth z (M,): the knot j its part is measured from and that part's geometry
        (:class:`_Ends`)."""
        lay = self.layers
        k = np.clip(np.searchsorted(lay.top, z, side="right") - 1, 0, len(lay.top) - 1)
        j = np.clip(k - 1, 0, len(self.knots) - 1)
        zj = self.knots[j]
        c_z = lay.c_top[k] + lay.grad[k] * (z - lay.top[k])
        return _Ends(self, j, np.abs(z - zj), np.where(z >= zj, 1.0, -1.0), self.c_knots[j], c_z)

    def eigenray(self, z_a, z_b, X, *, tol_m: float = 1e-9, max_iter: int = 60):
        """As :func:`eigenray` (p, T, ok, iterations), by the table; the pings out of its
        range (steeper than the table, or both ends at one depth) traced exactly."""
        z_a, z_b, X = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float)) for v in (z_a, z_b, X)))
        z1, z2 = np.minimum(z_a, z_b).ravel(), np.maximum(z_a, z_b).ravel()
        X = X.ravel()
        n = z1.size
        p, T, ok = np.zeros(n), np.zeros(n), np.ones(n, dtype=bool)
        ends = self._ends(np.concatenate([z1, z2]))
        H = z2 - z1
        # does the steepest tabulated ray reach X? the rest is traced exactly, never extrapolated
        x_hi = ends.distance(np.full(n, self.u_max))[0]
        inside = (H > 0) & (x_hi >= X) & (X > 0)
        exact = ~inside & (X > 0)
        it = 0
        if exact.any():
            self.n_exact += int(exact.sum())
            p[exact], T[exact], ok[exact], it = eigenray(self.layers, z1[exact], z2[exact], X[exact], tol_m=tol_m,
                                                         max_iter=max_iter)
        vertical = X == 0
        if vertical.any():       # the vertical time (0 where both ends are at one depth)
            T[vertical] = ends.time(np.zeros(n))[vertical]
        act = np.flatnonzero(inside)
        if act.size:
            e = ends.take(np.concatenate([act, n + act]))
            Xa, Ha = X[act], H[act]
            tol = tol_m * (1.0 + Xa / 1000.0)
            # start: the straight line at the harmonic mean speed (from the vertical time)
            sin0 = Xa / np.hypot(Xa, Ha)
            u = np.arcsin(np.clip(sin0 * e.time(np.zeros(act.size)) / Ha * self.c_max, 0.0, np.sin(self.u_max)))
            lo, hi = np.zeros(act.size), np.full(act.size, self.u_max)
            done = np.zeros(act.size, dtype=bool)
            while not done.all() and it < max_iter:
                it += 1
                x, dx = e.distance(u)
                f = x - Xa
                done |= np.abs(f) <= tol
                lo = np.where(f < 0, u, lo)
                hi = np.where(f > 0, u, hi)
                step = u - f / np.where(dx > 0, dx, np.inf)
                u = np.where(done, u, np.where((step > lo) & (step < hi), step, 0.5 * (lo + hi)))
            p[act], T[act] = np.sin(u) / self.c_max, e.time(u)
        return p, T, ok, it


class _Ends:
    """Both ends of N rays, as 2N rows (the shallower ends, then the deeper): the knot j of
    each, the thickness h >= 0 of its part of a layer and the part's sign (+1 below the
    knot), and the speeds at the knot and at the end."""

    def __init__(self, table: RayTable, j, h, sign, c_j, c_z):
        self.tab, self.j, self.h, self.sign = table, j, h, sign
        self.c2_j, self.c2_z = c_j * c_j, c_z * c_z
        self.s = c_j + c_z
        self.hs = h * self.s
        self.dc = c_z - c_j
        self.c_j, self.c_z = c_j, c_z
        self.vertical = sign * 2.0 * h / self.s * _atanh_ratio(self.dc / self.s)    # the part's time at p = 0

    def take(self, rows) -> _Ends:
        e = object.__new__(_Ends)
        for name, v in vars(self).items():
            setattr(e, name, v if name == "tab" else v[rows])
        return e

    def _cells(self, u):
        tab = self.tab
        x = np.concatenate([u, u]) / tab.du
        i = np.minimum(x.astype(int), tab.n_nodes - 2)
        return i, x - i

    def distance(self, u):
        """X(u) (N,) of the rays at angle u (N,) and dX/du."""
        tab, j = self.tab, self.j
        i, t = self._cells(u)
        t2 = t * t
        F0, F1, D0, D1 = tab.F[i, j], tab.F[i + 1, j], tab.dF[i, j], tab.dF[i + 1, j]
        F = ((1 + 2 * t) * (1 - t) ** 2 * F0 + t * (1 - t) ** 2 * tab.du * D0 + t2 * (3 - 2 * t) * F1
             + t2 * (t - 1) * tab.du * D1)
        dF = 6 * (t2 - t) / tab.du * (F0 - F1) + (3 * t2 - 4 * t + 1) * D0 + (3 * t2 - 2 * t) * D1
        uu = np.concatenate([u, u])
        p = np.sin(uu) / tab.c_max
        pp = p * p
        qj = np.sqrt(np.maximum(1.0 - pp * self.c2_j, 1e-300))
        qz = np.sqrt(np.maximum(1.0 - pp * self.c2_z, 1e-300))
        Q = qj + qz
        w = self.hs / Q
        part_dx = (w + pp * w * (self.c2_j / qj + self.c2_z / qz) / Q) * (np.cos(uu) / tab.c_max)
        F = F + self.sign * p * w
        dF = dF + self.sign * part_dx
        m = len(u)
        return F[m:] - F[:m], dF[m:] - dF[:m]

    def time(self, u):
        """T(u) (N,) of the rays at angle u (N,)."""
        tab, j = self.tab, self.j
        i, t = self._cells(u)
        t2 = t * t
        G = ((1 + 2 * t) * (1 - t) ** 2 * tab.G[i, j] + t * (1 - t) ** 2 * tab.du * tab.dG[i, j]
             + t2 * (3 - 2 * t) * tab.G[i + 1, j] + t2 * (t - 1) * tab.du * tab.dG[i + 1, j])
        G = G + self.vertical
        if u.any():
            p = np.sin(np.concatenate([u, u])) / tab.c_max
            pp = p * p
            Q = np.sqrt(np.maximum(1.0 - pp * self.c2_j, 1e-300)) + np.sqrt(np.maximum(1.0 - pp * self.c2_z, 1e-300))
            k = pp * self.hs / Q / (2.0 + Q)
            G = G + self.sign * 2.0 * k * _atanh_ratio(pp * self.dc * self.s / (Q * (2.0 + Q)))
        m = len(u)
        return G[m:] - G[:m]


def straight_time(A_n, B_n, speed_or_slowness, slowness: bool = False) -> np.ndarray:
    """``|B - A|`` / c (or ``|B - A|`` * slowness)."""
    D = np.linalg.norm(np.asarray(B_n, dtype=float) - np.asarray(A_n, dtype=float), axis=-1)
    return D * speed_or_slowness if slowness else D / speed_or_slowness


@dataclass
class OneWay:
    """One-way travel times of N transducer (A) -> transponder (B) pairs.

    time_s (N,); grad_a_n, grad_b_n (N, 3): d time / d A and d time / d B in n (ENU, per m);
    ok (N,): False where the model has no valid path (ray tracing: no direct eigenray; the
    time is then the harmonic-mean straight-line time, so fits stay continuous);
    ray_parameter_s_per_m (N,) (ray tracing only, else NaN); straight_m (N,): ``|B - A|``.
    """

    time_s: np.ndarray
    grad_a_n: np.ndarray
    grad_b_n: np.ndarray
    ok: np.ndarray
    ray_parameter_s_per_m: np.ndarray
    straight_m: np.ndarray


def _geometry(A_n, B_n, surface_height):
    A = np.atleast_2d(np.asarray(A_n, dtype=float))
    B = np.atleast_2d(np.asarray(B_n, dtype=float))
    A, B = np.broadcast_arrays(A, B)
    d = B - A
    return A, B, d, surface_height - A[:, 2], surface_height - B[:, 2]


class ConstantSpeed:
    """Straight rays at one speed (m/s)."""

    name = "constant"

    def __init__(self, speed_mps: float):
        if not speed_mps > 0:
            raise ValueError(f"sound speed must be positive, got {speed_mps}")
        self.speed_mps = float(speed_mps)

    def one_way(self, A_n: ArrayLike, B_n: ArrayLike, surface_height: float = 0.0) -> OneWay:
        """One-way travel times from the transducers ``A_n`` to the transponders ``B_n``
        ((N, 3) or (3,), E, N, U in n, m), the sea surface at height ``surface_height`` (m,
        U of n; default 0)."""
        A, B, d, _, _ = _geometry(A_n, B_n, surface_height)
        D = np.linalg.norm(d, axis=1)
        u = d / np.maximum(D, 1e-300)[:, None]
        g = u / self.speed_mps
        n = len(D)
        return OneWay(D / self.speed_mps, -g, g, np.ones(n, bool), np.full(n, np.nan), D)


class HarmonicMean:
    """Straight rays at the harmonic mean speed of the water between the two depths."""

    name = "harmonic"

    def __init__(self, profile: SoundSpeedProfile):
        self.profile = profile
        self.layers = layers_of(profile)

    def one_way(self, A_n: ArrayLike, B_n: ArrayLike, surface_height: float = 0.0) -> OneWay:
        """One-way travel times from the transducers ``A_n`` to the transponders ``B_n``
        ((N, 3) or (3,), E, N, U in n, m), the sea surface at height ``surface_height`` (m,
        U of n; default 0)."""
        A, B, d, za, zb = _geometry(A_n, B_n, surface_height)
        D = np.linalg.norm(d, axis=1)
        u = d / np.maximum(D, 1e-300)[:, None]
        m, dm_dza, dm_dzb = mean_slowness_gradient(self.layers, za, zb)
        up = np.array([0.0, 0.0, 1.0])
        gb = m[:, None] * u - (D * dm_dzb)[:, None] * up     # dz/dU = -1
        ga = -m[:, None] * u - (D * dm_dza)[:, None] * up
        n = len(D)
        return OneWay(D * m, ga, gb, np.ones(n, bool), np.full(n, np.nan), D)


class RayTrace:
    """The eigenray through the layered profile (module docstring)."""

    name = "raytrace"

    def __init__(self, profile: SoundSpeedProfile, tol_m: float = 1e-9, max_iter: int = 60, table: bool = True):
        self.profile = profile
        self.layers = layers_of(profile)
        self.tol_m = float(tol_m)
        self.max_iter = int(max_iter)
        self.table = bool(table)
        self._table: RayTable | None = None
        self._straight = HarmonicMean(profile)

    @property
    def ray_table(self) -> RayTable | None:
        """The profile's :class:`RayTable` (built on first use), None when tracing exactly."""
        if self.table and self._table is None:
            self._table = RayTable(self.layers)
        return self._table if self.table else None

    def eigenray(self, z_a: ArrayLike, z_b: ArrayLike, X: ArrayLike) -> tuple:
        """(p, T, ok, iterations) of :func:`eigenray`: by the table, or exactly (``table=False``)."""
        table = self.ray_table
        if table is not None:
            return table.eigenray(z_a, z_b, X, tol_m=self.tol_m, max_iter=self.max_iter)
        return eigenray(self.layers, z_a, z_b, X, tol_m=self.tol_m, max_iter=self.max_iter)

    def one_way(self, A_n: ArrayLike, B_n: ArrayLike, surface_height: float = 0.0) -> OneWay:
        """One-way travel times from the transducers ``A_n`` to the transponders ``B_n``
        ((N, 3) or (3,), E, N, U in n, m), the sea surface at height ``surface_height`` (m,
        U of n; default 0)."""
        A, B, d, za, zb = _geometry(A_n, B_n, surface_height)
        D = np.linalg.norm(d, axis=1)
        Xh = np.hypot(d[:, 0], d[:, 1])
        p, T, ok, _ = self.eigenray(za, zb, Xh)
        ca, cb = _speed(self.layers, za), _speed(self.layers, zb)
        eta_a = np.sqrt(np.maximum(1.0 - (p * ca) ** 2, 0.0)) / ca
        eta_b = np.sqrt(np.maximum(1.0 - (p * cb) ** 2, 0.0)) / cb
        sgn = np.sign(zb - za)                     # +1: B deeper than A
        uh = np.zeros_like(d)
        uh[:, :2] = d[:, :2] / np.maximum(Xh, 1e-300)[:, None]
        up = np.array([0.0, 0.0, 1.0])
        gb = p[:, None] * uh - (sgn * eta_b)[:, None] * up          # d tau / d z_b = sgn eta_b, dz/dU = -1
        ga = -p[:, None] * uh + (sgn * eta_a)[:, None] * up
        if not ok.all():
            hm = self._straight.one_way(A, B, surface_height)   # continuous stand-in where no eigenray
            bad = ~ok
            T = np.where(bad, hm.time_s, T)
            ga = np.where(bad[:, None], hm.grad_a_n, ga)
            gb = np.where(bad[:, None], hm.grad_b_n, gb)
        return OneWay(T, ga, gb, ok, p, D)


def make_model(name: str, profile: SoundSpeedProfile | None = None, speed_mps: float | None = None,
               ray_table: bool = True) -> ConstantSpeed | HarmonicMean | RayTrace:
    """A model by name: 'constant' (``speed_mps``, or the harmonic mean speed of the whole
    profile), 'harmonic' or 'raytrace' (need ``profile``; ``ray_table``: eigenrays by the
    profile's :class:`RayTable`, else traced exactly every time)."""
    if name not in MODELS:
        raise ValueError(f"sound-speed model must be one of {MODELS}, got {name!r}")
    if name == "constant":
        if speed_mps is None:
            if profile is None:
                raise ValueError("the constant model needs a sound speed or a profile")
            z = profile.depth_m
            speed_mps = (float(1.0 / mean_slowness(profile, z[0], z[-1])[0]) if len(z) > 1
                         else float(profile.speed_mps[0]))
        return ConstantSpeed(speed_mps)
    if profile is None:
        raise ValueError(f"the {name} model needs a sound-velocity profile")
    return HarmonicMean(profile) if name == "harmonic" else RayTrace(profile, table=ray_table)
