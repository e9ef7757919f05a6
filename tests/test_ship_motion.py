"""The ship moves during the ping: the simulator's exact two-leg fixes, the least squares'
two-leg model (its Jacobian against finite differences, noise-free recovery that fails on
the one-pose model), the fixes without a transmit pose, and the result JSON."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from usblcal.correct.refraction import FixModel
from usblcal.estimate.fixblock import TRANSMIT_REASONS
from usblcal.estimate.lsq import PARAM_NAMES, FixBlock, LsqCalibrator
from usblcal.frames import attitude2C_nb, misalignment2C_bt
from usblcal.geometry import NOMINAL_SOUND_SPEED_MPS, interpolate_poses
from usblcal.read.svp import SoundSpeedProfile
from usblcal.simulate import NOISE_FREE, LinePlan, Motion, Scenario, chen2013_lines, simulate_survey

KN = 1852.0 / 3600.0
STILL = Motion(pitch_amp_deg=0.0, pitch_period_s=6.5, roll_amp_deg=0.0, roll_period_s=8.0, heave_amp_m=0.0,
               heave_period_s=7.0, heading_wander_deg=0.0, heading_wander_period_s=90.0)
MIS = (0.9908, 5.6575, 1.9697)


def _one_way_lines(speed_mps, **kw):
    """The Chen 2013 trial's lines L1, L3, L5, L7: no line has its reciprocal."""
    return [replace(ln, speed_mps=speed_mps, **kw) for i, ln in enumerate(chen2013_lines()) if i % 2 == 0]


def _x(sc, scale=1.0, tau=0.0, lever_off=(0.0, 0.0, 0.0)):
    x = np.zeros(len(PARAM_NAMES))
    x[:3] = np.deg2rad(sc.misalignment_deg)
    x[3:6] = sc.transponder_n
    x[6] = scale
    x[7:10] = np.add(sc.lever_arm_b, lever_off)
    x[10] = tau
    x[PARAM_NAMES.index("array_sound_speed_mps")] = 1534.0
    return x


def test_simulated_range_is_the_mean_of_the_two_legs():
    """A straight line at constant speed and attitude: each fix's range against the exact
    two-leg geometry, the transmit epoch solved here by root finding."""
    v, course, depth = 5 * KN, 30.0, 1200.0
    plan = LinePlan("L", course, 40.0, half_length_m=600.0, speed_mps=v)
    sc = Scenario(lines=[plan], transponder_n=(100.0, 200.0, -depth), misalignment_deg=MIS, noise=NOISE_FREE,
                  motion=STILL, ship_motion=True)
    s = simulate_survey(sc, np.random.default_rng(3)).survey
    flat = simulate_survey(replace(sc, ship_motion=False), np.random.default_rng(3)).survey
    assert s.meta["ship_motion"] is True and flat.meta["ship_motion"] is False
    np.testing.assert_array_equal(s.p_n, flat.p_n)
    T = np.asarray(sc.transponder_n)
    C = attitude2C_nb(course, 0.0, 0.0)
    P = s.p_n + C @ np.asarray(sc.lever_arm_b)          # the transceiver at reception
    vel = v * np.array([math.sin(math.radians(course)), math.cos(math.radians(course)), 0.0])
    c = NOMINAL_SOUND_SPEED_MPS
    for k in range(0, len(s), 37):
        up = np.linalg.norm(T - P[k])

        def f(dt, k=k, up=up):      # two-way time dt = (down(t - dt) + up) / c
            return dt - (np.linalg.norm(T - (P[k] - vel * dt)) + up) / c
        dt = brentq(f, 0.0, 10.0, xtol=1e-15)
        want = 0.5 * (np.linalg.norm(T - (P[k] - vel * dt)) + up)
        assert np.linalg.norm(s.r_t[k]) == pytest.approx(want, abs=1e-6)     # epochs of 1e9 s: 0.2 us
        assert np.linalg.norm(flat.r_t[k]) == pytest.approx(up, abs=1e-9)
        # the direction is the reception pose's
        u, u0 = s.r_t[k] / np.linalg.norm(s.r_t[k]), flat.r_t[k] / np.linalg.norm(flat.r_t[k])
        np.testing.assert_allclose(u, u0, atol=1e-12)
    # the two legs differ by the ship's run along the line of sight: up to v dt at the ends
    assert np.abs(np.linalg.norm(s.r_t, axis=1) - np.linalg.norm(flat.r_t, axis=1)).max() > 1.0


