"""The line-method estimator: noise-free recovery, the one-pass moments, Monte Carlo bounds."""

import math

import numpy as np
import pytest

from usblcal.correct.course import corrected_fixes, line_geometry
from usblcal.estimate.line import LineMethodEstimator, line_moments, roll_increment
from usblcal.frames import misalignment2C_bt
from usblcal.simulate import NOISE_FREE, LinePlan, Motion, Noise, Scenario, chen2013_trial, simulate_survey


def _errors(est, mis):
    return np.array([[ln.alpha_deg - mis[0], ln.beta_deg - mis[1], ln.gamma_deg - mis[2]] for ln in est.result_.lines])


CASES = [
    # (misalignment, lines: (course, d, wander, sagitta, crab), depth, lever arm)
    ((0.9908, 5.6575, 1.9697), [(358.5, 8.67, 4, 0, 2), (180, -7.56, 0, 0, 0)], 297.09, (3.5, -2.0, -7.0)),
    ((10.0, -10.0, 10.0), [(0, 50, 8, 10, 5), (90, -50, 8, -10, -5)], 300.0, (0, 0, -5)),
    ((-10.0, 10.0, -10.0), [(45, 120, 5, 20, -8), (225, -120, 5, 0, 8)], 500.0, (2, 5, -3)),
    ((7.0, 3.0, -9.0), [(300, 5, 10, -15, 6), (123, -30, 3, 5, -3)], 1500.0, (-4, 1, -10)),
    ((-3.0, -6.0, 4.0), [(200, 0.5, 2, 3, 0), (20, -2.0, 6, 0, 10)], 80.0, (0, 0, 0)),
]


@pytest.mark.parametrize("roll_from", ["x", "both"])
@pytest.mark.parametrize("mis,lines,depth,lever", CASES)
def test_noise_free_recovery(mis, lines, depth, lever, roll_from):
    plans = [LinePlan(f"L{i}", c, d, wander_m=w, arc_sagitta_m=s, crab_deg=k) for i, (c, d, w, s, k) in enumerate(lines)]
    sc = Scenario(lines=plans, misalignment_deg=mis, transponder_n=(5000.0, 7000.0, -depth), lever_arm_b=lever,
                  noise=NOISE_FREE, motion=Motion(pitch_amp_deg=4, roll_amp_deg=6, heave_amp_m=1.5),
                  ship_motion=False)     # the method's geometry: one pose a fix (it does not model the motion)
    sim = simulate_survey(sc, np.random.default_rng(7))
    est = LineMethodEstimator(roll_from=roll_from, tol_deg=1e-9, max_iter=200).fit(sim.survey, sc.transponder_n, lever)
    assert all(ln.converged for ln in est.result_.lines)
    assert np.abs(_errors(est, mis)).max() < 1e-6


@pytest.mark.parametrize("d_over_depth", [-0.6, 0.5, 1.0])
def test_noise_free_recovery_roll_from_z_when_well_conditioned(d_over_depth):
    mis = (2.0, -3.0, 4.0)
    plans = [LinePlan("L1", 30.0, d_over_depth * 300.0, wander_m=3.0, crab_deg=2.0)]
    sc = Scenario(lines=plans, misalignment_deg=mis, transponder_n=(0.0, 0.0, -300.0), noise=NOISE_FREE,
                  ship_motion=False)
    sim = simulate_survey(sc, np.random.default_rng(3))
    est = LineMethodEstimator(roll_from="z", tol_deg=1e-9, max_iter=200).fit(sim.survey, sc.transponder_n,
                                                                             sc.lever_arm_b)
    assert np.abs(_errors(est, mis)).max() < 1e-6
    assert not est.result_.lines[0].warnings


def test_truth_is_a_fixed_point_without_cross_track_spread():
    sim = simulate_survey(chen2013_trial(noise=NOISE_FREE, ship_motion=False), np.random.default_rng(1))
    s, t = sim.survey, sim.truth
    est = LineMethodEstimator().fit(s, t["transponder_n"], t["lever_arm_b"])
    for lab, g in est.geometry_.items():
        q = corrected_fixes(g, s.r_t[s.line_indices()[lab]], misalignment2C_bt(t["alpha_deg"], t["beta_deg"], t["gamma_deg"]))
        assert np.allclose(q[:, 0], -g.d_m, atol=1e-8) and np.allclose(q[:, 2], g.P_Tz_m, atol=1e-8)


