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

The box-in is the estimation backbone (:mod:`usblcal.estimate.backbone`) with one block,
:class:`PingBlock`: residuals normalised by the a-priori travel-time sigma; a robust fit
(Huber, or Huber then Cauchy) whose threshold follows the robust spread of the residuals
(1.4826 x their median absolute value, iterated with the fit); rejection of the pings whose
normalised residual exceeds ``reject_sigma`` x that spread (reason "residual"; "no_eigenray"
where the ray model has no direct path); plain least squares on the kept pings until the
kept set is stable. Covariance: sigma0^2 (J^T J)^-1 with sigma0^2 the a-posteriori variance
factor (with ``reject_sigma=None``: the robust fit is final, with its sandwich covariance).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .. import _check
from .._check import finite_or_none
from .._deprecate import renamed_keywords
from .._poses import NO_POSE_REASONS, interpolate_poses
from .._result import ResultError
from .._text import is_finite_number, shown_list
from .._types import Indices, Progress, Vector
from ..correct.soundspeed import MODELS, OneWay, make_model, mean_slowness
from ..frames import CONVENTION
from ..read.pings import Pings
from ..read.svp import SoundSpeedProfile
from .backbone import (
    LOSSES,
    FitOptions,
    Param,
    ParameterSpace,
    ResidualBlock,
    Solution,
    fit_warnings,
    rejection_counts,
    solve,
    uncertainty,
)
from .boxin_pings import (
    DUPLICATE_POLICIES,
    DUPLICATE_REASON,
    DUPLICATE_TOLERANCE_S,
    duplicate_replies,
    pings_block,
    with_duplicates,
)

if TYPE_CHECKING:
    from ..align.grid import SurveyGrid

__all__ = ["LOSSES", "DEFAULT_LOSS_SCALE", "RECEIVE_REASONS", "receive_poses", "BoxIn",
           "BoxInResult", "TransponderFix", "PingObservations",
           "PingPartials", "PingBlock", "load_boxin_transponder", "load_boxin_fix"]

log = logging.getLogger(__name__)

#: Box-in's loss thresholds when ``loss_scale`` is not given, in robust spreads (Huber at
#: 1.345 and Cauchy at 2.385: 95 % efficiency for Gaussian residuals).
DEFAULT_LOSS_SCALE = {"huber": 1.345, "cauchy": 2.385, "linear": 1.0}
METHOD = "boxin"
CORRELATION_ADVICE = "widen the pattern (offsets near the depth) or fix one of them"


@dataclass
class TransponderFix:
    """One solved transponder: position in n (E, N, U), 1-sigma (m), bias (s) and usage."""

    id: str
    transponder_n: tuple[float, float, float]
    sigma_n_m: tuple[float, float, float]
    depth_m: float
    travel_time_bias_s: float           # solved, or the given one (its sigma is then None)
    travel_time_bias_sigma_s: float | None
    n_pings: int
    n_used: int
    rms_s: float
    rms_m: float
    horizontal_offset_m: tuple[float, float]
    #: WGS 84 latitude and longitude (deg) of a box-in from latitude and longitude, else None
    latitude_deg: float | None = None
    longitude_deg: float | None = None

    def to_dict(self) -> dict:
        geo = {} if self.latitude_deg is None else {"latitude_deg": self.latitude_deg,
                                                    "longitude_deg": self.longitude_deg}
        return {**geo, "id": self.id, "transponder_n": list(self.transponder_n), "sigma_n_m": list(self.sigma_n_m),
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
    svp: dict | None
    warnings: list[str] = field(default_factory=list)
    converged: bool = True
    robust_spread: float = float("nan")
    method: str = METHOD
    convention: str = CONVENTION
    #: the chi-square test of the variance factor (backbone.VarianceTest.to_dict)
    variance_test: dict | None = None
    #: the pings' map grid (``crs``; ``usblcal.align.grid.SurveyGrid.describe``): fitted in
    #: true metres about the pings, the transponders back in that grid (None: no grid)
    grid: dict | None = None
    #: which pings were used and why each other was not, the duplicate replies
    #: (:func:`usblcal.estimate.boxin_pings.pings_block`)
    pings: dict | None = None
    #: how latitude and longitude were projected (None: the table gave easting and northing)
    projection: dict | None = None

    def __repr__(self) -> str:
        ids = shown_list([t.id for t in self.transponders], max_items=3, max_chars=20)
        return (f"BoxInResult({len(self.transponders)} transponder(s) {ids}, {self.n_used} pings used, "
                f"{self.rejected.get('total', 0)} rejected, rms {self.rms_m * 1e3:.1f} mm, sigma0 {self.sigma0:.3f}"
                + ("" if self.converged else ", NOT converged") + ")")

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
                            "matrix": [[finite_or_none(v) for v in row] for row in self.correlation]},
            "residuals": {"rms_s": self.rms_s, "rms_m": self.rms_m, "sigma0": finite_or_none(self.sigma0),
                          "n_used": self.n_used, "robust_spread": finite_or_none(self.robust_spread)},
            "rejected": self.rejected, "variance_test": self.variance_test, "warnings": list(self.warnings),
            "converged": self.converged,
            "sound_speed_scale": self.sound_speed_scale, "lever_arm_b": list(self.lever_arm_b),
            "surface_height_m": self.surface_height_m, "svp": self.svp, "settings": self.settings,
            "usblcal_version": __version__,
        }
        if len(self.transponders) == 1:
            d["transponder_n"] = list(self.transponders[0].transponder_n)
        if self.grid is not None:
            d["grid"] = dict(self.grid)
        if self.pings is not None:
            d["pings"] = self.pings
        if self.projection is not None:
            d["projection"] = dict(self.projection)
        return d