@pytest.mark.parametrize("refraction", [None, FixModel(SoundSpeedProfile(np.array([0.0, 70.0, 400.0]),
                                                                         np.array([1541.0, 1503.0, 1499.0])),
                                                       tol_m=1e-12, usbl_sound_speed_mps=1510.0)],
                         ids=["straight", "refracted"])
def test_two_leg_jacobian_matches_finite_differences(refraction):
    sc = Scenario(lines=_one_way_lines(5 * KN, half_length_m=250.0)[:2], transponder_n=(12.0, -7.0, -300.0),
                  misalignment_deg=(3.0, -4.0, 6.0), noise=NOISE_FREE, ship_motion=True, refraction=refraction)
    sim = simulate_survey(sc, np.random.default_rng(4))
    fb = FixBlock(sim.survey, 0.2, 0.25, with_rates=True, refraction=refraction,
                  solve_array_speed=refraction is not None, ship_motion=True)
    x = _x(sc, scale=1.004, tau=0.04, lever_off=(0.03, -0.02, 0.05))
    fb.set_start(x)
    idx = np.arange(0, len(sim.survey), 3)
    _, J = fb.residuals(x, idx)
    assert np.all(np.isfinite(J))
    two = FixBlock(sim.survey, 0.2, 0.25, with_rates=True, refraction=refraction,
                   solve_array_speed=refraction is not None, ship_motion=False)
    two.set_start(x)
    assert np.abs(fb.predict(x, idx, False)[0] - two.predict(x, idx, False)[0]).max() > 0.1   # the model differs
    for k, name in enumerate(PARAM_NAMES):
        if name in ("travel_time_bias_s", "sound_speed_scale") or (refraction is None and "sound_speed" in name):
            continue
        h = {"latency_s": 1e-4, "array_sound_speed_mps": 1e-3, "range_scale": 1e-7}.get(
            name, 1e-4 if name.endswith("_m") else 1e-7)
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (fb.residuals(xp, idx, False)[0] - fb.residuals(xm, idx, False)[0]) / (2 * h)
        scale = np.abs(J[:, :, k]).max()
        assert scale > 0, name
        assert np.abs(fd - J[:, :, k]).max() <= 2e-6 * max(scale, 1.0), (name, np.abs(fd - J[:, :, k]).max(), scale)


@pytest.mark.parametrize("depth, knots", [(297.09, 5.0), (1000.0, 3.0)])
def test_noise_free_moving_ship_recovered_with_the_model_only(depth, knots):
    lines = _one_way_lines(knots * KN, half_length_m=max(300.0, depth))
    sc = Scenario(lines=lines, transponder_n=(163780.57, 2489603.35, -depth), misalignment_deg=MIS,
                  noise=NOISE_FREE, fix_interval_s=1.0, ship_motion=True)
    sim = simulate_survey(sc, np.random.default_rng(11))
    t = sim.truth
    errs = {}
    for on in (True, False):
        r = LsqCalibrator(ship_motion=on).fit(sim.survey, np.add(t["transponder_n"], (3.0, -2.0, 1.0)),
                                              t["lever_arm_b"]).result_
        errs[on] = np.abs(np.subtract([r.alpha_deg, r.beta_deg, r.gamma_deg], MIS))
        assert r.ship_motion["modelled"] is on and r.to_dict()["ship_motion"] == r.ship_motion
        if on:
            np.testing.assert_allclose(r.transponder_n, t["transponder_n"], atol=5e-3)
    assert errs[True].max() < 1e-4, errs[True]
    assert errs[False].max() > 1e-2, errs[False]         # the one-pose model is biased beyond that


