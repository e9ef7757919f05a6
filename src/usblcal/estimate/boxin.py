"""Box-in: transponder positions from two-way travel times, by robust least squares.

Model of one ping (frames of conventions.md; n = ENU grid, U up):

    P_tx = p_tx + C_nb,tx l            transducer at transmit (antenna p, lever arm l in b)
    P_rx = p_rx + C_nb,rx l            transducer at receive
    t    = (tau(P_tx, T) + tau(T, P_rx)) / k + b

tau is the one-way time of the sound-speed model (constant, harmonic mean or ray
tracing, :mod:`usblcal.correct.soundspeed`) through the profile, T the transponder, k a
sound-speed scale (the true speed is k times the profile) and b the transponder's
travel-time bias (its turn-around delay plus any fixed electronic delay). Unknowns: every
transponder's E, N, U; optionally b per transponder, k, and l.

The fit is Gauss-Newton / trust-region (scipy.optimize.least_squares) on residuals
normalised by the a-priori travel-time sigma, with a Huber or Cauchy loss; then one final
rejection of the pings whose normalised residual exceeds ``reject_at`` (normalised by the
larger of the a-priori sigma and the robust spread 1.4826 MAD of the residuals) and a plain
least-squares refit on the rest (with ``reject_at=None``, the robust fit is final). Covariance: sigma0^2 (J^T J)^-1 with sigma0^2 the a-posteriori variance factor.
"""

from __future__ import annotations

import json
import logging
import math
import os
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .. import _check
from ..correct.soundspeed import MODELS, make_model, mean_slowness
from ..frames import CONVENTION
from ..read.pings import Pings
from ..read.svp import SoundSpeedProfile

__all__ = ["LOSSES", "BoxIn", "BoxInResult", "TransponderFix", "PingObservations", "PingPartials",
           "load_boxin_transponder"]

log = logging.getLogger(__name__)

LOSSES = ("linear", "huber", "cauchy")
_DEFAULT_F_SCALE = {"linear": 1.0, "huber": 1.345, "cauchy": 2.385}
METHOD = "boxin"


@dataclass
class TransponderFix:
    """One solved transponder: position in n (E, N, U), 1-sigma (m), bias (s) and usage."""

    id: str
    transponder_n: tuple[float, float, float]
    sigma_n_m: tuple[float, float, float]
    depth_m: float
    travel_time_bias_s: float | None
    travel_time_bias_sigma_s: float | None
    n_pings: int
    n_used: int
    rms_s: float
    rms_m: float
    horizontal_offset_m: tuple[float, float]

    def to_dict(self) -> dict:
        return {"id": self.id, "transponder_n": list(self.transponder_n), "sigma_n_m": list(self.sigma_n_m),
                "depth_m": self.depth_m, "travel_time_bias_s": self.travel_time_bias_s,
                "travel_time_bias_sigma_s": self.travel_time_bias_sigma_s, "n_pings": self.n_pings,
                "n_used": self.n_used, "rms_s": self.rms_s, "rms_m": self.rms_m,
                "horizontal_offset_m": {"min": self.horizontal_offset_m[0], "max": self.horizontal_offset_m[1]}}


