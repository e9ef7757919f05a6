"""Joint least-squares calibration from all fixes of any pattern (conventions.md model).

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

Weights: the residual measured - predicted of each fix (frame t) is whitened with the
fix covariance Sigma = s_r^2 u u^T + (rho s_a)^2 (I - u u^T), whose inverse square root
is u u^T / s_r + (I - u u^T) / (rho s_a). u and rho are the measured fix's in the robust
stage and the predicted fix's (at the current estimate) in the final stage: the measured
direction carries the angular noise and would bias the ranges (see FixBlock.set_whitener).
Optionally the heading, pitch, roll and GNSS noise is propagated into each fix's
covariance (Sigma + G S_att G^T + H S_gnss H^T); the fix is then whitened by the inverse
Cholesky factor.

Fit, in three stages (see docs/least-squares.md):

1. a robust fit (Huber, or Huber then Cauchy) by Levenberg-Marquardt on iteratively
   re-weighted normal equations; the loss acts on each fix's Mahalanobis norm
   m_i = |Sigma^(-1/2) e_i| (a chi with 3 degrees of freedom for a good fix);
2. rejection: a fix whose range residual / s_r or angular residual / (rho s_a), both
   divided by the robust a-posteriori scale (from the median squared norm, never below
   0.1), exceeds ``reject_sigma`` is rejected
   (reason "range", "angle" or "range+angle"); fixes with non-finite values are
   rejected as "non_finite" before anything else;
3. weighted least squares (no robust loss) on the kept fixes, from the robust solution,
   re-checking the rejection until the kept set no longer changes.

The 1-sigma of each parameter is from the covariance (J^T W J)^-1 scaled by the
a-posteriori variance factor chi^2 / (m - p).

Extensibility: the objective is a list of residual blocks (:class:`FixBlock`, a USBL
fix block; :class:`PriorBlock`, Gaussian priors). Each block returns whitened residuals
(n_items, k) and their Jacobian (n_items, k, P) against the full parameter vector
:data:`PARAM_NAMES` (internal units: radians for angles, m, s, unitless scale). Another
observation type (e.g. acoustic ranges for a box-in) is one more block.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .. import _check
from ..frames import CONVENTION, attitude2C_nb, misalignment2C_bt, rot_x, rot_y, rot_z
from ..read.survey import Survey

__all__ = ["PARAM_NAMES", "LOSSES", "TRANSPONDER_MODES", "FixBlock", "PriorBlock", "LsqResult", "LsqCalibrator",
           "motion_rates", "fix_whitener", "WARN_SIGMA"]

log = logging.getLogger(__name__)

#: The full parameter vector (internal units: radians for the three angles).
PARAM_NAMES = ("alpha_deg", "beta_deg", "gamma_deg", "transponder_e_m", "transponder_n_m", "transponder_u_m",
               "range_scale", "lever_x_m", "lever_y_m", "lever_z_m", "latency_s",
               "travel_time_bias_s", "sound_speed_scale")   # the last two: travel-time blocks (estimate/joint.py)
_I_ANG, _I_T, _I_S, _I_L, _I_TAU = slice(0, 3), slice(3, 6), 6, slice(7, 10), 10
LOSSES = ("huber", "cauchy", "linear")
TRANSPONDER_MODES = ("free", "fixed", "prior")
METHOD = "lsq"
_CHI2_3_MEDIAN = 2.365974   # median of a chi-square with 3 degrees of freedom

# skew matrices of the unit axes: K_a v = e_a x v
_KX = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_KY = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_KZ = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def _mtv(C: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ji,...j->...i", C, v)


def motion_rates(survey: Survey) -> tuple[np.ndarray, np.ndarray]:
    """Per-line finite-difference rates at the fix epochs (numpy.gradient within each line).

    Returns (v_n, att_rate): the antenna velocity in n (N, 3), m/s, and the rates of
    (heading, pitch, roll) (N, 3) in deg/s (heading unwrapped first). A line of one fix
    has zero rates.
    """
    n = len(survey)
    v = np.zeros((n, 3))
    w = np.zeros((n, 3))
    for _, idx in survey.line_indices().items():
        if len(idx) < 2:
            continue
        t = survey.time[idx]
        v[idx] = np.gradient(survey.p_n[idx], t, axis=0)
        att = np.column_stack([np.unwrap(survey.heading[idx], period=360.0), survey.pitch[idx], survey.roll[idx]])
        w[idx] = np.gradient(att, t, axis=0)
    return v, w


def fix_whitener(r_t: np.ndarray, sigma_range_m: float, sigma_angle_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors u (N, 3) in t, slant ranges rho (N,) and the across-line-of-sight sigma
    rho * s_a (N,) of the fixes r_t, for Sigma^(-1/2) = u u^T/s_r + (I - u u^T)/(rho s_a)."""
    rho = np.linalg.norm(r_t, axis=1)
    u = r_t / np.where(rho > 0, rho, 1.0)[:, None]
    return u, rho, rho * sigma_angle_rad