def test_one_pose_survey_is_not_modelled_and_fits_as_before():
    sc = Scenario(lines=_one_way_lines(5 * KN), misalignment_deg=MIS, noise=NOISE_FREE, ship_motion=False)
    sim = simulate_survey(sc, np.random.default_rng(2))
    t = sim.truth
    r = LsqCalibrator(ship_motion=True).fit(sim.survey, t["transponder_n"], t["lever_arm_b"]).result_
    assert r.ship_motion["modelled"] is False and "one pose" in r.ship_motion["reason"]
    np.testing.assert_allclose([r.alpha_deg, r.beta_deg, r.gamma_deg], MIS, atol=1e-6)
    # the same fixes read from a table (no such note) are modelled when asked
    rm = LsqCalibrator(ship_motion=True).fit(replace(sim.survey, meta={}), t["transponder_n"],
                                             t["lever_arm_b"]).result_
    assert rm.ship_motion["modelled"] is True and rm.settings["ship_motion"] is True
    assert LsqCalibrator().fit(replace(sim.survey, meta={}), t["transponder_n"],
                               t["lever_arm_b"]).result_.ship_motion["modelled"] is True     # the default
    off = LsqCalibrator(ship_motion=False).fit(replace(sim.survey, meta={}), t["transponder_n"],
                                               t["lever_arm_b"]).result_
    assert off.ship_motion == {"modelled": False, "reason": "turned off (ship_motion=False)", "sound_speed_mps": None,
                               "n_no_transmit_pose": 0}
    np.testing.assert_allclose([off.alpha_deg, off.beta_deg, off.gamma_deg], MIS, atol=1e-6)


def test_fixes_without_a_transmit_pose_are_counted_with_their_reason():
    """4 km deep: the first fixes of a line were sent before its first row (5.3 s two-way at
    2 s a fix); a gap in a line leaves the fixes sent inside it without a pose."""
    lines = [LinePlan("A", 0.0, 300.0, half_length_m=1500.0, speed_mps=4 * KN),
             LinePlan("B", 90.0, -400.0, half_length_m=1500.0, speed_mps=4 * KN),
             LinePlan("C", 225.0, 200.0, half_length_m=1500.0, speed_mps=4 * KN)]
    sc = Scenario(lines=lines, transponder_n=(0.0, 0.0, -4000.0), misalignment_deg=MIS, noise=NOISE_FREE,
                  ship_motion=True)
    s = simulate_survey(sc, np.random.default_rng(5)).survey
    cut = np.flatnonzero(s.line == "B")[200:204]            # an 8 s gap inside line B
    keep = np.setdiff1d(np.arange(len(s)), cut)
    s = s.subset(keep)
    t = sc.transponder_n
    r = LsqCalibrator(sigma_range_m=0.5, sigma_angle_deg=0.1, reject_sigma=None, ship_motion=True).fit(
        s, t, sc.lever_arm_b).result_
    by = r.rejected["by_reason"]
    assert by.get("transmit_before_first_pose") == 3 * 2     # 5.3 s: two fixes beyond the one extrapolated
    assert by.get("transmit_pose_gap", 0) >= 1
    assert r.ship_motion["n_no_transmit_pose"] == by["transmit_before_first_pose"] + by["transmit_pose_gap"]
    assert set(by) <= set(TRANSMIT_REASONS)
    np.testing.assert_allclose([r.alpha_deg, r.beta_deg, r.gamma_deg], MIS, atol=1e-3)


