"""The USBL fix through a layered water column: ray bending, the sound speed at the array
face and the system's range speed (docs/sound-speed.md).

A USBL without ray-bending compensation measures the direction from which the ray arrives
at its array, not the straight line to the transponder, and forms its range from one sound
speed. Given a sound-velocity profile and each fix's transceiver position, this module
predicts the fix as such a system forms it (:func:`predict_fixes`, with analytic
derivatives for least squares) and turns a measured fix back into its straight-line
equivalent, the geometric vector T - p_tr resolved in t, with a current misalignment
(:func:`straight_line_fixes`, what the line-method estimator takes). One ray model serves the
package: the eigenray of :mod:`usblcal.correct.soundspeed`.

Depths are positive down from the sea surface: z = surface_height - U. Per fix, with the
transceiver p_tr (n, depth z_a) and the transponder T (n, depth z_b):

1. the eigenray between them through the layered profile: ray parameter p (s/m) and
   one-way travel time tau. The profile is horizontally stratified, so the ray stays in
   the vertical plane through both points: its azimuth is the geometric one, u_h;
2. its arrival direction at the array, resolved in n and pointing at the transponder:
   the ray enters the water at the face, of true speed c_f, by Snell's law,
   sin(theta) = p c_f, e_n = (sin(theta) u_h, -s cos(theta)), s = +1 when the transponder
   is the deeper;
3. in t: v = C_bt^T C_nb^T e_n (frames.py);
4. the array turns the phase differences along its baselines (t x and y) into direction
   cosines with the speed it assumed at the face, c_s: m_x = k v_x, m_y = k v_y with
   k = c_s / c_f, and m_z = sign(v_z) sqrt(1 - m_x^2 - m_y^2) from the unit norm;
5. the range R = c_r tau, c_r the system's sound speed;
6. the fix r_t = R m.

With ``raytraced=True`` (the system compensated ray bending itself, e.g. Kongsberg HiPAP
with a profile entered) steps 1-2 give the straight line, e_n = (T - p_tr) / |T - p_tr|,
and only the face speed (step 4) and range (step 5) models apply; the range is then the
straight-line distance unless the system's speed is given (R = c_r tau).

Defaults (:class:`FixModel`): c_f the profile at the transceiver's depth; c_r the harmonic
mean speed between the two depths (not ray-traced); c_s the true face speed c_f (the
system reads the speed at its face correctly: k = 1), or with ``raytraced`` the profile at
the transceiver's depth (the speed the system's own ray tracing starts from). For a level
array steps 2 and 4 combine to m_h = c_s p u_h: what moves the fix is the speed the system
assumed at its face; the true face speed alone enters only through the array's tilt.

All functions are vectorised over fixes (no Python loop runs over fixes).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._types import Vector
from ..frames import misalignment2C_bt, misalignment_derivatives, rotate, rotate_T
from ..read.svp import SPEED_LIMITS_MPS, SoundSpeedProfile
from .course import LineGeometry
from .soundspeed import Layers, eigenray, layers_of, mean_slowness_gradient, ray_distance_time, speed_gradient
from .timed import TimedProfiles

__all__ = ["FixModel", "PredictedFixes", "StraightLineFixes", "predict_fixes", "straight_line_fixes",
           "INVERSE_REASONS", "GeometryLimits", "LineBalance", "GeometryCheck", "geometry_check",
           "line_balance_sums", "geometry_check_of", "straight_line_survey", "survey_geometry_check", "LINE_MIN_ASPECT"]

#: Why a measured fix has no straight-line equivalent (:attr:`StraightLineFixes.reason`).
INVERSE_REASONS = {
    0: "ok",
    1: "direction impossible with the face speeds (the scaled baseline cosines exceed 1)",
    2: "direction points away from the transponder's side (up where the transponder is deeper, or level)",
    3: "ray turns before reaching the measured range (beyond its turning depth in the profile)",
    4: "no eigenray along the measured direction reaches the measured range",
}

_TAU_TOL_S = 1e-13      # travel-time tolerance of the inverse's root finders (0.15 nm of range)
_MAX_ITER = 40


def _check_speed(name: str, option: str, v: float | None) -> float | None:
    if v is None:
        return None
    v = float(v)
    lo, hi = SPEED_LIMITS_MPS
    if not (lo <= v <= hi):
        raise ValueError(f"{name} ({option}) = {v:g} m/s is outside the plausible range [{lo:g}, {hi:g}] m/s "
                         "for sea water")
    return v


@dataclass(frozen=True)
class FixModel:
    """How the USBL formed its fixes (module docstring, docs/sound-speed.md).

    - profile: the sound-velocity profile (depth positive down, m/s).
    - usbl_sound_speed_mps: c_r, the speed the system formed its range with (None: the
      harmonic mean between the two depths; with ``raytraced``, the straight-line range).
    - array_sound_speed_mps: c_f, the true speed at the array face (None: the profile at the
      transceiver's depth).
    - array_assumed_speed_mps: c_s, the speed the system assumed at the face (None: the true
      face speed c_f; with ``raytraced`` the profile at the transceiver's depth).
    - raytraced: the system compensated ray bending itself (only the face and range models apply).
    - surface_height: grid height U of the sea surface; depth = surface_height - U.
    - tol_m: landing tolerance of the eigenray solver.
    - extend_profile: hold the profile's end speeds beyond its first and last samples for any
      depth (default False: a transceiver or transponder more than
      :data:`~usblcal.read.svp.MAX_EXTRAPOLATION_M` above or below the profile is refused
      with a :class:`~usblcal.read.svp.ProfileError`). ``extended_m`` records how far
      the fixes reached beyond it (``above``, ``below``, m; the largest over every use of
      this model, not given by the caller), for the result's warnings.
    """

    profile: SoundSpeedProfile
    usbl_sound_speed_mps: float | None = None
    array_sound_speed_mps: float | None = None
    array_assumed_speed_mps: float | None = None
    raytraced: bool = False
    surface_height: float = 0.0
    tol_m: float = 1e-9
    extend_profile: bool = False
    #: several casts with their times (:class:`~usblcal.correct.timed.TimedProfiles`): each
    #: fix is traced through the profile of its time bin (None: ``profile`` for every fix)
    casts: TimedProfiles | None = None
    #: how far the fixes reached beyond the profile (m; kept by :meth:`check_depths`, shared
    #: by the copies ``dataclasses.replace`` makes)
    extended_m: dict = field(default_factory=lambda: {"above": 0.0, "below": 0.0}, compare=False, repr=False)
    _bin_models: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.profile, SoundSpeedProfile):
            raise TypeError("profile must be a SoundSpeedProfile (usblcal.read.read_svp)")
        object.__setattr__(self, "usbl_sound_speed_mps",
                           _check_speed("the USBL's sound speed", "--usbl-sound-speed", self.usbl_sound_speed_mps))
        object.__setattr__(self, "array_sound_speed_mps",
                           _check_speed("the sound speed at the array face", "--array-sound-speed",
                                        self.array_sound_speed_mps))
        object.__setattr__(self, "array_assumed_speed_mps",
                           _check_speed("the face speed the USBL assumed", "--usbl-array-sound-speed",
                                        self.array_assumed_speed_mps))
        if not np.isfinite(self.surface_height):
            raise ValueError(f"surface_height must be finite, got {self.surface_height}")
        if not self.tol_m > 0:
            raise ValueError(f"tol_m must be positive, got {self.tol_m}")
        if self.casts is not None and not isinstance(self.casts, TimedProfiles):
            raise TypeError("casts must be a TimedProfiles (usblcal.correct.timed) or None")

    @classmethod
    def timed(cls, casts: TimedProfiles, **settings: Any) -> FixModel:
        """A fix model through several casts in time (``casts``); ``profile`` is the first
        cast (what a single-profile use, such as its coverage, reads); ``settings``: the
        other fields."""
        return cls(casts.profiles[0], casts=casts, **settings)

    def in_time_bins(self, time_s: ArrayLike | None, n: int) -> list[tuple[FixModel, np.ndarray]]:
        """The fix models, each with the rows (indices of n fixes) it traces: this model for
        every row without ``casts``; with them, one model per time bin of ``time_s`` (s, (n,)),
        through that bin's profile (:meth:`TimedProfiles.bin_of`)."""
        if self.casts is None:
            return [(self, np.arange(n))]
        if time_s is None:
            raise ValueError("a fix model with casts in time needs the fixes' times (time_s)")
        k = self.casts.bin_of(np.broadcast_to(np.asarray(time_s, dtype=float), (n,)))
        out = []
        for b in np.unique(k):
            b = int(b)
            if b not in self._bin_models:
                self._bin_models[b] = replace(self, profile=self.casts.bin_profile(b), casts=None)
            out.append((self._bin_models[b], np.flatnonzero(k == b)))
        return out

    @cached_property
    def layers(self) -> Layers:
        return layers_of(self.profile)

    def check_depths(self, z_a: np.ndarray, z_b: np.ndarray) -> None:
        """Refuse transceiver depths ``z_a`` and transponder depths ``z_b`` (m, positive down)
        the profile does not reach (:meth:`~usblcal.read.svp.SoundSpeedProfile.check_coverage`),
        unless ``extend_profile``; with it, record how far they reach beyond it."""
        above, below = self.profile.check_coverage(np.concatenate([np.ravel(z_a), np.ravel(z_b)]),
                                                   extend=self.extend_profile,
                                                   what="the transceiver and the transponder")
        ext = self.extended_m
        ext["above"], ext["below"] = max(ext["above"], above), max(ext["below"], below)

    def extension_note(self) -> str | None:
        """A sentence saying that, and how far, the profile was extended with its end speeds
        (``extend_profile``) beyond :data:`~usblcal.read.svp.MAX_EXTRAPOLATION_M`; None when
        it was not."""
        from ..read.svp import MAX_EXTRAPOLATION_M
        above, below = self.extended_m["above"], self.extended_m["below"]
        if max(above, below) <= MAX_EXTRAPOLATION_M:
            return None
        z = self.profile.depth_m
        parts = ([f"the last sample's speed {self.profile.speed_mps[-1]:.2f} m/s held {below:.1f} m below its "
                  f"end at {z[-1]:g} m"] if below > MAX_EXTRAPOLATION_M else []) + \
                ([f"the first sample's speed {self.profile.speed_mps[0]:.2f} m/s held {above:.1f} m above its "
                  f"start at {z[0]:g} m"] if above > MAX_EXTRAPOLATION_M else [])
        return (f"sound-velocity profile {self.profile.source} extended as asked (--svp-extend): "
                + " and ".join(parts) + "; the fixes there are modelled through water the cast did not measure")

    def describe(self) -> dict:
        """The settings as plain values (for result JSON and reports): the profile, how the
        models traced it (``n_layers``, ``thin_tol_mps``: its thinned form, None when as
        given) and whether and how far it was extended beyond its ends."""
        z = self.profile.depth_m
        used = self.profile.modelled
        return {"profile": self.profile.source, "n_samples": len(self.profile),
                "depth_range_m": [float(z[0]), float(z[-1])], "n_layers": len(used),
                "thin_tol_mps": used.meta.get("thin_tol_mps") if used is not self.profile else None,
                "extend_profile": self.extend_profile,
                "extended_m": dict(self.extended_m) if self.extend_profile else None,
                "usbl_sound_speed_mps": self.usbl_sound_speed_mps, "array_sound_speed_mps": self.array_sound_speed_mps,
                "array_assumed_speed_mps": self.array_assumed_speed_mps, "fixes_raytraced": self.raytraced,
                "surface_height": self.surface_height,
                **({} if self.casts is None else {"casts": self.casts.describe(), "time_bins": self.casts.n_bins})}

    def notes(self) -> list[str]:
        """The sentences a result warns with: the profile's extension (:meth:`extension_note`)
        and fixes outside the casts' times (:meth:`TimedProfiles.outside_note`)."""
        notes = [self.extension_note()] + ([] if self.casts is None else [self.casts.outside_note()])
        return [w for w in notes if w]


@dataclass
class _Speeds:
    """Per-fix speeds (m/s) and their depth derivatives (1/s): c_a the profile at the
    transceiver, c_b at the transponder, c_f the true face speed, c_r the system's range speed
    (None: the straight-line range), c_s the face speed the system assumed."""

    c_a: np.ndarray
    c_b: np.ndarray
    c_f: np.ndarray
    dcf_dza: np.ndarray
    c_r: np.ndarray | None
    dcr: tuple[np.ndarray, np.ndarray]
    c_s: np.ndarray
    dcs: tuple[np.ndarray, np.ndarray, np.ndarray]


def _speeds(model: FixModel, z_a: np.ndarray, z_b: np.ndarray) -> _Speeds:
    lay = model.layers
    c_a, g_a = speed_gradient(lay, z_a)
    c_b, _ = speed_gradient(lay, z_b)
    zero = np.zeros_like(z_a)
    if model.array_sound_speed_mps is not None:
        c_f, dcf = np.full_like(z_a, model.array_sound_speed_mps), zero
    else:
        c_f, dcf = c_a, g_a
    if model.usbl_sound_speed_mps is not None:
        c_r, dcr = np.full_like(z_a, model.usbl_sound_speed_mps), (zero, zero)
    elif not model.raytraced:
        m, dm_a, dm_b = mean_slowness_gradient(lay, z_a, z_b)
        c_r = 1.0 / m
        dcr = (-c_r * c_r * dm_a, -c_r * c_r * dm_b)
    else:
        c_r, dcr = None, (zero, zero)
    if model.array_assumed_speed_mps is not None:
        c_s, dcs = np.full_like(z_a, model.array_assumed_speed_mps), (zero, zero, zero)
    elif model.raytraced:
        c_s, dcs = c_a, (g_a, zero, zero)
    else:
        c_s, dcs = c_f, (dcf, zero, np.ones_like(z_a))
    return _Speeds(c_a, c_b, c_f, dcf, c_r, dcr, c_s, dcs)


def _stack(T_n, p_tr_n, C_nb):
    P = np.atleast_2d(np.asarray(p_tr_n, dtype=float))
    T = np.broadcast_to(np.asarray(T_n, dtype=float), P.shape)
    C = np.broadcast_to(np.asarray(C_nb, dtype=float), P.shape + (3,))
    return T, P, C


def _merged(cls, n: int, parts: list):
    """One ``cls`` (PredictedFixes, StraightLineFixes) of n fixes from its parts, each (the
    rows' indices, that result for them): every per-fix array put back in the rows' order."""
    out: dict[str, np.ndarray | None] = {}
    for f in fields(cls):
        vals = [getattr(res, f.name) for _, res in parts]
        if vals[0] is None:
            out[f.name] = None
            continue
        full = np.empty((n,) + np.shape(vals[0])[1:], dtype=np.asarray(vals[0]).dtype)
        for (idx, _), v in zip(parts, vals):
            full[idx] = v
        out[f.name] = full
    return cls(**out)


@dataclass
class PredictedFixes:
    """Predicted fixes and, when asked, their derivatives (frames as named).

    - r_t (N, 3): the fix as the USBL forms it, in t (NaN where ``ok`` is False).
    - ok (N,): False where no direct eigenray reaches the transceiver (a shadow zone, or both at
      one depth), or the face speeds make the direction impossible.
    - ray_parameter_s_per_m, travel_time_s (N,): the eigenray's (NaN with ``raytraced`` and no
      system speed: no ray is traced).
    - d_transponder (N, 3, 3): d r_t / d T_n (row: r_t component, column: E, N, U).
    - d_transceiver (N, 3, 3): d r_t / d p_tr_n.
    - d_misalignment (N, 3, 3): d r_t / d (alpha, beta, gamma), per radian.
    - d_array_speed (N, 3): d r_t / d c_f, per m/s (at fixed positions).
    - d_attitude (N, 3, 3): d r_t / d w, per radian, for a small rotation w of the body frame
      about its own axes, C_nb -> C_nb (I + [w]x), at a fixed transceiver position (what a
      change of heading, pitch or roll does besides moving the transceiver).
    """

    r_t: np.ndarray
    ok: np.ndarray
    ray_parameter_s_per_m: np.ndarray
    travel_time_s: np.ndarray
    d_transponder: np.ndarray | None = None
    d_transceiver: np.ndarray | None = None
    d_misalignment: np.ndarray | None = None
    d_array_speed: np.ndarray | None = None
    d_attitude: np.ndarray | None = None


# Derivatives are carried as gradients over the 13 base variables
# (T_E, T_N, T_U, p_E, p_N, p_U, alpha, beta, gamma, c_f, w_x, w_y, w_z).
_NB = 13


def _skew(a: np.ndarray) -> np.ndarray:
    """[a]x (N, 3, 3) of vectors a (N, 3): [a]x b = a x b."""
    S = np.zeros(a.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -a[..., 2], a[..., 1], -a[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = a[..., 2], -a[..., 1], a[..., 0]
    return S


def _unit(k: int, n: int) -> np.ndarray:
    g = np.zeros((n, _NB))
    g[:, k] = 1.0
    return g


def _eigenray_gradients(model, sp, z_a, z_b, p, sgn, G_X, G_za, G_zb):
    """Gradients of the eigenray's p and tau: dX/dp from the closed forms; at fixed p,
    dX/dz_b = s p c_b / q_b, dX/dz_a = -s p c_a / q_a; dtau = p dX + s (q_b/c_b dz_b - q_a/c_a dz_a)."""
    _, _, Xp = ray_distance_time(model.layers, z_a, z_b, p, derivative=True)
    q_a = np.sqrt(np.maximum(1.0 - (p * sp.c_a) ** 2, 0.0))
    q_b = np.sqrt(np.maximum(1.0 - (p * sp.c_b) ** 2, 0.0))
    Xp = np.where(Xp > 0, Xp, np.inf)
    p_za = sgn * p * sp.c_a / np.maximum(q_a, 1e-300) / Xp
    p_zb = -sgn * p * sp.c_b / np.maximum(q_b, 1e-300) / Xp
    G_p = G_X / Xp[:, None] + p_za[:, None] * G_za + p_zb[:, None] * G_zb
    G_tau = p[:, None] * G_X - (sgn * q_a / sp.c_a)[:, None] * G_za + (sgn * q_b / sp.c_b)[:, None] * G_zb
    return G_p, G_tau


def predict_fixes(model: FixModel, transponder_n: ArrayLike, p_tr_n: ArrayLike, C_nb: ArrayLike,
                  misalignment_deg: Vector = (0.0, 0.0, 0.0), derivatives: bool = False,
                  time_s: ArrayLike | None = None) -> PredictedFixes:
    """The fixes (t frame) a USBL forms through the water column of ``model``.

    transponder_n: T in n (3,) or (N, 3); p_tr_n: the transceiver (acoustic centre) in n,
    (N, 3) (the antenna plus C_nb l_b); C_nb (N, 3, 3) or (3, 3): body -> n;
    misalignment_deg: (alpha, beta, gamma) of C_bt = Rz(alpha) Rx(beta) Ry(gamma),
    transceiver -> body (conventions.md). With ``derivatives`` the analytic derivatives of
    :class:`PredictedFixes` are filled in. ``time_s`` (N,): the fixes' times (s), needed
    when the model has casts in time (:meth:`FixModel.in_time_bins`).
    """
    T, P, Cn = _stack(transponder_n, p_tr_n, C_nb)
    if model.casts is not None and len(P):
        return _merged(PredictedFixes, len(P), [
            (idx, predict_fixes(m, T[idx], P[idx], Cn[idx], misalignment_deg, derivatives))
            for m, idx in model.in_time_bins(time_s, len(P))])
    n = len(P)
    C_bt = misalignment2C_bt(*misalignment_deg)
    M = Cn @ C_bt                                          # t -> n
    d = T - P
    z_a = model.surface_height - P[:, 2]
    z_b = model.surface_height - T[:, 2]
    model.check_depths(z_a, z_b)
    sgn = np.where(z_b >= z_a, 1.0, -1.0)
    sp = _speeds(model, z_a, z_b)
    ok = np.ones(n, dtype=bool)
    G_za, G_zb = -_unit(5, n), -_unit(2, n)
    Xh = np.hypot(d[:, 0], d[:, 1])
    Xs = np.maximum(Xh, 1e-300)
    u_h = d[:, :2] / Xs[:, None]
    G_X = np.zeros((n, _NB))
    G_X[:, 0:2], G_X[:, 3:5] = u_h, -u_h
    need_ray = not model.raytraced or sp.c_r is not None
    p = tau = np.full(n, np.nan)
    if need_ray:
        p, tau, ok_ray, _ = eigenray(model.layers, z_a, z_b, Xh, tol_m=model.tol_m)
        ok &= ok_ray & (z_b != z_a)
    if not model.raytraced:
        sin_f = p * sp.c_f
        ok &= sin_f < 1.0
        q_f = np.sqrt(np.maximum(1.0 - sin_f * sin_f, 0.0))
        e = np.column_stack([sin_f[:, None] * u_h, -sgn * q_f])
        R = sp.c_r * tau
    else:
        D = np.linalg.norm(d, axis=1)
        e = d / np.maximum(D, 1e-300)[:, None]
        R = D if sp.c_r is None else sp.c_r * tau
    v = rotate_T(M, e)
    k = sp.c_s / sp.c_f
    h2 = v[:, 0] ** 2 + v[:, 1] ** 2
    w2 = 1.0 - k * k * h2
    ok &= w2 > 0
    w = np.sqrt(np.maximum(w2, 0.0))
    sig = np.where(v[:, 2] < 0, -1.0, 1.0)
    m = np.column_stack([k * v[:, 0], k * v[:, 1], sig * w])
    r = R[:, None] * m
    r[~ok] = np.nan
    out = PredictedFixes(r_t=r, ok=ok, ray_parameter_s_per_m=p, travel_time_s=tau)
    if not derivatives:
        return out
    # --- derivatives, as gradients over the 10 base variables ---
    G_cf = sp.dcf_dza[:, None] * G_za + _unit(9, n)
    if need_ray:
        G_p, G_tau = _eigenray_gradients(model, sp, z_a, z_b, p, sgn, G_X, G_za, G_zb)
    G_cr = sp.dcr[0][:, None] * G_za + sp.dcr[1][:, None] * G_zb
    G_e = np.zeros((n, 3, _NB))
    if not model.raytraced:
        assert sp.c_r is not None  # a straight-ray model always has a range speed (_speeds)
        J = (np.eye(2)[None] - u_h[:, :, None] * u_h[:, None, :]) / Xs[:, None, None]
        G_uh = np.zeros((n, 2, _NB))
        G_uh[:, :, 0:2], G_uh[:, :, 3:5] = J, -J
        G_sin = sp.c_f[:, None] * G_p + p[:, None] * G_cf
        G_e[:, :2] = u_h[:, :, None] * G_sin[:, None, :] + sin_f[:, None, None] * G_uh
        G_e[:, 2] = (sgn * sin_f / np.maximum(q_f, 1e-300))[:, None] * G_sin
        G_R = tau[:, None] * G_cr + sp.c_r[:, None] * G_tau
    else:
        G_d = np.zeros((n, 3, _NB))
        G_d[:, :, 0:3], G_d[:, :, 3:6] = np.eye(3), -np.eye(3)
        Pe = (np.eye(3)[None] - e[:, :, None] * e[:, None, :]) / np.maximum(D, 1e-300)[:, None, None]
        G_e = Pe @ G_d
        G_R = np.einsum("ni,nij->nj", e, G_d) if sp.c_r is None else sp.c_r[:, None] * G_tau
    G_v = np.einsum("nji,njk->nik", M, G_e)
    dC = misalignment_derivatives(*misalignment_deg)               # (3, 3, 3) per radian
    e_b = rotate_T(Cn, e)                                          # C_nb^T e
    G_v[:, :, 6:9] += np.einsum("kji,nj->nik", dC, e_b)            # dC_k^T C_nb^T e
    # body rotation: v -> C_bt^T (I - [w]x) C_nb^T e = v + C_bt^T [e_b]x w
    G_v[:, :, 10:13] += np.einsum("ji,njk->nik", C_bt, _skew(e_b))
    G_cs = sp.dcs[0][:, None] * G_za + sp.dcs[1][:, None] * G_zb + sp.dcs[2][:, None] * _unit(9, n)
    G_k = (G_cs - k[:, None] * G_cf) / sp.c_f[:, None]
    G_m = np.empty((n, 3, _NB))
    G_m[:, 0] = v[:, 0, None] * G_k + k[:, None] * G_v[:, 0]
    G_m[:, 1] = v[:, 1, None] * G_k + k[:, None] * G_v[:, 1]
    ws = np.maximum(w, 1e-300)
    G_w = (-(k * h2 / ws)[:, None] * G_k
           - (k * k / ws)[:, None] * (v[:, 0, None] * G_v[:, 0] + v[:, 1, None] * G_v[:, 1]))
    G_m[:, 2] = sig[:, None] * G_w
    G_r = m[:, :, None] * G_R[:, None, :] + R[:, None, None] * G_m
    G_r[~ok] = np.nan
    out.d_transponder, out.d_transceiver = G_r[:, :, 0:3], G_r[:, :, 3:6]
    out.d_misalignment, out.d_array_speed = G_r[:, :, 6:9], G_r[:, :, 9]
    out.d_attitude = G_r[:, :, 10:13]
    return out


@dataclass
class StraightLineFixes:
    """Measured fixes turned into their straight-line equivalents.

    - r_t (N, 3): the geometric vector T - p_tr the fix stands for, resolved in t with the
      misalignment given (NaN where ``ok`` is False);
    - ok (N,); reason (N,) int: a key of :data:`INVERSE_REASONS` (0 where ok).
    """

    r_t: np.ndarray
    ok: np.ndarray
    reason: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    def rejected(self) -> dict[str, int]:
        """Counts of fixes without a straight-line equivalent, by reason."""
        keys, counts = np.unique(self.reason[self.reason > 0], return_counts=True)
        return {INVERSE_REASONS[int(k)]: int(c) for k, c in zip(keys, counts)}


def _max_speed_between(lay: Layers, c1, c2, z1, z2) -> np.ndarray:
    """The largest speed of the layers ``lay`` over [min(z1, z2), max(z1, z2)] given the end
    speeds c1, c2 (N,): the largest sample speed strictly inside, by a sparse table of range
    maxima over the samples (no (N, samples) array)."""
    lo, hi = np.minimum(z1, z2), np.maximum(z1, z2)
    z, c = lay.top[1:], lay.c_top[1:]                      # the sample depths and speeds
    i = np.searchsorted(z, lo, side="right")               # first sample deeper than lo
    j = np.searchsorted(z, hi, side="left")                # one past the last sample shallower than hi
    out = np.maximum(c1, c2)
    has = j > i
    if not has.any():
        return out
    levels = [c]
    while 2 ** len(levels) <= len(c):
        prev, w = levels[-1], 2 ** (len(levels) - 1)
        levels.append(np.maximum(prev[:-w], prev[w:]))
    ii, jj = i[has], j[has]
    k = np.floor(np.log2(jj - ii)).astype(int)
    inner = np.empty(len(ii))
    for lev in np.unique(k):
        sel = k == lev
        tab = levels[lev]
        inner[sel] = np.maximum(tab[ii[sel]], tab[jj[sel] - 2 ** lev])
    out[has] = np.maximum(out[has], inner)
    return out


def _depth_for_time(model: FixModel, z_a, p, tau, h0, sgn):
    """The depth offset h >= 0 at which the ray of parameter p from z_a (going the way of
    sgn) has travel time tau: Newton on tau(h), dtau/dh = 1 / (c q). Returns (h, ok, turned)."""
    lay = model.layers
    h = np.array(h0, dtype=float)
    active = np.flatnonzero(np.isfinite(tau))
    turned = np.zeros(len(h), dtype=bool)
    for _ in range(_MAX_ITER):
        if not active.size:
            break
        z = z_a[active] + sgn[active] * h[active]
        _, t = ray_distance_time(lay, z_a[active], z, p[active])
        c, _ = speed_gradient(lay, z)
        q2 = 1.0 - (p[active] * c) ** 2
        bad = q2 <= 0
        turned[active[bad]] = True
        f = t - tau[active]
        step = f * c * np.sqrt(np.maximum(q2, 0.0))
        h[active] = np.maximum(h[active] - step, 0.0)
        done = (np.abs(f) <= _TAU_TOL_S) | bad
        active = active[~done]
    ok = ~turned & np.isfinite(tau)
    ok[active] = False       # did not converge
    c_a, _ = speed_gradient(lay, z_a)
    z_e = z_a + sgn * h
    c_e, _ = speed_gradient(lay, z_e)
    ok &= p * _max_speed_between(lay, c_a, c_e, z_a, z_e) < 1.0
    return h, ok


def _distance_for_time(model: FixModel, z_a, e, tau, D0):
    """The distance D along the straight direction e (n) from depth z_a at which the eigenray's
    travel time is tau: fixed point D <- D tau / tau(D) (tau / D varies slowly with D)."""
    D = np.array(D0, dtype=float)
    ok = np.zeros(len(D), dtype=bool)
    active = np.flatnonzero(np.isfinite(tau) & (D > 0))
    eh = np.hypot(e[:, 0], e[:, 1])
    for _ in range(_MAX_ITER):
        if not active.size:
            break
        _, t, okr, _ = eigenray(model.layers, z_a[active], z_a[active] - D[active] * e[active, 2],
                                D[active] * eh[active],
                                tol_m=model.tol_m)
        f = t - tau[active]
        D[active] = D[active] * tau[active] / t
        done = (np.abs(f) <= _TAU_TOL_S) | ~okr
        ok[active[done & okr]] = True
        active = active[~done]
    return D, ok


def straight_line_fixes(model: FixModel, r_t: ArrayLike, transponder_n: ArrayLike, p_tr_n: ArrayLike, C_nb: ArrayLike,
                        C_bt: ArrayLike, time_s: ArrayLike | None = None) -> StraightLineFixes:
    """Turn measured fixes (t) into the straight-line vectors T - p_tr they stand for,
    resolved in t with the misalignment ``C_bt`` (3, 3), transceiver -> body.

    The inverse of :func:`predict_fixes`: the face scaling is undone, the direction is
    turned into n with C_nb C_bt, giving the ray parameter p = sin(theta) / c_f and the
    azimuth; the travel time tau = ``|r_t|`` / c_r; the depth at which the ray of parameter p
    has travelled tau (Newton) and the ray's horizontal distance there give the end point.
    With ``raytraced`` the direction is straight and only the range is re-formed.
    The known transponder (n) sets only the system's default speeds (the harmonic mean
    between the depths) and which way is down; the end point comes from the fix itself.
    ``time_s`` (N,): the fixes' times (s), needed when the model has casts in time.
    """
    T, P, Cn = _stack(transponder_n, p_tr_n, C_nb)
    r = np.asarray(r_t, dtype=float)
    if model.casts is not None and len(P):
        r = np.broadcast_to(r, P.shape)
        return _merged(StraightLineFixes, len(P), [
            (idx, straight_line_fixes(m, r[idx], T[idx], P[idx], Cn[idx], C_bt))
            for m, idx in model.in_time_bins(time_s, len(P))])
    n = len(P)
    M = Cn @ np.asarray(C_bt, dtype=float)
    z_a = model.surface_height - P[:, 2]
    z_b = model.surface_height - T[:, 2]
    model.check_depths(z_a, z_b)
    sgn = np.where(z_b >= z_a, 1.0, -1.0)
    sp = _speeds(model, z_a, z_b)
    R = np.linalg.norm(r, axis=1)
    mvec = r / np.maximum(R, 1e-300)[:, None]
    k = sp.c_s / sp.c_f
    vh = mvec[:, :2] / k[:, None]
    h2 = (vh * vh).sum(axis=1)
    reason = np.zeros(n, dtype=int)
    reason[~(h2 < 1.0)] = 1
    v = np.column_stack([vh, np.where(mvec[:, 2] < 0, -1.0, 1.0) * np.sqrt(np.maximum(1.0 - h2, 0.0))])
    e = rotate(M, v)                                        # n, unit, toward the transponder
    reason[(reason == 0) & ~(e[:, 2] * sgn < 0)] = 2
    out = np.full((n, 3), np.nan)
    if model.raytraced:
        if sp.c_r is None:
            d_n = R[:, None] * e
            good = reason == 0
        else:
            D, good = _distance_for_time(model, z_a, e, np.where(reason == 0, R / sp.c_r, np.nan), R)
            reason[(reason == 0) & ~good] = 4
            d_n = D[:, None] * e
    else:
        sin_f = np.hypot(e[:, 0], e[:, 1])
        u_h = e[:, :2] / np.maximum(sin_f, 1e-300)[:, None]
        p = sin_f / sp.c_f
        tau = np.where(reason == 0, R / sp.c_r, np.nan)
        h, good = _depth_for_time(model, z_a, p, tau, np.abs(z_b - z_a), sgn)
        reason[(reason == 0) & ~good] = 3
        z_e = z_a + sgn * h
        X, _ = ray_distance_time(model.layers, z_a, z_e, p)
        d_n = np.column_stack([X[:, None] * u_h, -sgn * h])
    good = reason == 0
    out[good] = rotate_T(M[good], d_n[good])
    return StraightLineFixes(r_t=out, ok=good, reason=reason)


# ---------------------------------------------------------------------------------------------
# Geometry checks: when can ray bending bias a calibration?
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GeometryLimits:
    """When a survey's geometry lets ray bending bias a fit made without a profile.

    max_imbalance: a line is unbalanced when the fraction of its fixes past the closest
        approach differs from one half by more than this (0.1: outside 40-60 %).
    max_offset_fraction: horizontal offsets beyond this fraction of the water depth below the
        transceiver are refracted enough to matter (0.5: Sonardyne's guidance, docs/field-reference.md).
    max_side_fraction: the mean signed across-track offset of the transponder over all fixes,
        as a fraction of depth, beyond which port and starboard do not balance.
    """

    max_imbalance: float = 0.1
    max_offset_fraction: float = 0.5
    max_side_fraction: float = 0.05


@dataclass
class LineBalance:
    """One line's geometry about its closest approach to the transponder (lengths in m).

    past_fraction: fraction of the fixes past the closest approach (in the direction of
    travel); past_m, before_m: how far the line runs past and before it; port_fraction:
    fraction of the fixes with the transponder to port; max_offset_m: the largest horizontal
    distance transceiver-transponder; depth_m: the transponder's depth below the mean
    transceiver.
    """

    line: str
    n_fixes: int
    past_fraction: float
    past_m: float
    before_m: float
    port_fraction: float
    max_offset_m: float
    depth_m: float
    #: a straight leg (its balance and side are judged); False: a circle, station or turn,
    #: of which only the offsets count
    straight: bool = True

    @property
    def max_offset_fraction(self) -> float:
        return self.max_offset_m / self.depth_m if self.depth_m > 0 else float("inf")

    def to_dict(self) -> dict:
        return {"line": self.line, "n_fixes": self.n_fixes, "past_fraction": self.past_fraction, "past_m": self.past_m,
                "before_m": self.before_m, "port_fraction": self.port_fraction, "max_offset_m": self.max_offset_m,
                "depth_m": self.depth_m, "max_offset_fraction": self.max_offset_fraction, "straight": self.straight}


@dataclass
class GeometryCheck:
    """Per-line balance and offsets (:class:`LineBalance`) and the survey's port/starboard
    balance: ``side_fraction``, the mean across-track offset of the transponder over all fixes
    (positive: to starboard) over the mean depth."""

    lines: list[LineBalance]
    side_fraction: float
    limits: GeometryLimits = field(default_factory=GeometryLimits)

    def unbalanced(self) -> list[LineBalance]:
        """The straight lines whose fixes are not balanced about the closest approach (more
        than ``limits.max_imbalance`` off a half past it)."""
        return [ln for ln in self.lines if ln.straight and abs(ln.past_fraction - 0.5) > self.limits.max_imbalance]

    def far(self) -> list[LineBalance]:
        """The lines that pass farther off the transponder than ``limits.max_offset_fraction``
        of its depth."""
        return [ln for ln in self.lines if ln.max_offset_fraction > self.limits.max_offset_fraction]

    def one_sided(self) -> bool:
        """Whether the fixes lie on one side of the transponder (``side_fraction`` beyond
        ``limits.max_side_fraction``)."""
        return abs(self.side_fraction) > self.limits.max_side_fraction

    def warnings(self, profile_given: bool) -> list[str]:
        """What to tell the crew when the geometry meets a fit without a profile (none with one)."""
        if profile_given:
            return []
        out = []
        unb = self.unbalanced()
        if unb:
            each = ", ".join(f"{ln.line} {100 * ln.past_fraction:.0f} % of fixes past it ({ln.before_m:.0f} m before, "
                             f"{ln.past_m:.0f} m past)" for ln in unb[:3]) \
                + (f" and {len(unb) - 3} more" if len(unb) > 3 else "")
            out.append(f"{len(unb)} line(s) do not run as far before the transponder as past it: {each}. No "
                       f"sound-velocity profile was given: ray bending tilts an unbalanced line's fixes and biases "
                       f"pitch (and heading) by far more than the fit's own spread shows. Give the profile (--svp "
                       f"SVP.csv), or run each line equally far either side of the transponder")
        far = self.far()
        if far:
            worst = max(far, key=lambda ln: ln.max_offset_fraction)
            half = self.limits.max_offset_fraction
            out.append(f"{len(far)} line(s) ({', '.join(ln.line for ln in far)}) reach horizontal offsets beyond "
                       f"{half:g} x the water depth (up to {worst.max_offset_m:.0f} m, "
                       f"{worst.max_offset_fraction:.2f} x "
                       f"the {worst.depth_m:.0f} m below the transceiver). No sound-velocity profile was given: there "
                       f"the fixes are bent by refraction (shallower and farther than the straight line); balanced "
                       f"lines cancel most of it in pitch, not all of it in roll and heading. Give the profile "
                       f"(--svp SVP.csv), or keep within {half * worst.depth_m:.0f} m of the transponder")
        if self.one_sided():
            side = "starboard" if self.side_fraction > 0 else "port"
            out.append(f"the transponder lies to {side} of the lines on average ({100 * abs(self.side_fraction):.1f} % "
                       f"of the depth): ray bending's effect on roll and heading does not cancel between lines. Give "
                       f"the profile (--svp SVP.csv), or run lines with the transponder on either side")
        return out

    def table(self) -> str:
        """A plain-text table, one row per line."""
        head = (f"{'line':<10} {'fixes':>6} {'past %':>7} {'before m':>9} {'past m':>8} {'port %':>7} "
                f"{'max off m':>10} {'x depth':>8}")
        rows = [head, "-" * len(head)]
        for ln in self.lines:
            flag = ("" if ln.straight else " (not a line)") + \
                   (" unbalanced" if ln.straight and abs(ln.past_fraction - 0.5) > self.limits.max_imbalance
                    else "") + \
                   (" far" if ln.max_offset_fraction > self.limits.max_offset_fraction else "")
            rows.append(f"{ln.line:<10} {ln.n_fixes:>6} {100 * ln.past_fraction:>7.0f} {ln.before_m:>9.0f} "
                        f"{ln.past_m:>8.0f} {100 * ln.port_fraction:>7.0f} {ln.max_offset_m:>10.0f} "
                        f"{ln.max_offset_fraction:>8.2f}{flag}")
        side = "starboard" if self.side_fraction > 0 else "port"
        rows.append(f"transponder to {side} of the lines on average by {100 * abs(self.side_fraction):.1f} % "
                    "of the depth")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        """The check as plain JSON-able values (lines, side fraction, limits, warnings)."""
        return {"lines": [ln.to_dict() for ln in self.lines], "side_fraction": self.side_fraction,
                "limits": {"max_imbalance": self.limits.max_imbalance,
                           "max_offset_fraction": self.limits.max_offset_fraction,
                           "max_side_fraction": self.limits.max_side_fraction},
                "unbalanced": [ln.line for ln in self.unbalanced()], "far": [ln.line for ln in self.far()],
                "one_sided": self.one_sided()}


def geometry_check(lines: Mapping[str, LineGeometry], transponder_n: Vector, limits: GeometryLimits | None = None,
                   straight: set | None = None) -> GeometryCheck:
    """The refraction geometry of lines: ``lines`` maps labels to
    :class:`~usblcal.correct.course.LineGeometry` (the line-method estimator's ``geometry_``);
    transponder_n (3,) in n. Along-track positions are measured from the closest approach on
    each line's fitted course; across-track ones along its starboard axis. ``straight``: the
    labels of the legs that are lines (None: all); the others count for their offsets only."""
    T = np.asarray(transponder_n, dtype=float).reshape(3)
    return geometry_check_of({label: line_balance_sums(g, T) for label, g in lines.items()}, lines, limits, straight)


def line_balance_sums(g: LineGeometry, transponder_n: np.ndarray) -> tuple[int, float, float, int, float, float]:
    """The sums :func:`geometry_check` takes of one line's fixes (as
    :attr:`usblcal.correct.course.LinePass.balance`, which the compiled loops give): fixes past
    the closest approach, the largest and smallest distance past it (m, along the course), fixes
    with the transponder to port, the sum of the transponder's offsets to starboard (m) and the
    largest horizontal distance transceiver-transponder (m); transponder_n (3,) in n."""
    dh = g.p_tr_n[:, :2] - transponder_n[:2]
    s = dh @ g.y_c_n[:2]                       # along the course from the closest approach
    across = -(g.cross_track_m + g.d_m)        # the transponder's offset to starboard: -(dh . x_c) = -(e + d)
    if not len(s):
        return 0, 0.0, 0.0, 0, 0.0, 0.0
    return (int((s > 0).sum()), float(s.max()), float(s.min()), int((across < 0).sum()), float(across.sum()),
            float(np.hypot(dh[:, 0], dh[:, 1]).max()))


def geometry_check_of(sums: Mapping[str, tuple[int, float, float, int, float, float]],
                      lines: Mapping[str, LineGeometry], limits: GeometryLimits | None = None,
                      straight: set | None = None) -> GeometryCheck:
    """:func:`geometry_check` from each line's :func:`line_balance_sums` (``sums``, by label)
    and its geometry (``lines``: its fixes and depth)."""
    return _balanced([_leg_balance(label, sums[label], len(g.cross_track_m), -g.P_Tz_m,
                                   straight is None or label in straight) for label, g in lines.items()], limits)


def _leg_balance(label, sums: tuple[int, float, float, int, float, float], n: int, depth: float,
                 is_line: bool) -> tuple[LineBalance, float, float]:
    """One leg's :class:`LineBalance` from its :func:`line_balance_sums`, its number of fixes
    and the depth of the transponder below the transceiver (m); with the sum of its fixes'
    offsets to starboard (m) and its depth weighted by its fixes (m) for the side fraction."""
    n_past, past_hi, past_lo, n_port, side, offset = sums
    ln = LineBalance(line=str(label), n_fixes=n, past_fraction=n_past / n if n else float("nan"),
                     past_m=float(max(past_hi, 0.0)) if n else 0.0,
                     before_m=float(max(-past_lo, 0.0)) if n else 0.0,
                     port_fraction=n_port / n if n else float("nan"),
                     max_offset_m=float(offset) if n else 0.0,
                     depth_m=float(depth),
                     straight=is_line)
    return ln, float(side), float(depth) * n


def _balanced(legs: list[tuple[LineBalance, float, float]], limits: GeometryLimits | None) -> GeometryCheck:
    """The check of the legs' balances (:func:`_leg_balance`): the side fraction over the lines."""
    side_sum, depth_sum = 0.0, 0.0
    for ln, side, depth_n in legs:
        if ln.straight:
            side_sum += side
            depth_sum += depth_n
    side = side_sum / depth_sum if depth_sum > 0 else 0.0
    return GeometryCheck(lines=[leg[0] for leg in legs], side_fraction=side, limits=limits or GeometryLimits())


#: a leg is straight (a line) when its along-track extent is at least this many times its
#: across-track one (the same aspect as the verification's line legs, docs/verify.md)
LINE_MIN_ASPECT = 5.0


def survey_geometry_check(survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0),
                          limits: GeometryLimits | None = None) -> GeometryCheck:
    """:func:`geometry_check` of every leg of ``survey`` (any pattern: the least squares'):
    each leg's course fitted as the line method's (course.line_geometry) about the transponder
    ``transponder_n`` (n) with the transceiver at p + C_nb l_b; a leg counts as a line when its
    transceiver track is at least :data:`LINE_MIN_ASPECT` times longer than wide, and only
    lines are judged for their balance and side (every leg for its offsets)."""
    from .course import line_geometry
    T = np.asarray(transponder_n, dtype=float).reshape(3)
    lever = np.asarray(lever_arm_b, dtype=float).reshape(3)
    legs = []
    finite = np.all(np.isfinite(survey.p_n), axis=1)       # column by column: no copy of all fixes' columns
    for a in (survey.heading, survey.pitch, survey.roll, survey.time):
        finite &= np.isfinite(a)
    for label, idx in survey.iter_line_indices():
        idx = idx[finite[idx]]
        if len(idx) < 2:
            continue
        g = line_geometry(survey.p_n[idx], survey.heading[idx], survey.pitch[idx], survey.roll[idx], T, lever,
                          time=survey.time[idx], matrices=False)
        h = g.p_tr_n[:, :2]
        along, across = np.ptp(h @ g.y_c_n[:2]), np.ptp(h @ g.x_c_n[:2])
        # each leg is judged as it comes: no leg's per-fix arrays are kept for the next
        legs.append(_leg_balance(label, line_balance_sums(g, T), len(g.cross_track_m), -g.P_Tz_m,
                                 bool(along >= LINE_MIN_ASPECT * across)))
        del g, h
    return _balanced(legs, limits)


def straight_line_survey(model: FixModel, survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0), C_bt=None):
    """Every fix of ``survey`` (a :class:`~usblcal.read.survey.Survey`) turned into its
    straight-line equivalent with the misalignment ``C_bt`` (3, 3; identity when None), the
    transceiver at p + C_nb l_b: the survey with those fixes (rows without one keep NaN) and
    the :class:`StraightLineFixes` (its ``ok`` is the mask of fixes that have one)."""
    from dataclasses import replace

    from ..frames import attitude2C_nb
    C_nb = attitude2C_nb(survey.heading, survey.pitch, survey.roll)
    p_tr = survey.p_n + rotate(C_nb, np.asarray(lever_arm_b, dtype=float))
    sl = straight_line_fixes(model, survey.r_t, transponder_n, p_tr, C_nb, np.eye(3) if C_bt is None else C_bt,
                             time_s=survey.time)
    return replace(survey, r_t=sl.r_t), sl