def test_moments_match_direct_statistics():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(11))
    s, t = sim.survey, sim.truth
    idx = s.line_indices()["L3"]
    g = line_geometry(s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], t["transponder_n"], t["lever_arm_b"])
    mom = line_moments(g, s.r_t[idx])
    C = misalignment2C_bt(1.3, 4.0, -2.0)
    q = corrected_fixes(g, s.r_t[idx], C)
    mx, mz, kxy, kzy, vy = mom.stats(C)
    assert mx == pytest.approx(q[:, 0].mean(), abs=1e-9)
    assert mz == pytest.approx(q[:, 2].mean(), abs=1e-9)
    assert kxy == pytest.approx(np.polyfit(q[:, 1], q[:, 0], 1)[0], rel=1e-9, abs=1e-12)
    assert kzy == pytest.approx(np.polyfit(q[:, 1], q[:, 2], 1)[0], rel=1e-9, abs=1e-12)
    assert vy == pytest.approx(q[:, 1].var(), rel=1e-12)


def test_history_obeys_eq9_and_stops_below_tolerance():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(5))
    est = LineMethodEstimator(tol_deg=1e-3).fit(sim.survey, sim.truth["transponder_n"], sim.truth["lever_arm_b"])
    for ln in est.result_.lines:
        h = ln.history
        assert h[0]["alpha"] == h[0]["beta"] == h[0]["gamma"] == 0.0
        for prev, cur in zip(h, h[1:]):
            for k in ("alpha", "beta", "gamma"):
                assert cur[k] == pytest.approx(prev[k] + cur["d_" + k], abs=1e-12)
        last = h[-1]
        assert ln.converged and max(abs(last["d_alpha"]), abs(last["d_beta"]), abs(last["d_gamma"])) < 1e-3
        assert ln.iterations == len(h) - 1 and 2 <= ln.iterations <= 8


def _trials(n, roll_from):
    out = []
    for i in range(n):
        # one pose a fix: the method does not model the ship's motion (+0.03 deg of beta at 3 kn)
        sim = simulate_survey(chen2013_trial(ship_motion=False), np.random.default_rng([2013, i]))
        est = LineMethodEstimator(roll_from=roll_from).fit(sim.survey, sim.truth["transponder_n"],
                                                           sim.truth["lever_arm_b"])
        out.append(_errors(est, sim.truth["scenario"]["misalignment_deg"]))
    return np.concatenate(out)


def test_monte_carlo_per_line_estimates_are_unbiased_within_their_standard_error():
    err = _trials(40, "x")                 # 320 line estimates
    se = err.std(axis=0, ddof=1) / math.sqrt(len(err))
    assert np.all(np.abs(err.mean(axis=0)) < 3.5 * se), (err.mean(axis=0), se)
    # and the spread is what the instruments allow at 297 m (not a hard-coded number: a loose physical bound)
    assert np.all(err.std(axis=0) < 0.2)


def test_monte_carlo_gamma_from_eq13_spreads_many_times_more_than_from_eq12():
    gx = _trials(15, "x")[:, 2]
    gz = _trials(15, "z")[:, 2]
    assert gz.std() > 5 * gx.std()


def test_eq13_in_chen2013_geometry_says_ill_conditioned_and_never_returns_nan():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(9))
    est = LineMethodEstimator(roll_from="z").fit(sim.survey, sim.truth["transponder_n"], sim.truth["lever_arm_b"])
    for ln in est.result_.lines:
        assert all(math.isfinite(v) and -180 < v <= 180 for v in (ln.alpha_deg, ln.beta_deg, ln.gamma_deg))
        assert any("ill-conditioned" in w for w in ln.warnings)
    assert est.result_.warnings


def test_eq13_without_a_real_root_is_clipped_and_flagged():
    R = math.hypot(8.67, -297.09)
    dg, ratio, clipped = roll_increment(0.0, -1.001 * R, 8.67, -297.09, "z")
    assert clipped and ratio < -1 and math.isfinite(dg)


def test_roll_from_x_lines_carry_no_warning_in_chen2013_geometry():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(9))
    est = LineMethodEstimator(roll_from="x").fit(sim.survey, sim.truth["transponder_n"], sim.truth["lever_arm_b"])
    assert not any(ln.warnings for ln in est.result_.lines)
    # Chen's (2013) lines run 300 m either side at 297 m: balanced, but beyond half the depth, and
    # no profile was given: the one warning is the refraction geometry's (docs/sound-speed.md)
    assert len(est.result_.warnings) == 1 and "beyond 0.5 x the water depth" in est.result_.warnings[0]
    assert not est.geometry_check_.unbalanced()


def test_settings_are_validated():
    with pytest.raises(ValueError, match="roll_from"):
        LineMethodEstimator(roll_from="y")
    with pytest.raises(ValueError, match="tol_deg"):
        LineMethodEstimator(tol_deg=0)


def test_non_convergence_is_reported_and_left_out_of_the_mean():
    sim = simulate_survey(chen2013_trial(noise=Noise()), np.random.default_rng(1))
    est = LineMethodEstimator(tol_deg=1e-12, max_iter=2).fit(sim.survey, sim.truth["transponder_n"],
                                                             sim.truth["lever_arm_b"])
    assert not any(ln.converged for ln in est.result_.lines)
    assert any("no line converged" in w for w in est.result_.warnings)
