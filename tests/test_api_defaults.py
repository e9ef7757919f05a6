"""api.calibrate does not restate the estimators' defaults (issue 22): a setting the caller
leaves out takes the estimator's own default, which is written in one place only."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from usblcal import api
from usblcal.estimate.joint import JointCalibrator
from usblcal.estimate.lsq import LsqCalibrator
from usblcal.estimate.line import LineMethodEstimator
from usblcal.simulate import chen2013_trial, simulate_survey


def _params(f) -> dict[str, inspect.Parameter]:
    return dict(inspect.signature(f).parameters)


def test_no_estimator_default_is_written_twice():
    settings = {**_params(LineMethodEstimator), **_params(LsqCalibrator), **_params(JointCalibrator),
                **_params(JointCalibrator.fit)}
    shared = 0
    for f in (api.calibrate, api._calibrate, api._calibrate_lsq):
        for name, p in _params(f).items():
            if name in settings and name not in ("survey", "transponder_n", "lever_arm_b", "self") \
                    and p.kind is not p.VAR_KEYWORD:
                shared += 1
                assert p.default in (None, inspect.Parameter.empty), \
                    f"{f.__name__}({name}={p.default!r}) restates the estimator's default"
    assert shared >= 5       # roll_from, tol_deg, max_iter, refraction, pings, svp, ...


@pytest.fixture(scope="module")
def survey():
    sc = chen2013_trial()
    return sc, simulate_survey(sc, np.random.default_rng(2)).survey


def test_a_changed_estimator_default_is_what_the_api_runs(survey, monkeypatch):
    sc, s = survey
    loose = api.calibrate(s, sc.transponder_n, sc.lever_arm_b)
    monkeypatch.setitem(LineMethodEstimator.__init__.__kwdefaults__, "tol_deg", 0.5)
    monkeypatch.setitem(LineMethodEstimator.__init__.__kwdefaults__, "roll_from", "z")
    changed = api.calibrate(s, sc.transponder_n, sc.lever_arm_b)
    assert changed.result.tol_deg == 0.5 and changed.result.roll_from == "z"
    assert loose.result.tol_deg == 1e-3 and loose.result.roll_from == "x"
    assert api.calibrate(s, sc.transponder_n, sc.lever_arm_b, tol_deg=1e-3).result.tol_deg == 1e-3


def test_the_lsq_path_takes_the_least_squares_defaults(survey):
    sc, s = survey
    run = api.calibrate(s, sc.transponder_n, sc.lever_arm_b, method="lsq")
    direct = LsqCalibrator().fit(s, sc.transponder_n, sc.lever_arm_b)
    assert run.estimator.max_iter == direct.max_iter and run.estimator.tol == direct.tol
    np.testing.assert_allclose(run.result.covariance, direct.result_.covariance, rtol=1e-12)