def test_pose_interpolation_ends_gaps_and_heading_wrap():
    t = np.array([0.0, 2.0, 4.0, 12.0, 14.0])
    p = np.column_stack([t, 2 * t, np.zeros(5)])
    hpr = np.array([[358.0, 0, 0], [2.0, 1, 0], [6.0, 2, 0], [38.0, 3, 0], [42.0, 4, 0]])
    q = np.array([1.0, -1.5, -2.5, 8.0, 15.0, 17.0])
    pq, aq, code = interpolate_poses(t, p, hpr, q)
    assert code.tolist() == [0, 0, 1, 3, 0, 2]
    np.testing.assert_allclose(pq[0], [1.0, 2.0, 0.0])           # a straight run stays straight
    assert aq[0, 0] == pytest.approx(0.0) and aq[0, 1] == pytest.approx(0.5)
    np.testing.assert_allclose(pq[1], [-1.5, -3.0, 0.0])         # extrapolated within one interval
    assert aq[1, 0] == pytest.approx(355.0)                      # through north
    assert np.isnan(pq[2]).all() and np.isnan(aq[3]).all()
    # a wave of 8 s sampled every 2 s: the cubic keeps it to a few per cent of its amplitude
    tw = np.arange(0.0, 60.0, 2.0)
    wave = np.column_stack([np.zeros((len(tw), 3)), np.zeros(len(tw)), np.zeros(len(tw)),
                            3.0 * np.sin(2 * np.pi * tw / 8.0)])
    qw = np.linspace(4.0, 50.0, 200)
    _, aw, cw = interpolate_poses(tw, wave[:, :3], wave[:, 3:], qw)
    assert not cw.any()
    assert np.abs(aw[:, 2] - 3.0 * np.sin(2 * np.pi * qw / 8.0)).max() < 0.2 * 3.0
    assert np.allclose(misalignment2C_bt(*MIS) @ misalignment2C_bt(*MIS).T, np.eye(3))


def test_boxin_interpolates_the_receive_pose_of_a_transmit_only_table():
    """A 4 km box-in whose table has transmit poses only: the receive pose interpolated from
    them at time_tx + travel_time is the true one to the interpolation's error, and a ping
    received in a gap of the table is rejected with its reason."""
    from usblcal.estimate.boxin import RECEIVE_REASONS, BoxIn, receive_poses
    from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
    prof = layered_profile("linear", max_depth_m=4100.0)
    sc = PingScenario([PingTransponder("T", (0.0, 0.0, -4000.0), 0.0)], radii_m=(0.0, 1500.0), speed_mps=5 * KN,
                      pings_per_circle=400, motion=STILL)
    p = simulate_pings(sc, prof, np.random.default_rng(2)).pings
    one = replace(p, p_rx=p.p_tx.copy(), attitude_rx=p.attitude_tx.copy(), meta={**p.meta, "receive_pose_given": False})
    got, why = receive_poses(one)
    ok = why == ""
    assert ok.sum() >= len(p) - 3 and set(why[~ok]) <= set(RECEIVE_REASONS)
    err = np.linalg.norm(got.p_rx - p.p_rx, axis=1)[ok]
    assert np.sort(err)[-4] < 0.05 and err.max() < 0.25      # to cm; the last, extrapolated on a circle, 0.2 m
    assert np.abs(one.p_rx - p.p_rx).max() > 5.0                     # 5.3 s at 5 kn: the transmit pose is 13 m off
    r = BoxIn(reject_sigma=None).fit(one, prof, sc.lever_arm_b).result_
    assert r.settings["receive_pose"] == "interpolated"
    assert sum(r.rejected["by_reason"].values()) == int((~ok).sum())
    off = BoxIn(reject_sigma=None, ship_motion=False).fit(one, prof, sc.lever_arm_b).result_
    assert off.settings["receive_pose"] == "transmit"
    np.testing.assert_allclose(r.transponders[0].transponder_n, (0.0, 0.0, -4000.0), atol=0.01)