class FixBlock:
    """The USBL fixes as a residual block: whitened (measured - predicted) per fix.

    ``robust = True``: its items (fixes) take the robust loss and can be rejected.
    """

    robust = True
    k = 3

    def __init__(self, survey: Survey, sigma_range_m: float, sigma_angle_deg: float, with_rates: bool = True,
                 nav_sigma=None):
        """nav_sigma: optional (heading, pitch, roll in deg; GNSS E, N, U in m) 1-sigmas of the
        navigation and attitude, propagated into each fix's covariance (0 or None: the
        USBL noise model alone)."""
        if not (sigma_range_m > 0 and sigma_angle_deg > 0):
            raise ValueError(f"sigma_range_m and sigma_angle_deg must be positive, got {sigma_range_m}, {sigma_angle_deg}")
        self.p = np.asarray(survey.p_n, dtype=float)
        self.att_deg = np.column_stack([survey.heading, survey.pitch, survey.roll]).astype(float)
        self.r = np.asarray(survey.r_t, dtype=float)
        self.sigma_range_m = float(sigma_range_m)
        self.sigma_angle_rad = math.radians(sigma_angle_deg)
        self.u, self.rho, sig_a = fix_whitener(self.r, self.sigma_range_m, self.sigma_angle_rad)
        self.inv_r = 1.0 / self.sigma_range_m
        self.inv_a = 1.0 / np.where(sig_a > 0, sig_a, np.inf)
        self.rho_measured = self.rho.copy()
        if with_rates:
            self.v, self.w_deg = motion_rates(survey)
        else:
            self.v, self.w_deg = np.zeros_like(self.p), np.zeros_like(self.att_deg)
        self.C_nb0 = attitude2C_nb(*self.att_deg.T)
        self.n = len(self.r)
        self._cache = []
        ns = np.zeros(6) if nav_sigma is None else np.asarray(nav_sigma, dtype=float).reshape(6)
        if np.any(ns < 0) or not np.all(np.isfinite(ns)):
            raise ValueError(f"navigation sigmas must be finite and >= 0, got {ns}")
        self.var_att = np.deg2rad(ns[:3]) ** 2
        self.var_gnss = ns[3:] ** 2
        self.nav_noise = bool(np.any(ns > 0))
        self.x_nav: np.ndarray | None = None

    def set_nav_point(self, x: np.ndarray) -> None:
        """The parameters at which the navigation noise is propagated into the fix covariance."""
        self.x_nav = np.array(x, dtype=float)
        self._cache = []

    def _nav_covariance(self, sl, u, rho_a) -> np.ndarray:
        """Full fix covariance (n, 3, 3) in t: USBL + G Sigma_att G^T + H Sigma_gnss H^T at x_nav,
        G = d r / d(heading, pitch, roll), H = d r / d p = -s C_bt^T C_nb^T."""
        x = self.x_nav
        C_bt = misalignment2C_bt(*x[_I_ANG], degrees=False)
        s = x[_I_S]
        att = np.deg2rad(self.att_deg[sl])
        C = self.C_nb0[sl]
        dT = x[_I_T] - self.p[sl]
        dCs = (-(_KZ @ C), rot_z(-att[:, 0]) @ _KX @ rot_x(att[:, 1]) @ rot_y(att[:, 2]), C @ _KY)
        Sig = (self.sigma_range_m ** 2 - rho_a[:, None, None] ** 2) * (u[:, :, None] * u[:, None, :]) \
            + np.eye(3) * (rho_a ** 2)[:, None, None]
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
        C_nbT = np.ascontiguousarray(np.transpose(self.C_nb0[sl], (0, 2, 1)))
        p = self.p[sl]
        u, ia = self.u[sl], self.inv_a[sl]
        if self.nav_noise and self.x_nav is not None:
            W = np.linalg.inv(np.linalg.cholesky(self._nav_covariance(sl, u, 1.0 / ia)))
        else:
            W = (u[:, :, None] * u[:, None, :]) * (self.inv_r - ia)[:, None, None] + np.eye(3) * ia[:, None, None]
        view = {"p": p, "v": self.v[sl], "w": np.deg2rad(self.w_deg[sl]), "att": np.deg2rad(self.att_deg[sl]),
                "C_nb": self.C_nb0[sl], "C_nbT": C_nbT, "C_nbT_p": np.matmul(C_nbT, p[:, :, None])[:, :, 0],
                "r": self.r[sl], "W": W}
        self._cache = [(idx, view)] + self._cache[:2]
        return view

    def predict(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True, cols=None):
        """Predicted fixes (n, 3) in t and, with ``jac``, their Jacobian (n, 3, P) on PARAM_NAMES
        (all P columns; with ``cols`` (indices) only those columns, in that order)."""
        V = self._view(idx)
        a, b, g = x[_I_ANG]
        T, s, lev, tau = x[_I_T], x[_I_S], x[_I_L], x[_I_TAU]
        if tau != 0.0:
            att = V["att"] + tau * V["w"]
            C_nb = attitude2C_nb(*att.T, degrees=False)
            p = V["p"] + tau * V["v"]
            C_nbT = np.transpose(C_nb, (0, 2, 1))
            dT = T - p                                   # n
            d_b = _mtv(C_nb, dT) - lev                   # b
        else:
            att, C_nb, C_nbT, p = V["att"], V["C_nb"], V["C_nbT"], V["p"]
            d_b = C_nbT @ T - V["C_nbT_p"] - lev         # C_nb^T (T - p) - l, b
        Rz, Rx, Ry = rot_z(a), rot_x(b), rot_y(g)
        C_bt = Rz @ Rx @ Ry
        q = d_b @ C_bt                               # C_bt^T d_b, t
        r = s * q
        if not jac:
            return r, None
        n = len(p)
        cols = list(range(len(PARAM_NAMES))) if cols is None else [int(c) for c in cols]
        J = np.empty((n, 3, len(cols)))
        for j, c in enumerate(cols):
            if c == 0:      # d(C_bt^T)/da = -C_bt^T K_z
                J[:, :, j] = -s * ((d_b @ _KZ.T) @ C_bt)
            elif c == 1:    # d(C_bt^T)/db = -Ry^T Rx^T K_x Rz^T
                J[:, :, j] = -s * ((((d_b @ Rz) @ _KX.T) @ Rx) @ Ry)
            elif c == 2:    # d(C_bt^T)/dg = -Ry^T K_y Rx^T Rz^T
                J[:, :, j] = -s * ((((d_b @ Rz) @ Rx) @ _KY.T) @ Ry)
            elif c in (3, 4, 5):   # s C_bt^T C_nb^T, column c - 3
                J[:, :, j] = s * (C_nbT[:, :, c - 3] @ C_bt)
            elif c == _I_S:
                J[:, :, j] = q
            elif c in (7, 8, 9):   # -s C_bt^T
                J[:, :, j] = -s * C_bt.T[:, c - 7]
            elif c != _I_TAU:   # travel-time parameters (estimate/joint.py): no effect on fixes
                J[:, :, j] = 0.0
            else:           # latency: dC_nb/dtau = hdot dC/dh + pdot dC/dp + rdot dC/dr, dp/dtau = v
                w = V["w"]
                dC = (-w[:, 0, None, None] * (_KZ @ C_nb)
                      + w[:, 1, None, None] * (rot_z(-att[:, 0]) @ _KX @ rot_x(att[:, 1]) @ rot_y(att[:, 2]))
                      + w[:, 2, None, None] * (C_nb @ _KY))
                dd = _mtv(dC, T - p) - _mtv(C_nb, V["v"])
                J[:, :, j] = s * (dd @ C_bt)
        return r, J

    def set_whitener(self, x: np.ndarray, idx: np.ndarray) -> None:
        """Take u and rho of Sigma from the fixes predicted at ``x`` (rows ``idx``).

        The measured direction carries the angular noise, and projecting the noise on it
        biases the range residual by about |n_perp|^2 / rho (a systematic 1-2 cm at 300 m);
        the predicted direction does not."""
        pred, _ = self.predict(x, idx, jac=False)
        u, rho, sig_a = fix_whitener(pred, self.sigma_range_m, self.sigma_angle_rad)
        self.u[idx], self.rho[idx] = u, rho
        self.inv_a[idx] = 1.0 / np.where(sig_a > 0, sig_a, np.inf)
        self.set_nav_point(x)

    def residuals(self, x: np.ndarray, idx: np.ndarray, jac: bool = True, cols=None):
        """Whitened residuals (n, 3) of measured - predicted and their Jacobian (n, 3, P)
        (P = all parameters, or the columns ``cols``)."""
        pred, J = self.predict(x, idx, jac, cols)
        V = self._view(idx)
        W = V["W"]
        ew = np.matmul(W, (V["r"] - pred)[:, :, None])[:, :, 0]
        Jw = None if J is None else -np.matmul(W, J)
        return ew, Jw

    def components(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw residuals (n, 3) in t, and normalised range and angular residuals (n,)."""
        pred, _ = self.predict(x, idx, jac=False)
        e = self.r[idx] - pred
        u = self.u[idx]
        along = np.einsum("ni,ni->n", u, e)
        across = np.linalg.norm(e - along[:, None] * u, axis=1)
        return e, np.abs(along) * self.inv_r, across * self.inv_a[idx]


class PriorBlock:
    """Gaussian priors: residual (x_j - mean_j) / sigma_j for the parameters ``index``."""

    robust = False
    k = 1

    def __init__(self, index, mean, sigma, label: str = "prior"):
        self.index = np.atleast_1d(np.asarray(index, dtype=int))
        self.mean = np.atleast_1d(np.asarray(mean, dtype=float))
        self.sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        if np.any(~(self.sigma > 0)):
            raise ValueError(f"{label}: prior sigmas must be positive, got {self.sigma}")
        self.label = label
        self.n = len(self.index)

    def residuals(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True, cols=None):
        r = ((x[self.index] - self.mean) / self.sigma)[:, None]
        J = np.zeros((self.n, 1, len(PARAM_NAMES)))
        J[np.arange(self.n), 0, self.index] = -1.0 / self.sigma   # residual = (mean - x)/sigma convention: -d/dx
        return -r, (J if cols is None else J[:, :, cols])


def _robust_rho(s: np.ndarray, loss: str, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Robust cost rho(s) and weight rho'(s) of squared norms s (scipy's conventions)."""
    if loss == "linear":
        return s, np.ones_like(s)
    if loss == "huber":
        c2 = c * c
        big = s > c2
        rs = np.sqrt(np.where(big, s, c2))
        return np.where(big, 2 * c * rs - c2, s), np.where(big, c / rs, 1.0)
    if loss == "cauchy":
        c2 = c * c
        return c2 * np.log1p(s / c2), 1.0 / (1.0 + s / c2)
    raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")


@dataclass
class LsqResult:
    """A joint least-squares calibration (the least-squares JSON contract).

    parameters/sigma: free parameters in output units (degrees for the angles);
    correlation: names and matrix; covariance: (p, p) in output units.
    """

    alpha_deg: float
    beta_deg: float
    gamma_deg: float
    parameters: dict
    sigma: dict
    correlation_names: list
    correlation: np.ndarray
    covariance: np.ndarray
    transponder_n: tuple
    lever_arm_b: tuple
    range_scale: float
    latency_s: float
    residuals: dict
    rejected: dict
    lines: list
    warnings: list
    iterations: int
    converged: bool
    variance_factor: float
    used_mask: np.ndarray = field(repr=False, default=None)
    reasons: np.ndarray = field(repr=False, default=None)
    settings: dict = field(default_factory=dict)
    method: str = METHOD
    convention: str = CONVENTION

    @property
    def C_bt(self) -> np.ndarray:
        return misalignment2C_bt(self.alpha_deg, self.beta_deg, self.gamma_deg)

    def to_dict(self) -> dict:
        from .. import __version__
        return {
            "alpha_deg": self.alpha_deg, "beta_deg": self.beta_deg, "gamma_deg": self.gamma_deg,
            "method": self.method, "convention": self.convention,
            "parameters": dict(self.parameters), "sigma": dict(self.sigma),
            "correlation": {"names": list(self.correlation_names),
                            "matrix": [[float(v) for v in row] for row in self.correlation]},
            "residuals": self.residuals, "rejected": self.rejected,
            "transponder_n": [float(v) for v in self.transponder_n], "lever_arm_b": [float(v) for v in self.lever_arm_b],
            "range_scale": float(self.range_scale), "latency_s": float(self.latency_s),
            "variance_factor": float(self.variance_factor), "iterations": int(self.iterations),
            "converged": bool(self.converged), "settings": self.settings,
            "warnings": list(self.warnings), "usblcal_version": __version__, "lines": self.lines,
        }


#: Default bounds above which a parameter's 1-sigma is reported as poorly determined.
WARN_SIGMA = {"angle_deg": 0.05, "transponder_m": 0.5, "range_scale": 0.002, "lever_m": 0.5, "latency_s": 0.005}


def _to_output(x: np.ndarray) -> np.ndarray:
    y = np.array(x, dtype=float)
    y[_I_ANG] = np.rad2deg(y[_I_ANG])
    return y


def _sigmas(name: str, value, rng):
    """None, one 1-sigma for all three components, or three (each inside ``rng``)."""
    if value is None:
        return None
    if np.ndim(value) == 0:
        return _check.number(name, value, rng)
    return _check.vector(name, value, rng)


class LsqCalibrator:
    """Joint least-squares USBL calibration (see the module docstring for the model).

    Parameters
    ----------
    estimate_transponder: "free" (start at the given position), "fixed" or "prior"
        (free with the prior sigmas ``transponder_sigma`` (E, N, U) in m about the given one).
    range_scale: estimate a range scale factor (sound-speed error).
    lever_arm: estimate the lever arm (b) with the prior ``lever_arm_sigma`` (m, scalar or 3;
        None: no prior, rarely determinable).
    latency: estimate a USBL-to-navigation latency (s).
    sigma_range_m, sigma_angle_deg: the USBL noise model (conventions.md).
    sigma_heading_deg, sigma_pitch_deg, sigma_roll_deg, sigma_gnss_h_m, sigma_gnss_v_m: optional
        navigation and attitude noise, propagated into each fix's covariance (default 0:
        the USBL model alone, as conventions.md).
    loss: "huber", "cauchy" or "linear"; loss_scale: its scale in units of the fix's
        Mahalanobis norm (a good fix has about sqrt(3)).
    reject_sigma: rejection bound on the normalised range and angular residuals.
    max_iter, tol: Levenberg-Marquardt limits; stop when the step's predicted cost
        decrease sqrt(d^T A d) is below ``tol`` (d in units of the formal sigmas).
    warn_sigma: overrides of :data:`WARN_SIGMA`; warn_correlation: |r| above which a
        pair of parameters is reported as not separable.
    start_deg: starting (alpha, beta, gamma).

    Fitted: ``result_`` (:class:`LsqResult`), ``parameters_`` / ``sigma_`` (dicts, output
    units), ``covariance_``, ``correlation_``, ``misalignment_``, ``C_bt_``, ``x_`` (full
    internal vector), ``free_`` (names of the free parameters).
    """

    def __init__(self, estimate_transponder: str = "free", transponder_sigma=None, range_scale: bool = False,
                 lever_arm: bool = False, lever_arm_sigma=0.1, latency: bool = False, sigma_range_m: float = 0.2,
                 sigma_angle_deg: float = 0.25, loss: str = "huber", loss_scale: float = 3.0,
                 reject_sigma: float = 4.0, max_iter: int = 50, tol: float = 1e-7, warn_sigma: dict | None = None,
                 warn_correlation: float = 0.95, start_deg=(0.0, 0.0, 0.0), sigma_heading_deg: float = 0.0,
                 sigma_pitch_deg: float = 0.0, sigma_roll_deg: float = 0.0, sigma_gnss_h_m: float = 0.0,
                 sigma_gnss_v_m: float = 0.0):
        c = _check
        self.estimate_transponder = c.choice("estimate_transponder", estimate_transponder, TRANSPONDER_MODES)
        if estimate_transponder == "prior" and transponder_sigma is None:
            raise ValueError("estimate_transponder='prior' needs transponder_sigma=(sE, sN, sU) in m")
        self.transponder_sigma = _sigmas("transponder_sigma", transponder_sigma, c.PRIOR_SIGMA_M)
        self.range_scale = c.flag("range_scale", range_scale)
        self.lever_arm = c.flag("lever_arm", lever_arm)
        self.lever_arm_sigma = _sigmas("lever_arm_sigma", lever_arm_sigma, c.SIGMA_M)
        self.latency = c.flag("latency", latency)
        self.sigma_range_m = c.number("sigma_range_m", sigma_range_m, c.SIGMA_M)
        self.sigma_angle_deg = c.number("sigma_angle_deg", sigma_angle_deg, c.SIGMA_ANGLE_DEG)
        self.loss = c.choice("loss", loss, LOSSES)
        self.loss_scale = c.number("loss_scale", loss_scale, c.K_SIGMA)
        self.reject_sigma = c.number("reject_sigma", reject_sigma, c.K_SIGMA)
        self.max_iter = c.integer("max_iter", max_iter, c.ITERATIONS)
        self.tol = c.number("tol", tol, c.TOL)
        if warn_sigma is not None and not isinstance(warn_sigma, dict):
            raise ValueError(f"warn_sigma must be a dict of {sorted(WARN_SIGMA)}, got {warn_sigma!r}")
        unknown = sorted(set(warn_sigma or {}) - set(WARN_SIGMA))
        if unknown:
            raise ValueError(f"warn_sigma: unknown key(s) {unknown}; known: {sorted(WARN_SIGMA)}")
        self.warn_sigma = {**WARN_SIGMA, **{k: c.number(f"warn_sigma[{k!r}]", v, c.POSITIVE)
                                            for k, v in (warn_sigma or {}).items()}}
        self.warn_correlation = c.number("warn_correlation", warn_correlation, c.CORRELATION)
        self.start_deg = c.vector("start_deg", start_deg, c.ANGLE_DEG)
        self.sigma_heading_deg = c.number("sigma_heading_deg", sigma_heading_deg, c.NAV_SIGMA_DEG)
        self.sigma_pitch_deg = c.number("sigma_pitch_deg", sigma_pitch_deg, c.NAV_SIGMA_DEG)
        self.sigma_roll_deg = c.number("sigma_roll_deg", sigma_roll_deg, c.NAV_SIGMA_DEG)
        self.sigma_gnss_h_m = c.number("sigma_gnss_h_m", sigma_gnss_h_m, c.NAV_SIGMA_M)
        self.sigma_gnss_v_m = c.number("sigma_gnss_v_m", sigma_gnss_v_m, c.NAV_SIGMA_M)

    def nav_sigma(self) -> tuple:
        """(heading, pitch, roll deg; GNSS E, N, U m) 1-sigmas propagated into the fix covariance."""
        return (self.sigma_heading_deg, self.sigma_pitch_deg, self.sigma_roll_deg,
                self.sigma_gnss_h_m, self.sigma_gnss_h_m, self.sigma_gnss_v_m)

    # ----------------------------------------------------------------- set-up
    def free_names(self) -> list[str]:
        names = list(PARAM_NAMES[:3])
        if self.estimate_transponder != "fixed":
            names += list(PARAM_NAMES[3:6])
        if self.range_scale:
            names.append("range_scale")
        if self.lever_arm:
            names += list(PARAM_NAMES[7:10])
        if self.latency:
            names.append("latency_s")
        return names

    def start_vector(self, transponder_n, lever_arm_b) -> np.ndarray:
        x = np.zeros(len(PARAM_NAMES))
        x[_I_ANG] = np.deg2rad(self.start_deg)
        x[_I_T] = np.asarray(transponder_n, dtype=float).reshape(3)
        x[_I_S] = 1.0
        x[_I_L] = np.asarray(lever_arm_b, dtype=float).reshape(3)
        return x

    def blocks(self, survey: Survey, transponder_n, lever_arm_b) -> list:
        """The residual blocks of this configuration: fixes, then the priors."""
        out: list = [FixBlock(survey, self.sigma_range_m, self.sigma_angle_deg, with_rates=self.latency,
                              nav_sigma=self.nav_sigma())]
        if self.estimate_transponder == "prior":
            sig = np.broadcast_to(np.asarray(self.transponder_sigma, dtype=float), (3,))
            out.append(PriorBlock(np.arange(3, 6), transponder_n, sig, "transponder prior"))
        if self.lever_arm and self.lever_arm_sigma is not None:
            sig = np.broadcast_to(np.asarray(self.lever_arm_sigma, dtype=float), (3,))
            out.append(PriorBlock(np.arange(7, 10), lever_arm_b, sig, "lever-arm prior"))
        return out

    # ----------------------------------------------------------------- solver
    def _assemble(self, blocks, items, x, free, loss, jac=True):
        """Stacked weighted residuals and Jacobian (free columns), robust cost, per-item s."""
        rs, Js, cost, s_fix = [], [], 0.0, None
        for blk, idx in zip(blocks, items):
            r, J = blk.residuals(x, idx, jac, free)
            s = np.einsum("nk,nk->n", r, r)
            if blk.robust:
                rho, wt = _robust_rho(s, loss, self.loss_scale)
                s_fix = s
            else:
                rho, wt = s, np.ones_like(s)
            cost += float(rho.sum())
            sw = np.sqrt(wt)
            rs.append((r * sw[:, None]).ravel())
            if jac:
                Js.append((J * sw[:, None, None]).reshape(-1, len(free)))
        r = np.concatenate(rs)
        J = np.concatenate(Js) if jac else None
        return r, J, cost, s_fix

    def _lm(self, blocks, items, x, free, loss, tol=None):
        """Levenberg-Marquardt (IRLS for robust losses) from x; returns (x, iterations, converged)."""
        tol = self.tol if tol is None else tol
        lam = 1e-6
        r, J, cost, _ = self._assemble(blocks, items, x, free, loss)
        for it in range(1, self.max_iter + 1):
            A = J.T @ J
            g = J.T @ r
            D = np.diag(A).copy()
            D[D <= 0] = 1.0
            accepted = False
            for _ in range(30):
                try:
                    delta = -np.linalg.solve(A + lam * np.diag(D), g)
                except np.linalg.LinAlgError:
                    lam *= 10.0
                    continue
                x_new = x.copy()
                x_new[free] += delta
                _, _, cost_new, _ = self._assemble(blocks, items, x_new, free, loss, jac=False)
                if cost_new <= cost or not np.isfinite(cost):
                    accepted = True
                    break
                lam *= 10.0
            if not accepted:
                return x, it, True    # no descent possible: at the minimum to machine precision
            pred = float(np.sqrt(max(delta @ A @ delta, 0.0)))
            x = x_new
            r, J, cost, _ = self._assemble(blocks, items, x, free, loss)
            lam = max(lam / 10.0, 1e-12)
            if pred < tol:
                return x, it, True
        return x, self.max_iter, False

    def _reject(self, blk: FixBlock, x: np.ndarray, finite: np.ndarray, kept: np.ndarray):
        """Per-fix rejection reasons at x ("" = kept) over the finite fixes."""
        idx = np.flatnonzero(finite)
        _, zr, za = blk.components(x, idx)
        kept_local = kept[idx]
        s = zr ** 2 + za ** 2
        scale = math.sqrt(float(np.median(s[kept_local])) / _CHI2_3_MEDIAN) if kept_local.any() else 1.0
        scale = max(scale, 0.1) if math.isfinite(scale) else 1.0   # noise-free data: do not reject round-off
        bound = self.reject_sigma * scale
        reasons = np.full(blk.n, "", dtype=object)
        reasons[~finite] = "non_finite"
        br, ba = zr > bound, za > bound
        loc = np.where(br & ba, "range+angle", np.where(br, "range", np.where(ba, "angle", "")))
        reasons[idx] = loc
        return reasons, scale

    # -------------------------------------------------------------------- fit
    def fit(self, survey: Survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0)) -> "LsqCalibrator":
        """Calibrate from every fix of ``survey``.

        transponder_n: (E, N, U) in n: the starting value (free), the prior mean
        (prior) or the known position (fixed). lever_arm_b: antenna -> transceiver (b),
        the known value or the prior mean.
        """
        transponder_n = _check.vector("transponder_n", transponder_n, _check.POSITION_N)
        lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
        x0 = self.start_vector(transponder_n, lever_arm_b)
        names = self.free_names()
        free = np.array([PARAM_NAMES.index(n) for n in names])
        blocks = self.blocks(survey, transponder_n, lever_arm_b)
        fb: FixBlock = blocks[0]
        fb.set_nav_point(x0)
        arrays = np.column_stack([fb.p, fb.att_deg, fb.r])
        finite = np.all(np.isfinite(arrays), axis=1) & (fb.rho > 0)
        if self.latency:
            finite &= np.all(np.isfinite(fb.v), axis=1) & np.all(np.isfinite(fb.w_deg), axis=1)
        if finite.sum() * 3 <= len(free):
            raise ValueError(f"{survey.source}: only {int(finite.sum())} usable fixes for {len(free)} parameters")
        others = [np.arange(b.n) for b in blocks[1:]]
        # stage 1 and 2: robust fit on all finite fixes
        kept = finite.copy()
        x, iters, conv = x0, 0, True
        stages = ["linear"] if self.loss == "linear" else (["huber"] if self.loss == "huber" else ["huber", "cauchy"])
        for loss in stages:
            # the robust stages only prepare the rejection: a loose tolerance is enough
            x, k, conv = self._lm(blocks, [np.flatnonzero(kept)] + others, x, free, loss, tol=max(self.tol, 1e-3))
            iters += k
        # stage 3: reject, refit by plain weighted least squares until the kept set is stable
        reasons = np.full(fb.n, "", dtype=object)
        fin_idx = np.flatnonzero(finite)
        for round_ in range(10):
            # the whitener moves with x only to second order: once the kept set is stable
            # after a weighted least-squares pass, the estimate is final
            fb.set_whitener(x, fin_idx)
            reasons, robust_scale = self._reject(fb, x, finite, kept)
            new_kept = reasons == ""
            if new_kept.sum() * 3 <= len(free):
                raise ValueError(f"{survey.source}: rejection left only {int(new_kept.sum())} fixes")
            if round_ > 0 and np.array_equal(new_kept, kept):
                break
            kept = new_kept
            x, k, conv = self._lm(blocks, [np.flatnonzero(kept)] + others, x, free, "linear")
            iters += k
        self._finish(survey, blocks, others, x, free, names, kept, reasons, iters, conv, transponder_n, lever_arm_b)
        return self

    def information(self, survey: Survey, x_full, transponder_n=None, lever_arm_b=None, mask=None) -> tuple[np.ndarray, list[str]]:
        """Fisher information J^T W J (free parameters, internal units) at ``x_full``.

        Priors are centred on transponder_n / lever_arm_b (default: x_full's)."""
        x_full = np.asarray(x_full, dtype=float)
        T = x_full[_I_T] if transponder_n is None else transponder_n
        lev = x_full[_I_L] if lever_arm_b is None else lever_arm_b
        names = self.free_names()
        free = np.array([PARAM_NAMES.index(n) for n in names])
        blocks = self.blocks(survey, T, lev)
        blocks[0].set_nav_point(x_full)
        items = [np.arange(len(survey)) if mask is None else np.flatnonzero(mask)] + [np.arange(b.n) for b in blocks[1:]]
        _, J, _, _ = self._assemble(blocks, items, x_full, free, "linear")
        return J.T @ J, names

    def _finish(self, survey, blocks, others, x, free, names, kept, reasons, iters, conv, T0, L0):
        fb: FixBlock = blocks[0]
        items = [np.flatnonzero(kept)] + others
        r, J, cost, _ = self._assemble(blocks, items, x, free, "linear")
        m, p = len(r), len(free)
        A = J.T @ J
        dof = m - p
        vf = float(r @ r) / dof if dof > 0 else float("nan")
        warnings: list[str] = []
        # scale columns to unit diagonal for a well-conditioned inverse
        d = np.sqrt(np.where(np.diag(A) > 0, np.diag(A), 1.0))
        As = A / np.outer(d, d)
        w_eig = np.linalg.eigvalsh(As)
        if w_eig[0] <= 1e-13 * w_eig[-1]:
            warnings.append("the normal equations are singular: some parameters are not determined at all by this "
                            "pattern (see the correlations); their sigmas are from a pseudo-inverse and meaningless")
            Ainv = np.linalg.pinv(As) / np.outer(d, d)
        else:
            Ainv = np.linalg.inv(As) / np.outer(d, d)
        cov_int = Ainv * (vf if np.isfinite(vf) else 1.0)
        conv_scale = np.ones(p)
        for j, nm in enumerate(names):
            if nm in PARAM_NAMES[:3]:
                conv_scale[j] = 180.0 / math.pi
        cov = cov_int * np.outer(conv_scale, conv_scale)
        sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sig, sig)
        corr = np.where(np.isfinite(corr), corr, 0.0)
        xo = _to_output(x)
        params = {nm: float(xo[PARAM_NAMES.index(nm)]) for nm in names}
        sigma = {nm: float(sig[j]) for j, nm in enumerate(names)}
        # residuals of the kept fixes, frame t
        e_all, _, _ = fb.components(x, np.arange(fb.n))
        e = e_all[kept]
        rho_k = fb.rho_measured[kept]
        rms = np.sqrt((e ** 2).mean(axis=0)) if len(e) else np.full(3, np.nan)
        mean_rho = float(rho_k.mean()) if len(e) else float("nan")
        residuals = {"rms_m": dict(zip("xyz", map(float, rms))),
                     "rms_pct_slant_range": dict(zip("xyz", (float(100 * v / mean_rho) for v in rms))),
                     "mean_slant_range_m": mean_rho, "n_used": int(kept.sum())}
        by_reason: dict[str, int] = {}
        for rsn in reasons[~kept]:
            by_reason[str(rsn)] = by_reason.get(str(rsn), 0) + 1
        rejected = {"total": int((~kept).sum()), "by_reason": by_reason, "bound_sigma": self.reject_sigma}
        # per-line summaries
        lines = []
        for lab, idx in survey.line_indices().items():
            k = kept[idx]
            ek = e_all[idx][k]
            lines.append({"line": lab, "n_fixes": int(len(idx)), "n_used": int(k.sum()),
                          "n_rejected": int((~k).sum()),
                          "rms_m": dict(zip("xyz", (float(v) for v in (np.sqrt((ek ** 2).mean(axis=0)) if len(ek)
                                                                       else np.full(3, np.nan))))),
                          "mean_slant_range_m": float(fb.rho_measured[idx][k].mean()) if k.any() else None})
        for ln in lines:
            ln["rms_m"] = {a: (v if math.isfinite(v) else None) for a, v in ln["rms_m"].items()}
        warnings += self.warnings_for(names, sigma, corr)
        if not conv:
            warnings.append(f"the least-squares iteration did not converge in {self.max_iter} iterations")
        if rejected["total"] > 0.2 * fb.n:
            warnings.append(f"{rejected['total']} of {fb.n} fixes rejected (more than 20 %): check the noise model "
                            "(--sigma-range, --sigma-angle), the transponder start and the data")
        for w in warnings:
            log.info(w)
        settings = {"estimate_transponder": self.estimate_transponder,
                    "transponder_sigma": (None if self.transponder_sigma is None
                                          else [float(v) for v in np.broadcast_to(np.asarray(self.transponder_sigma, float), (3,))]),
                    "range_scale": self.range_scale, "lever_arm": self.lever_arm,
                    "lever_arm_sigma": (None if self.lever_arm_sigma is None
                                        else [float(v) for v in np.broadcast_to(np.asarray(self.lever_arm_sigma, float), (3,))]),
                    "latency": self.latency, "sigma_range_m": self.sigma_range_m,
                    "sigma_angle_deg": self.sigma_angle_deg, "loss": self.loss, "loss_scale": self.loss_scale,
                    "reject_sigma": self.reject_sigma, "nav_sigma": list(self.nav_sigma())}
        self.x_ = x
        self.free_ = names
        self.result_ = LsqResult(
            alpha_deg=float(xo[0]), beta_deg=float(xo[1]), gamma_deg=float(xo[2]), parameters=params, sigma=sigma,
            correlation_names=names, correlation=corr, covariance=cov, transponder_n=tuple(map(float, x[_I_T])),
            lever_arm_b=tuple(map(float, x[_I_L])), range_scale=float(x[_I_S]), latency_s=float(x[_I_TAU]),
            residuals=residuals, rejected=rejected, lines=lines, warnings=warnings, iterations=iters, converged=conv,
            variance_factor=vf, used_mask=kept, reasons=reasons, settings=settings)
        self.parameters_ = params
        self.sigma_ = sigma
        self.covariance_ = cov
        self.correlation_ = corr
        self.misalignment_ = (float(xo[0]), float(xo[1]), float(xo[2]))
        self.C_bt_ = self.result_.C_bt

    def warnings_for(self, names, sigma, corr) -> list[str]:
        """Plain sentences for each poorly determined parameter (sigma above its bound, or
        |correlation| above ``warn_correlation``), given output-unit sigmas and correlations."""
        out = []
        ws = self.warn_sigma
        for nm in names:
            s = sigma[nm]
            if nm in PARAM_NAMES[:3]:
                bound, unit = ws["angle_deg"], "deg"
            elif nm.startswith("transponder"):
                bound, unit = ws["transponder_m"], "m"
            elif nm == "range_scale":
                bound, unit = ws["range_scale"], ""
            elif nm.startswith("lever"):
                bound, unit = ws["lever_m"], "m"
            elif nm == "sound_speed_scale":
                bound, unit = ws["range_scale"], ""
            else:
                bound, unit = ws["latency_s"], "s"
            if not s <= bound:
                out.append(f"{nm} is poorly determined: 1-sigma {s:.4g} {unit} exceeds {bound:g} {unit}".rstrip())
        p = len(names)
        for i in range(p):
            partners = [f"{names[j]} ({corr[i, j]:+.3f})" for j in range(i + 1, p)
                        if abs(corr[i, j]) > self.warn_correlation]
            if partners:
                out.append(f"{names[i]} is not separable with this pattern from {', '.join(partners)} (correlation "
                           f"above {self.warn_correlation:g}): add lines or headings in other directions, or fix one of them")
        if self.lever_arm:
            prior = None if self.lever_arm_sigma is None else np.broadcast_to(np.asarray(self.lever_arm_sigma, float), (3,))
            for k, nm in enumerate(PARAM_NAMES[7:10]):
                if prior is not None and sigma[nm] > 0.5 * prior[k]:
                    out.append(f"{nm} is weakly observable: its 1-sigma {sigma[nm]:.3g} m is more than half its prior "
                               f"{prior[k]:g} m, so the result mostly repeats the prior (measure the lever arm instead)")
        return out
