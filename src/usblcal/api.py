"""The Python API behind the CLI: calibrate a survey, apply a calibration, load results.

>>> from usblcal import read_survey, calibrate
>>> run = calibrate(read_survey("survey.csv"), transponder_n=(163780.57, 2489603.35, -297.09),
...                 lever_arm_b=(3.5, -2.0, -7.0))
>>> run.calibration.misalignment_deg, run.after.drms_m
>>> run.calibration.georeference(read_survey("check.csv"))     # every fix, the whole calibration

Angles are the misalignment of conventions.md (C_bt = Rz(alpha) Rx(beta) Ry(gamma),
transceiver -> body, degrees); positions are in the survey's grid (frame n, U up).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import _check
from ._types import Vector
from .calibration import ANGLE_NAMES, RESULT_VERSION, CurrentAlignment, Provenance
from .calibration import Calibration as CalibrationValues
from .correct.refraction import FixModel
from .estimate.line import OLD_METHODS, LineMethodEstimator, LineMethodResult, LineResult
from .estimate.lsq import LsqCalibrator, LsqResult
from .geometry import PositioningStats
from .read.survey import Survey

__all__ = ["CalibrationRun", "calibrate", "apply_calibration", "load_calibration"]


@dataclass(kw_only=True)
class CalibrationRun:
    """One fit of a survey, with the same fields whatever the method (like scipy's
    ``OptimizeResult``; docs/api.md, "The result of calibrate").

    Method-specific: ``result`` (also ``detail``), the estimator's own result (the line method's
    per-line tables, the least squares' residuals and rejections, ...), and ``estimator``,
    the fitted estimator. Common: ``calibration``, the
    :class:`~usblcal.calibration.Calibration` it solved (what every consumer applies);
    positioning ``before`` (no calibration) and ``after`` (the whole calibration, on the
    fixes the fit used); and the fields below.

    method: the method's name as the result JSON writes it; misalignment_deg: (alpha, beta,
    gamma); sigma_deg: their 1-sigmas (None where there is no covariance);
    parameter_names / covariance: the calibration's named covariance (output units; None:
    none); lines: the per-line results of the line method (:class:`LineResult`; empty for
    least squares, whose per-line residuals are in ``result.lines``); variance_factor,
    variance_test, residuals, rejected: the fit statistics of least squares (None for the
    line method, which has none); iterations: the least squares' iterations, or the most
    any line took; converged: every line converged, or the least squares did; message: one
    line saying how the fit ended; warnings: the result's warnings.
    """

    result: LineMethodResult | LsqResult
    estimator: LineMethodEstimator | LsqCalibrator
    calibration: CalibrationValues
    before: PositioningStats
    after: PositioningStats
    method: str
    misalignment_deg: tuple[float, float, float]
    sigma_deg: tuple[float | None, float | None, float | None]
    parameter_names: tuple[str, ...]
    covariance: np.ndarray | None = field(repr=False)
    lines: list[LineResult]
    variance_factor: float | None
    variance_test: dict | None
    residuals: dict | None
    rejected: dict | None
    iterations: int
    converged: bool
    message: str
    warnings: list[str]
    #: the survey's map grid when one was given (``crs``): the fit worked in true metres in
    #: the local plane about the survey; the transponder is back in the grid (None: no grid)
    grid: Any = None

    @property
    def detail(self) -> LineMethodResult | LsqResult:
        """The method's own result (the same object as ``result``)."""
        return self.result

    def to_dict(self) -> dict:
        """The result JSON (docs/json-result.md): the estimator's keys, positioning, the
        ``calibration`` block (``result_version`` 2) and, with a grid, ``grid``."""
        d = self.result.to_dict()
        if self.grid is not None:
            d["grid"] = self.grid.describe()
        d["positioning"] = {"before": self.before.to_dict(), "after": self.after.to_dict()}
        d["calibration"] = self.calibration.to_dict()
        d["result_version"] = RESULT_VERSION
        return d

    def __repr__(self) -> str:
        return (f"CalibrationRun({self.calibration!r}; DRMS {self.before.drms_m:.2f} m before, "
                f"{self.after.drms_m:.2f} m after)")


