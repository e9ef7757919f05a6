"""The navigation noise (issue 22): one frozen dataclass, drawn by the simulator and
propagated by the estimators; the old separate keywords still work, deprecated."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import usblcal
from usblcal.design.study import StudyConfig
from usblcal.design.systematic import SystematicConfig
from usblcal.estimate.lsq import LsqCalibrator
from usblcal.noise import NAVIGATION_FIELDS, NavigationNoise
from usblcal.simulate import FIELD_NOISE, NOISE_FREE, Noise, chen2013_trial, simulate_survey

NAV = NavigationNoise(sigma_heading_deg=0.1, sigma_pitch_deg=0.02, sigma_roll_deg=0.03, sigma_gnss_h_m=0.04,
                      sigma_gnss_v_m=0.05)


def test_it_is_exported_frozen_and_checked():
    assert usblcal.NavigationNoise is NavigationNoise
    with pytest.raises(dataclasses.FrozenInstanceError):
        NAV.sigma_heading_deg = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        NavigationNoise(0.1)  # type: ignore[misc]      # keyword-only
    for name in NAVIGATION_FIELDS:
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(ValueError, match=name):
                NavigationNoise(**{name: bad})
    assert NAV.sigmas() == (0.1, 0.02, 0.03, 0.04, 0.04, 0.05)
    assert not NavigationNoise() and NAV


def test_the_simulator_and_the_estimator_share_it():
    assert FIELD_NOISE.navigation == NavigationNoise(sigma_heading_deg=0.03, sigma_pitch_deg=0.01,
                                                     sigma_roll_deg=0.01, sigma_gnss_h_m=0.05, sigma_gnss_v_m=0.10)
    assert not NOISE_FREE.navigation
    est = LsqCalibrator(navigation_noise=FIELD_NOISE.navigation)
    assert est.navigation_noise is not None and est.nav_sigma() == FIELD_NOISE.navigation.sigmas()
    assert LsqCalibrator().nav_sigma() == (0.0,) * 6
    # the studies give the least squares the simulated navigation noise as it is
    assert StudyConfig().noise_model()["navigation_noise"] == Noise().navigation
    assert "navigation_noise" not in StudyConfig(model_nav_noise=False).noise_model()
    assert SystematicConfig().noise_model()["navigation_noise"] == SystematicConfig().planned().noise.navigation
    with pytest.raises(ValueError, match="navigation_noise"):
        LsqCalibrator(navigation_noise=(0.1, 0.0, 0.0, 0.0, 0.0))  # type: ignore[arg-type]


def test_the_simulated_heading_noise_is_the_one_given():
    sc = chen2013_trial(noise=dataclasses.replace(NOISE_FREE, sigma_heading_deg=0.5))
    a = simulate_survey(sc, np.random.default_rng(4)).survey
    b = simulate_survey(dataclasses.replace(sc, noise=NOISE_FREE), np.random.default_rng(4)).survey
    d = (np.asarray(a.heading) - np.asarray(b.heading) + 180.0) % 360.0 - 180.0
    assert math.isclose(float(np.std(d)), 0.5, rel_tol=0.1)
    np.testing.assert_array_equal(a.pitch, b.pitch)


def test_the_old_keywords_still_work_deprecated():
    with pytest.warns(DeprecationWarning, match=r"sigma_[a-z_]+ is deprecated.*NavigationNoise") as rec:
        old = LsqCalibrator(**{k: getattr(NAV, k) for k in NAVIGATION_FIELDS})
    assert len(rec) == len(NAVIGATION_FIELDS) and all(r.filename == __file__ for r in rec)
    assert old.navigation_noise == NAV
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="sigma_roll_deg"):
        LsqCalibrator(sigma_roll_deg=-1.0)
    with pytest.raises(TypeError, match="both"):
        LsqCalibrator(sigma_heading_deg=0.1, navigation_noise=NAV)
