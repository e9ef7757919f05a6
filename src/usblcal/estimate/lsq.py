"""Joint least-squares calibration from all fixes of any pattern: the estimator :class:`LsqCalibrator`.

The model of one fix, r_i = s * C_bt^T ( C_nb(t_i + tau)^T (T - p(t_i + tau)) - l ) + noise
(or the fix formed through a sound-velocity profile), its Jacobian and its whitening are
in :mod:`usblcal.estimate.fixblock` (:class:`~usblcal.estimate.fixblock.FixBlock`); this
module sets the fit up from the options, runs it and assembles the :class:`LsqResult`.

The fit is the estimation backbone's (:mod:`usblcal.estimate.backbone`, docs/least-squares.md):
a robust fit whose loss threshold follows the robust spread of the residuals; rejection of
a fix whose range residual / s_r or angular residual / (rho s_a), divided by that spread,
exceeds ``reject_sigma`` (reasons "range", "angle", "range+angle"; "non_finite" first);
plain weighted least squares on the kept fixes until the kept set is stable. The 1-sigma
of each parameter is from the covariance (J^T W J)^-1 scaled by the a-posteriori variance
factor chi^2 / (m - p), and the chi-square test of that factor says whether the fit is
consistent with the stated noise (``result_.variance_test``).

Parameters: the full vector :data:`LSQ_SPACE` (:data:`PARAM_NAMES` are its internal names,
whose suffixes are the internal units: radians for the angles, m, s, unitless scales;
:data:`OUTPUT_NAMES` the names results are reported under: degrees for the angles). The
objective is a list of residual blocks (:class:`FixBlock`, the USBL fixes;
:class:`~usblcal.estimate.backbone.PriorBlock`, Gaussian priors; the travel times'
:class:`~usblcal.estimate.boxin.PingBlock` in the joint fit).

The names of :mod:`usblcal.estimate.fixblock` used by other code (:data:`LSQ_SPACE`,
:data:`PARAM_NAMES`, :data:`OUTPUT_NAMES`, :data:`DEFAULT_CHUNK`, :class:`FixBlock`,
:func:`fix_whitener`) are importable from here as well.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Self

import numpy as np

from .. import _check
from .._check import finite_or_none
from .._deprecate import renamed_keywords
from .._types import Vector
from ..correct.refraction import FixModel, survey_geometry_check
from ..frames import CONVENTION, attitude2C_nb, misalignment2C_bt
from ..noise import NavigationNoise, navigation_keywords
from ..read.survey import Survey
from .backbone import (
    LOSSES,
    WARN_SIGMA,
    FitOptions,
    PriorBlock,
    Solution,
    fit_warnings,
    normal_equations,
    rejection_counts,
    solve,
    uncertainty,
)
from .fixblock import (
    _I_ANG,
    _I_CF,
    _I_L,
    _I_S,
    _I_T,
    _I_TAU,
    DEFAULT_CHUNK,
    LSQ_SPACE,
    OUTPUT_NAMES,
    PARAM_NAMES,
    FixBlock,
    fix_whitener,
)

__all__ = ["LSQ_SPACE", "PARAM_NAMES", "OUTPUT_NAMES", "LOSSES", "TRANSPONDER_MODES", "FixBlock", "PriorBlock",
           "LsqResult", "LsqCalibrator", "fix_whitener", "WARN_SIGMA", "DEFAULT_CHUNK"]

log = logging.getLogger(__name__)

TRANSPONDER_MODES = ("free", "fixed", "prior")
#: the old keyword spellings of :class:`LsqCalibrator` (deprecated) -> the names of every estimator
LSQ_RENAMES = {"range_scale": "solve_range_scale", "lever_arm": "solve_lever_arm", "latency": "solve_latency",
               "array_sound_speed": "solve_array_sound_speed", "transponder_sigma": "sigma_transponder_m",
               "lever_arm_sigma": "sigma_lever_arm_m"}
METHOD = "lsq"
CORRELATION_ADVICE = "add lines or headings in other directions, or fix one of them"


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
    used_mask: np.ndarray | None = field(repr=False, default=None)
    reasons: np.ndarray | None = field(repr=False, default=None)
    settings: dict = field(default_factory=dict)
    method: str = METHOD
    convention: str = CONVENTION
    #: the chi-square test of the variance factor (backbone.VarianceTest.to_dict, with
    #: ``by_type`` per observation type when there are several)
    variance_test: dict | None = None
    #: the fix model (FixModel.describe, None: straight lines), the solved face speed and the
    #: refraction geometry check (docs/sound-speed.md)
    sound_speed: dict | None = None
    #: the ship-motion model: ``modelled``, ``reason`` (why not, None when modelled), the
    #: ``sound_speed_mps`` of the two-way times, ``n_no_transmit_pose`` (docs/least-squares.md)
    ship_motion: dict | None = None

    @property
    def C_bt(self) -> np.ndarray:
        return misalignment2C_bt(self.alpha_deg, self.beta_deg, self.gamma_deg)

    def __repr__(self) -> str:
        used = "" if self.used_mask is None else f", {int(np.sum(self.used_mask))} of {len(self.used_mask)} fixes used"
        sigma0 = math.sqrt(self.variance_factor) if self.variance_factor >= 0 else float("nan")
        return (f"LsqResult(alpha={self.alpha_deg:.4f}, beta={self.beta_deg:.4f}, gamma={self.gamma_deg:.4f} deg, "
                f"sigma0 {sigma0:.3f}, {self.iterations} iterations" + ("" if self.converged else " NOT converged")
                + f"{used}, {len(self.warnings)} warnings)")

    def to_dict(self) -> dict:
        """The public JSON contract (docs/json-result.md): angles in deg, transponder in n and
        lever arm in b in m, sigmas, correlation, residuals, rejections and settings."""
        from .. import __version__
        return {
            "alpha_deg": self.alpha_deg, "beta_deg": self.beta_deg, "gamma_deg": self.gamma_deg,
            "method": self.method, "convention": self.convention,
            "parameters": dict(self.parameters), "sigma": dict(self.sigma),
            "correlation": {"names": list(self.correlation_names),
                            "matrix": [[float(v) for v in row] for row in self.correlation]},
            "residuals": self.residuals, "rejected": self.rejected,
            "transponder_n": [float(v) for v in self.transponder_n],
            "lever_arm_b": [float(v) for v in self.lever_arm_b],
            "range_scale": float(self.range_scale), "latency_s": float(self.latency_s),
            "variance_factor": finite_or_none(self.variance_factor), "variance_test": self.variance_test,
            "iterations": int(self.iterations), "converged": bool(self.converged), "settings": self.settings,
            "sound_speed": self.sound_speed, "ship_motion": self.ship_motion,
            "warnings": list(self.warnings), "usblcal_version": __version__, "lines": self.lines,
        }


def _sigma3(name: str, value) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if np.ndim(value) == 0:
        v = _check.number(name, value, _check.POSITIVE)
        return v, v, v
    return _check.vector(name, value, _check.POSITIVE)


def _sigmas(name: str, value, rng):
    """None, one 1-sigma for all three components, or three (each inside ``rng``)."""
    if value is None:
        return None
    if np.ndim(value) == 0:
        return _check.number(name, value, rng)
    return _check.vector(name, value, rng)


class LsqCalibrator(FitOptions):
    """Joint least-squares USBL calibration (see the module docstring for the model).

    Parameters
    ----------
    estimate_transponder: "free" (start at the given position), "fixed" or "prior"
        (free with the prior sigmas ``sigma_transponder_m`` (E, N, U) in m about the given one).
    solve_range_scale: estimate a range scale factor (sound-speed error).
    solve_lever_arm: estimate the lever arm (b) with the prior ``sigma_lever_arm_m`` (m, scalar
        or 3; None: no prior, rarely determinable).
    solve_latency: estimate a USBL-to-navigation latency (s).
    sigma_range_m, sigma_angle_deg: the USBL noise model (conventions.md).
    navigation_noise: a :class:`~usblcal.noise.NavigationNoise`, the navigation and attitude
        noise propagated into each fix's covariance (default None: none, the USBL model alone,
        as conventions.md); the separate ``sigma_heading_deg``, ... keywords are deprecated.
    loss: "huber", "cauchy" or "linear" (:data:`LOSSES`); loss_scale: its threshold in units of
        the robust spread of the fixes' Mahalanobis norms (a good fix has about sqrt(3)).
    reject_sigma: rejection bound on the normalised range and angular residuals, in units of
        their robust spread (None: no rejection; the robust fit is then final).
    max_iter, tol: Levenberg-Marquardt limits; stop when the step's size sqrt(d^T A d) is
        below ``tol`` (d in units of the formal sigmas).
    chunk_size: fixes per block (default :data:`DEFAULT_CHUNK`) when accumulating the normal
        equations and in every other pass over the fixes, so that the memory of the fit is this
        many fixes times the unknowns besides a few numbers per fix (None: all fixes in one
        block, the dense normal equations; the same estimates to round-off).
    warn_sigma: overrides of :data:`WARN_SIGMA`; warn_correlation: abs(r) above which a
        pair of parameters is reported as not separable.
    start_deg: starting (alpha, beta, gamma).
    refraction: a :class:`~usblcal.correct.refraction.FixModel`: the fixes are predicted as the
        USBL forms them through that sound-velocity profile (docs/sound-speed.md); None:
        straight lines (the geometric vector).
    solve_array_sound_speed: solve the true sound speed at the array face (m/s, one for all fixes;
        needs ``refraction``), started at the model's ``array_sound_speed_mps`` or the
        profile's speed at the mean transceiver depth.
    ship_motion: model the ship's motion during the ping (default True; ``--no-ship-motion``
        turns it off): a fix's range is the
        mean of the transmit leg, from the pose interpolated within its line at its time minus
        its two-way time 2 ‖r‖ / c, and the receive leg, to the fix's own pose (c: the fix
        model's ``usbl_sound_speed_mps``, else 1500 m/s). A fix without a transmit pose is
        rejected with its reason (:data:`~usblcal.estimate.fixblock.TRANSMIT_REASONS`). Not
        applied to a survey whose ``meta["ship_motion"]`` is False (fixes formed from one
        pose, as the simulator makes by default); ``result_.ship_motion`` says which.

    Fitted: ``result_`` (:class:`LsqResult`), ``parameters_`` / ``sigma_`` (dicts, output
    units), ``covariance_``, ``correlation_``, ``misalignment_``, ``C_bt_``, ``x_`` (full
    internal vector), ``free_`` (output names of the free parameters), ``solution_`` (the
    backbone's :class:`~usblcal.estimate.backbone.Solution`), ``fix_model_`` (the fix model at
    the solution: the solved face speed in it; None without one), ``geometry_check_`` (the
    refraction geometry, :class:`~usblcal.correct.refraction.GeometryCheck`).
    """

    @navigation_keywords
    @renamed_keywords(LSQ_RENAMES)
    def __init__(self, *, estimate_transponder: str = "free",
                 sigma_transponder_m: float | Sequence[float] | None = None,
                 solve_range_scale: bool = False, solve_lever_arm: bool = False,
                 sigma_lever_arm_m: float | Sequence[float] | None = 0.1, solve_latency: bool = False,
                 sigma_range_m: float = 0.2, sigma_angle_deg: float = 0.25, loss: str = "huber",
                 loss_scale: float = 3.0, reject_sigma: float | None = 4.0, max_iter: int = 50, tol: float = 1e-7,
                 warn_sigma: dict | None = None, warn_correlation: float = 0.95,
                 start_deg: Sequence[float] = (0.0, 0.0, 0.0), navigation_noise: NavigationNoise | None = None,
                 chunk_size: int | None = DEFAULT_CHUNK,
                 refraction: FixModel | None = None, solve_array_sound_speed: bool = False,
                 ship_motion: bool = True):
        c = _check
        self.estimate_transponder = c.choice("estimate_transponder", estimate_transponder, TRANSPONDER_MODES)
        if estimate_transponder == "prior" and sigma_transponder_m is None:
            raise ValueError("estimate_transponder='prior' needs sigma_transponder_m=(sE, sN, sU) in m")
        self.sigma_transponder_m = _sigmas("sigma_transponder_m", sigma_transponder_m, c.PRIOR_SIGMA_M)
        self.solve_range_scale = c.flag("solve_range_scale", solve_range_scale)
        self.solve_lever_arm = c.flag("solve_lever_arm", solve_lever_arm)
        self.sigma_lever_arm_m = _sigmas("sigma_lever_arm_m", sigma_lever_arm_m, c.SIGMA_M)
        self.solve_latency = c.flag("solve_latency", solve_latency)
        self.sigma_range_m = c.number("sigma_range_m", sigma_range_m, c.SIGMA_M)
        self.sigma_angle_deg = c.number("sigma_angle_deg", sigma_angle_deg, c.SIGMA_ANGLE_DEG)
        if navigation_noise is not None and not isinstance(navigation_noise, NavigationNoise):
            raise ValueError(f"navigation_noise must be a usblcal.NavigationNoise (or None), got {navigation_noise!r}")
        self.navigation_noise = NavigationNoise() if navigation_noise is None else navigation_noise
        self._set_fit_options(loss=loss, loss_scale=loss_scale, reject_sigma=reject_sigma, max_iter=max_iter, tol=tol,
                              chunk_size=chunk_size, warn_sigma=warn_sigma, warn_correlation=warn_correlation)
        self.start_deg = c.vector("start_deg", start_deg, c.ANGLE_DEG)
        if refraction is not None and not isinstance(refraction, FixModel):
            raise ValueError("refraction must be a usblcal.correct.refraction.FixModel (or None)")
        self.refraction = refraction
        self.solve_array_sound_speed = c.flag("solve_array_sound_speed", solve_array_sound_speed)
        if self.solve_array_sound_speed and refraction is None:
            raise ValueError("solve_array_sound_speed=True (--solve-array-sound-speed) needs the fix model: a "
                             "sound-velocity profile (refraction=FixModel(profile), --svp SVP.csv)")
        self._cf_start: float | None = None
        self.ship_motion = c.flag("ship_motion", ship_motion)

    def nav_sigma(self) -> tuple[float, float, float, float, float, float]:
        """(heading, pitch, roll deg; GNSS E, N, U m) 1-sigmas propagated into the fix covariance."""
        return self.navigation_noise.sigmas()

    # ----------------------------------------------------------------- set-up
    def free_names(self) -> list[str]:
        """Output names of the free parameters (:data:`OUTPUT_NAMES`), in vector order."""
        names = list(OUTPUT_NAMES[:3])
        if self.estimate_transponder != "fixed":
            names += list(OUTPUT_NAMES[3:6])
        if self.solve_range_scale:
            names.append("range_scale")
        if self.solve_lever_arm:
            names += list(OUTPUT_NAMES[7:10])
        if self.solve_latency:
            names.append("latency_s")
        if self.solve_array_sound_speed:
            names.append("array_sound_speed_mps")
        return names

    def free_index(self) -> np.ndarray:
        """Positions of the free parameters in the full vector."""
        return np.array([LSQ_SPACE.index(n) for n in self.free_names()], dtype=int)

    def start_vector(self, transponder_n: Vector, lever_arm_b: Vector) -> np.ndarray:
        """The full starting vector (internal units)."""
        x = np.zeros(len(LSQ_SPACE))
        x[_I_ANG] = np.deg2rad(self.start_deg)
        x[_I_T] = _check.vector("transponder_n", transponder_n)
        x[_I_S] = 1.0
        x[_I_L] = _check.vector("lever_arm_b", lever_arm_b)
        if self.refraction is not None:
            x[_I_CF] = self.refraction.array_sound_speed_mps or self._cf_start or 0.0
        return x

    def face_speed_start(self, survey: Survey, lever_arm_b: Vector) -> float | None:
        """The face speed the fit starts from (solved) or holds: the model's, or the profile's
        speed at the mean transceiver depth (None without a fix model)."""
        m = self.refraction
        if m is None:
            return None
        if m.array_sound_speed_mps is not None:
            return m.array_sound_speed_mps
        C_nb = attitude2C_nb(survey.heading, survey.pitch, survey.roll)
        u = survey.p_n[:, 2] + (C_nb @ np.asarray(lever_arm_b, dtype=float))[:, 2]
        u = u[np.isfinite(u)]
        return float(m.profile.speed_at(m.surface_height - float(u.mean()))) if u.size else None

    def misfit_causes(self) -> list[str]:
        """What can make the fixes' residuals larger than the noise model allows, given what
        this configuration leaves out (the words of the chi-square flag)."""
        out = []
        if self.refraction is None:
            out.append("refraction: no sound-velocity profile was given (--svp SVP.csv), and fixes bend with the "
                       "water's sound speed (docs/sound-speed.md; the residuals against horizontal offset show it)")
        else:
            out.append("a profile that is not the water's, or fixes the USBL ray-traced itself (--fixes-raytraced) "
                       "taken as uncompensated or the other way round")
            if not self.solve_array_sound_speed:
                out.append("a wrong array-face sound speed (--array-sound-speed, or solve it: "
                           "--solve-array-sound-speed)")
        if not self.solve_range_scale:
            out.append("a range (sound-speed) scale error (--solve-range-scale)")
        if not self.solve_latency:
            out.append("a latency between the USBL and the navigation (--solve-latency)")
        if self.estimate_transponder == "fixed":
            out.append("a wrong transponder position (it is held by --fix-transponder)")
        if not self.solve_lever_arm:
            out.append("a wrong lever arm (--lever-arm)")
        if not self.navigation_noise:
            out.append("heading, attitude or GNSS noise left out of the noise model (--sigma-heading, "
                       "--sigma-pitch-roll, --sigma-gnss)")
        if self.reject_sigma is None:
            out.append("outliers (nothing is rejected: --reject-sigma 0)")
        out.append("--sigma-range / --sigma-angle smaller than the USBL's real noise")
        return out

    def ship_motion_applies(self, survey: Survey) -> tuple[bool, str | None]:
        """(whether the ship's motion is modelled for ``survey``, why not: None when it is)."""
        if not self.ship_motion:
            return False, "turned off (ship_motion=False)"
        if survey.meta.get("ship_motion", True) is False:
            return False, "the survey's fixes were formed from one pose (meta ship_motion False)"
        return True, None

    def blocks(self, survey: Survey, transponder_n: Vector, lever_arm_b: Vector) -> list:
        """The residual blocks of this configuration: fixes, then the priors."""
        fb = FixBlock(survey, self.sigma_range_m, self.sigma_angle_deg, with_rates=self.solve_latency,
                      nav_sigma=self.nav_sigma(), refraction=self.refraction,
                      solve_array_speed=self.solve_array_sound_speed,
                      chunk_size=self.chunk_size, ship_motion=self.ship_motion_applies(survey)[0])
        fb.misfit_causes = tuple(self.misfit_causes())
        out: list = [fb]
        if self.estimate_transponder == "prior":
            out.append(PriorBlock(np.arange(3, 6), transponder_n,
                                  _sigma3("sigma_transponder_m", self.sigma_transponder_m),
                                  label="transponder prior"))
        if self.solve_lever_arm and self.sigma_lever_arm_m is not None:
            out.append(PriorBlock(np.arange(7, 10), lever_arm_b, _sigma3("sigma_lever_arm_m", self.sigma_lever_arm_m),
                                  label="lever-arm prior", advice="measure the lever arm instead"))
        return out

    # -------------------------------------------------------------------- fit
    def fit(self, survey: Survey, transponder_n: Vector,
            lever_arm_b: Vector = (0.0, 0.0, 0.0)) -> Self:
        """Calibrate from every fix of ``survey``.

        transponder_n: (E, N, U) in n: the starting value (free), the prior mean
        (prior) or the known position (fixed). lever_arm_b: antenna -> transceiver (b),
        the known value or the prior mean.
        """
        transponder_n = _check.vector("transponder_n", transponder_n, _check.POSITION_N)
        lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
        self._cf_start = self.face_speed_start(survey, lever_arm_b)
        x0 = self.start_vector(transponder_n, lever_arm_b)
        free = self.free_index()
        blocks = self.blocks(survey, transponder_n, lever_arm_b)
        fb: FixBlock = blocks[0]
        fb.set_start(x0)
        _, codes = fb.usable_codes()
        n_usable, no_ray, no_tx = int((codes == 0).sum()), int((codes == 2).sum()), int((codes > 2).sum())
        del codes
        if n_usable * 3 <= len(free):
            raise ValueError(f"{survey.source}: only {n_usable} usable fixes for {len(free)} parameters"
                             + (f" ({no_ray} fixes have no eigenray through the profile at the start: check the "
                                f"profile, its depths, --surface-height and the transponder start)" if no_ray else "")
                             + (f" ({no_tx} fixes have no transmit pose in their line for the ship-motion model: "
                                f"lines of two or more fixes in time order, or ship_motion=False)" if no_tx else ""))
        sol = solve(blocks, x0, free, self.solve_settings())
        self._finish(survey, blocks, sol)
        return self

    def information(self, survey: Survey, x_full: np.ndarray, transponder_n: Vector | None = None,
                    lever_arm_b: Vector | None = None,
                    mask: np.ndarray | None = None) -> tuple[np.ndarray, list[str]]:
        """Fisher information J^T W J (free parameters, internal units) at ``x_full`` and the
        output names of its rows. Priors are centred on transponder_n / lever_arm_b (default:
        x_full's); ``mask``: the fixes to use (default all)."""
        x_full = np.asarray(x_full, dtype=float)
        T = x_full[_I_T] if transponder_n is None else transponder_n
        lev = x_full[_I_L] if lever_arm_b is None else lever_arm_b
        free = self.free_index()
        blocks = self.blocks(survey, T, lev)
        blocks[0].set_start(x_full)
        items = ([np.arange(len(survey)) if mask is None else np.flatnonzero(mask)]
                 + [np.arange(b.n) for b in blocks[1:]])
        A, _, _, _ = normal_equations(blocks, items, x_full, free, self.chunk_size)
        return A, self.free_names()

    def _finish(self, survey: Survey, blocks: list, sol: Solution) -> None:
        fb: FixBlock = blocks[0]
        x, kept, reasons = sol.x, sol.kept[0], sol.reasons[0]
        unc = uncertainty(sol.covariance, LSQ_SPACE, sol.free)
        names = unc.names
        xo = LSQ_SPACE.to_output(x)
        params = {nm: float(xo[i]) for nm, i in zip(names, sol.free)}
        # residuals of the kept fixes, frame t, line by line (one line's residuals at a time)
        lines, sq_sum, n_kept = [], np.zeros(3), int(kept.sum())
        rho_kept, at = np.empty(n_kept), 0       # the kept fixes' slant ranges, line by line
        for lab, idx in survey.iter_line_indices():
            k = kept[idx]
            ek = fb.components(x, idx[k])[0]
            sq_sum += (ek ** 2).sum(axis=0)
            rms_l = np.sqrt((ek ** 2).mean(axis=0)) if len(ek) else np.full(3, np.nan)
            rho_l = fb.slant_ranges(idx[k])
            lines.append({"line": lab, "n_fixes": int(len(idx)), "n_used": int(k.sum()), "n_rejected": int((~k).sum()),
                          "rms_m": {a: finite_or_none(v) for a, v in zip("xyz", rms_l)},
                          "mean_slant_range_m": float(rho_l.mean()) if k.any() else None})
            rho_kept[at:at + len(rho_l)] = rho_l
            at += len(rho_l)
        rms = np.sqrt(sq_sum / n_kept) if n_kept else np.full(3, np.nan)
        mean_rho = float(rho_kept.mean()) if n_kept else float("nan")
        del rho_kept
        residuals = {"rms_m": dict(zip("xyz", map(float, rms))),
                     "rms_pct_slant_range": dict(zip("xyz", (float(100 * v / mean_rho) for v in rms))),
                     "mean_slant_range_m": mean_rho, "n_used": int(kept.sum()), "robust_spread": float(sol.spread[0]),
                     "sigma0": finite_or_none(sol.block_sigma0[0])}
        rejected = {**rejection_counts(reasons), "bound_sigma": self.reject_sigma}
        warnings = fit_warnings(sol, LSQ_SPACE, blocks, unc, warn_sigma=self.warn_sigma,
                                warn_correlation=self.warn_correlation, advice=CORRELATION_ADVICE)
        self.geometry_check_ = survey_geometry_check(survey, x[_I_T], x[_I_L])
        warnings += self.geometry_check_.warnings(profile_given=self.refraction is not None)
        warnings += [] if self.refraction is None else self.refraction.notes()
        for w in warnings:
            log.info(w)
        self.fix_model_ = fb.model_at(x)
        sound_speed = {"model": None if self.fix_model_ is None else self.fix_model_.describe(),
                       "array_sound_speed_solved": self.solve_array_sound_speed,
                       "geometry": self.geometry_check_.to_dict()}
        vtest = sol.variance_test.to_dict()
        robust = [(blk, t) for blk, t in zip(blocks, sol.block_variance_test) if blk.robust and t is not None]
        if len(robust) > 1:
            vtest["by_type"] = {blk.label: t.to_dict() for blk, t in robust}
        applied, why_not = self.ship_motion_applies(survey)
        _, codes = fb.usable_codes()
        ship_motion = {"modelled": applied, "reason": why_not,
                       "sound_speed_mps": None if not applied else fb.two_way_speed_mps,
                       "n_no_transmit_pose": int((codes > 2).sum())}
        del codes
        settings = {"estimate_transponder": self.estimate_transponder,
                    "transponder_sigma": _list3(self.sigma_transponder_m),
                    "range_scale": self.solve_range_scale, "lever_arm": self.solve_lever_arm,
                    "lever_arm_sigma": _list3(self.sigma_lever_arm_m),
                    "latency": self.solve_latency, "sigma_range_m": self.sigma_range_m,
                    "sigma_angle_deg": self.sigma_angle_deg, **sol.settings.to_dict(),
                    "nav_sigma": list(self.nav_sigma()),
                    "array_sound_speed": self.solve_array_sound_speed, "ship_motion": self.ship_motion}
        self.x_ = x
        self.free_ = names
        self.solution_ = sol
        self.result_ = LsqResult(
            alpha_deg=float(xo[0]), beta_deg=float(xo[1]), gamma_deg=float(xo[2]), parameters=params,
            sigma=unc.sigma, correlation_names=names, correlation=unc.correlation, covariance=unc.covariance,
            transponder_n=tuple(map(float, x[_I_T])), lever_arm_b=tuple(map(float, x[_I_L])),
            range_scale=float(x[_I_S]), latency_s=float(x[_I_TAU]), residuals=residuals, rejected=rejected,
            lines=lines, warnings=warnings, iterations=sol.iterations, converged=sol.converged,
            variance_factor=sol.variance_factor, used_mask=kept, reasons=reasons, settings=settings,
            variance_test=vtest, sound_speed=sound_speed, ship_motion=ship_motion)
        self.parameters_ = params
        self.sigma_ = unc.sigma
        self.covariance_ = unc.covariance
        self.correlation_ = unc.correlation
        self.misalignment_ = (float(xo[0]), float(xo[1]), float(xo[2]))
        self.C_bt_ = self.result_.C_bt


def _list3(v) -> list[float] | None:
    return None if v is None else [float(a) for a in np.broadcast_to(np.asarray(v, dtype=float), (3,))]