def _run(survey: Survey, est, cal: CalibrationValues, transponder_n, lever_arm_b, mask=None) -> CalibrationRun:
    """Before: every fix as recorded, georeferenced with the given lever arm about the given
    transponder; after: with the whole solved calibration about its transponder, over the
    fixes the fit used (``mask``; None: all)."""
    given = CalibrationValues(misalignment_deg=(0.0, 0.0, 0.0), transponder_n=transponder_n, lever_arm_b=lever_arm_b,
                              provenance=cal.provenance)
    before = given.positioning(survey, calibrated=False)
    after = cal.positioning(survey, mask=mask)
    return CalibrationRun(result=est.result_, estimator=est, calibration=cal, before=before, after=after,
                          **_common_fields(est.result_, cal))


def _common_fields(r: LineMethodResult | LsqResult, cal: CalibrationValues) -> dict[str, Any]:
    """The fields of :class:`CalibrationRun` that do not depend on the method, from the
    method's result ``r`` and the calibration ``cal`` made of it."""
    common = dict(method=r.method, misalignment_deg=cal.misalignment_deg,
                  sigma_deg=tuple(cal.sigma(n) for n in ANGLE_NAMES), parameter_names=tuple(cal.parameter_names),
                  covariance=cal.covariance, warnings=list(r.warnings))
    if isinstance(r, LsqResult):
        state = "converged" if r.converged else f"did not converge within max_iter {r.settings.get('max_iter')}"
        return common | dict(lines=[], variance_factor=r.variance_factor, variance_test=r.variance_test,
                             residuals=r.residuals, rejected=r.rejected, iterations=r.iterations,
                             converged=r.converged, message=f"least squares {state} after {r.iterations} iterations")
    n_ok = sum(ln.converged for ln in r.lines)
    return common | dict(lines=list(r.lines), variance_factor=None, variance_test=None, residuals=None, rejected=None,
                         iterations=max((ln.iterations for ln in r.lines), default=0), converged=n_ok == len(r.lines),
                         message=f"{n_ok} of {len(r.lines)} lines converged to {r.tol_deg:g} deg within "
                                 f"{r.max_iter} iterations; {len(r.lines_used)} in the mean")


def _refuse_impossible_geometry(survey: Survey, transponder_n: Vector, lever_arm_b: Vector) -> None:
    """Raise ValueError, before any fit, when the transponder is not below the transceiver
    (``verify.sanity.IMPOSSIBLE_GEOMETRY``): no estimator's geometry is finite there."""
    from .verify.sanity import IMPOSSIBLE_GEOMETRY, check_inputs
    bad = [f for f in check_inputs(survey, transponder_n, lever_arm_b) if f.code in IMPOSSIBLE_GEOMETRY]
    if bad:
        raise ValueError(f"[{bad[0].code}] {bad[0].message}")


