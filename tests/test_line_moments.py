"""The line-method estimator's per-line moments against the per-fix evaluation, and the fast
attitude matrices they are built from (frames.sincos_deg, frames.attitude2C_nb9)."""

import math

import numpy as np
import pytest

from usblcal.correct.course import corrected_fixes, line_geometry
from usblcal.estimate.line import DirectLine, LineMethodEstimator, line_moments
from usblcal.frames import attitude2C_nb, attitude2C_nb9, misalignment2C_bt, sincos_deg
from usblcal.simulate import LinePlan, Motion, Scenario, simulate_survey


def _curved_noisy_survey(seed=21):
    plans = [LinePlan("A", 37.0, 60.0, wander_m=6.0, arc_sagitta_m=25.0, crab_deg=-7.0),
             LinePlan("B", 217.0, -45.0, wander_m=4.0, arc_sagitta_m=-15.0, crab_deg=5.0),
             LinePlan("C", 300.0, 10.0, wander_m=8.0, arc_sagitta_m=40.0, crab_deg=3.0)]
    sc = Scenario(lines=plans, misalignment_deg=(4.0, -6.0, 8.0), transponder_n=(5000.0, 7000.0, -400.0),
                  lever_arm_b=(2.0, 5.0, -3.0), motion=Motion(pitch_amp_deg=4, roll_amp_deg=6, heave_amp_m=1.5))
    return sc, simulate_survey(sc, np.random.default_rng(seed)).survey


@pytest.mark.parametrize("roll_from", ["x", "z", "both"])
def test_moment_fit_equals_the_per_fix_fit(roll_from):
    sc, s = _curved_noisy_survey()
    est = LineMethodEstimator(roll_from=roll_from, tol_deg=1e-7, max_iter=100)
    for label, idx in s.line_indices().items():
        g = line_geometry(s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], sc.transponder_n, sc.lever_arm_b,
                          time=s.time[idx])
        a = est.fit_line(label, g, line_moments(g, s.r_t[idx]))
        b = est.fit_line(label, g, DirectLine(g, s.r_t[idx]))
        assert a.converged and b.converged and a.iterations == b.iterations >= 3
        for k in ("alpha_deg", "beta_deg", "gamma_deg", "gamma_sensitivity_deg_per_m"):
            assert getattr(a, k) == pytest.approx(getattr(b, k), rel=1e-12, abs=1e-13), k
        # each iteration's increments and means alike (the means to 1e-12 relative); gamma's
        # increment to within what 1e-12 of its mean (X or Z, of the order of R) moves it
        R = math.hypot(g.d_m, g.P_Tz_m)
        tol = {"d_gamma": 1e-12 + 1e-12 * R * a.gamma_sensitivity_deg_per_m}
        for ha, hb in zip(a.history[1:], b.history[1:]):
            for k in ("d_alpha", "d_beta", "d_gamma", "mean_x", "mean_z"):
                assert ha[k] == pytest.approx(hb[k], rel=1e-12, abs=tol.get(k, 1e-12)), (k, ha[k], hb[k])


def test_moment_statistics_equal_the_per_fix_ones_for_any_misalignment():
    sc, s = _curved_noisy_survey(3)
    idx = s.line_indices()["B"]
    g = line_geometry(s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], sc.transponder_n, sc.lever_arm_b)
    mom, direct = line_moments(g, s.r_t[idx]), DirectLine(g, s.r_t[idx])
    rng = np.random.default_rng(0)
    for mis in [(0.0, 0.0, 0.0), (4.0, -6.0, 8.0), *rng.uniform(-30, 30, (5, 3))]:
        C = misalignment2C_bt(*mis)
        got, want = mom.stats(C), direct.stats(C)
        q = corrected_fixes(g, s.r_t[idx], C)
        assert want[0] == pytest.approx(q[:, 0].mean(), rel=1e-13)
        for x, y in zip(got, want):
            assert x == pytest.approx(y, rel=1e-12, abs=1e-12)


def test_a_line_of_one_fix_is_refused_by_the_per_fix_statistics():
    sc, s = _curved_noisy_survey()
    g = line_geometry(s.p_n[:1], s.heading[:1], s.pitch[:1], s.roll[:1], sc.transponder_n)
    with pytest.raises(ValueError, match="at least 2"):
        DirectLine(g, s.r_t[:1]).stats(np.eye(3))