@dataclass
class BoxInResult:
    """A box-in: per-transponder fixes, the free parameters, their sigmas and correlation."""

    transponders: list[TransponderFix]
    parameters: dict
    sigma: dict
    correlation_names: list[str]
    correlation: np.ndarray
    sigma0: float
    rms_s: float
    rms_m: float
    n_used: int
    rejected: dict
    sound_speed_scale: float
    lever_arm_b: tuple[float, float, float]
    surface_height_m: float
    model: str
    settings: dict
    svp: dict
    warnings: list[str] = field(default_factory=list)
    converged: bool = True
    method: str = METHOD
    convention: str = CONVENTION

    def transponder(self, transponder_id: str | None = None) -> TransponderFix:
        """The fix of ``transponder_id`` (the only one when None and there is one)."""
        return _pick(self.transponders, transponder_id, "this box-in")

    def to_dict(self) -> dict:
        """The box-in JSON (docs/box-in.md), in the least-squares contract's style."""
        from .. import __version__
        d = {
            "method": self.method, "model": self.model, "convention": self.convention,
            "transponders": [t.to_dict() for t in self.transponders],
            "parameters": dict(self.parameters), "sigma": dict(self.sigma),
            "correlation": {"names": list(self.correlation_names),
                            "matrix": [[_num(v) for v in row] for row in self.correlation]},
            "residuals": {"rms_s": self.rms_s, "rms_m": self.rms_m, "sigma0": self.sigma0, "n_used": self.n_used},
            "rejected": self.rejected, "warnings": list(self.warnings), "converged": self.converged,
            "sound_speed_scale": self.sound_speed_scale, "lever_arm_b": list(self.lever_arm_b),
            "surface_height_m": self.surface_height_m, "svp": self.svp, "settings": self.settings,
            "usblcal_version": __version__,
        }
        if len(self.transponders) == 1:
            d["transponder_n"] = list(self.transponders[0].transponder_n)
        return d


def _num(v) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _pick(items, transponder_id, where):
    ids = [t["id"] if isinstance(t, dict) else t.id for t in items]
    if transponder_id is None:
        if len(items) != 1:
            raise ValueError(f"{where} has {len(items)} transponders ({', '.join(ids)}): say which with a transponder id")
        return items[0]
    if transponder_id not in ids:
        raise ValueError(f"{where} has no transponder {transponder_id!r}; it has {', '.join(ids)}")
    return items[ids.index(transponder_id)]


