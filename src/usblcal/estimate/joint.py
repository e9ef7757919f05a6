"""Joint least squares from USBL fixes and two-way travel times together.

:class:`JointCalibrator` is the joint least-squares calibrator (:mod:`usblcal.estimate.lsq`)
with one more residual block, :class:`~usblcal.estimate.boxin.PingBlock`: the two-way
travel times of the box-in model (:mod:`usblcal.estimate.boxin`),

    t = (tau(P_tx, T) + tau(T, P_rx)) / k + b,     P = p + C_nb l,

sharing the transponder T and the lever arm l with the fixes (the USBL transceiver is the
transducer that measures the times), plus the travel-time bias b (``travel_time_bias_s``)
and the sound-speed scale k (``sound_speed_scale``) when they are free. The ranges pin the
transponder's position independently of the misalignment, which the fixes alone can only
separate from it through the pattern's geometry.

A box-in of the chosen transponder alone gives the start (transponder, bias and scale).
The joint fit then takes all of that transponder's pings: it is the estimation backbone's
(:mod:`usblcal.estimate.backbone`) with the fixes and the pings as two robust blocks, each
with its own robust spread, so that the robust loss and the rejection of a ping (reason
"residual" or "no_eigenray") or of a fix are scaled by the residuals of its own kind.
Each ping's residual is whitened by ``sigma_travel_time_s``.
"""

from __future__ import annotations

from typing import Any, Self

import numpy as np

from .. import _check
from .._deprecate import renamed_keywords
from .._types import Vector
from ..correct.soundspeed import MODELS, make_model
from ..read.pings import Pings
from ..read.survey import Survey
from ..read.svp import SoundSpeedProfile
from .backbone import rejection_counts
from .boxin import BoxIn, PingBlock, PingObservations, receive_poses
from .boxin_pings import DUPLICATE_REASON, with_duplicates
from .lsq import LSQ_SPACE, LsqCalibrator

__all__ = ["PingBlock", "JointCalibrator"]

_I_B, _I_K = LSQ_SPACE.index("travel_time_bias_s"), LSQ_SPACE.index("sound_speed_scale")


#: the old keyword spellings of :class:`JointCalibrator`'s ping settings (deprecated); the
#: least-squares ones are :data:`~usblcal.estimate.lsq.LSQ_RENAMES`
JOINT_RENAMES = {"fit_bias": "solve_travel_time_bias", "fit_sound_speed": "solve_sound_speed_scale"}