#: Why a ping of a table without receive poses has none (ship_motion): its reception before
#: the table's first ping or after its last (beyond one ping interval), in a gap of the
#: table, or a table of fewer than two pings.
RECEIVE_REASONS = tuple(f"receive_{r}" for r in NO_POSE_REASONS[1:])


def receive_poses(pings: Pings) -> tuple[Pings, np.ndarray]:
    """``pings`` with the receive pose at ``time_tx + travel_time`` interpolated from the table's
    own transmit poses (every transponder's pings, in time order; _poses.interpolate_poses),
    when the table gives none (``meta["receive_pose_given"]`` False); as given otherwise.
    Returns (pings, reason (N,) object: "" or the :data:`RECEIVE_REASONS` word of a ping
    without a receive pose, whose pose is then NaN)."""
    n = len(pings)
    reason = np.full(n, "", dtype=object)
    if pings.meta.get("receive_pose_given", True) or n == 0:
        return pings, reason
    order = np.argsort(pings.time_tx, kind="stable")
    t = pings.time_tx[order]
    keep = np.concatenate([[True], np.diff(t) > 0])        # one pose per epoch (pings of several transponders)
    rows = order[keep]
    p_rx, a_rx, code = interpolate_poses(pings.time_tx[rows], pings.p_tx[rows], pings.attitude_tx[rows],
                                         pings.time_tx + pings.travel_time)
    words = np.array([""] + [f"receive_{r}" for r in NO_POSE_REASONS[1:]], dtype=object)
    reason = words[code]
    from dataclasses import replace
    return replace(pings, p_rx=p_rx, attitude_rx=a_rx,
                   meta={**pings.meta, "receive_pose_interpolated": True}), reason


def _pick(items, transponder_id, where):
    ids = [t["id"] if isinstance(t, dict) else t.id for t in items]
    if transponder_id is None:
        if len(items) != 1:
            raise ValueError(f"{where} has {len(items)} transponders ({', '.join(ids)}): "
                             "say which with a transponder id")
        return items[0]
    if transponder_id not in ids:
        raise ValueError(f"{where} has no transponder {transponder_id!r}; it has {', '.join(ids)}")
    return items[ids.index(transponder_id)]


def load_boxin_transponder(path: str | os.PathLike, transponder_id: str | None = None) -> tuple[float, float, float]:
    """(E, N, U) of a transponder from a box-in JSON written by ``usblcal boxin --json``.

    With several transponders in the file, ``transponder_id`` picks one. Refuses a file
    in another convention or that is not a box-in result."""
    return load_boxin_fix(path, transponder_id)[0]


def load_boxin_fix(path: str | os.PathLike, transponder_id: str | None = None
                   ) -> tuple[tuple[float, float, float], tuple[float, float, float] | None]:
    """((E, N, U), its 1-sigma (E, N, U) or None) of a transponder from a box-in JSON, as
    :func:`load_boxin_transponder`; the 1-sigma is the box-in's ``sigma_n_m`` (None when it
    is absent or not three finite numbers)."""
    with open(path, encoding="utf-8") as fh:
        try:
            d = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ResultError(f"not JSON ({exc})", path=str(path)) from None
    if not isinstance(d, dict) or d.get("method") != METHOD or not isinstance(d.get("transponders"), list):
        raise ResultError("not a usblcal box-in result (needs method 'boxin' and a transponders list)",
                          path=str(path))
    if d.get("convention", CONVENTION) != CONVENTION:
        raise ResultError(f"written in convention {d.get('convention')!r}, expected {CONVENTION!r}", path=str(path))
    t = _pick(d["transponders"], transponder_id, str(path))
    try:
        E, N, U = (float(v) for v in t["transponder_n"])
    except (KeyError, TypeError, ValueError):
        raise ResultError(f"transponder {t.get('id')!r} has no numeric transponder_n [E, N, U]",
                          path=str(path)) from None
    sig = t.get("sigma_n_m")
    ok = isinstance(sig, list) and len(sig) == 3 and all(is_finite_number(v) for v in sig)
    return (E, N, U), ((float(sig[0]), float(sig[1]), float(sig[2])) if ok else None)


