"""The per-fix model of the joint least squares and its Jacobian: :class:`FixBlock`.

This module holds what one USBL fix contributes to the fit: the predicted fix, its
derivatives with respect to every unknown, its whitening, its rejection components and
the compiled pass over straight fixes. The estimator that assembles a calibration from
these blocks is :mod:`usblcal.estimate.lsq`.

Model (frames and signs of conventions.md). For fix i, stamped t_i, with the antenna at
p_i (n), attitude (heading, pitch, roll)_i and the raw fix r_i measured in t:

    r_i = s * C_bt^T ( C_nb(t_i + tau)^T (T - p(t_i + tau)) - l ) + noise

- C_bt = Rz(alpha) Rx(beta) Ry(gamma): the misalignment (always estimated);
- T: the transponder in n (E, N, U): free, fixed, or free with a Gaussian prior;
- s: a range scale (sound-speed error), optional, 1 when not estimated;
- l: the lever arm antenna -> transceiver in b, optional, with a prior sigma;
- tau: a latency between the USBL epochs and the navigation/attitude epochs, optional.
  The navigation and attitude are linearised within each line:
  p(t + tau) = p + tau v, heading/pitch/roll(t + tau) = angle + tau * rate, with v and the
  rates the finite differences (numpy.gradient, second order) of the recorded streams of
  that line at the fix epochs. tau > 0: the fix was measured where the navigation says
  the vessel was tau seconds after the fix's time stamp.

With a sound-velocity profile (``refraction``: a :class:`~usblcal.correct.refraction.FixModel`,
docs/sound-speed.md) the bracket is replaced by the fix the USBL forms through the water
column from T to the transceiver p + C_nb l (eigenray direction, array-face speed, range
speed), times s, with the analytic derivatives of
:func:`~usblcal.correct.refraction.predict_fixes`; the true array-face speed
(``array_sound_speed_mps``) can then be an unknown too.

Weights: the residual measured - predicted of each fix (frame t) is whitened with the
fix covariance Sigma = s_r^2 u u^T + (rho s_a)^2 (I - u u^T), whose inverse square root
is u u^T / s_r + (I - u u^T) / (rho s_a). u and rho are the measured fix's in the robust
stage and the predicted fix's (at the current estimate) in the final stage: the measured
direction carries the angular noise and would bias the ranges (see FixBlock.set_whitener).
Optionally the heading, pitch, roll and GNSS noise is propagated into each fix's
covariance (Sigma + G S_att G^T + H S_gnss H^T); the fix is then whitened by the inverse
Cholesky factor.

Parameters: the full vector :data:`LSQ_SPACE` (:data:`PARAM_NAMES` are its internal names,
whose suffixes are the internal units: radians for the angles, m, s, unitless scales;
:data:`OUTPUT_NAMES` the names results are reported under: degrees for the angles).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from types import ModuleType

import numpy as np

from .. import _check
from .._types import Indices
from ..correct.refraction import FixModel, predict_fixes
from ..frames import (
    attitude2C_nb,
    attitude_derivatives,
    attitude_sincos,
    misalignment2C_bt,
    misalignment_derivatives,
    rotate_T,
    sincos2C_nb9,
)
from ..geometry import NO_POSE_REASONS, NOMINAL_SOUND_SPEED_MPS, motion_rates, transmit_poses, two_way_time
from ..read.survey import Survey
from ..read.svp import SPEED_LIMITS_MPS
from .backbone import (
    Param,
    ParameterSpace,
    ResidualBlock,
)

__all__ = ["LSQ_SPACE", "PARAM_NAMES", "OUTPUT_NAMES", "DEFAULT_CHUNK", "TRANSMIT_REASONS", "FixBlock",
           "fix_whitener"]

_DEG = 180.0 / math.pi
#: The full parameter vector of the least squares (internal units in the names: radians for
#: the three angles; output names in degrees). The last two belong to the travel-time
#: block of the joint fit (estimate/joint.py).
LSQ_SPACE = ParameterSpace((
    Param("alpha_rad", "alpha_deg", _DEG, kind="angle_deg", unit="deg"),
    Param("beta_rad", "beta_deg", _DEG, kind="angle_deg", unit="deg"),
    Param("gamma_rad", "gamma_deg", _DEG, kind="angle_deg", unit="deg"),
    Param("transponder_e_m", kind="transponder_m", unit="m"),
    Param("transponder_n_m", kind="transponder_m", unit="m"),
    Param("transponder_u_m", kind="transponder_m", unit="m"),
    Param("range_scale", kind="range_scale"),
    Param("lever_x_m", kind="lever_m", unit="m"),
    Param("lever_y_m", kind="lever_m", unit="m"),
    Param("lever_z_m", kind="lever_m", unit="m"),
    Param("latency_s", kind="latency_s", unit="s"),
    Param("travel_time_bias_s", kind="travel_time_bias_s", unit="s"),
    Param("sound_speed_scale", kind="sound_speed_scale"),
    Param("array_sound_speed_mps", kind="array_sound_speed_mps", unit="m/s"),
))
#: Internal names of :data:`LSQ_SPACE` (the solver's units).
PARAM_NAMES = LSQ_SPACE.names
#: Output names of :data:`LSQ_SPACE` (results, JSON: degrees for the angles).
OUTPUT_NAMES = LSQ_SPACE.outputs
_I_ANG, _I_T, _I_S, _I_L, _I_TAU = slice(0, 3), slice(3, 6), 6, slice(7, 10), 10
_I_CF = LSQ_SPACE.index("array_sound_speed_mps")

_mtv = rotate_T      # C^T v for stacks (frames)
_cnormal: ModuleType | None
try:        # the compiled pass over straight fixes (optional: without it the numpy path, same results)
    from . import _normal as _cnormal
except ImportError:         # pragma: no cover - not built (no C compiler at installation)
    _cnormal = None
#: Why a fix has no transmit pose with the ship's motion (geometry.NO_POSE_REASONS, prefixed):
#: its transmit epoch before its line's first row (beyond one row interval), after its last,
#: in a gap of its line, or a line with fewer than two ordered rows.
TRANSMIT_REASONS = tuple(f"transmit_{r}" for r in NO_POSE_REASONS[1:])
_SCRATCH = 21       # doubles a fix the compiled pass keeps between the norms and the products (_normal.c)
#: Fixes per block when the least squares accumulates its normal equations (and in every other
#: pass over the fixes): the memory of the fit is of order this many fixes times the unknowns,
#: besides a few numbers per fix (docs/least-squares.md, Memory and speed).
DEFAULT_CHUNK = 16384


def fix_whitener(r_t: np.ndarray, sigma_angle_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors u (N, 3) in t, slant ranges rho (N,) and the across-line-of-sight sigma
    rho * s_a (N,) of the fixes r_t (frame t), for Sigma^(-1/2) = u u^T/s_r + (I - u u^T)/(rho s_a)."""
    x, y, z = r_t[:, 0], r_t[:, 1], r_t[:, 2]
    rho = np.sqrt(x * x + y * y + z * z)          # np.linalg.norm(r_t, axis=1), the same doubles, faster
    u = r_t / np.where(rho > 0, rho, 1.0)[:, None]
    return u, rho, rho * sigma_angle_rad