class JointCalibrator(LsqCalibrator):
    """Joint least squares from fixes and travel times (module docstring).

    Takes every :class:`~usblcal.estimate.lsq.LsqCalibrator` setting (``loss``,
    ``loss_scale``, ``reject_sigma``, ... apply to the fixes and the pings alike), and for
    the pings: sound_model ('raytrace', 'harmonic', 'constant'), speed_mps (constant model),
    solve_travel_time_bias (a travel-time bias), bias_s (its known or starting value),
    solve_sound_speed_scale (a sound-speed scale), sigma_travel_time_s. The old spellings
    ``fit_bias`` and ``fit_sound_speed`` are deprecated (:data:`JOINT_RENAMES`).

    Fitted, besides the lsq attributes: ``boxin_`` (the box-in that gave the start, a fitted
    :class:`BoxIn`), ``ping_used_`` (bool mask over the given transponder's pings).
    """

    @renamed_keywords(JOINT_RENAMES)
    def __init__(self, *, sound_model: str = "raytrace", speed_mps: float | None = None,
                 solve_travel_time_bias: bool = False, bias_s: float = 0.0, solve_sound_speed_scale: bool = False,
                 sigma_travel_time_s: float = 5e-5,
                 **lsq_settings: Any) -> None:
        super().__init__(**lsq_settings)
        c = _check
        self.sound_model = c.choice("sound_model", sound_model, MODELS)
        self.speed_mps = c.optional_number("speed_mps", speed_mps, c.SOUND_SPEED_MPS)
        self.solve_travel_time_bias = c.flag("solve_travel_time_bias", solve_travel_time_bias)
        self.bias_s = c.number("bias_s", bias_s, c.TIME_BIAS_S)
        self.solve_sound_speed_scale = c.flag("solve_sound_speed_scale", solve_sound_speed_scale)
        self.sigma_travel_time_s = c.number("sigma_travel_time_s", sigma_travel_time_s, c.SIGMA_TIME_S)
        self._pings_block: PingBlock | None = None
        self._ping_start = (0.0, 1.0)

    def free_names(self) -> list[str]:
        names = super().free_names()
        if self._pings_block is not None:
            if self.solve_travel_time_bias:
                names.append("travel_time_bias_s")
            if self.solve_sound_speed_scale:
                names.append("sound_speed_scale")
        return names

    def start_vector(self, transponder_n: Vector, lever_arm_b: Vector) -> np.ndarray:
        x = super().start_vector(transponder_n, lever_arm_b)
        x[_I_B], x[_I_K] = self._ping_start
        return x

    def blocks(self, survey: Survey, transponder_n: Vector, lever_arm_b: Vector) -> list:
        out = super().blocks(survey, transponder_n, lever_arm_b)
        return out + ([self._pings_block] if self._pings_block is not None else [])

    def fit(self, survey: Survey, transponder_n: Vector, lever_arm_b: Vector = (0.0, 0.0, 0.0),
            pings: Pings | None = None, svp: SoundSpeedProfile | None = None, surface_height: float = 0.0,
            transponder_id: str | None = None) -> Self:
        """Calibrate from the fixes of ``survey`` and, when given, the travel times of
        ``pings`` to transponder ``transponder_id`` (the only one when None) through ``svp``.

        transponder_n: as for LsqCalibrator (start, prior mean or fixed value); with pings and
        a free transponder, the fit starts from the box-in's position instead.
        """
        self._pings_block = None
        self._ping_start = (self.bias_s, 1.0)
        if pings is None:
            return super().fit(survey, transponder_n, lever_arm_b)
        if pings.latlon_tx is not None:
            from ..read.pings import PingTableError
            raise PingTableError("the ping table gives latitude and longitude: the joint fit needs the pings in the "
                                 "survey's easting and northing (only usblcal boxin projects them)",
                                 path=str(pings.source), column="latitude_tx")
        ids = pings.transponder_ids
        if transponder_id is None:
            if len(ids) != 1:
                raise ValueError(f"{pings.source} has {len(ids)} transponders ({', '.join(ids)}): say which one "
                                 f"the survey's fixes are of")
            transponder_id = ids[0]
        if transponder_id not in ids:
            raise ValueError(f"{pings.source} has no transponder {transponder_id!r}; it has {', '.join(ids)}")
        mine = pings.subset(np.flatnonzero(pings.transponder == transponder_id))
        box = BoxIn(sound_model=self.sound_model, speed_mps=self.speed_mps,
                    solve_travel_time_bias=self.solve_travel_time_bias, bias_s=self.bias_s,
                    solve_sound_speed_scale=self.solve_sound_speed_scale, sigma_travel_time_s=self.sigma_travel_time_s,
                    loss=self.loss,
                    reject_sigma=self.reject_sigma, max_iter=self.max_iter, ship_motion=self.ship_motion,
                    extend_profile=bool(getattr(self.refraction, "extend_profile", False))).fit(mine, svp, lever_arm_b,
                                                                                                 surface_height)
        rb = box.result_
        self.boxin_ = box
        self._ping_start = (rb.transponders[0].travel_time_bias_s, rb.sound_speed_scale)
        model = make_model(self.sound_model, svp, self.speed_mps)
        # a table without receive poses: interpolated from this transponder's pings (as the box-in did)
        mine, no_pose = receive_poses(mine) if self.ship_motion else (mine, None)
        self._pings_block = PingBlock(PingObservations(mine, model, surface_height=surface_height),
                                      self.sigma_travel_time_s,
                                      source=str(pings.source))
        no_pose = with_duplicates(no_pose, box.reject_reason_ == DUPLICATE_REASON)   # as the box-in's policy
        self._pings_block.no_receive_pose = no_pose if no_pose is not None and np.any(no_pose != "") else None
        start = rb.transponders[0].transponder_n if self.estimate_transponder == "free" else transponder_n
        super().fit(survey, start, lever_arm_b)
        self._add_ping_summary(transponder_id, box)
        return self

    def _add_ping_summary(self, transponder_id: str, box: BoxIn) -> None:
        blk = self._pings_block
        assert blk is not None  # called after a fit with pings
        b = len(self.solution_.kept) - 1
        kept, reasons = self.solution_.kept[b], self.solution_.reasons[b]
        r, _ = blk.residuals(self.x_, np.flatnonzero(kept), jac=False)
        res_s = r[:, 0] * blk.sigma
        self.ping_used_ = kept
        R = self.result_
        R.residuals["pings"] = {"rms_s": float(np.sqrt(np.mean(res_s ** 2))) if len(res_s) else None,
                                "n_used": int(kept.sum()), "transponder_id": transponder_id,
                                "robust_spread": float(self.solution_.spread[b]),
                                "sigma0": self.solution_.block_sigma0[b]}
        R.rejected["pings"] = rejection_counts(reasons)
        R.settings.update({"pings": True, "sound_model": self.sound_model, "fit_bias": self.solve_travel_time_bias,
                           "bias_s": self.bias_s, "fit_sound_speed": self.solve_sound_speed_scale,
                           "sigma_travel_time_s": self.sigma_travel_time_s})
        R.warnings.extend(f"pings (box-in start): {w}" for w in box.model_warnings_ + box.duplicate_warnings_)