@dataclass
class PingPartials:
    """Partial derivatives of predicted two-way times (N,): d_T (N, 3) per m of the ping's
    transponder (n), d_scale (N,) per unit of the sound-speed scale, d_lever (N, 3) per m of
    the lever arm (b); the bias enters with 1. down, up: the one-way legs; tau: their sum (s)."""

    down: OneWay
    up: OneWay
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

    def __init__(self, pings: Pings, sound_model, *, surface_height: float = 0.0, origin: Vector | None = None):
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

    def transducers(self, lever_b: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Transducer positions at transmit and receive (relative to origin), (n, 3) each."""
        return (self.p_tx[rows] + np.einsum("nij,j->ni", self.C_tx[rows], lever_b),
                self.p_rx[rows] + np.einsum("nij,j->ni", self.C_rx[rows], lever_b))

    def predict(self, T: np.ndarray, bias: np.ndarray, k: float, lever_b: np.ndarray, rows: np.ndarray,
                jac: bool = True) -> tuple[np.ndarray, PingPartials]:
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


class PingBlock(ResidualBlock):
    """Two-way travel times as a residual block: (n, 1) whitened residuals (measured -
    predicted) / sigma and their Jacobian (n, 1, P) on the full parameter vector.

    The columns of the unknowns in that vector: ``transponder_cols`` (m, 3) E, N, U of each
    transponder of ``obs`` (in the order of ``obs.ids``), ``bias_cols`` (m,), ``scale_col``,
    ``lever_cols`` (3,), out of ``n_params``; the transponder columns hold positions relative
    to ``position_origin`` (n). The default is the least squares' layout (one transponder:
    :data:`usblcal.estimate.lsq.LSQ_SPACE`, absolute positions), for the joint fit.
    ``min_pings``: fewest pings a transponder must keep (else ValueError).

    Predictions at the last parameter vector are kept, so that the rejection and the
    covariance after a solve trace no ray again.
    """

    label = "pings"
    noun = "pings"
    robust = True
    k = 1
    reject_advice = ("check --sigma, the profile, the lever arm and the data; a wrong model makes good pings "
                     "look bad")
    bad_reason = "no_eigenray"
    misfit_causes = ("a profile that is not the water's, or a sound-speed error (--scale)",
                     "a turn-around delay not solved (--solve-turnaround) or wrong (--delay)",
                     "a transponder that moved, or a wrong lever arm", "multipath or late replies",
                     "--sigma-travel-time smaller than the real timing noise")

    def __init__(self, obs: PingObservations, sigma_travel_time_s: float, *,
                 transponder_cols: np.ndarray | Sequence[Sequence[int]] | None = None, bias_cols: Indices | None = None,
                 scale_col: int | None = None, lever_cols: Indices | None = None, n_params: int | None = None,
                 position_origin: Vector | None = None, min_pings: int = 0, source: str = ""):
        m = len(obs.ids)
        if transponder_cols is None:
            if m != 1:
                raise ValueError(f"the least squares' layout holds one transponder, got {obs.ids}")
            from .fixblock import LSQ_SPACE
            idx = LSQ_SPACE.index
            transponder_cols = [[idx("transponder_e_m"), idx("transponder_n_m"), idx("transponder_u_m")]]
            bias_cols, scale_col = [idx("travel_time_bias_s")], idx("sound_speed_scale")
            lever_cols, n_params = [idx("lever_x_m"), idx("lever_y_m"), idx("lever_z_m")], len(LSQ_SPACE)
        if scale_col is None or n_params is None:
            raise ValueError("a ping block with its own layout needs scale_col and n_params")
        self.obs = obs
        self.sigma = _check.number("sigma_travel_time_s", sigma_travel_time_s, _check.POSITIVE)
        self.t_cols = np.asarray(transponder_cols, dtype=int).reshape(m, 3)
        self.b_cols = np.asarray(bias_cols, dtype=int).reshape(m)
        self.k_col = int(scale_col)
        self.l_cols = np.asarray(lever_cols, dtype=int).reshape(3)
        self.n_params = int(n_params)
        self.shift = (np.zeros(3) if position_origin is None else np.asarray(position_origin, dtype=float)) - obs.origin
        self.min_pings = int(min_pings)
        self.source = str(source)
        self.n = obs.n
        self._x: np.ndarray | None = None
        #: progress(n): called with the number of pings each pass models (None: not reported)
        self.progress: Progress | None = None
        #: per ping, why it has no receive pose ("" where it has one; None: every ping has one)
        self.no_receive_pose: np.ndarray | None = None

    def _evaluate(self, x: np.ndarray, rows: np.ndarray):
        """Predicted times and partials of ``rows`` at x (from the cache where traced at x)."""
        if self._x is None or not np.array_equal(self._x, x):
            self._x = np.array(x, dtype=float)
            n = self.n
            self._have = np.zeros(n, dtype=bool)
            self._pred, self._ok = np.empty(n), np.ones(n, dtype=bool)
            self._dT, self._dk, self._dl = np.empty((n, 3)), np.empty(n), np.empty((n, 3))
        todo = rows[~self._have[rows]]
        if len(todo):
            T = x[self.t_cols] + self.shift
            pred, g = self.obs.predict(T, x[self.b_cols], float(x[self.k_col]), x[self.l_cols], todo, True)
            self._pred[todo], self._ok[todo] = pred, g.down.ok & g.up.ok
            self._dT[todo], self._dk[todo], self._dl[todo] = g.d_T, g.d_scale, g.d_lever
            self._have[todo] = True
            if self.progress is not None:
                self.progress(len(todo))
        return self._pred[rows], self._dT[rows], self._dk[rows], self._dl[rows], self._ok[rows]

    def residuals(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True,
                  cols: Indices | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        rows = np.arange(self.n) if idx is None else np.asarray(idx, dtype=int)
        pred, dT, dk, dl, _ = self._evaluate(x, rows)
        r = ((self.obs.tt[rows] - pred) / self.sigma)[:, None]
        if not jac:
            return r, None
        cols = np.arange(self.n_params) if cols is None else np.asarray(cols, dtype=int)
        pos = np.full(self.n_params, -1)
        pos[cols] = np.arange(len(cols))
        n = len(rows)
        J = np.zeros((n, 1, len(cols)))
        j = self.obs.tid[rows]
        s = -1.0 / self.sigma
        at = np.arange(n)

        def put(col_per_row, values):
            c = pos[col_per_row]
            use = c >= 0
            J[at[use], 0, c[use]] = values[use]

        for a in range(3):
            put(self.t_cols[j, a], s * dT[:, a])
            put(np.full(n, self.l_cols[a]), s * dl[:, a])
        put(self.b_cols[j], np.full(n, s))
        put(np.full(n, self.k_col), s * dk)
        return r, J

    def usable(self) -> np.ndarray:
        o = self.obs
        no_pose = self.no_receive_pose
        ok = (np.isfinite(o.tt) & (o.tt > 0) & np.all(np.isfinite(o.p_tx), axis=1)
              & np.all(np.isfinite(o.C_tx.reshape(-1, 9)), axis=1))
        out = np.where(ok, "", "non_finite").astype(object)
        if no_pose is not None:
            out[ok & (no_pose != "")] = no_pose[ok & (no_pose != "")]
            ok &= no_pose == ""
        ok_rx = np.all(np.isfinite(o.p_rx), axis=1) & np.all(np.isfinite(o.C_rx.reshape(-1, 9)), axis=1)
        out[ok & ~ok_rx] = "non_finite"
        return out

    def rejection_components(self, x: np.ndarray,
                             idx: np.ndarray) -> tuple[np.ndarray, tuple[str, ...], int, np.ndarray]:
        r, _ = self.residuals(x, idx, jac=False)
        ok = self._evaluate(x, np.asarray(idx, dtype=int))[4]
        return np.abs(r), ("residual",), 1, ~ok

    def check_kept(self, kept: np.ndarray) -> None:
        if self.min_pings <= 0:
            return
        counts = np.bincount(self.obs.tid[kept], minlength=len(self.obs.ids))
        for tid, c in zip(self.obs.ids, counts):
            if c < self.min_pings:
                raise ValueError(f"{self.source}: transponder {tid!r} keeps {int(c)} pings after rejection; too few "
                                 f"to solve (check the data or raise reject_sigma)")


#: the old keyword spellings of :class:`BoxIn` (deprecated) -> the names of every estimator
BOXIN_RENAMES = {"model": "sound_model", "fit_bias": "solve_travel_time_bias", "fit_scale": "solve_sound_speed_scale",
                 "fit_lever_arm": "solve_lever_arm"}


class BoxIn(FitOptions):
    """Box-in estimator (settings here; :meth:`fit` solves; results in ``result_``).

    sound_model: 'constant', 'harmonic' or 'raytrace'; speed_mps: for 'constant' (default the
    profile's harmonic mean); solve_travel_time_bias: a travel-time bias per transponder
    (turn-around delay); solve_sound_speed_scale: a sound-speed scale; solve_lever_arm: the
    lever arm (needs headings spread round the compass); bias_s: the known travel-time bias
    (s; one value, or {id: value}), subtracted when solve_travel_time_bias is False and the
    starting value when True; the old spellings ``model``, ``fit_bias``, ``fit_scale`` and
    ``fit_lever_arm`` are deprecated (:data:`BOXIN_RENAMES`);
    sigma_travel_time_s: a-priori two-way time sigma; initial_n: {id: (E, N, U)} starting
    positions (default: a straight-line trilateration); ray_table: with 'raytrace', find the
    eigenrays by the profile's :class:`~usblcal.correct.soundspeed.RayTable` (within its
    documented error bound of the exact eigenray, the rays out of its range traced exactly;
    the bound and that count are in ``result_.settings``), else trace every one exactly;
    extend_profile: hold the profile's end speeds beyond its ends (default False: a transducer
    or solved transponder more than :data:`~usblcal.read.svp.MAX_EXTRAPOLATION_M` beyond the
    profile is refused with a :class:`~usblcal.read.svp.ProfileError`; with it, a warning).
    ship_motion: for a table without receive poses, interpolate each ping's receive pose at
    ``time_tx + travel_time`` from the table's transmit poses (:func:`receive_poses`; a ping
    without one is rejected with its reason, :data:`RECEIVE_REASONS`); default True. False:
    the receive pose is the transmit pose (the ship still during the ping). A table with
    receive poses uses them either way.
    duplicates: what becomes of duplicate replies, pings of one transponder whose transmit
    times are within ``duplicate_tolerance_s`` (default 1 ms): 'first' (default) keeps the
    first and rejects the others (reason ``duplicate_reply``), 'drop' rejects them all,
    'keep' uses them all (:mod:`usblcal.estimate.boxin_pings`).

    The fit's options have the names of every estimator (:class:`~usblcal.estimate.backbone.SolveSettings`):
    loss ('huber', 'cauchy' or 'linear'); loss_scale, its threshold in robust spreads of the
    residuals (default :data:`DEFAULT_LOSS_SCALE`); reject_sigma, the rejection bound in the
    same units (None: no rejection, the robust fit is final); max_iter, tol, chunk_size;
    warn_sigma (bounds of :data:`~usblcal.estimate.backbone.WARN_SIGMA`) and
    warn_correlation (``|correlation|`` above which a pair is reported).

    Fitted: ``result_`` (:class:`BoxInResult`), ``transponders_n_`` {id: (E, N, U)},
    ``covariance_`` (P, P), ``sigma_`` {name: 1-sigma}, ``used_`` (N,) bool mask,
    ``reject_reason_`` (N,) str ('' where used), ``residuals_s_`` (N,), ``solution_``,
    ``duplicate_warnings_`` (the warning on duplicate replies, if any).
    ``grid_``: the pings' :class:`~usblcal.align.grid.SurveyGrid` when fitted with ``crs`` (else None).
    """

    @renamed_keywords(BOXIN_RENAMES)
    def __init__(self, *, sound_model: str = "raytrace", speed_mps: float | None = None,
                 solve_travel_time_bias: bool = False, solve_sound_speed_scale: bool = False,
                 solve_lever_arm: bool = False, sigma_travel_time_s: float = 5e-5,
                 loss: str = "huber", loss_scale: float | None = None, reject_sigma: float | None = 4.0,
                 max_iter: int = 50, tol: float = 1e-7, warn_sigma: dict | None = None, warn_correlation: float = 0.95,
                 initial_n: dict | None = None, bias_s: float | dict = 0.0, chunk_size: int | None = None,
                 ray_table: bool = True, extend_profile: bool = False, ship_motion: bool = True,
                 duplicates: str = "first", duplicate_tolerance_s: float = DUPLICATE_TOLERANCE_S):
        c = _check
        self.duplicates = c.choice("duplicates", duplicates, DUPLICATE_POLICIES)
        self.duplicate_tolerance_s = c.number("duplicate_tolerance_s", duplicate_tolerance_s, c.Range(0.0, 1.0))
        self.ship_motion = c.flag("ship_motion", ship_motion)
        self.ray_table = c.flag("ray_table", ray_table)
        self.extend_profile = c.flag("extend_profile", extend_profile)
        self.sound_model = c.choice("sound_model", sound_model, MODELS)
        self.speed_mps = c.optional_number("speed_mps", speed_mps, c.SOUND_SPEED_MPS)
        self.solve_travel_time_bias = c.flag("solve_travel_time_bias", solve_travel_time_bias)
        self.solve_sound_speed_scale = c.flag("solve_sound_speed_scale", solve_sound_speed_scale)
        self.solve_lever_arm = c.flag("solve_lever_arm", solve_lever_arm)
        self.sigma_travel_time_s = c.number("sigma_travel_time_s", sigma_travel_time_s, c.SIGMA_TIME_S)
        c.choice("loss", loss, LOSSES)
        self._set_fit_options(loss=loss, loss_scale=DEFAULT_LOSS_SCALE[loss] if loss_scale is None else loss_scale,
                              reject_sigma=reject_sigma, max_iter=max_iter, tol=tol, chunk_size=chunk_size,
                              warn_sigma=warn_sigma, warn_correlation=warn_correlation)
        if initial_n is not None and not isinstance(initial_n, dict):
            raise ValueError(f"initial_n must be a dict {{transponder id: (E, N, U)}}, got {initial_n!r}")
        self.initial_n = {str(k): c.vector(f"initial_n[{k!r}]", v, c.POSITION_N) for k, v in (initial_n or {}).items()}
        self.bias_s: float | dict[str, float]
        if isinstance(bias_s, dict):
            self.bias_s = {str(k): c.number(f"bias_s[{k!r}]", v, c.TIME_BIAS_S) for k, v in bias_s.items()}
        else:
            self.bias_s = c.number("bias_s", bias_s, c.TIME_BIAS_S)

    # ---- parameters ----------------------------------------------------------------------
    def _space(self) -> tuple[ParameterSpace, np.ndarray]:
        """The full vector (transponders relative to the pings' origin, biases, scale, lever
        arm) and the positions of the free parameters in it."""
        m, one = self._m, self._m == 1
        params: list[Param] = []
        free: list[int] = []
        for tid in self._ids:
            sfx = "" if one else f"[{tid}]"
            for axis, o in zip("enu", self._origin):
                free.append(len(params))
                params.append(Param(f"transponder_{axis}_from_origin_m{sfx}", f"transponder_{axis}_m{sfx}",
                                    offset=float(o), kind="transponder_m", unit="m"))
        for tid in self._ids:
            if self.solve_travel_time_bias:
                free.append(len(params))
            params.append(Param("travel_time_bias_s" + ("" if one else f"[{tid}]"), kind="travel_time_bias_s",
                                unit="s"))
        if self.solve_sound_speed_scale:
            free.append(len(params))
        params.append(Param("sound_speed_scale", kind="sound_speed_scale"))
        for axis in "xyz":
            if self.solve_lever_arm:
                free.append(len(params))
            params.append(Param(f"lever_{axis}_m", kind="lever_m", unit="m"))
        assert len(params) == 4 * m + 4
        return ParameterSpace(params), np.array(free, dtype=int)

    def _names(self) -> list[str]:
        return [self._space_.outputs[i] for i in self._free]

    # ---- start ---------------------------------------------------------------------------
    def _start_full(self, profile: SoundSpeedProfile | None) -> np.ndarray:
        if profile is not None and len(profile) > 1:
            c = float(1.0 / mean_slowness(profile, profile.depth_m[0], profile.depth_m[-1])[0])
        else:
            c = self.speed_mps or (float(profile.speed_mps[0]) if profile is not None else 1500.0)
        T = []
        for j, tid in enumerate(self._ids):
            if tid in self.initial_n:
                T.append(np.asarray(self.initial_n[tid], dtype=float) - self._origin)
                continue
            rows = np.flatnonzero(self._tid == j)
            P_tx, P_rx = self._obs.transducers(self._lever0, rows)
            P = 0.5 * (P_tx + np.where(np.isfinite(P_rx), P_rx, P_tx))     # (a ping without a receive pose)
            r = 0.5 * c * (self._tt[rows] - self._bias0[j])
            Ph = P[:, :2]
            A = 2.0 * (Ph - Ph.mean(axis=0))
            b = (np.sum(Ph ** 2, axis=1) - np.mean(np.sum(Ph ** 2, axis=1))) - (r ** 2 - np.mean(r ** 2))
            Th = np.linalg.lstsq(A, b, rcond=1e-6)[0] if np.ptp(Ph, axis=0).max() > 1.0 else Ph.mean(axis=0)
            dh2 = np.sum((Ph - Th) ** 2, axis=1)
            U = float(np.median(P[:, 2] - np.sqrt(np.maximum(r ** 2 - dh2, 0.0))))
            T.append([float(Th[0]), float(Th[1]), U])
        return np.concatenate([np.ravel(T), self._bias0, [1.0], self._lever0])

    def _start(self, pings: Pings, profile: SoundSpeedProfile | None) -> np.ndarray:
        """The starting values of the free parameters (of the fitted pings)."""
        return self._start_full(profile)[self._free]

    def _predict(self, x_free: np.ndarray, rows: np.ndarray,
                 jac: bool) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Predicted two-way times of ``rows``, their Jacobian on the free parameters (or None)
        and the mask of the pings the model has a path for."""
        x = self._x_fixed.copy()
        x[self._free] = x_free
        rows = np.asarray(rows, dtype=int)
        r, J = self._block.residuals(x, rows, jac, self._free)
        s = self.sigma_travel_time_s
        ok = ~self._block.rejection_components(x, rows)[3]
        return self._tt[rows] - r[:, 0] * s, (None if J is None else -J[:, 0, :] * s), ok

    # ---- fit -----------------------------------------------------------------------------
    def fit(self, pings: Pings, svp: SoundSpeedProfile | None = None, lever_arm_b: Vector = (0.0, 0.0, 0.0),
            surface_height: float = 0.0, progress: Progress | None = None, *, crs: int | str | None = None) -> BoxIn:
        """Solve the transponders of ``pings`` (antenna poses in n) through the profile ``svp``.

        lever_arm_b: antenna -> transducer in b (x starboard, y forward, z up), m; the
        starting value when the lever arm is free. surface_height: the grid height U of the
        sea surface (depth = surface_height - U). progress(n): called with the number of
        pings modelled (ray-traced) at each evaluation, for a progress bar. crs: the map grid
        of the pings' positions (EPSG code or ``EPSG:code``; None: taken as true metres): the
        fit then works in true metres about the pings and gives the transponders, their
        covariance and ``initial_n`` in the grid (:func:`usblcal.estimate.boxin_grid.fit_in_grid`).
        """
        if pings.latlon_tx is not None:
            from .boxin_grid import fit_geodetic
            return fit_geodetic(self, pings, crs, svp, lever_arm_b, surface_height, progress)
        if crs is not None:
            from .boxin_grid import fit_in_grid
            return fit_in_grid(self, pings, crs, svp, lever_arm_b, surface_height, progress)
        self.grid_: SurveyGrid | None = None
        lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
        self._check_attitude(pings, lever_arm_b)
        surface_height = _check.number("surface_height", surface_height, _check.HEIGHT_M)
        no_pose = None
        self._rx_interpolated = False
        if self.ship_motion and not pings.meta.get("receive_pose_given", True):
            pings, no_pose = receive_poses(pings)
            self._rx_interpolated = True
        self._sm = make_model(self.sound_model, svp, self.speed_mps, ray_table=self.ray_table)
        height = _check.number("surface_height", surface_height)
        self._obs = obs = PingObservations(pings, self._sm, surface_height=height)
        self._ids, self._m, self._tid, self._origin, self._tt = obs.ids, len(obs.ids), obs.tid, obs.origin, obs.tt
        self._lever0 = np.asarray(_check.vector("lever_arm_b", lever_arm_b), dtype=float)
        self._surface = obs.surface
        if isinstance(self.bias_s, dict):
            unknown = sorted(set(self.bias_s) - set(self._ids))
            if unknown:
                raise ValueError(f"bias_s names transponder(s) {unknown} that are not in {pings.source}")
            self._bias0 = np.array([float(self.bias_s.get(t, 0.0)) for t in self._ids])
        else:
            self._bias0 = np.full(self._m, self.bias_s)
        n = len(pings)
        self._space_, self._free = self._space()
        names = self._names()
        per_t = 3 + self.solve_travel_time_bias
        counts = np.bincount(self._tid, minlength=self._m)
        for tid, cnt in zip(self._ids, counts):
            if cnt < per_t + 2:
                raise ValueError(f"{pings.source}: transponder {tid!r} has {cnt} pings; "
                                 f"at least {per_t + 2} are needed")
        if n < len(names) + 2:
            raise ValueError(f"{pings.source}: {n} pings for {len(names)} unknowns")
        m = self._m
        self._block = PingBlock(obs, self.sigma_travel_time_s, transponder_cols=np.arange(3 * m).reshape(m, 3),
                                bias_cols=3 * m + np.arange(m), scale_col=4 * m, lever_cols=4 * m + 1 + np.arange(3),
                                n_params=4 * m + 4, position_origin=obs.origin, min_pings=per_t + 2,
                                source=str(pings.source))
        self._block.progress = progress
        dup, self._duplicates = duplicate_replies(pings.transponder, pings.time_tx, self.duplicates,
                                                  self.duplicate_tolerance_s)
        self._block.no_receive_pose = with_duplicates(no_pose, dup)
        x0 = self._start_full(svp)
        self._x_fixed = x0.copy()
        try:
            sol = solve([self._block], x0, self._free, self.solve_settings())
        finally:
            self._block.progress = None
        self._finish(pings, svp, sol)
        return self

    def _finish(self, pings: Pings, svp: SoundSpeedProfile | None, sol: Solution) -> None:
        blk, space, x = self._block, self._space_, sol.x
        n, m = len(pings), self._m
        used, reason = sol.kept[0], sol.reasons[0]
        rows = np.flatnonzero(used)
        r_all, _ = blk.residuals(x, np.arange(n), jac=False)
        resid = r_all[:, 0] * self.sigma_travel_time_s
        unc = uncertainty(sol.covariance, space, sol.free)
        names, sig = unc.names, unc.sigma
        T = x[:3 * m].reshape(m, 3)
        bias, k, lever = x[3 * m:4 * m], float(x[4 * m]), x[4 * m + 1:]
        T_abs = T + self._origin
        # residual as a one-way range: residual x (straight-line length / travel time) / 2
        P_tx, P_rx = self._obs.transducers(lever, np.arange(n))
        straight = np.linalg.norm(T[self._tid] - P_tx, axis=1) + np.linalg.norm(T[self._tid] - P_rx, axis=1)
        tau = (self._tt - resid - bias[self._tid]) * k
        resid_m = resid * 0.5 * straight / np.maximum(tau, 1e-300) * k
        xo = space.to_output(x)
        params = {nm: float(xo[i]) for nm, i in zip(names, sol.free)}
        fixes = []
        for j, tid in enumerate(self._ids):
            sel = self._tid == j
            use = sel & used
            hoff = np.hypot(*(P_tx[sel, :2] - T[j, :2]).T)
            sfx = "" if m == 1 else f"[{tid}]"
            fixes.append(TransponderFix(
                id=tid, transponder_n=_check.triple(T_abs[j]),
                sigma_n_m=tuple(sig[f"transponder_{a}_m{sfx}"] for a in "enu"),
                depth_m=float(self._surface - T_abs[j, 2]), travel_time_bias_s=float(bias[j]),
                travel_time_bias_sigma_s=sig.get(f"travel_time_bias_s{sfx}"), n_pings=int(sel.sum()),
                n_used=int(use.sum()), rms_s=float(np.sqrt(np.mean(resid[use] ** 2))),
                rms_m=float(np.sqrt(np.mean(resid_m[use] ** 2))),
                horizontal_offset_m=(float(hoff.min()), float(hoff.max()))))
        warnings = fit_warnings(sol, space, [blk], unc, warn_sigma=self.warn_sigma,
                                warn_correlation=self.warn_correlation, advice=CORRELATION_ADVICE)
        self.model_warnings_ = self._model_warnings(pings, svp, k, T_abs, P_tx, P_rx)
        self.duplicate_warnings_ = self._duplicate_warnings()
        warnings += self.model_warnings_ + self.duplicate_warnings_
        for w in warnings:
            log.info(w)
        self.used_ = used
        self.reject_reason_ = reason.astype(str)
        self.residuals_s_ = resid
        self.covariance_ = unc.covariance
        self.sigma_ = sig
        self.transponders_n_ = {f.id: f.transponder_n for f in fixes}
        self.solution_ = sol
        svp_info = None
        if svp is not None:
            svp_info = {"source": svp.source, "n_samples": len(svp),
                        "depth_range_m": [float(svp.depth_m[0]), float(svp.depth_m[-1])]}
        self.result_ = BoxInResult(
            transponders=fixes, parameters=params, sigma=sig, correlation_names=names, correlation=unc.correlation,
            sigma0=sol.sigma0, rms_s=float(np.sqrt(np.mean(resid[rows] ** 2))),
            rms_m=float(np.sqrt(np.mean(resid_m[rows] ** 2))), n_used=int(len(rows)),
            rejected=rejection_counts(reason), sound_speed_scale=k, lever_arm_b=_check.triple(lever),
            surface_height_m=self._surface, model=self.sound_model, svp=svp_info, warnings=warnings,
            converged=sol.converged, robust_spread=float(sol.spread[0]), variance_test=sol.variance_test.to_dict(),
            pings=pings_block(reason, self._duplicates),
            settings={"model": self.sound_model, "speed_mps": getattr(self._sm, "speed_mps", None),
                      "fit_bias": self.solve_travel_time_bias, "fit_scale": self.solve_sound_speed_scale,
                      "fit_lever_arm": self.solve_lever_arm,
                      "sigma_travel_time_s": self.sigma_travel_time_s, "bias_s": self.bias_s,
                      **self._ray_settings(), "ship_motion": self.ship_motion,
                      "receive_pose": ("interpolated" if self._rx_interpolated else
                                       "given" if pings.meta.get("receive_pose_given", True) else "transmit"),
                      "duplicates": self.duplicates, "duplicate_tolerance_s": self.duplicate_tolerance_s,
                      "attitude": "given" if pings.meta.get("attitude_given", True) else "absent, taken as 0",
                      **sol.settings.to_dict()})

    def _check_attitude(self, pings: Pings, lever_arm_b: Vector) -> None:
        """Refuse pings without attitude when the lever arm matters (not zero, or solved)."""
        if pings.meta.get("attitude_given", True):
            return
        if self.solve_lever_arm or any(float(v) != 0.0 for v in lever_arm_b):
            from ..read.pings import POSE_TX, PingTableError
            what = "the lever arm is solved" if self.solve_lever_arm else f"the lever arm is {list(lever_arm_b)} m"
            raise PingTableError(f"the table has no attitude columns ({', '.join(POSE_TX[3:])} missing) but "
                                 f"{what}: the transducer's position needs the attitude; give those columns or a "
                                 f"zero lever arm", path=str(pings.source), column=POSE_TX[3])

    def _duplicate_warnings(self) -> list[str]:
        d = self._duplicates
        if not d["groups"]:
            return []
        ex = "; ".join(f"{e['transponder']} at {e['time_tx']:.3f} s rows {', '.join(map(str, e['rows']))}"
                       for e in d["examples"][:3])
        what = {"first": f"the first of each kept, {d['rejected']} rejected ({DUPLICATE_REASON})",
                "drop": f"all {d['rejected']} rejected ({DUPLICATE_REASON})",
                "keep": "all used (policy keep): a late or echoed reply biases the fix; 'first' is safer"}
        return [f"{d['pings']} duplicate replies in {d['groups']} groups (transmit times within "
                f"{d['tolerance_s'] * 1e3:g} ms), e.g. {ex}: {what[d['policy']]}"]

    def _ray_settings(self) -> dict:
        """How the eigenrays were found: by the profile's table (its error bound, s, and the
        pings traced exactly out of its range) or exactly."""
        table = getattr(self._sm, "ray_table", None)
        if table is None:
            return {"ray_table": False} if self.sound_model == "raytrace" else {}
        return {"ray_table": True, "ray_table_error_bound_s": table.error_bound_s,
                "ray_table_exact_rays": table.n_exact}

    def _model_warnings(self, pings: Pings, svp: SoundSpeedProfile | None, k: float, T_abs: np.ndarray,
                        P_tx: np.ndarray, P_rx: np.ndarray) -> list[str]:
        """The box-in's own checks: the scale's size, the headings for a free lever arm, the
        profile's depths (``P_tx``, ``P_rx``: the transducers relative to the origin; a gap
        beyond the limit refused unless ``extend_profile``)."""
        out = []
        if self.solve_sound_speed_scale and not 0.95 <= k <= 1.05:
            out.append(f"sound-speed scale {k:.4f} is outside 0.95-1.05: check the profile and its units")
        if self.solve_lever_arm:
            hd = np.concatenate([pings.attitude_tx[:, 0], pings.attitude_rx[:, 0]])
            R = abs(np.mean(np.exp(1j * np.radians(hd))))
            if R > 0.7:
                out.append(f"headings are concentrated (mean resultant length {R:.2f}): the lever arm is "
                           f"poorly determined; sail headings round the compass")
        if svp is not None and self.sound_model != "constant":
            depths = self._surface - np.concatenate([T_abs[:, 2], P_tx[:, 2] + self._origin[2],
                                                     P_rx[:, 2] + self._origin[2]])
            above, below = svp.check_coverage(depths, extend=self.extend_profile,
                                              what="the transducers and the solved transponders")
            if below > 1.0:
                out.append(f"the profile ends at {svp.depth_m[-1]:g} m but a transponder is at "
                           f"{svp.depth_m[-1] + below:.1f} m: the last speed was held constant below the profile"
                           + (" (--svp-extend)" if self.extend_profile else ""))
            if above > 1.0:
                out.append(f"the profile starts at {svp.depth_m[0]:g} m but a transducer is at "
                           f"{svp.depth_m[0] - above:.1f} m: the first speed was held constant above the profile"
                           + (" (--svp-extend)" if self.extend_profile else ""))
        return out