def test_cli_simulate_ship_motion_and_calibrate(tmp_path, capsys):
    import json

    from usblcal.cli import main
    out = tmp_path / "s.csv"
    assert main(["simulate", "--out", str(out), "--seed", "1", "--noise", "field", "--ship-motion"]) == 0
    assert json.loads((tmp_path / "s.truth.json").read_text())["scenario"]["ship_motion"] is True
    assert main(["simulate", "--out", str(tmp_path / "one.csv"), "--seed", "1", "--no-ship-motion"]) == 0
    assert json.loads((tmp_path / "one.truth.json").read_text())["scenario"]["ship_motion"] is False
    args = ["calibrate", str(out), "--transponder=163780.57,2489603.35,-297.09", "--lever-arm=3.5,-2.0,-7.0",
            "--method", "lsq", "--sigma-range", "0.15", "--sigma-angle", "0.15"]
    assert main([*args, "--json", str(tmp_path / "on.json")]) == 0
    assert main([*args, "--no-ship-motion", "--json", str(tmp_path / "off.json")]) == 0
    on, off = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("on", "off"))
    assert on["ship_motion"]["modelled"] is True and on["settings"]["ship_motion"] is True
    assert off["ship_motion"]["modelled"] is False and off["settings"]["ship_motion"] is False
    assert on["variance_test"]["chi2"] < off["variance_test"]["chi2"]   # the two-leg ranges fit the model
    capsys.readouterr()
    assert main(["calibrate", str(out), "--transponder=163780.57,2489603.35,-297.09", "--no-ship-motion"]) == 2
    assert "--no-ship-motion" in capsys.readouterr().err


def test_a_job_file_sets_the_simulators_switch(tmp_path, capsys):
    import json

    from usblcal.cli import main
    job = tmp_path / "job.toml"
    job.write_text("[simulate]\nship_motion = true\n")
    assert main(["simulate", "--out", str(tmp_path / "s.csv"), "--config", str(job), "-q"]) == 0
    assert json.loads((tmp_path / "s.truth.json").read_text())["scenario"]["ship_motion"] is True
    job.write_text('[simulate]\nship_motion = "no"\n')
    assert main(["simulate", "--out", str(tmp_path / "t.csv"), "--config", str(job), "-q"]) == 2
    assert "ship_motion" in capsys.readouterr().err and not (tmp_path / "t.csv").exists()


def test_a_simulated_table_says_how_its_fixes_were_formed(tmp_path):
    """write_survey (and usblcal simulate) write ``fix_range_legs`` (1 or 2) and read_survey
    reads it into ``meta["ship_motion"]``, so the default fit of a simulated file models
    what the simulator made. Without the column, one-pose fixes on lines without their
    reciprocal bias the default fit's beta (docs/least-squares.md)."""
    import polars as pl

    from usblcal.read.survey import read_survey, write_survey
    from usblcal.simulate import field_scenario
    base = field_scenario("lines", 297.09, noise="none")
    sc = replace(base, lines=base.lines[::2])                 # L1, L3, L5, L7: no reciprocal pairs
    truth = np.asarray(sc.misalignment_deg)

    def fit(survey):
        r = LsqCalibrator().fit(survey, sc.transponder_n, sc.lever_arm_b).result_
        return np.subtract((r.alpha_deg, r.beta_deg, r.gamma_deg), truth), r.ship_motion["modelled"]

    for legs in (True, False):
        sim = simulate_survey(replace(sc, ship_motion=legs), np.random.default_rng(4))
        path = write_survey(sim.survey, tmp_path / f"{legs}.csv")
        assert set(pl.read_csv(path)["fix_range_legs"].to_list()) == {2 if legs else 1}
        back = read_survey(path)
        assert back.meta["ship_motion"] is legs
        err, modelled = fit(back)
        assert modelled is legs
        np.testing.assert_allclose(err, 0.0, atol=5e-4 if legs else 1e-6)
    bare = tmp_path / "bare.csv"                               # the column dropped: a real USBL's table
    pl.read_csv(path).drop("fix_range_legs").write_csv(bare)
    err, modelled = fit(read_survey(bare))
    assert modelled is True and err[1] < -0.02                 # one-pose fixes, two-leg model: biased