def calibrate(survey: Survey, transponder_n: Vector, lever_arm_b: Vector = (0.0, 0.0, 0.0), *,
              roll_from: str | None = None, tol_deg: float | None = None, max_iter: int | None = None,
              method: str = "line",
              refraction: FixModel | None = None,
              provenance: Provenance | None = None, current_alignment: CurrentAlignment | None = None,
              crs: int | str | None = None, **lsq_options: Any) -> CalibrationRun:
    """Estimate the misalignment of ``survey`` with the line method (Chen 2013, eqs 9-13), or with
    ``method="lsq"`` the joint least squares (``lsq_options``: :class:`LsqCalibrator` settings;
    ``transponder_n`` is then the starting value unless the transponder is fixed).

    ``roll_from`` and ``tol_deg`` are the line method's; giving them with ``method="lsq"`` is
    an error, as is an lsq option with the line method. A setting left at None (and every
    lsq option not given) takes the estimator's own default: the defaults live in the
    estimators' constructors only (:class:`LineMethodEstimator`, :class:`LsqCalibrator`,
    :class:`~usblcal.estimate.joint.JointCalibrator`). ``method="seed"``, the old name of
    ``"line"``, works with a DeprecationWarning.
    transponder_n (E, N, U in the survey's grid) and lever_arm_b (body frame, m) must be
    finite and plausible (``usblcal._check``), and the transponder below the transceiver
    (ValueError before the fit otherwise).
    ``refraction``: how the USBL formed its fixes through the water column (a
    :class:`~usblcal.correct.refraction.FixModel` with the sound-velocity profile;
    docs/sound-speed.md), for either method; with ``method="lsq"`` and ``pings`` but no
    ``svp``, its profile serves the travel times too.
    ``current_alignment``: what the USBL system held when the fixes were logged
    (:func:`usblcal.report.alignment.current_alignment`); the calibration's angles are then a
    residual, and ``run.calibration.composed()`` the values to enter (docs/export.md).
    ``crs``: the map grid of the survey's positions and ``transponder_n`` (an EPSG code or
    ``"EPSG:code"``; None: taken as true metres). The fit then works in true metres, in the
    local tangent plane about the survey (:class:`usblcal.align.grid.SurveyGrid`); the
    transponder and its covariance come back in the grid, positioning and residuals are in
    true metres, and ``run.grid`` says so (docs/survey-table.md, "Grid and true metres")."""
    method = _check.renamed("method", method, OLD_METHODS)
    grid = None
    if crs is not None:
        grid, survey, transponder_n = _to_plane(crs, survey, transponder_n)
        if lsq_options.get("pings") is not None:
            lsq_options["pings"] = grid.pings_to_plane(lsq_options["pings"])
    run = _calibrate(survey, transponder_n, lever_arm_b, roll_from=roll_from, tol_deg=tol_deg, max_iter=max_iter,
                     method=method, refraction=refraction, provenance=provenance, **lsq_options)
    if current_alignment is not None:
        run.calibration = replace(run.calibration, current_alignment=current_alignment)
    return run if grid is None else _back_in_grid(run, grid)


def _to_plane(crs: int | str, survey: Survey, transponder_n: Vector):
    """(the survey's grid, the survey and the transponder in its local plane) for ``crs``."""
    from .align.grid import SurveyGrid
    transponder_n = _check.vector("transponder_n", transponder_n, _check.POSITION_N)
    grid = SurveyGrid.about(crs, survey.p_n[:, 0], survey.p_n[:, 1])
    return grid, grid.survey_to_plane(survey), tuple(float(v) for v in grid.to_plane(transponder_n))


def _back_in_grid(run: CalibrationRun, grid) -> CalibrationRun:
    """``run`` (fitted in the local plane of ``grid``) with its transponder and covariance in
    the grid: the calibration, the estimator's result and the transponder it was given."""
    J = grid.jacobian(run.calibration.transponder_n)
    e, n, u = (float(v) for v in grid.to_grid(run.calibration.transponder_n))
    T = (e, n, u)
    cal = run.calibration
    cal = replace(cal, transponder_n=T, covariance=grid.covariance_to_grid(cal.parameter_names, cal.covariance, J),
                  grid=grid.describe())
    r = run.result
    changes: dict[str, Any] = {"transponder_n": tuple(float(v) for v in grid.to_grid(r.transponder_n))}
    if isinstance(r, LsqResult):
        names = list(r.correlation_names)
        cov = grid.covariance_to_grid(names, r.covariance, J)
        params = dict(r.parameters)
        if "transponder_e_m" in params and "transponder_n_m" in params:
            params["transponder_e_m"], params["transponder_n_m"] = changes["transponder_n"][:2]
        sigma = dict(r.sigma)
        if cov is not None and cov.shape == (len(names), len(names)):
            sd, corr = grid.sigma_and_correlation(cov)
            sigma.update({n: float(v) for n, v in zip(names, sd) if n in sigma})
            changes.update(covariance=cov, correlation=corr)
        changes.update(parameters=params, sigma=sigma)
    r = replace(r, **changes)
    return replace(run, result=r, calibration=cal, grid=grid, **_common_fields(r, cal))