def load_boxin_transponder(path: str | os.PathLike, transponder_id: str | None = None) -> tuple[float, float, float]:
    """(E, N, U) of a transponder from a box-in JSON written by ``usblcal boxin --json``.

    With several transponders in the file, ``transponder_id`` picks one. Refuses a file
    in another convention or that is not a box-in result."""
    with open(path, encoding="utf-8") as fh:
        try:
            d = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not JSON ({exc})") from None
    if not isinstance(d, dict) or d.get("method") != METHOD or not isinstance(d.get("transponders"), list):
        raise ValueError(f"{path}: not a usblcal box-in result (needs method 'boxin' and a transponders list)")
    if d.get("convention", CONVENTION) != CONVENTION:
        raise ValueError(f"{path}: written in convention {d.get('convention')!r}, expected {CONVENTION!r}")
    t = _pick(d["transponders"], transponder_id, str(path))
    try:
        E, N, U = (float(v) for v in t["transponder_n"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: transponder {t.get('id')!r} has no numeric transponder_n [E, N, U]") from None
    return E, N, U


@dataclass
class PingPartials:
    """Partial derivatives of predicted two-way times (N,): d_T (N, 3) per m of the ping's
    transponder (n), d_scale (N,) per unit of the sound-speed scale, d_lever (N, 3) per m of
    the lever arm (b); the bias enters with 1. down, up: the one-way legs; tau: their sum (s)."""

    down: object
    up: object
    tau: np.ndarray
    d_T: np.ndarray | None = None
    d_scale: np.ndarray | None = None
    d_lever: np.ndarray | None = None


class PingObservations:
    """Pings prepared for prediction: the model t = (tau(P_tx, T) + tau(T, P_rx)) / k + b.

    Positions are kept relative to ``origin`` (the mean antenna position, U = 0) so that
    grid coordinates of 1e6 m lose no precision; transponder positions given to
    :meth:`predict` are relative to it too. ``sound_model``: a model of
    :mod:`usblcal.correct.soundspeed`.
    """

    def __init__(self, pings: Pings, sound_model, surface_height: float = 0.0, origin=None):
        self.ids = pings.transponder_ids
        lookup = {t: i for i, t in enumerate(self.ids)}
        self.tid = np.array([lookup[t] for t in pings.transponder], dtype=int)
        self.origin = (np.array([*np.mean(pings.p_tx[:, :2], axis=0), 0.0]) if origin is None
                       else np.asarray(origin, dtype=float).reshape(3))
        self.p_tx = pings.p_tx - self.origin
        self.p_rx = pings.p_rx - self.origin
        self.C_tx, self.C_rx = pings.C_nb_tx, pings.C_nb_rx
        self.tt = np.asarray(pings.travel_time, dtype=float)
        self.model = sound_model
        self.surface = float(surface_height)
        self.n = len(self.tt)

    def transducers(self, lever_b, rows):
        """Transducer positions at transmit and receive (relative to origin), (n, 3) each."""
        return (self.p_tx[rows] + np.einsum("nij,j->ni", self.C_tx[rows], lever_b),
                self.p_rx[rows] + np.einsum("nij,j->ni", self.C_rx[rows], lever_b))

    def predict(self, T, bias, k: float, lever_b, rows, jac: bool = True):
        """Predicted two-way times of ``rows`` (n,) and their :class:`PingPartials`.

        T (m, 3): every transponder (relative to origin), in the order of ``ids``;
        bias (m,) s; k the sound-speed scale; lever_b (3,) in b."""
        j = self.tid[rows]
        P_tx, P_rx = self.transducers(lever_b, rows)
        d = self.model.one_way(P_tx, T[j], self.surface)
        u = self.model.one_way(P_rx, T[j], self.surface)
        tau = d.time_s + u.time_s
        g = PingPartials(d, u, tau)
        if jac:
            g.d_T = (d.grad_b_n + u.grad_b_n) / k
            g.d_scale = -tau / (k * k)
            g.d_lever = (np.einsum("ni,nij->nj", d.grad_a_n, self.C_tx[rows])
                         + np.einsum("ni,nij->nj", u.grad_a_n, self.C_rx[rows])) / k
        return tau / k + np.asarray(bias)[j], g


class BoxIn:
    """Box-in estimator (settings here; :meth:`fit` solves; results in ``result_``).

    model: 'constant', 'harmonic' or 'raytrace'; speed_mps: for 'constant' (default the
    profile's harmonic mean); fit_bias: a travel-time bias per transponder (turn-around
    delay); fit_scale: a sound-speed scale; fit_lever_arm: the lever arm (needs headings
    spread round the compass); bias_s: the known travel-time bias (s; one value, or
    {id: value}), subtracted when fit_bias is False and the starting value when True;
    sigma_travel_time_s: a-priori two-way time sigma; loss:
    'huber', 'cauchy' or 'linear', f_scale its threshold in sigmas (default 1.345 Huber,
    2.385 Cauchy); reject_at: the normalised-residual bound of the final rejection
    (None: no rejection); max_nfev: iteration limit; correlation_warn: |correlation| above
    which a pair is reported as poorly separated.

    Fitted: ``result_`` (:class:`BoxInResult`), ``transponders_n_`` {id: (E, N, U)},
    ``covariance_`` (P, P), ``sigma_`` {name: 1-sigma}, ``used_`` (N,) bool mask,
    ``reject_reason_`` (N,) str ('' where used), ``residuals_s_`` (N,).
    """

    def __init__(self, model: str = "raytrace", speed_mps: float | None = None, fit_bias: bool = False,
                 fit_scale: bool = False, fit_lever_arm: bool = False, sigma_travel_time_s: float = 5e-5,
                 loss: str = "huber", f_scale: float | None = None, reject_at: float | None = 4.0,
                 max_nfev: int = 100, correlation_warn: float = 0.95, initial_n: dict | None = None,
                 bias_s: float | dict = 0.0):
        c = _check
        self.model = c.choice("model", model, MODELS)
        self.speed_mps = c.optional_number("speed_mps", speed_mps, c.SOUND_SPEED_MPS)
        self.fit_bias = c.flag("fit_bias", fit_bias)
        self.fit_scale = c.flag("fit_scale", fit_scale)
        self.fit_lever_arm = c.flag("fit_lever_arm", fit_lever_arm)
        self.sigma_travel_time_s = c.number("sigma_travel_time_s", sigma_travel_time_s, c.SIGMA_TIME_S)
        self.loss = c.choice("loss", loss, LOSSES)
        self.f_scale = _DEFAULT_F_SCALE[loss] if f_scale is None else c.number("f_scale", f_scale, c.K_SIGMA)
        self.reject_at = c.optional_number("reject_at", reject_at, c.K_SIGMA)
        self.max_nfev = c.integer("max_nfev", max_nfev, c.ITERATIONS)
        self.correlation_warn = c.number("correlation_warn", correlation_warn, c.CORRELATION)
        if initial_n is not None and not isinstance(initial_n, dict):
            raise ValueError(f"initial_n must be a dict {{transponder id: (E, N, U)}}, got {initial_n!r}")
        self.initial_n = {k: c.vector(f"initial_n[{k!r}]", v, c.POSITION_N) for k, v in (initial_n or {}).items()}
        if isinstance(bias_s, dict):
            self.bias_s = {k: c.number(f"bias_s[{k!r}]", v, c.TIME_BIAS_S) for k, v in bias_s.items()}
        else:
            self.bias_s = c.number("bias_s", bias_s, c.TIME_BIAS_S)

    # ---- model ---------------------------------------------------------------------------
    def _unpack(self, x):
        m = self._m
        T = x[:3 * m].reshape(m, 3)
        o = 3 * m
        bias = x[o:o + m] if self.fit_bias else self._bias0
        o += m if self.fit_bias else 0
        k = x[o] if self.fit_scale else 1.0
        o += 1 if self.fit_scale else 0
        lever = x[o:o + 3] if self.fit_lever_arm else self._lever0
        return T, bias, k, lever

    def _predict(self, x, rows, jac: bool):
        T, bias, k, lever = self._unpack(x)
        pred, g = self._obs.predict(T, bias, k, lever, rows, jac)
        aux = (g.down, g.up, g.tau, k)
        if not jac:
            return pred, None, aux
        m = self._m
        n = len(rows)
        j = self._tid[rows]
        J = np.zeros((n, len(x)))
        r = np.arange(n)
        for c in range(3):
            J[r, 3 * j + c] = g.d_T[:, c]
        o = 3 * m
        if self.fit_bias:
            J[r, o + j] = 1.0
            o += m
        if self.fit_scale:
            J[:, o] = g.d_scale
            o += 1
        if self.fit_lever_arm:
            J[:, o:o + 3] = g.d_lever
        return pred, J, aux

    def _names(self):
        names = []
        one = self._m == 1
        for tid in self._ids:
            sfx = "" if one else f"[{tid}]"
            names += [f"transponder_e_m{sfx}", f"transponder_n_m{sfx}", f"transponder_u_m{sfx}"]
        if self.fit_bias:
            names += ["travel_time_bias_s" + ("" if one else f"[{tid}]") for tid in self._ids]
        if self.fit_scale:
            names.append("sound_speed_scale")
        if self.fit_lever_arm:
            names += ["lever_x_m", "lever_y_m", "lever_z_m"]
        return names

    # ---- start ---------------------------------------------------------------------------
    def _start(self, pings: Pings, profile: SoundSpeedProfile | None) -> np.ndarray:
        if profile is not None and len(profile) > 1:
            c = float(1.0 / mean_slowness(profile, profile.depth_m[0], profile.depth_m[-1])[0])
        else:
            c = self.speed_mps or (float(profile.speed_mps[0]) if profile is not None else 1500.0)
        x = []
        for tid in self._ids:
            if tid in self.initial_n:
                x += list(np.asarray(self.initial_n[tid], dtype=float) - self._origin)
                continue
            rows = np.flatnonzero(self._tid == self._ids.index(tid))
            P_tx, P_rx = self._obs.transducers(self._lever0, rows)
            P = 0.5 * (P_tx + P_rx)
            r = 0.5 * c * (self._tt[rows] - self._bias0[self._ids.index(tid)])
            Ph = P[:, :2]
            A = 2.0 * (Ph - Ph.mean(axis=0))
            b = (np.sum(Ph ** 2, axis=1) - np.mean(np.sum(Ph ** 2, axis=1))) - (r ** 2 - np.mean(r ** 2))
            Th = np.linalg.lstsq(A, b, rcond=1e-6)[0] if np.ptp(Ph, axis=0).max() > 1.0 else Ph.mean(axis=0)
            dh2 = np.sum((Ph - Th) ** 2, axis=1)
            U = float(np.median(P[:, 2] - np.sqrt(np.maximum(r ** 2 - dh2, 0.0))))
            x += [float(Th[0]), float(Th[1]), U]
        if self.fit_bias:
            x += list(self._bias0)
        if self.fit_scale:
            x.append(1.0)
        if self.fit_lever_arm:
            x += list(self._lever0)
        return np.asarray(x, dtype=float)

    # ---- fit -----------------------------------------------------------------------------
    def _solve(self, x0, rows, loss):
        """Robust least squares from x0; with a robust loss, first at a loss threshold wide
        enough for the starting residuals (continuation), then at ``f_scale``. The stopping
        tolerances are tight on purpose: depth, bias and scale form a long narrow valley in
        which looser ones stop early, far from the minimum (seen in the Monte Carlo test)."""
        s = self.sigma_travel_time_s
        tt = self._tt[rows]

        cache: dict = {}

        def evaluate(x):
            # least_squares asks for the Jacobian at the point it just evaluated: trace the rays once
            if cache.get("x") is None or not np.array_equal(cache["x"], x):
                pred, J, _ = self._predict(x, rows, True)
                cache.update(x=np.array(x, copy=True), r=(tt - pred) / s, J=-J / s)
            return cache

        def fun(x):
            return evaluate(x)["r"]

        def jac(x):
            return evaluate(x)["J"]

        kw = dict(jac=jac, loss=loss, x_scale="jac", method="trf", ftol=1e-14, xtol=1e-12, gtol=1e-14)
        nfev = 0
        if loss != "linear":
            r0 = fun(x0)
            wide = 3.0 * 1.4826 * float(np.median(np.abs(r0 - np.median(r0))))
            while wide > 10.0 * self.f_scale and nfev < self.max_nfev:
                sol = least_squares(fun, x0, f_scale=wide, max_nfev=self.max_nfev - nfev, **kw)
                x0, nfev = sol.x, nfev + sol.nfev
                wide /= 30.0
        sol = least_squares(fun, x0, f_scale=self.f_scale, max_nfev=max(self.max_nfev - nfev, 5), **kw)
        sol.nfev += nfev
        return sol

    def fit(self, pings: Pings, svp: SoundSpeedProfile | None = None, lever_arm_b=(0.0, 0.0, 0.0),
            surface_height: float = 0.0) -> "BoxIn":
        """Solve the transponders of ``pings`` (antenna poses in n) through the profile ``svp``.

        lever_arm_b: antenna -> transducer in b (x starboard, y forward, z up), m; the
        starting value when the lever arm is free. surface_height: the grid height U of the
        sea surface (depth = surface_height - U).
        """
        lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
        surface_height = _check.number("surface_height", surface_height, _check.HEIGHT_M)
        self._sm = make_model(self.model, svp, self.speed_mps)
        self._obs = obs = PingObservations(pings, self._sm, surface_height)
        self._ids, self._m, self._tid, self._origin, self._tt = obs.ids, len(obs.ids), obs.tid, obs.origin, obs.tt
        lookup = {tid: i for i, tid in enumerate(self._ids)}
        self._lever0 = np.asarray(lever_arm_b, dtype=float).reshape(3)
        self._surface = obs.surface
        if isinstance(self.bias_s, dict):
            unknown = sorted(set(self.bias_s) - set(self._ids))
            if unknown:
                raise ValueError(f"bias_s names transponder(s) {unknown} that are not in {pings.source}")
            self._bias0 = np.array([float(self.bias_s.get(t, 0.0)) for t in self._ids])
        else:
            self._bias0 = np.full(self._m, self.bias_s)
        n = len(pings)
        names = self._names()
        per_t = 3 + self.fit_bias
        counts = np.bincount(self._tid, minlength=self._m)
        for tid, cnt in zip(self._ids, counts):
            if cnt < per_t + 2:
                raise ValueError(f"{pings.source}: transponder {tid!r} has {cnt} pings; at least {per_t + 2} are needed")
        if n < len(names) + 2:
            raise ValueError(f"{pings.source}: {n} pings for {len(names)} unknowns")
        x0 = self._start(pings, svp)
        all_rows = np.arange(n)
        refit = self.reject_at is not None and self.loss != "linear"
        sol = self._solve(x0, all_rows, self.loss)
        reason = np.full(n, "", dtype=object)
        pred, _, (d, u, _, _) = self._predict(sol.x, all_rows, False)
        resid = self._tt - pred
        reason[~(d.ok & u.ok)] = "no_eigenray"
        if self.reject_at is not None:
            spread = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
            scale = max(self.sigma_travel_time_s, spread)
            reason[(reason == "") & (np.abs(resid) > self.reject_at * scale)] = "residual"
        used = reason == ""
        for tid, i in lookup.items():
            if used[self._tid == i].sum() < per_t + 2:
                raise ValueError(f"{pings.source}: transponder {tid!r} keeps {int(used[self._tid == i].sum())} pings "
                                 f"after rejection; too few to solve (check the data or raise reject_at)")
        rows = np.flatnonzero(used)
        if refit:
            # after the rejection, plain least squares on the kept pings: the estimate the covariance describes
            sol = self._solve(sol.x, rows, "linear")
        elif not used.all():
            sol = self._solve(sol.x, rows, self.loss)
        self._finish(pings, svp, sol, rows, used, reason, names)
        return self

    def _finish(self, pings, svp, sol, rows, used, reason, names):
        x = sol.x
        n = len(pings)
        pred_all, _, (d_all, u_all, tau_all, k) = self._predict(x, np.arange(n), False)
        resid = self._tt - pred_all
        _, J, _ = self._predict(x, rows, True)
        Jw = J / self.sigma_travel_time_s
        rw = resid[rows] / self.sigma_travel_time_s
        dof = max(len(rows) - len(x), 1)
        sigma0 = float(math.sqrt(np.sum(rw ** 2) / dof))
        D = np.linalg.norm(Jw, axis=0)                   # columns to unit norm: seconds, metres and
        D = np.where(D > 0, D, 1.0)                      # a unitless scale differ by orders of magnitude
        _, sv, Vt = np.linalg.svd(Jw / D, full_matrices=False)
        warnings = []
        rank_tol = sv[0] * 1e-10 if sv.size else 0.0
        if np.any(sv <= rank_tol):
            warnings.append("the geometry does not determine every unknown (rank-deficient normal equations): "
                            "sigmas are pseudo-inverse values; add offsets, headings or fix parameters")
        inv = np.where(sv > rank_tol, 1.0 / np.where(sv > 0, sv, 1.0) ** 2, 0.0)
        cov = (Vt.T * inv) @ Vt / np.outer(D, D) * sigma0 ** 2
        sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sig, sig)
        corr[~np.isfinite(corr)] = np.nan
        T, bias, k, lever = self._unpack(x)
        T_abs = T + self._origin
        straight = d_all.straight_m + u_all.straight_m
        c_eff = straight / np.maximum(tau_all, 1e-300) * k
        resid_m = resid * 0.5 * c_eff
        params, sigmas = {}, {}
        for i, name in enumerate(names):
            val = x[i] + (self._origin[i % 3] if i < 3 * self._m else 0.0)
            params[name] = float(val)
            sigmas[name] = float(sig[i])
        fixes = []
        for j, tid in enumerate(self._ids):
            sel = self._tid == j
            use = sel & used
            P = self._obs.transducers(lever, np.flatnonzero(sel))[0]
            hoff = np.hypot(*(P[:, :2] - T[j, :2]).T)
            bsig = float(sig[3 * self._m + j]) if self.fit_bias else None
            fixes.append(TransponderFix(
                id=tid, transponder_n=tuple(float(v) for v in T_abs[j]), sigma_n_m=tuple(float(v) for v in sig[3 * j:3 * j + 3]),
                depth_m=float(self._surface - T_abs[j, 2]), travel_time_bias_s=float(bias[j]),
                travel_time_bias_sigma_s=bsig, n_pings=int(sel.sum()), n_used=int(use.sum()),
                rms_s=float(np.sqrt(np.mean(resid[use] ** 2))), rms_m=float(np.sqrt(np.mean(resid_m[use] ** 2))),
                horizontal_offset_m=(float(hoff.min()), float(hoff.max()))))
        cw = self.correlation_warn
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                if np.isfinite(corr[a, b]) and abs(corr[a, b]) > cw:
                    warnings.append(f"{names[a]} and {names[b]} are poorly separated (correlation {corr[a, b]:+.3f}): "
                                    f"widen the pattern (offsets near the depth) or fix one of them")
        if self.fit_scale and not 0.95 <= k <= 1.05:
            warnings.append(f"sound-speed scale {k:.4f} is outside 0.95-1.05: check the profile and its units")
        if self.fit_lever_arm:
            hd = np.concatenate([pings.attitude_tx[:, 0], pings.attitude_rx[:, 0]])
            R = abs(np.mean(np.exp(1j * np.radians(hd))))
            if R > 0.7:
                warnings.append(f"headings are concentrated (mean resultant length {R:.2f}): the lever arm is "
                                f"poorly determined; sail headings round the compass")
        n_rej = int((~used).sum())
        if n_rej > 0.2 * n:
            warnings.append(f"{n_rej} of {n} pings rejected (more than 20 %): check --sigma, the profile, the "
                            f"lever arm and the data; a wrong model makes good pings look bad")
        if not sol.success or sol.status == 0:
            warnings.append(f"the solver stopped before converging ({sol.message})")
        if svp is not None and self.model != "constant":
            deepest = float(max(self._surface - T_abs[:, 2].min(), 0.0))
            if deepest > svp.depth_m[-1] + 1.0:
                warnings.append(f"the profile ends at {svp.depth_m[-1]:g} m but a transponder is at {deepest:.1f} m: "
                                f"the last speed was held constant below the profile")
        for w in warnings:
            log.info(w)
        counts = {r: int((reason == r).sum()) for r in sorted(set(reason) - {""})}
        self.used_ = used
        self.reject_reason_ = reason.astype(str)
        self.residuals_s_ = resid
        self.covariance_ = cov
        self.sigma_ = sigmas
        self.transponders_n_ = {f.id: f.transponder_n for f in fixes}
        svp_info = None
        if svp is not None:
            svp_info = {"source": svp.source, "n_samples": len(svp), "depth_range_m": [float(svp.depth_m[0]), float(svp.depth_m[-1])]}
        self.result_ = BoxInResult(
            transponders=fixes, parameters=params, sigma=sigmas, correlation_names=names, correlation=corr,
            sigma0=sigma0, rms_s=float(np.sqrt(np.mean(resid[rows] ** 2))), rms_m=float(np.sqrt(np.mean(resid_m[rows] ** 2))),
            n_used=int(len(rows)), rejected={"total": int((~used).sum()), "by_reason": counts},
            sound_speed_scale=float(k), lever_arm_b=tuple(float(v) for v in lever), surface_height_m=self._surface,
            model=self.model, svp=svp_info, warnings=warnings, converged=bool(sol.success and sol.status != 0),
            settings={"model": self.model, "speed_mps": getattr(self._sm, "speed_mps", None), "fit_bias": self.fit_bias,
                      "fit_scale": self.fit_scale, "fit_lever_arm": self.fit_lever_arm,
                      "sigma_travel_time_s": self.sigma_travel_time_s,
                      "bias_s": self.bias_s, "loss": self.loss, "f_scale": self.f_scale,
                      "reject_at": self.reject_at})
        return self