@pytest.mark.parametrize("cell, words", [("1.5", "fix_range_legs = 1.5: 1 (one pose) or 2"),
                                         ("2", "the first row's 1: one table")])
def test_a_bad_fix_range_legs_is_refused_naming_its_row(tmp_path, cell, words):
    from usblcal.read.survey import SurveyError, read_survey, write_survey
    sim = simulate_survey(Scenario(lines=_one_way_lines(2.0)[:1], noise=NOISE_FREE), np.random.default_rng(1))
    lines = write_survey(sim.survey, tmp_path / "s.csv").read_text().splitlines()
    lines[5] = lines[5].rsplit(",", 1)[0] + "," + cell
    (tmp_path / "b.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(SurveyError, match="file line 6") as ei:
        read_survey(tmp_path / "b.csv")
    assert words in str(ei.value)


def test_joint_fit_with_a_transmit_only_ping_table():
    """The joint fit (fixes and travel times) of a moving ship: two-leg fixes and a ping table
    without receive poses, both modelled; the truth recovered."""
    from usblcal.estimate.joint import JointCalibrator
    from usblcal.simulate import CHEN2013_MISALIGNMENT_DEG, CHEN2013_TRANSPONDER_N, chen2013_trial
    from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
    prof = layered_profile("linear", max_depth_m=400.0)
    lever = (3.5, -2.0, -7.0)
    survey = simulate_survey(chen2013_trial(noise=NOISE_FREE, ship_motion=True), np.random.default_rng(0)).survey
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0),
                      pings_per_circle=200, lever_arm_b=lever, motion=STILL)
    p = simulate_pings(sc, prof, np.random.default_rng(1)).pings
    one = replace(p, p_rx=p.p_tx.copy(), attitude_rx=p.attitude_tx.copy(), meta={**p.meta, "receive_pose_given": False})
    T0 = np.add(CHEN2013_TRANSPONDER_N, (3.0, -2.0, 5.0))
    r = JointCalibrator(solve_travel_time_bias=True, reject_sigma=None).fit(survey, T0, lever, pings=one,
                                                                             svp=prof).result_
    np.testing.assert_allclose((r.alpha_deg, r.beta_deg, r.gamma_deg), CHEN2013_MISALIGNMENT_DEG, atol=1e-4)
    np.testing.assert_allclose(r.transponder_n, CHEN2013_TRANSPONDER_N, atol=0.01)
    assert r.ship_motion["modelled"] is True


@pytest.mark.parametrize("free", [[0, 1, 2, 3, 4, 5], list(range(10)), [0, 1, 2, 6, 11, 12]],
                         ids=["angles+transponder", "with-scale-and-lever", "travel-time-columns"])
def test_two_leg_short_cut_equals_the_jacobian_normal_equations(free):
    """FixBlock.normal_terms with the ship's motion (numpy, no J formed) gives the sums
    J^T W J, J^T W r and the squared norms of the general path, away from the truth."""
    from normal_sums import assert_short_cut_matches
    sc = Scenario(lines=_one_way_lines(5 * KN), transponder_n=(12.0, -7.0, -300.0), misalignment_deg=MIS,
                  noise=NOISE_FREE, ship_motion=True)
    survey = simulate_survey(sc, np.random.default_rng(2)).survey
    fb = FixBlock(survey, 0.2, 0.25, ship_motion=True)
    x = _x(sc, scale=1.004, lever_off=(0.05, -0.04, 0.03))
    x[:3] += np.deg2rad([0.3, -0.2, 0.4])
    x[3:6] += (1.5, -2.0, 1.0)
    fb.set_start(x)
    idx = np.arange(3, len(survey), 2)
    w = np.random.default_rng(0).uniform(0.1, 1.0, len(idx))
    s_fast = assert_short_cut_matches(fb, x, idx, free, w)
    one = FixBlock(survey, 0.2, 0.25)
    one.set_start(x)
    assert np.abs(one.normal_terms(x, idx, free)[0] - s_fast).max() > 1.0      # the two models differ
