"""Joint least squares from USBL fixes and two-way travel times together.

:class:`JointCalibrator` is the joint least-squares calibrator (:mod:`usblcal.estimate.lsq`)
with one more residual block, :class:`PingBlock`: the two-way travel times of the box-in
model (:mod:`usblcal.estimate.boxin`),

    t = (tau(P_tx, T) + tau(T, P_rx)) / k + b,     P = p + C_nb l,

sharing the transponder T and the lever arm l with the fixes (the USBL transceiver is the
transducer that measures the times), plus the travel-time bias b (``travel_time_bias_s``)
and the sound-speed scale k (``sound_speed_scale``) when they are free. The ranges pin the
transponder's position independently of the misalignment, which the fixes alone can only
separate from it through the pattern's geometry.

The pings are cleaned first by a box-in of the chosen transponder alone (robust loss and the
final rejection of :class:`~usblcal.estimate.boxin.BoxIn`, every rejected ping counted by
reason); the kept pings then enter the joint fit, which also starts from the box-in's
transponder, bias and scale. Each ping's residual is whitened by ``sigma_travel_time_s``.
"""

from __future__ import annotations

import numpy as np

from .. import _check
from ..correct.soundspeed import MODELS, make_model
from ..read.pings import Pings
from ..read.survey import Survey
from ..read.svp import SoundSpeedProfile
from .boxin import LOSSES as PING_LOSSES
from .boxin import BoxIn, PingObservations
from .lsq import PARAM_NAMES, LsqCalibrator

__all__ = ["PingBlock", "JointCalibrator"]

_I_T, _I_L = slice(3, 6), slice(7, 10)
_I_B, _I_K = PARAM_NAMES.index("travel_time_bias_s"), PARAM_NAMES.index("sound_speed_scale")


class PingBlock:
    """Two-way travel times of one transponder as an lsq residual block: (n, 1) whitened
    residuals (measured - predicted) / sigma and their Jacobian (n, 1, P) on PARAM_NAMES."""

    robust = True
    k = 1

    def __init__(self, obs: PingObservations, sigma_travel_time_s: float):
        if len(obs.ids) != 1:
            raise ValueError(f"a ping block holds one transponder, got {obs.ids}")
        self.obs = obs
        self.sigma = float(sigma_travel_time_s)
        self.n = obs.n

    def predict(self, x: np.ndarray, idx, jac: bool = True):
        T = (x[_I_T] - self.obs.origin)[None, :]
        return self.obs.predict(T, np.array([x[_I_B]]), float(x[_I_K]), x[_I_L], idx, jac)

    def residuals(self, x: np.ndarray, idx=None, jac: bool = True, cols=None):
        idx = np.arange(self.n) if idx is None else idx
        pred, g = self.predict(x, idx, jac)
        r = ((self.obs.tt[idx] - pred) / self.sigma)[:, None]
        if not jac:
            return r, None
        J = np.zeros((len(idx), 1, len(PARAM_NAMES)))
        J[:, 0, _I_T] = -g.d_T / self.sigma
        J[:, 0, _I_L] = -g.d_lever / self.sigma
        J[:, 0, _I_B] = -1.0 / self.sigma
        J[:, 0, _I_K] = -g.d_scale / self.sigma
        return r, (J if cols is None else J[:, :, cols])