def _attitude_derivatives(att: np.ndarray, C_nb: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """d C_nb / d(heading, pitch, roll) (each (n, 3, 3), per radian) at the attitudes ``att``
    (n, 3) in radians, C_nb = Rz(-heading) Rx(pitch) Ry(roll) (frames.attitude2C_nb)."""
    a = np.asarray(att, dtype=float)
    dh, dp, dr = attitude_derivatives(a[:, 0], a[:, 1], a[:, 2], degrees=False)
    return dh, dp, dr


def _as_slice(idx: np.ndarray):
    """``idx`` (increasing row indices) as a slice when its rows are contiguous (views, no
    gathered copies), else as given."""
    if isinstance(idx, np.ndarray) and idx.ndim == 1 and len(idx) and int(idx[-1]) - int(idx[0]) == len(idx) - 1 \
            and (len(idx) < 3 or np.all(np.diff(idx) == 1)):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _vee(S: np.ndarray) -> np.ndarray:
    """The vector w (n, 3) of skew matrices S = [w]x (n, 3, 3)."""
    return np.stack([S[:, 2, 1], S[:, 0, 2], S[:, 1, 0]], axis=-1)


class FixBlock(ResidualBlock):
    """The USBL fixes as a residual block: whitened (measured - predicted) per fix, frame t.

    ``robust = True``: its items (fixes) take the robust loss and can be rejected, for their
    range or angular residual (reasons "range", "angle", "range+angle"); a fix with a
    non-finite value or a zero range is unusable ("non_finite").

    ``refraction``: a :class:`~usblcal.correct.refraction.FixModel`: the fixes are predicted
    as the USBL forms them through its water column (eigenray direction, face-speed scaling,
    system range speed; docs/sound-speed.md) with the analytic derivatives of
    :func:`~usblcal.correct.refraction.predict_fixes`, the transceiver at p + C_nb l. The
    range scale multiplies that fix, and ``array_sound_speed_mps`` is the true face speed
    when ``solve_array_speed`` (then one speed for every fix). A fix the model cannot predict
    at the start (no direct eigenray, an impossible direction at the face) is unusable
    ("no_eigenray"); steps that would leave a kept fix without one are refused by the fit.
    """

    label = "fixes"
    noun = "fixes"
    robust = True
    k = 3
    reject_advice = "check the noise model (--sigma-range, --sigma-angle), the transponder start and the data"
    bad_reason = "no_eigenray"

    def __init__(self, survey: Survey, sigma_range_m: float, sigma_angle_deg: float, *, with_rates: bool = True,
                 nav_sigma: Sequence[float] | None = None, refraction: FixModel | None = None,
                 solve_array_speed: bool = False, chunk_size: int | None = DEFAULT_CHUNK,
                 ship_motion: bool = False):
        """nav_sigma: optional (heading, pitch, roll in deg; GNSS E, N, U in m) 1-sigmas of the
        navigation and attitude, propagated into each fix's covariance (0 or None: the
        USBL noise model alone). chunk_size: fixes per block in the block's own passes over
        all fixes (usability, rejection components, whitener; None: all at once).
        ship_motion: a fix's range is the mean of the transmit leg, from the pose interpolated
        at its time minus its two-way time, and the receive leg (class docstring)."""
        _check.number("sigma_range_m", sigma_range_m, _check.POSITIVE)
        _check.number("sigma_angle_deg", sigma_angle_deg, _check.POSITIVE)
        if refraction is not None and not isinstance(refraction, FixModel):
            raise ValueError("refraction must be a usblcal.correct.refraction.FixModel (or None)")
        if solve_array_speed and refraction is None:
            raise ValueError("solving the array-face sound speed needs the fix model (a sound-velocity profile)")
        self.model = refraction
        self.solve_array_speed = bool(solve_array_speed)
        self._models: dict = {}
        self.source = str(survey.source)
        self.chunk_size = None if chunk_size is None else _check.integer("chunk_size", chunk_size, _check.COUNT)
        ns = np.zeros(6) if nav_sigma is None else np.asarray(nav_sigma, dtype=float).reshape(6)
        if np.any(ns < 0) or not np.all(np.isfinite(ns)):
            raise ValueError(f"navigation sigmas must be finite and >= 0, got {ns}")
        self.var_att = np.deg2rad(ns[:3]) ** 2
        self.var_gnss = ns[3:] ** 2
        self.nav_noise = bool(np.any(ns > 0))
        self.x_nav: np.ndarray | None = None
        self.x_start: np.ndarray | None = None
        # the survey's own arrays (no copies); per fix the block adds the cosines and sines of
        # its attitude (6 a fix: the body -> navigation rotations are formed from them a block
        # at a time, the same doubles as attitude2C_nb, no trigonometry per pass)
        self.p = np.asarray(survey.p_n, dtype=float)
        self.hpr_deg = tuple(np.asarray(a, dtype=float) for a in (survey.heading, survey.pitch, survey.roll))
        self.r = np.asarray(survey.r_t, dtype=float)
        self.n = len(self.r)
        #: the fixes' times (s): the fix model's casts in time take each fix's profile by it
        self.time = np.asarray(survey.time, dtype=float)
        self.sigma_range_m = float(sigma_range_m)
        self.sigma_angle_rad = math.radians(sigma_angle_deg)
        self.sincos = np.empty((6, self.n))
        for sl in self._slices():
            self.sincos[:, sl] = attitude_sincos(*(a[sl] for a in self.hpr_deg))
        self.inv_r = 1.0 / self.sigma_range_m
        self.with_rates = bool(with_rates)
        self.motion = bool(ship_motion)
        self.p_tx: np.ndarray | None = None
        self._tx_code: np.ndarray | None = None
        c = None if refraction is None else refraction.usbl_sound_speed_mps
        #: the speed (m/s) turning a fix's range into its two-way time (the ship's motion)
        self.two_way_speed_mps = NOMINAL_SOUND_SPEED_MPS if c is None else float(c)
        if self.motion:
            with np.errstate(invalid="ignore"):
                self.p_tx, hpr_tx, self._tx_code = transmit_poses(survey, two_way_time(self.r,
                                                                                       self.two_way_speed_mps))
            self.hpr_tx_deg = tuple(np.ascontiguousarray(a) for a in hpr_tx.T)
            self.sincos_tx = np.full((6, self.n), np.nan)
            ok = self._tx_code == 0
            self.sincos_tx[:, ok] = attitude_sincos(*(a[ok] for a in self.hpr_tx_deg))
            self._tx_cache: list[tuple[np.ndarray | None, dict]] = []
        # The whitener (u, 1 / (rho s_a)) of each fix: straight fixes without latency and
        # navigation noise (the short cut of normal_terms) form it a block at a time, from the
        # measured fixes or, after set_whitener(x), from the fixes predicted at ``_wx``; the
        # other cases keep it per fix (4 floats a fix), set_whitener updating it in place.
        self._lean = refraction is None and not self.nav_noise and not self.with_rates and not self.motion
        self._wx: np.ndarray | None = None
        self._u: np.ndarray | None = None
        self._ia: np.ndarray | None = None
        if not self._lean:
            self._u, self._ia = np.empty((self.n, 3)), np.empty(self.n)
            for sl in self._slices():
                self._u[sl], self._ia[sl] = self._measured_whitener(sl)
        self._c_memo: dict[bytes, np.ndarray] = {}
        self._usable: tuple | None = None
        self._scratch, self._scratch_owner = np.empty(0), object()
        self._c_consts = np.array([self.sigma_angle_rad, self.inv_r])
        self.v: np.ndarray | None
        self.w_deg: np.ndarray | None
        self.v, self.w_deg = motion_rates(survey) if with_rates else (None, None)
        self._cache: list[tuple[np.ndarray | None, dict]] = []

    def _slices(self):
        """Contiguous row slices of at most ``chunk_size`` fixes covering the block."""
        size = self.n if self.chunk_size is None else self.chunk_size
        return [slice(lo, min(lo + size, self.n)) for lo in range(0, self.n, max(size, 1))]

    def _chunks(self, idx: np.ndarray):
        """``idx`` in pieces of at most ``chunk_size`` rows: (offset, rows) pairs."""
        idx = np.asarray(idx)
        size = len(idx) if self.chunk_size is None else self.chunk_size
        return [(lo, idx[lo:lo + size]) for lo in range(0, len(idx), max(size, 1))]

    def att_deg(self, sl) -> np.ndarray:
        """(heading, pitch, roll) in degrees of the rows ``sl``, (n, 3)."""
        return np.column_stack([a[sl] for a in self.hpr_deg])

    def C_nb9(self, sl) -> np.ndarray:
        """Recorded body -> navigation rotations C_nb of the rows ``sl``, entry-major (9, n)."""
        return sincos2C_nb9(self.sincos[:, sl])

    def C_nb(self, sl) -> np.ndarray:
        """Recorded body -> navigation rotations C_nb of the rows ``sl``, (n, 3, 3)."""
        return np.ascontiguousarray(self.C_nb9(sl).T).reshape(-1, 3, 3)

    def _measured_whitener(self, sl) -> tuple[np.ndarray, np.ndarray]:
        """(u (n, 3), 1 / (rho s_a) (n,)) of the measured fixes of the rows ``sl``."""
        u, _, sig_a = fix_whitener(self.r[sl], self.sigma_angle_rad)
        return u, 1.0 / np.where(sig_a > 0, sig_a, np.inf)

    def _predicted_whitener(self, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u (n, 3), 1 / (rho s_a) (n,), good) of the predicted fixes ``pred`` (n, 3); good: the
        rows where those are finite and not zero (the others' u and ia are not to be used)."""
        u, rho, sig_a = fix_whitener(pred, self.sigma_angle_rad)
        return u, 1.0 / np.where(sig_a > 0, sig_a, np.inf), np.isfinite(rho) & (rho > 0)

    def _whitener(self, sel, parts: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(u (n, 3) in t, 1 / (rho s_a) (n,)) of the whitener of the rows ``sel`` (class notes
        in __init__); ``parts``: _straight_parts of those rows at ``_wx``, when at hand."""
        if self._u is not None and self._ia is not None:
            return self._u[sel], self._ia[sel]
        if self._wx is None:
            return self._measured_whitener(sel)
        q = (parts if parts is not None else self._straight_parts(self._wx, sel))[3]
        u, ia, good = self._predicted_whitener(self._wx[_I_S] * np.column_stack(q))
        if not good.all():          # (a fix predicted at the transceiver itself: its measured one)
            bad = ~good
            u[bad], ia[bad] = (a[bad] for a in self._measured_whitener(sel))
        return u, ia

    def slant_ranges(self, sel) -> np.ndarray:
        """Measured slant ranges ``|r_t|`` (m) of the rows ``sel``."""
        return np.linalg.norm(self.r[sel], axis=1)

    def _rates(self, sl) -> tuple[np.ndarray, np.ndarray]:
        """(antenna velocity m/s in n, attitude rates rad/s) of the rows ``sl`` (zeros without rates)."""
        if self.v is None or self.w_deg is None:
            m = len(self.r[sl])
            return np.zeros((m, 3)), np.zeros((m, 3))
        return self.v[sl], np.deg2rad(self.w_deg[sl])

    def set_nav_point(self, x: np.ndarray) -> None:
        """The parameters at which the navigation noise is propagated into the fix covariance."""
        self.x_nav = np.array(x, dtype=float)
        self._cache = []

    def set_start(self, x: np.ndarray) -> None:
        """The starting parameters: the navigation-noise point, and (with a fix model) the
        point at which :meth:`usable` tells which fixes the model can predict."""
        self.x_start = np.array(x, dtype=float)
        self.set_nav_point(x)

    def model_at(self, x: np.ndarray) -> FixModel | None:
        """The fix model at ``x``: the given one, with the face speed x's when it is solved
        (None when that speed is not a plausible one: the fit then refuses the step)."""
        if not self.solve_array_speed:
            return self.model
        c = float(x[_I_CF])
        if c not in self._models:
            lo, hi = SPEED_LIMITS_MPS
            if not lo <= c <= hi:
                return None
            if len(self._models) > 8:
                self._models.clear()
            assert self.model is not None  # the face speed is solved only with a fix model
            self._models[c] = replace(self.model, array_sound_speed_mps=c)
        return self._models[c]

    def _nav_covariance(self, sl, u, rho_a) -> np.ndarray:
        """Full fix covariance (n, 3, 3) in t: USBL + G Sigma_att G^T + H Sigma_gnss H^T at x_nav,
        G = d r / d(heading, pitch, roll), H = d r / d p (-s C_bt^T C_nb^T for straight fixes;
        through the fix model's derivatives with one)."""
        x = self.x_nav
        assert x is not None  # set_nav_point comes first
        C_bt = misalignment2C_bt(x[0], x[1], x[2], degrees=False)
        s = x[_I_S]
        C = self.C_nb(sl)
        dCs = _attitude_derivatives(np.deg2rad(self.att_deg(sl)), C)
        Sig = (self.sigma_range_m ** 2 - rho_a[:, None, None] ** 2) * (u[:, :, None] * u[:, None, :]) \
            + np.eye(3) * (rho_a ** 2)[:, None, None]
        if self.model is not None:
            pf = self._predict_model(x, sl, True, view=False)
            if pf is not None:
                lev = x[_I_L]
                for var, dC in zip(self.var_att, dCs):
                    if var > 0:
                        g = s * (np.einsum("nij,nj->ni", pf.d_attitude, _vee(np.matmul(np.transpose(C, (0, 2, 1)), dC)))
                                 + np.einsum("nij,nj->ni", pf.d_transceiver, dC @ lev))
                        Sig = Sig + var * (g[:, :, None] * g[:, None, :])
                if np.any(self.var_gnss > 0):
                    H = s * pf.d_transceiver
                    Sig = Sig + np.matmul(H * self.var_gnss, np.transpose(H, (0, 2, 1)))
                return np.where(np.isfinite(Sig), Sig, np.eye(3) * (rho_a ** 2)[:, None, None])
        dT = x[_I_T] - self.p[sl]
        for var, dC in zip(self.var_att, dCs):
            if var > 0:
                g = s * (_mtv(dC, dT) @ C_bt)
                Sig = Sig + var * (g[:, :, None] * g[:, None, :])
        if np.any(self.var_gnss > 0):
            H = -s * np.matmul(C_bt.T, np.transpose(C, (0, 2, 1)))
            Sig = Sig + np.matmul(H * self.var_gnss, np.transpose(H, (0, 2, 1)))
        return Sig

    def _view(self, idx):
        """Per-fix arrays of the rows ``idx`` (cached for the last index array used)."""
        for key, view in self._cache:
            if key is idx or (key is not None and idx is not None and len(key) == len(idx)
                              and np.array_equal(key, idx)):
                return view
        sl = slice(None) if idx is None else idx
        C_nb = self.C_nb(sl)
        C_nbT = np.ascontiguousarray(np.transpose(C_nb, (0, 2, 1)))
        p = self.p[sl]
        u, ia = self._whitener(sl)
        if self.nav_noise and self.x_nav is not None:
            W = np.linalg.inv(np.linalg.cholesky(self._nav_covariance(sl, u, 1.0 / ia)))
        else:
            W = (u[:, :, None] * u[:, None, :]) * (self.inv_r - ia)[:, None, None] + np.eye(3) * ia[:, None, None]
        v, w = self._rates(sl)
        view = {"p": p, "v": v, "w": w, "att": np.deg2rad(self.att_deg(sl)),
                "C_nb": C_nb, "C_nbT": C_nbT, "C_nbT_p": _mtv(C_nb, p),
                "r": self.r[sl], "W": W, "t": self.time[sl]}
        self._cache = [(idx, view)] + self._cache[:2]
        return view

    def _tx_view(self, idx):
        """Per-fix arrays of the rows ``idx`` at their transmit epochs (:meth:`_view`'s keys but
        the whitener; the rates, of the latency, are the reception's), cached like it."""
        for key, view in self._tx_cache:
            if key is idx or (key is not None and idx is not None and len(key) == len(idx)
                              and np.array_equal(key, idx)):
                return view
        assert self.p_tx is not None  # built with the ship's motion
        sl = slice(None) if idx is None else idx
        C_nb = np.ascontiguousarray(sincos2C_nb9(self.sincos_tx[:, sl]).T).reshape(-1, 3, 3)
        p = self.p_tx[sl]
        v, w = self._rates(sl)
        view = {"p": p, "v": v, "w": w, "att": np.deg2rad(np.column_stack([a[sl] for a in self.hpr_tx_deg])),
                "C_nb": C_nb, "C_nbT": np.ascontiguousarray(np.transpose(C_nb, (0, 2, 1))), "C_nbT_p": _mtv(C_nb, p),
                "t": self.time[sl]}
        self._tx_cache = [(idx, view)] + self._tx_cache[:2]
        return view

    def _navigation(self, V: dict, tau: float):
        """(attitude (rad), C_nb, antenna p) at the fix epochs shifted by the latency tau."""
        if tau == 0.0:
            return V["att"], V["C_nb"], V["p"]
        att = V["att"] + tau * V["w"]
        return att, attitude2C_nb(att[:, 0], att[:, 1], att[:, 2], degrees=False), V["p"] + tau * V["v"]

    def _predict_model(self, x: np.ndarray, idx, derivatives: bool, view: bool = True, V: dict | None = None):
        """predict_fixes of the rows ``idx`` at ``x`` (None when the model is undefined there);
        ``V``: the per-fix arrays to predict from (default the rows' reception view);
        ``view=False``: from the recorded navigation, without the latency (the view is being built)."""
        model = self.model_at(x)
        if model is None:
            return None
        if view:
            V = self._view(idx) if V is None else V
            _, C_nb, p = self._navigation(V, x[_I_TAU])
            t = V["t"]
        else:
            C_nb, p, t = self.C_nb(idx), self.p[idx], self.time[idx]
        p_tr = p + np.einsum("nij,j->ni", C_nb, x[_I_L])
        return predict_fixes(model, x[_I_T], p_tr, C_nb, np.degrees(x[_I_ANG]), derivatives=derivatives, time_s=t)

    def predict(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True,
                cols: Indices | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Predicted fixes (n, 3) in t and, with ``jac``, their Jacobian (n, 3, P) on PARAM_NAMES
        (all P columns; with ``cols`` (indices) only those columns, in that order). NaN where
        the fix model cannot predict a fix. With the ship's motion, the two-leg fix
        (:meth:`_two_leg`)."""
        if self.motion:
            return self._two_leg(self._predict_at(x, self._view(idx), jac, cols),
                                 self._predict_at(x, self._tx_view(idx), jac, cols))
        if self.model is None and not jac and x[_I_TAU] == 0.0 and idx is not None:
            q = self._straight_parts(x, np.asarray(idx))[3]
            return x[_I_S] * np.column_stack(q), None
        return self._predict_at(x, self._view(idx), jac, cols)

    @staticmethod
    def _two_leg(rx: tuple[np.ndarray, np.ndarray | None],
                 tx: tuple[np.ndarray, np.ndarray | None]) -> tuple[np.ndarray, np.ndarray | None]:
        """The fix whose range is the mean of the two legs, r = k r_rx with k = (‖r_rx‖ + ‖r_tx‖)
        / (2 ‖r_rx‖), from the fixes (n, 3) predicted from the reception and the transmit
        poses and their Jacobians (n, 3, P): J = k J_rx + r_rx dk^T, d‖r‖ = (r / ‖r‖)^T J."""
        (r_rx, J_rx), (r_tx, J_tx) = rx, tx
        rho_rx, rho_tx = np.linalg.norm(r_rx, axis=1), np.linalg.norm(r_tx, axis=1)
        k = 0.5 * (1.0 + rho_tx / rho_rx)
        r = k[:, None] * r_rx
        if J_rx is None or J_tx is None:
            return r, None
        d_rx = np.einsum("ni,nip->np", r_rx / rho_rx[:, None], J_rx)
        d_tx = np.einsum("ni,nip->np", r_tx / rho_tx[:, None], J_tx)
        dk = 0.5 * (d_tx * rho_rx[:, None] - rho_tx[:, None] * d_rx) / (rho_rx * rho_rx)[:, None]
        return r, k[:, None, None] * J_rx + r_rx[:, :, None] * dk[:, None, :]

    def _predict_at(self, x: np.ndarray, V: dict, jac: bool, cols) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`predict` of one leg, from the per-fix arrays ``V`` (a reception or a transmit view)."""
        if self.model is not None:
            return self._predict_refracted(x, V, jac, cols)
        a, b, g = x[_I_ANG]
        T, s, lev, tau = x[_I_T], x[_I_S], x[_I_L], x[_I_TAU]
        if tau != 0.0:
            att, C_nb, p = self._navigation(V, tau)
            C_nbT = np.transpose(C_nb, (0, 2, 1))
            dT = T - p                                   # n
            d_b = _mtv(C_nb, dT) - lev                   # b
        else:
            att, C_nb, C_nbT, p = V["att"], V["C_nb"], V["C_nbT"], V["p"]
            d_b = C_nbT @ T - V["C_nbT_p"] - lev         # C_nb^T (T - p) - l, b
        C_bt = misalignment2C_bt(a, b, g, degrees=False)
        q = d_b @ C_bt                               # C_bt^T d_b, t
        r = s * q
        if not jac:
            return r, None
        dC_bt = misalignment_derivatives(a, b, g, degrees=False)
        n = len(p)
        cols = list(range(len(PARAM_NAMES))) if cols is None else [int(c) for c in cols]
        J = np.empty((n, 3, len(cols)))
        for j, c in enumerate(cols):
            if c in (0, 1, 2):      # s (dC_bt / d angle)^T d_b
                J[:, :, j] = s * (d_b @ dC_bt[c])
            elif c in (3, 4, 5):   # s C_bt^T C_nb^T, column c - 3
                J[:, :, j] = s * (C_nbT[:, :, c - 3] @ C_bt)
            elif c == _I_S:
                J[:, :, j] = q
            elif c in (7, 8, 9):   # -s C_bt^T
                J[:, :, j] = -s * C_bt.T[:, c - 7]
            elif c != _I_TAU:
                # travel-time parameters (estimate/joint.py), the face speed: no effect on straight fixes
                J[:, :, j] = 0.0
            else:           # latency: dC_nb/dtau = hdot dC/dh + pdot dC/dp + rdot dC/dr, dp/dtau = v
                dC = self._latency_rotation(V, att, C_nb)
                dd = _mtv(dC, T - p) - _mtv(C_nb, V["v"])
                J[:, :, j] = s * (dd @ C_bt)
        return r, J

    @staticmethod
    def _latency_rotation(V: dict, att: np.ndarray, C_nb: np.ndarray) -> np.ndarray:
        """d C_nb / d tau = hdot dC/dh + pdot dC/dp + rdot dC/dr (n, 3, 3)."""
        w = V["w"]
        dh, dp, dr = _attitude_derivatives(att, C_nb)
        return w[:, 0, None, None] * dh + w[:, 1, None, None] * dp + w[:, 2, None, None] * dr

    def _predict_refracted(self, x: np.ndarray, V: dict, jac: bool, cols) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`predict` through the fix model (class docstring), from the per-fix arrays ``V``."""
        n = len(V["p"])
        pf = self._predict_model(x, None, jac, V=V)
        if pf is None:
            nan = np.full((n, 3), np.nan)
            return nan, (None if not jac else np.full((n, 3, len(PARAM_NAMES) if cols is None else len(cols)), np.nan))
        s = x[_I_S]
        r = s * pf.r_t
        if not jac:
            return r, None
        cols = list(range(len(PARAM_NAMES))) if cols is None else [int(c) for c in cols]
        J = np.zeros((n, 3, len(cols)))
        att, C_nb, _ = self._navigation(V, x[_I_TAU])
        for j, c in enumerate(cols):
            if c <= 2:
                J[:, :, j] = s * pf.d_misalignment[:, :, c]
            elif c <= 5:
                J[:, :, j] = s * pf.d_transponder[:, :, c - 3]
            elif c == _I_S:
                J[:, :, j] = pf.r_t
            elif c <= 9:           # p_tr = p + C_nb l
                J[:, :, j] = s * np.einsum("nij,nj->ni", pf.d_transceiver, C_nb[:, :, c - 7])
            elif c == _I_TAU:      # p_tr moves by v + dC/dtau l; the body turns by vee(C_nb^T dC/dtau)
                dC = self._latency_rotation(V, att, C_nb)
                dp = V["v"] + np.einsum("nij,j->ni", dC, x[_I_L])
                omega = _vee(np.matmul(np.transpose(C_nb, (0, 2, 1)), dC))
                J[:, :, j] = s * (np.einsum("nij,nj->ni", pf.d_transceiver, dp)
                                  + np.einsum("nij,nj->ni", pf.d_attitude, omega))
            elif c == _I_CF:
                J[:, :, j] = s * pf.d_array_speed
        return r, J

    def set_whitener(self, x: np.ndarray, idx: np.ndarray) -> None:
        """Take u and rho of Sigma from the fixes predicted at ``x`` (rows ``idx``; a fix the
        model cannot predict keeps its former ones).

        The measured direction carries the angular noise, and projecting the noise on it
        biases the range residual by about ``|n_perp|^2 / rho`` (a systematic 1-2 cm at 300 m);
        the predicted direction does not."""
        if self._u is None or self._ia is None:     # formed a block at a time from x (_whitener)
            self._wx = np.array(x, dtype=float)
        else:
            for _, sel in self._chunks(idx):
                pred, _ = self.predict(x, sel, jac=False)
                u, ia, good = self._predicted_whitener(pred)
                self._u[sel[good]], self._ia[sel[good]] = u[good], ia[good]
                self._cache = []
        self.set_nav_point(x)

    def residuals(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True,
                  cols: Indices | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Whitened residuals (n, 3) of measured - predicted and their Jacobian (n, 3, P)
        (P = all parameters, or the columns ``cols``)."""
        if self.model is None and not self.nav_noise and not self.motion and x[_I_TAU] == 0.0 and idx is not None:
            return self._straight_residuals(x, np.asarray(idx), jac, cols)
        return self._general_residuals(x, idx, jac, cols)

    def _straight_parts(self, x: np.ndarray, idx, C9: np.ndarray | None = None,
                        p: np.ndarray | None = None, with_q: bool = True) -> tuple:
        """(C_nb entry-major (9, n), d_b = C_nb^T (T - p) - l as 3 arrays (b), C_bt, q = C_bt^T d_b
        as 3 arrays (t); None without ``with_q``) of the rows ``idx`` at ``x`` (no latency);
        ``C9``, ``p`` (3, n): those rows' rotations and antenna positions, when at hand."""
        T, lev = x[_I_T], x[_I_L]
        idx = _as_slice(idx)
        C9 = self.C_nb9(idx) if C9 is None else C9
        p = self.p[idx].T if p is None else p
        dT = [T[j] - p[j] for j in range(3)]
        d_b = [C9[i] * dT[0] + C9[3 + i] * dT[1] + C9[6 + i] * dT[2] - lev[i] for i in range(3)]
        al, be, ga = x[_I_ANG]
        C_bt = misalignment2C_bt(al, be, ga, degrees=False)
        q = [C_bt[0, k] * d_b[0] + C_bt[1, k] * d_b[1] + C_bt[2, k] * d_b[2] for k in range(3)] if with_q else None
        return C9, d_b, C_bt, q

    def _straight_residuals(self, x: np.ndarray, idx: np.ndarray, jac: bool, cols) -> tuple[np.ndarray,
                                                                                          np.ndarray | None]:
        """:meth:`residuals` of straight fixes without latency and navigation noise, written out
        one component at a time over the rows ``idx`` (arrays (n,): no stacks of 3 x 3
        products, no small matrix products): the same values as the general path.

        d_b = C_nb^T (T - p) - l (b), predicted fix s C_bt^T d_b (t), whitened with
        u u^T / s_r + (I - u u^T) / (rho s_a): W e = ia e + (1 / s_r - ia) (u . e) u."""
        a, b, g = x[_I_ANG]
        s = x[_I_S]
        C9, d_b, C_bt, q = self._straight_parts(x, idx)
        u, ia = self._whitener(idx)
        r, u = self.r[idx].T, u.T
        aw = self.inv_r - ia

        def whiten(v):      # W v for v = 3 components (arrays or scalars), (n, 3)
            uv = aw * (u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
            return [ia * v[k] + uv * u[k] for k in range(3)]

        n = len(idx)
        ew = np.empty((n, 3))
        for k, c in enumerate(whiten([r[k] - s * q[k] for k in range(3)])):
            ew[:, k] = c
        if not jac:
            return ew, None
        cols = list(range(len(PARAM_NAMES))) if cols is None else [int(c) for c in cols]
        J = np.empty((len(cols), 3, n))
        dC_bt = None
        for j, c in enumerate(cols):
            if c in (0, 1, 2):      # s (dC_bt / d angle)^T d_b
                dC_bt = misalignment_derivatives(a, b, g, degrees=False) if dC_bt is None else dC_bt
                D = dC_bt[c]
                col = [s * (D[0, k] * d_b[0] + D[1, k] * d_b[1] + D[2, k] * d_b[2]) for k in range(3)]
            elif c in (3, 4, 5):    # s C_bt^T C_nb^T e_(c-3)
                row = C9[3 * (c - 3):3 * (c - 3) + 3]
                col = [s * (C_bt[0, k] * row[0] + C_bt[1, k] * row[1] + C_bt[2, k] * row[2]) for k in range(3)]
            elif c == _I_S:
                col = q
            elif c in (7, 8, 9):    # -s C_bt^T e_(c-7)
                col = [np.full(n, -s * C_bt[c - 7, k]) for k in range(3)]
            elif c == _I_TAU:
                return self._general_residuals(x, idx, jac, cols)
            else:                   # travel-time parameters, the face speed: no effect on straight fixes
                J[j] = 0.0
                continue
            for k, v in enumerate(whiten(col)):
                J[j, k] = -v
        return ew, np.transpose(J, (2, 1, 0))

    def normal_terms(self, x: np.ndarray, idx: np.ndarray, cols: Sequence[int], jac: bool = True,
                     weighted: bool = True):
        """The backbone's chunk of normal equations (:meth:`ResidualBlock.normal_terms`). Straight
        fixes without latency and navigation noise take a short cut: in the body frame (the
        predicted fix is s C_bt^T d_b, and C_bt^T, the same rotation for every fix, changes no
        inner product) with W^2 = ia^2 I + (1 / s_r^2 - ia^2) u u^T, so that J is never
        formed: the Jacobian of d_b on the transponder is C_nb^T itself. The same sums as
        J^T W^2 J and J^T W^2 e of :meth:`residuals` (to round-off). With the ship's motion the
        predicted fix is k s C_bt^T d_b, its derivatives k M + s d_b dk (:meth:`_two_leg_parts`;
        numpy, not the compiled pass)."""
        cols = [int(c) for c in cols]
        if self.model is not None or self.nav_noise or x[_I_TAU] != 0.0 or (jac and _I_TAU in cols):
            return super().normal_terms(x, idx, cols, jac)
        idx = _as_slice(np.asarray(idx))
        if self._compiled():
            return self._compiled_terms(x, idx, cols, jac, weighted)
        s = x[_I_S]
        wx = self._wx
        p = self.p[idx].T
        C9, d_b, C_bt, q = parts = self._straight_parts(x, idx, None, p, with_q=wx is not None)
        if wx is None:
            u, ia = self._whitener(idx)
        else:       # from the fixes predicted at wx (often x itself: the first pass after set_whitener)
            u, ia = self._whitener(idx, parts if np.array_equal(wx, x) else self._straight_parts(wx, idx, C9, p))
        del p, q, parts
        two = self._two_leg_parts(x, idx, C9, d_b) if self.motion else None
        sk = s if two is None else s * two[0]        # s k: the range scale times the two-leg factor
        r, u = self.r[idx].T, u.T
        a2 = ia * ia
        beta = self.inv_r * self.inv_r - a2
        # in b: e_b = C_bt r - s k d_b, u_b = C_bt u
        e = [C_bt[k, 0] * r[0] + C_bt[k, 1] * r[1] + C_bt[k, 2] * r[2] - sk * d_b[k] for k in range(3)]
        ub = [C_bt[k, 0] * u[0] + C_bt[k, 1] * u[1] + C_bt[k, 2] * u[2] for k in range(3)]
        ue = ub[0] * e[0] + ub[1] * e[1] + ub[2] * e[2]
        sq = a2 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) + beta * ue * ue
        if not jac:
            return sq, None
        n, P = len(ia), len(cols)
        M = np.empty((P, 3, n))           # d(predicted fix)/d(parameter), in b
        G = None
        for j, c in enumerate(cols):
            if c in (0, 1, 2):            # s C_bt (dC_bt / d angle)^T d_b = w x d_b (C_bt dC_bt^T is skew)
                if G is None:
                    al, be, ga = x[_I_ANG]
                    G = [s * _vee((C_bt @ D.T)[None])[0] for D in misalignment_derivatives(al, be, ga, degrees=False)]
                w0, w1, w2 = G[c]
                np.subtract(w1 * d_b[2], w2 * d_b[1], out=M[j, 0])
                np.subtract(w2 * d_b[0], w0 * d_b[2], out=M[j, 1])
                np.subtract(w0 * d_b[1], w1 * d_b[0], out=M[j, 2])
            elif c in (3, 4, 5):          # s C_nb^T e_(c-3): the row c - 3 of C_nb
                np.multiply(C9[3 * (c - 3):3 * (c - 3) + 3], s, out=M[j])
            elif c == _I_S:
                for k in range(3):
                    M[j, k] = d_b[k]
            elif c in (7, 8, 9):          # -s e_(c-7)
                M[j] = 0.0
                M[j, c - 7] = -s
            else:                         # travel-time parameters, the face speed: no effect on straight fixes
                M[j] = 0.0
        if two is not None:               # k M + s d_b dk (k depends on the transponder and the lever arm)
            M *= two[0]
            for j, c in enumerate(cols):
                if c in two[1]:
                    for k in range(3):
                        M[j, k] += s * d_b[k] * two[1][c]
        uM = ub[0] * M[:, 0] + ub[1] * M[:, 1] + ub[2] * M[:, 2]       # (P, n)
        e3 = np.stack(e)

        def products(w):
            w1, w2 = (a2, beta) if w is None else (w * a2, w * beta)
            Ms = (M * np.sqrt(w1)).reshape(P, 3 * n)
            B = (uM * w2) @ uM.T
            A = Ms @ Ms.T + 0.5 * (B + B.T)
            g = -(Ms @ (e3 * np.sqrt(w1)).reshape(3 * n) + uM @ (w2 * ue))
            return A, g
        return sq, products

    def _two_leg_parts(self, x: np.ndarray, idx, C9: np.ndarray, d_b: list) -> tuple[np.ndarray, dict]:
        """(k (n,), {column: dk / d parameter (n,)}) of the two-leg factor k = (rho_rx + rho_tx) /
        (2 rho_rx) of the rows ``idx`` at ``x`` (straight fixes, no latency): rho_rx = |d_b|,
        rho_tx = |T - p_tx - C_nb,tx l|; k depends on the transponder (columns 3-5) and the
        lever arm (7-9) only. ``C9``, ``d_b``: the rows' reception rotations and d_b (3 arrays)."""
        T, lev = x[_I_T], x[_I_L]
        assert self.p_tx is not None  # built with the ship's motion
        Ct = sincos2C_nb9(self.sincos_tx[:, idx])
        ptx = self.p_tx[idx].T
        g = [T[i] - ptx[i] - (Ct[3 * i] * lev[0] + Ct[3 * i + 1] * lev[1] + Ct[3 * i + 2] * lev[2]) for i in range(3)]
        rho_tx = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
        rho_rx = np.sqrt(d_b[0] * d_b[0] + d_b[1] * d_b[1] + d_b[2] * d_b[2])
        den = 2.0 * rho_rx * rho_rx
        dk = {}
        for i in range(3):      # transponder: d rho_tx = g_i / rho_tx, d rho_rx = (C_nb d_b)_i / rho_rx
            g_rx = C9[3 * i] * d_b[0] + C9[3 * i + 1] * d_b[1] + C9[3 * i + 2] * d_b[2]
            dk[3 + i] = (g[i] / rho_tx * rho_rx - rho_tx * g_rx / rho_rx) / den
        for j in range(3):      # lever arm: d rho_tx = -(C_tx^T g)_j / rho_tx, d rho_rx = -d_b,j / rho_rx
            d_tx = -(Ct[j] * g[0] + Ct[3 + j] * g[1] + Ct[6 + j] * g[2]) / rho_tx
            dk[7 + j] = (d_tx * rho_rx + rho_tx * d_b[j] / rho_rx) / den
        return 0.5 * (1.0 + rho_tx / rho_rx), dk

    # ---- the compiled pass (_normal.c) over straight fixes without latency and navigation noise
    def _compiled(self) -> bool:
        """Whether this block's short cut runs compiled: the extension is built, the whitener is
        formed a block at a time (no latency, navigation noise or fix model) and the survey's
        arrays are contiguous doubles."""
        return (_cnormal is not None and self._lean and self.p.flags.c_contiguous and self.r.flags.c_contiguous
                and self.p.dtype == np.float64 and self.r.dtype == np.float64)

    def _c_params(self, x: np.ndarray) -> np.ndarray:
        """T, l, s, C_bt (row-major) and the angle vectors G (3 x 3) of ``x`` for the compiled
        pass (those of the numpy short cut), kept for the last few ``x`` (one per chunk call)."""
        key = np.asarray(x, dtype=float).tobytes()
        got = self._c_memo.get(key)
        if got is None:
            al, be, ga = x[_I_ANG]
            C_bt = misalignment2C_bt(al, be, ga, degrees=False)
            out: list[np.ndarray] = [x[_I_T], x[_I_L], x[_I_S:_I_S + 1], C_bt.ravel()]
            out += [x[_I_S] * _vee((C_bt @ D.T)[None])[0] for D in misalignment_derivatives(al, be, ga, degrees=False)]
            if len(self._c_memo) > 8:
                self._c_memo.clear()
            got = self._c_memo[key] = np.concatenate(out).astype(float)
        return got

    def _c_rows(self, idx) -> tuple[np.ndarray | None, int, int]:
        """(rows or None, lo, n) of ``idx`` (a slice of rows or an index array) for _normal.straight."""
        if isinstance(idx, slice):
            return None, int(idx.start), int(idx.stop - idx.start)
        rows = np.ascontiguousarray(idx)
        if rows.dtype not in (np.int32, np.int64):
            rows = rows.astype(np.int64)
        return rows, 0, len(rows)

    def _c_call(self, mode: int, x: np.ndarray, idx, cols=None, w=None, o1=None, o2=None, o3=None) -> None:
        rows, lo, n = self._c_rows(idx)
        wx = None if self._wx is None else self._c_params(self._wx)
        assert _cnormal is not None
        _cnormal.straight(mode, self.sincos, self.p, self.r, rows, lo, n, self._c_params(x), wx, self._c_consts,
                          cols, w, o1, o2, o3)

    def _compiled_terms(self, x: np.ndarray, idx, cols: list[int], jac: bool, weighted: bool):
        """:meth:`normal_terms` by the compiled pass: the same squared norms as the numpy short
        cut (the same products in the same order), the same per-fix factors of the normal
        equations summed in another order (round-off)."""
        n = self._c_rows(idx)[2]
        sq = np.empty(n)
        c = np.array(cols, dtype=np.int64)
        token = None
        if jac and not weighted:        # both in one pass: the products are asked for without weights
            A1, g1 = np.zeros((len(c), len(c))), np.zeros(len(c))
            self._c_call(3, x, idx, c, None, A1, g1, sq)
        elif jac:       # the fixes' intermediate results kept (one block's scratch) for the products
            if self._scratch.size < _SCRATCH * n:
                self._scratch = np.empty(_SCRATCH * n)
            token = self._scratch_owner = object()
            self._c_call(0, x, idx, o1=sq, o2=self._scratch[:_SCRATCH * n])
        else:
            self._c_call(0, x, idx, o1=sq)
        if not jac:
            return sq, None

        def products(w):
            if w is None and not weighted:
                return A1, g1
            A, g = np.zeros((len(c), len(c))), np.zeros(len(c))
            kept = self._scratch[:_SCRATCH * n] if token is not None and self._scratch_owner is token else None
            self._c_call(1, x, idx, c, None if w is None else np.ascontiguousarray(w, dtype=float), A, g, kept)
            return A, g
        return sq, products

    def _general_residuals(self, x, idx, jac, cols):
        """:meth:`residuals` through :meth:`predict` and the full whitener of each fix."""
        pred, J = self.predict(x, idx, jac, cols)
        V = self._view(idx)
        W = V["W"]
        ew = np.einsum("nij,nj->ni", W, V["r"] - pred)
        Jw = None if J is None else -np.einsum("nij,njp->nip", W, J)
        return ew, Jw

    def components(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw residuals (n, 3) in t, and normalised range and angular residuals (n,), a block
        of ``chunk_size`` fixes at a time."""
        e = np.empty((len(idx), 3))
        return (e, *self._normalised(x, idx, e))

    def _normalised(self, x: np.ndarray, idx: np.ndarray, e: np.ndarray | None = None,
                    Z: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Normalised range and angular residuals (n,) of the rows ``idx`` (and the raw residuals
        into ``e`` (n, 3) when given), a block of ``chunk_size`` fixes at a time; ``Z`` (n, 2):
        the array whose columns they are (else new ones)."""
        idx = np.asarray(idx)
        Z = np.empty((len(idx), 2)) if Z is None else Z
        zr, za = Z[:, 0], Z[:, 1]
        if self._compiled() and x[_I_TAU] == 0.0:
            for lo, sel in self._chunks(idx):
                hi = lo + len(sel)
                a, b = np.empty(len(sel)), np.empty(len(sel))
                self._c_call(2, x, _as_slice(sel), o1=None if e is None else e[lo:hi], o2=a, o3=b)
                zr[lo:hi], za[lo:hi] = a, b
            return zr, za
        for lo, sel in self._chunks(idx):
            pred, _ = self.predict(x, sel, jac=False)
            ek = self.r[sel] - pred
            u, ia = self._whitener(sel)
            along = np.einsum("ni,ni->n", u, ek)
            across = np.linalg.norm(ek - along[:, None] * u, axis=1)
            hi = lo + len(sel)
            zr[lo:hi], za[lo:hi] = np.abs(along) * self.inv_r, across * ia
            if e is not None:
                e[lo:hi] = ek
        return zr, za

    # ---- backbone hooks (estimate.backbone.ResidualBlock)
    def usable(self) -> np.ndarray:
        """"non_finite" for a fix with a non-finite position, attitude, fix (or rate, with
        the latency) or a zero range; with a fix model, "no_eigenray" for one it cannot
        predict at the start (:meth:`set_start`); "" for the others."""
        words, codes = self.usable_codes()
        return np.array(words, dtype=object)[codes]      # shared strings: no text array of all fixes

    def usable_codes(self) -> tuple[list[str], np.ndarray]:
        """:meth:`usable` as (words, codes): a byte a fix, 0 = "" (usable), 1 = "non_finite",
        2 = "no_eigenray". Kept for the start it was found at (the fit asks twice)."""
        key = None if self.x_start is None or self.model is None else self.x_start.tobytes()
        if self._usable is not None and self._usable[0] == key:
            return list(self._usable[1]), self._usable[2].copy()
        ok = np.empty(self.n, dtype=bool)
        for sl in self._slices():
            k = np.all(np.isfinite(self.p[sl]), axis=1) & np.all(np.isfinite(self.r[sl]), axis=1)
            for a in self.hpr_deg:
                k &= np.isfinite(a[sl])
            k &= self.slant_ranges(sl) > 0
            if self.v is not None and self.w_deg is not None:       # with the rates (the latency)
                k &= np.all(np.isfinite(self.v[sl]), axis=1) & np.all(np.isfinite(self.w_deg[sl]), axis=1)
            ok[sl] = k
        codes = (~ok).astype(np.uint8)
        words = ["", "non_finite", self.bad_reason]
        if self.motion:         # no transmit pose: code 2 + its reason's index in NO_POSE_REASONS
            assert self._tx_code is not None
            words += list(TRANSMIT_REASONS)
            none = ok & (self._tx_code != 0)
            codes[none] = 2 + self._tx_code[none]
            ok &= ~none
        if self.model is not None and self.x_start is not None and ok.any():
            for _, sel in self._chunks(np.flatnonzero(ok)):
                pred, _ = self.predict(self.x_start, sel, jac=False)
                codes[sel[~np.all(np.isfinite(pred), axis=1)]] = 2
        self._usable = (key, words, codes)
        return list(self._usable[1]), codes.copy()

    def prepare_final(self, x: np.ndarray, idx: np.ndarray) -> None:
        self.set_whitener(x, idx)

    def rejection_components(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, tuple[str, ...], int,
                                                                            np.ndarray | None]:
        Z = np.empty((len(idx), 2))
        self._normalised(x, idx, Z=Z)           # zr, za side by side (no copy)
        if self.model is None:
            return Z, ("range", "angle"), 3, None
        bad = ~np.all(np.isfinite(Z), axis=1)
        return np.where(bad[:, None], 0.0, Z), ("range", "angle"), 3, bad