def _given(**settings: Any) -> dict[str, Any]:
    """The settings the caller gave (not None): the rest take the estimator's defaults."""
    return {k: v for k, v in settings.items() if v is not None}


def _calibrate(survey: Survey, transponder_n: Vector, lever_arm_b: Vector, *, roll_from: str | None,
               tol_deg: float | None, max_iter: int | None, method: str, refraction: FixModel | None,
               provenance: Provenance | None, **lsq_options: Any) -> CalibrationRun:
    """:func:`calibrate` without the current alignment."""
    _check.choice("method", method, ("line", "lsq"))
    transponder_n = _check.vector("transponder_n", transponder_n, _check.POSITION_N)
    lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
    _refuse_impossible_geometry(survey, transponder_n, lever_arm_b)
    if method == "lsq":
        given = [k for k, v in (("roll_from", roll_from), ("tol_deg", tol_deg)) if v is not None]
        if given:
            raise ValueError(f"{' and '.join(given)} apply to method='line' only (the least squares' stop "
                             "criterion is its option tol)")
        return _calibrate_lsq(survey, transponder_n, lever_arm_b, provenance=provenance,
                              **_given(max_iter=max_iter, refraction=refraction), **lsq_options)
    if lsq_options:
        raise TypeError(f"options {sorted(lsq_options)} apply to method='lsq' only")
    est = LineMethodEstimator(**_given(roll_from=roll_from, tol_deg=tol_deg, max_iter=max_iter,
                                       refraction=refraction)).fit(survey, transponder_n, lever_arm_b)
    cal = CalibrationValues.from_line_result(est.result_, fix_model=refraction, provenance=provenance)
    return _run(survey, est, cal, transponder_n, lever_arm_b)


def _calibrate_lsq(survey: Survey, transponder_n, lever_arm_b, pings=None, svp=None,
                   surface_height: float | None = None, transponder_id: str | None = None,
                   provenance: Provenance | None = None, **options) -> CalibrationRun:
    """Joint least squares; positioning after uses the whole solved calibration (transponder,
    lever arm, range scale, latency), over the fixes it kept. With ``pings`` (and ``svp``), the travel times of
    transponder ``transponder_id`` enter the fit too (:class:`~usblcal.estimate.joint.JointCalibrator`;
    its ping settings go in ``options``)."""
    est: LsqCalibrator
    if pings is not None:
        from .estimate.joint import JointCalibrator
        model = options.get("refraction")
        est = JointCalibrator(**options).fit(survey, transponder_n, lever_arm_b, pings=pings,
                                             svp=svp if svp is not None or model is None else model.profile,
                                             **_given(surface_height=surface_height, transponder_id=transponder_id))
    else:
        est = LsqCalibrator(**options).fit(survey, transponder_n, lever_arm_b)
    cal = CalibrationValues.from_lsq_result(est.result_, fix_model=est.fix_model_, provenance=provenance)
    return _run(survey, est, cal, transponder_n, lever_arm_b, mask=est.result_.used_mask)


def apply_calibration(survey: Survey, calibration: CalibrationValues | str | os.PathLike) -> np.ndarray:
    """Georeference every fix of ``survey`` with the whole ``calibration`` (a
    :class:`~usblcal.calibration.Calibration`, or the path of a result JSON): the
    transponder position of each fix in n, (N, 3); NaN rows where a fix has no position
    (through a sound-velocity profile, a fix with no straight-line equivalent)."""
    cal = calibration if isinstance(calibration, CalibrationValues) else load_calibration(calibration)
    P, ok = cal.georeference(survey)
    P = np.array(P, dtype=float)
    P[~ok] = np.nan
    return P


def load_calibration(path: str | os.PathLike) -> CalibrationValues:
    """The :class:`~usblcal.calibration.Calibration` of a result JSON written by ``usblcal
    calibrate`` (refuses another convention and implausible values, naming the file)."""
    return CalibrationValues.from_json(path)