class JointCalibrator(LsqCalibrator):
    """Joint least squares from fixes and travel times (module docstring).

    Takes every :class:`~usblcal.estimate.lsq.LsqCalibrator` setting, and for the pings:
    sound_model ('raytrace', 'harmonic', 'constant'), speed_mps (constant model),
    fit_bias (a travel-time bias), bias_s (its known or starting value), fit_sound_speed
    (a sound-speed scale), sigma_travel_time_s, ping_loss, ping_reject_at (the box-in's
    cleaning).

    Fitted, besides the lsq attributes: ``boxin_`` (the cleaning box-in, a fitted
    :class:`BoxIn`), ``ping_used_`` (bool mask over the given transponder's pings).
    """

    def __init__(self, *, sound_model: str = "raytrace", speed_mps: float | None = None, fit_bias: bool = False,
                 bias_s: float = 0.0, fit_sound_speed: bool = False, sigma_travel_time_s: float = 5e-5,
                 ping_loss: str = "huber", ping_reject_at: float | None = 4.0, **lsq_settings):
        super().__init__(**lsq_settings)
        c = _check
        self.sound_model = c.choice("sound_model", sound_model, MODELS)
        self.speed_mps = c.optional_number("speed_mps", speed_mps, c.SOUND_SPEED_MPS)
        self.fit_bias = c.flag("fit_bias", fit_bias)
        self.bias_s = c.number("bias_s", bias_s, c.TIME_BIAS_S)
        self.fit_sound_speed = c.flag("fit_sound_speed", fit_sound_speed)
        self.sigma_travel_time_s = c.number("sigma_travel_time_s", sigma_travel_time_s, c.SIGMA_TIME_S)
        self.ping_loss = c.choice("ping_loss", ping_loss, PING_LOSSES)
        self.ping_reject_at = c.optional_number("ping_reject_at", ping_reject_at, c.K_SIGMA)
        self._pings_block = None
        self._ping_start = (0.0, 1.0)

    def free_names(self) -> list[str]:
        names = super().free_names()
        if self._pings_block is not None:
            if self.fit_bias:
                names.append("travel_time_bias_s")
            if self.fit_sound_speed:
                names.append("sound_speed_scale")
        return names

    def start_vector(self, transponder_n, lever_arm_b) -> np.ndarray:
        x = super().start_vector(transponder_n, lever_arm_b)
        x[_I_B], x[_I_K] = self._ping_start
        return x

    def blocks(self, survey: Survey, transponder_n, lever_arm_b) -> list:
        out = super().blocks(survey, transponder_n, lever_arm_b)
        return out + ([self._pings_block] if self._pings_block is not None else [])

    def fit(self, survey: Survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0), pings: Pings | None = None,
            svp: SoundSpeedProfile | None = None, surface_height: float = 0.0,
            transponder_id: str | None = None) -> "JointCalibrator":
        """Calibrate from the fixes of ``survey`` and, when given, the travel times of
        ``pings`` to transponder ``transponder_id`` (the only one when None) through ``svp``.

        transponder_n: as for LsqCalibrator (start, prior mean or fixed value); with pings and
        a free transponder, the fit starts from the box-in's position instead.
        """
        self._pings_block = None
        self._ping_start = (self.bias_s, 1.0)
        if pings is None:
            return super().fit(survey, transponder_n, lever_arm_b)
        ids = pings.transponder_ids
        if transponder_id is None:
            if len(ids) != 1:
                raise ValueError(f"{pings.source} has {len(ids)} transponders ({', '.join(ids)}): say which one "
                                 f"the survey's fixes are of")
            transponder_id = ids[0]
        if transponder_id not in ids:
            raise ValueError(f"{pings.source} has no transponder {transponder_id!r}; it has {', '.join(ids)}")
        mine = pings.subset(np.flatnonzero(pings.transponder == transponder_id))
        box = BoxIn(model=self.sound_model, speed_mps=self.speed_mps, fit_bias=self.fit_bias, bias_s=self.bias_s,
                    fit_scale=self.fit_sound_speed, sigma_travel_time_s=self.sigma_travel_time_s,
                    loss=self.ping_loss, reject_at=self.ping_reject_at).fit(mine, svp, lever_arm_b, surface_height)
        rb = box.result_
        self.boxin_, self.ping_used_ = box, box.used_
        self._ping_start = (rb.transponders[0].travel_time_bias_s, rb.sound_speed_scale)
        model = make_model(self.sound_model, svp, self.speed_mps)
        obs = PingObservations(mine.subset(np.flatnonzero(box.used_)), model, surface_height)
        self._pings_block = PingBlock(obs, self.sigma_travel_time_s)
        start = rb.transponders[0].transponder_n if self.estimate_transponder == "free" else transponder_n
        super().fit(survey, start, lever_arm_b)
        self._add_ping_summary(transponder_id, rb)
        return self

    def _add_ping_summary(self, transponder_id, rb) -> None:
        blk = self._pings_block
        r, _ = blk.residuals(self.x_, None, jac=False)
        res_s = r[:, 0] * blk.sigma
        R = self.result_
        R.residuals["pings"] = {"rms_s": float(np.sqrt(np.mean(res_s ** 2))), "n_used": int(blk.n),
                                "transponder_id": transponder_id}
        R.rejected["pings"] = dict(rb.rejected)
        R.settings.update({"pings": True, "sound_model": self.sound_model, "fit_bias": self.fit_bias,
                           "bias_s": self.bias_s, "fit_sound_speed": self.fit_sound_speed,
                           "sigma_travel_time_s": self.sigma_travel_time_s, "ping_loss": self.ping_loss,
                           "ping_reject_at": self.ping_reject_at})
        R.warnings.extend(f"pings (box-in cleaning): {w}" for w in rb.warnings)
