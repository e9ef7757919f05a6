"""calibrate() returns one result type (issue 22): the same fields whatever the method, like
scipy's OptimizeResult, with the method's own result kept as ``detail``; the JSON unchanged."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from usblcal import CalibrationRun, calibrate
from usblcal.simulate import chen2013_trial, simulate_survey

COMMON = ("calibration", "before", "after", "method", "misalignment_deg", "sigma_deg", "parameter_names",
          "covariance", "lines", "variance_factor", "variance_test", "residuals", "rejected", "iterations",
          "converged", "message", "warnings")


@pytest.fixture(scope="module")
def runs():
    sc = chen2013_trial()
    s = simulate_survey(sc, np.random.default_rng(8)).survey
    return sc, {m: calibrate(s, sc.transponder_n, sc.lever_arm_b, method=m) for m in ("line", "lsq")}


def test_every_method_fills_the_same_fields(runs):
    _, by = runs
    names = {f.name for f in dataclasses.fields(CalibrationRun)}
    assert set(COMMON) <= names
    for run in by.values():
        assert isinstance(run, CalibrationRun) and run.detail is run.result
        assert len(run.misalignment_deg) == 3 and len(run.sigma_deg) == 3
        assert isinstance(run.iterations, int) and run.iterations >= 1 and run.converged
        assert isinstance(run.message, str) and run.message and isinstance(run.warnings, list)
        assert run.parameter_names[:3] == ("alpha_deg", "beta_deg", "gamma_deg")


def test_the_common_fields_are_the_methods_numbers(runs):
    sc, by = runs
    line, lsq = by["line"], by["lsq"]
    for run in (line, lsq):
        r = run.result
        assert run.misalignment_deg == (r.alpha_deg, r.beta_deg, r.gamma_deg)
        assert run.method == r.method and run.warnings == r.warnings
        cov = run.covariance
        assert cov is not None and cov.shape == (len(run.parameter_names),) * 2
        assert run.sigma_deg == pytest.approx(tuple(math.sqrt(cov[i, i]) for i in range(3)))
        # the angles are the truth, within four of their own sigmas
        err = np.subtract(run.misalignment_deg, sc.misalignment_deg)
        assert np.all(np.abs(err) < 4 * np.asarray(run.sigma_deg, dtype=float)), (run.method, err, run.sigma_deg)
    # the line method: its lines, no fit statistics; the least squares: no lines, its statistics
    assert [ln.line for ln in line.lines] == [ln.line for ln in line.result.lines] and len(line.lines) == 8
    assert line.variance_factor is None and line.variance_test is None and line.residuals is None
    assert line.rejected is None
    assert line.iterations == max(ln.iterations for ln in line.result.lines)
    assert "8 of 8 lines converged" in line.message
    assert lsq.lines == [] and lsq.variance_factor == lsq.result.variance_factor
    assert lsq.variance_test == lsq.result.variance_test and lsq.residuals == lsq.result.residuals
    assert lsq.rejected == lsq.result.rejected and lsq.iterations == lsq.result.iterations
    assert lsq.message == f"least squares converged after {lsq.result.iterations} iterations"


def test_the_json_is_the_one_before(runs):
    _, by = runs
    for run in by.values():
        d = run.to_dict()
        want = run.result.to_dict()
        assert {k: d[k] for k in want} == want
        assert set(d) == set(want) | {"positioning", "calibration", "result_version"}