@pytest.mark.parametrize("lo,hi", [(-45, 45), (-90, 90), (-180, 180), (-360, 720), (40, 50), (85, 95), (-1e5, 1e5)])
def test_sincos_deg_is_the_library_sin_and_cos(lo, hi):
    rng = np.random.default_rng(4)
    a = np.r_[rng.uniform(lo, hi, 20000), np.linspace(lo, hi, 2001)]
    s, c = sincos_deg(a)
    r = np.deg2rad(a)
    tol = 4e-16 * max(1.0, abs(hi) / 180)          # the conversion to radians of the library path rounds
    assert np.abs(s - np.sin(r)).max() <= tol and np.abs(c - np.cos(r)).max() <= tol
    assert np.all(np.abs(s) <= 1) and np.all(np.abs(c) <= 1)


def test_sincos_deg_exact_angles_and_fallbacks():
    s, c = sincos_deg(np.array([0.0, 30.0, 90.0, 180.0, -90.0, 270.0, 360.0, -45.0]))
    assert s.tolist()[:1] == [0.0] and s[1] == pytest.approx(0.5, rel=1e-15)
    assert np.array_equal(np.abs(s[2:7]), [1.0, 0.0, 1.0, 1.0, 0.0])
    assert np.array_equal(np.abs(c[2:7]), [0.0, 1.0, 0.0, 0.0, 1.0])
    assert s[-1] == pytest.approx(-math.sqrt(0.5), rel=1e-15) and c[-1] == pytest.approx(math.sqrt(0.5), rel=1e-15)
    s, c = sincos_deg(np.array([np.nan, 1e300, 10.0]))      # the library's: NaN stays NaN
    assert math.isnan(s[0]) and math.isnan(c[0]) and s[2] == pytest.approx(math.sin(math.radians(10.0)), rel=1e-15)
    s, c = sincos_deg(3.0)
    assert float(s) == math.sin(math.radians(3.0)) and float(c) == math.cos(math.radians(3.0))
    s, c = sincos_deg(np.array([]))
    assert s.shape == c.shape == (0,)


def test_attitude2C_nb9_is_attitude2C_nb_entry_major():
    rng = np.random.default_rng(5)
    h, p, r = rng.uniform(-360, 720, 5000), rng.uniform(-90, 90, 5000), rng.uniform(-180, 180, 5000)
    np.testing.assert_allclose(attitude2C_nb9(h, p, r), attitude2C_nb(h, p, r, entry_major=True), rtol=0, atol=2e-15)
    h1 = rng.uniform(100, 110, 100)                          # one quadrant of heading, small pitch and roll
    np.testing.assert_allclose(attitude2C_nb9(h1, p[:100] / 9, r[:100] / 9),
                               attitude2C_nb(h1, p[:100] / 9, r[:100] / 9, entry_major=True), rtol=0, atol=1e-15)


@pytest.mark.parametrize("start_m, end_m", [(-1500.0, 1500.0), (200.0, 3200.0)])
def test_the_compiled_moments_keep_their_precision_in_deep_water_and_far_along(start_m, end_m):
    """The compiled loops sum the second moments uncentred (only their symmetric part): at 3 km
    depth, 800 m across and up to 3.2 km along the line, on one side of the transponder or
    both, the statistics of any misalignment still equal the per-fix ones (which centre the
    corrected fixes) to 1e-12, and the slopes to 1e-13 absolute (5e-12 deg)."""
    plans = [LinePlan("deep", 63.0, 800.0, start_m=start_m, end_m=end_m, speed_mps=1.5, wander_m=5.0, crab_deg=3.0)]
    sc = Scenario(lines=plans, misalignment_deg=(2.0, -1.0, 3.0), transponder_n=(512_345.0, 6_712_345.0, -3000.0),
                  lever_arm_b=(1.0, 4.0, -6.0), fix_interval_s=0.2, motion=Motion(pitch_amp_deg=3, roll_amp_deg=5))
    s = simulate_survey(sc, np.random.default_rng(7)).survey
    idx = s.line_indices()["deep"]
    assert len(idx) > 9000
    g = line_geometry(s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], sc.transponder_n, sc.lever_arm_b)
    mom, direct = line_moments(g, s.r_t[idx]), DirectLine(g, s.r_t[idx])
    for mis in [(0.0, 0.0, 0.0), (2.0, -1.0, 3.0), (2.0, 0.0, 3.0), (-20.0, 15.0, 10.0)]:
        got, want = mom.stats(misalignment2C_bt(*mis)), direct.stats(misalignment2C_bt(*mis))
        for k, (x, y) in enumerate(zip(got, want)):
            assert x == pytest.approx(y, rel=1e-12, abs=1e-13 if k in (2, 3) else 1e-9), (mis, k, x, y)
