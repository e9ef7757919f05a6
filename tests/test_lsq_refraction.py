"""Least squares through the sound-speed-aware fix model (estimate/lsq.py with a FixModel):
Jacobians against finite differences, noise-free recovery through a layered profile, the
array-face speed as an unknown, the chi-square test of the variance factor, the geometry
warnings, the joint fit with one profile for fixes and pings, and the CLI."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from usblcal.api import calibrate
from usblcal.cli import main
from usblcal.correct.refraction import FixModel, survey_geometry_check
from usblcal.estimate.backbone import VARIANCE_TEST_ALPHA, variance_test
from usblcal.estimate.lsq import PARAM_NAMES, FixBlock, LsqCalibrator
from usblcal.noise import NavigationNoise
from usblcal.read.svp import SoundSpeedProfile
from usblcal.simulate import NOISE_FREE, CirclePlan, LinePlan, Noise, Scenario, simulate_survey

#: a mixed layer, a thermocline, a minimum and a rise: gradients of both signs
LAYERED = SoundSpeedProfile(np.array([0.0, 25.0, 70.0, 140.0, 210.0, 330.0]),
                            np.array([1541.0, 1539.0, 1503.0, 1492.0, 1499.0, 1504.0]))
LINEAR = SoundSpeedProfile(np.array([0.0, 297.09]), np.array([1540.0, 1500.0]))
UNIFORM = SoundSpeedProfile(np.array([0.0, 1000.0]), np.array([1500.0, 1500.0]))
MIS = (0.9908, 5.6575, 1.9697)
I_CF = PARAM_NAMES.index("array_sound_speed_mps")


def _scenario(model, extent=(-400.0, 800.0), depth=300.0, noise=NOISE_FREE, T=(5000.0, 7000.0), n_lines=4):
    lines = [LinePlan(f"L{i + 1}", c, d, wander_m=4.0, crab_deg=(2.0 if i % 2 == 0 else -1.5), start_m=extent[0],
                      end_m=extent[1])
             for i, (c, d) in enumerate([(10, 8.0), (190, -12.0), (95, 20.0), (280, 5.0)][:n_lines])]
    return Scenario(lines=lines, transponder_n=(T[0], T[1], -depth), misalignment_deg=MIS, noise=noise,
                    refraction=model)


def _x(sc, scale=1.0, tau=0.0, face=1530.0, lever_off=(0.0, 0.0, 0.0)):
    x = np.zeros(len(PARAM_NAMES))
    x[:3] = np.deg2rad(sc.misalignment_deg)
    x[3:6] = sc.transponder_n
    x[6] = scale
    x[7:10] = np.add(sc.lever_arm_b, lever_off)
    x[10] = tau
    x[I_CF] = face
    return x


FD_VARIANTS = [dict(), dict(usbl_sound_speed_mps=1510.0), dict(array_assumed_speed_mps=1533.0),
               dict(raytraced=True), dict(raytraced=True, usbl_sound_speed_mps=1512.0)]


@pytest.mark.parametrize("kw", FD_VARIANTS, ids=lambda kw: ",".join(kw) or "default")
@pytest.mark.parametrize("nav", [False, True], ids=["usbl-noise", "nav-noise"])
def test_refracted_fix_block_jacobian_matches_finite_differences(kw, nav):
    model = FixModel(LAYERED, tol_m=1e-12, **kw)
    sc = _scenario(model, extent=(-300.0, 600.0), T=(12.0, -7.0), n_lines=2)
    sim = simulate_survey(sc, np.random.default_rng(4))
    fb = FixBlock(sim.survey, 0.2, 0.25, nav_sigma=(0.1, 0.02, 0.02, 0.01, 0.01, 0.02) if nav else None,
                  refraction=model, solve_array_speed=True)
    x = _x(sc, scale=1.004, tau=0.04, face=1534.0, lever_off=(0.03, -0.02, 0.05))
    fb.set_start(x)
    idx = np.arange(0, len(sim.survey), 3)
    _, J = fb.residuals(x, idx)
    assert np.all(np.isfinite(J))
    for k, name in enumerate(PARAM_NAMES):
        h = {"latency_s": 1e-4, "array_sound_speed_mps": 1e-3, "range_scale": 1e-7}.get(name, 1e-4 if name.endswith("_m") else 1e-7)
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (fb.residuals(xp, idx, False)[0] - fb.residuals(xm, idx, False)[0]) / (2 * h)
        scale = np.abs(J[:, :, k]).max()
        if name in ("travel_time_bias_s", "sound_speed_scale"):
            assert scale == 0 and np.abs(fd).max() == 0, name
            continue
        assert scale > 0, name
        assert np.abs(fd - J[:, :, k]).max() <= 2e-6 * max(scale, 1.0), (name, np.abs(fd - J[:, :, k]).max(), scale)


def test_an_identity_fix_model_gives_the_straight_line_block():
    """Ray-traced fixes through uniform water are the geometric vector: the block through the
    model must give the straight block's residuals, Jacobian and navigation-noise whitening."""
    sc = _scenario(None, extent=(-300.0, 300.0), T=(12.0, -7.0), n_lines=3)
    sim = simulate_survey(sc, np.random.default_rng(8))
    nav = (0.1, 0.02, 0.03, 0.01, 0.01, 0.02)
    straight = FixBlock(sim.survey, 0.2, 0.25, nav_sigma=nav)
    through = FixBlock(sim.survey, 0.2, 0.25, nav_sigma=nav, refraction=FixModel(UNIFORM, raytraced=True))
    x = _x(sc, scale=1.002, tau=0.03, lever_off=(0.05, 0.02, -0.04))
    x[:3] += np.deg2rad([0.3, -0.2, 0.4])
    x[3:6] += (1.5, -0.7, 0.9)
    cols = list(range(11))
    for blk in (straight, through):
        blk.set_start(x)
    r0, J0 = straight.residuals(x, None, True, cols)
    r1, J1 = through.residuals(x, None, True, cols)
    np.testing.assert_allclose(r1, r0, atol=1e-8)
    np.testing.assert_allclose(J1, J0, atol=1e-8 * np.abs(J0).max())


MODELS = {"default": dict(), "face-and-system-speed": dict(array_sound_speed_mps=1556.0, usbl_sound_speed_mps=1505.0),
          "raytraced": dict(raytraced=True, array_sound_speed_mps=1556.0)}


@pytest.mark.parametrize("solve_face", [False, True], ids=["face-given", "face-solved"])
@pytest.mark.parametrize("name", list(MODELS))
def test_noise_free_recovery_through_a_strongly_layered_profile(name, solve_face):
    """Three and more layers, gradients of both signs, lines 400 m before to 800 m past the
    transponder at 300 m; transponder free (started 5 m off), range scale free. With the face
    speed solved (one speed for every fix: the truth has one) the fit starts 9-16 m/s off it."""
    kw = MODELS[name]
    if solve_face:
        kw = {"array_sound_speed_mps": 1549.0, **kw}
    truth = FixModel(LAYERED, **kw)
    sc = _scenario(truth)
    sim = simulate_survey(sc, np.random.default_rng(3))
    fit_model = truth if not solve_face else FixModel(LAYERED, **{**kw, "array_sound_speed_mps": 1540.0})
    est = LsqCalibrator(refraction=fit_model, solve_array_sound_speed=solve_face, solve_range_scale=True, tol=1e-10)
    est.fit(sim.survey, np.add(sc.transponder_n, (3.0, -2.0, 3.5)), sc.lever_arm_b)
    r = est.result_
    assert np.abs(np.subtract(est.misalignment_, MIS)).max() < 1e-6
    assert np.abs(np.subtract(r.transponder_n, sc.transponder_n)).max() < 1e-5
    assert abs(r.range_scale - 1.0) < 1e-9 and r.rejected["total"] == 0 and r.converged
    if solve_face:
        assert abs(r.parameters["array_sound_speed_mps"] - kw["array_sound_speed_mps"]) < 1e-5
        assert r.sound_speed["model"]["array_sound_speed_mps"] == pytest.approx(r.parameters["array_sound_speed_mps"])
    assert not any("do not run as far" in w for w in r.warnings)     # the profile is given


def test_face_speed_and_range_scale_are_separate_unknowns():
    truth = FixModel(LAYERED, array_sound_speed_mps=1549.0)
    sc = _scenario(truth)
    sim = simulate_survey(sc, np.random.default_rng(6))
    survey = replace(sim.survey, r_t=sim.survey.r_t * 1.004)
    est = LsqCalibrator(refraction=FixModel(LAYERED), solve_array_sound_speed=True, solve_range_scale=True, tol=1e-10)
    r = est.fit(survey, sc.transponder_n, sc.lever_arm_b).result_
    assert abs(r.parameters["array_sound_speed_mps"] - 1549.0) < 1e-5 and abs(r.range_scale - 1.004) < 1e-10
    assert np.abs(np.subtract(est.misalignment_, MIS)).max() < 1e-6
    # started from the profile's speed at the transceiver (no --array-sound-speed given)
    assert abs(est.face_speed_start(survey, sc.lever_arm_b) - float(LAYERED.speed_at(4.0))) < 0.5


def test_the_face_speed_unknown_needs_the_fix_model():
    with pytest.raises(ValueError, match="needs the fix model"):
        LsqCalibrator(solve_array_sound_speed=True)
    with pytest.raises(ValueError, match="FixModel"):
        LsqCalibrator(refraction="svp.csv")


# ---- the chi-square test of the variance factor -------------------------------------------------

@pytest.mark.parametrize("chi2,dof", [(4800.0, 4800), (5100.0, 4800), (4500.0, 4800), (3.0, 12), (40.0, 12)])
def test_variance_test_tail_probabilities(chi2, dof):
    t = variance_test(chi2, dof)
    assert t.p_upper == pytest.approx(stats.chi2.sf(chi2, dof), rel=1e-9)
    assert t.p_lower == pytest.approx(stats.chi2.cdf(chi2, dof), rel=1e-9)
    want = ("too_large" if stats.chi2.sf(chi2, dof) < VARIANCE_TEST_ALPHA else
            "too_small" if stats.chi2.cdf(chi2, dof) < VARIANCE_TEST_ALPHA else "consistent")
    assert t.verdict == want and t.variance_factor == pytest.approx(chi2 / dof)
    assert variance_test(1.0, 0).verdict == "no_redundancy" and variance_test(1.0, 0).consistent


def test_a_fit_without_the_profile_is_flagged_and_with_it_is_consistent():
    model = FixModel(LINEAR)
    sc = _scenario(model, depth=297.09, noise=Noise())
    sim = simulate_survey(sc, np.random.default_rng(11))
    nav = dict(navigation_noise=NavigationNoise(sigma_heading_deg=0.1, sigma_pitch_deg=0.01, sigma_roll_deg=0.01,
                                                sigma_gnss_h_m=0.01, sigma_gnss_v_m=0.02))
    blind = LsqCalibrator(**nav).fit(sim.survey, sc.transponder_n, sc.lever_arm_b).result_
    assert blind.variance_test["verdict"] == "too_large" and blind.variance_test["p_upper"] < 1e-6
    flag = [w for w in blind.warnings if "inconsistent with the stated noise" in w]
    assert len(flag) == 1 and "--svp" in flag[0] and "Likely causes" in flag[0]
    assert any("do not run as far before the transponder as past it" in w for w in blind.warnings)
    assert blind.sound_speed["model"] is None and blind.sound_speed["geometry"]["unbalanced"]
    seen = LsqCalibrator(refraction=model, **nav).fit(sim.survey, sc.transponder_n, sc.lever_arm_b).result_
    assert seen.variance_test["verdict"] == "consistent" and seen.variance_test["consistent"]
    assert not seen.warnings
    assert abs(blind.beta_deg - MIS[1]) > 0.1 and abs(seen.beta_deg - MIS[1]) < 4 * seen.sigma["beta_deg"]


def test_fixes_the_model_cannot_predict_are_set_aside_and_counted():
    model = FixModel(LINEAR)
    sc = _scenario(model, depth=297.09, extent=(-300.0, 300.0))
    sim = simulate_survey(sc, np.random.default_rng(2))
    p = sim.survey.p_n.copy()
    p[7, :2] += 30000.0                 # 30 km away: no direct ray reaches the transponder
    survey = replace(sim.survey, p_n=p)
    r = LsqCalibrator(refraction=model).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
    assert r.rejected["by_reason"] == {"no_eigenray": 1} and not r.used_mask[7]
    assert np.abs(np.subtract((r.alpha_deg, r.beta_deg, r.gamma_deg), MIS)).max() < 1e-6


def test_geometry_check_of_any_pattern_judges_balance_on_lines_only():
    sc = Scenario(lines=[LinePlan("A", 0.0, 10.0, start_m=-400.0, end_m=800.0), CirclePlan("C", radius_m=120.0)],
                  transponder_n=(0.0, 0.0, -300.0), noise=NOISE_FREE)
    sim = simulate_survey(sc, np.random.default_rng(0))
    chk = survey_geometry_check(sim.survey, sc.transponder_n, sc.lever_arm_b)
    by = {ln.line: ln for ln in chk.lines}
    assert by["A"].straight and not by["C"].straight
    assert [ln.line for ln in chk.unbalanced()] == ["A"] and "(not a line)" in chk.table()


# ---- fixes and pings through one profile ---------------------------------------------------------

def test_joint_fit_takes_the_one_profile_for_fixes_and_pings():
    from usblcal.simulate import CHEN2013_TRANSPONDER_N, chen2013_trial
    from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
    profile = layered_profile("strong")
    model = FixModel(profile)
    sc = replace(chen2013_trial(noise=NOISE_FREE), refraction=model)
    sc.lines = [replace(ln, start_m=-400.0, end_m=800.0) for ln in sc.lines[:4]]
    survey = simulate_survey(sc, np.random.default_rng(1)).survey
    ps = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0),
                      pings_per_circle=20, lever_arm_b=sc.lever_arm_b)
    pings = simulate_pings(ps, profile, np.random.default_rng(2)).pings
    T0 = np.add(CHEN2013_TRANSPONDER_N, (3.0, -2.0, 5.0))
    cal = calibrate(survey, T0, sc.lever_arm_b, method="lsq", refraction=model, pings=pings,
                    solve_travel_time_bias=True)
    r = cal.result
    np.testing.assert_allclose((r.alpha_deg, r.beta_deg, r.gamma_deg), sc.misalignment_deg, atol=1e-6)
    np.testing.assert_allclose(r.transponder_n, CHEN2013_TRANSPONDER_N, atol=1e-4)
    assert r.residuals["pings"]["n_used"] == 60 and r.sound_speed["model"]["profile"] == profile.source
    assert set(r.variance_test["by_type"]) == {"fixes", "pings"}
    # positioning after: the straight-line equivalents with the estimate land on the transponder
    assert cal.after.drms_m < 1e-4 < cal.before.drms_m


# ---- the command line -----------------------------------------------------------------------------

@pytest.mark.slow
def test_cli_lsq_through_a_profile(tmp_path, capsys):
    svp = tmp_path / "svp.csv"
    svp.write_text("depth,speed\n0,1540\n297.09,1500\n")
    out = tmp_path / "s.csv"
    assert main(["simulate", "--out", str(out), "--seed", "3", "--svp", str(svp), "--line-extent=-400,800",
                 "--array-sound-speed", "1555", "--noise", "chen2013", "--ship-motion"]) == 0   # the sigmas' noise
    truth = json.loads((tmp_path / "s.truth.json").read_text())
    args = ["calibrate", str(out), "--transponder=163780.57,2489603.35,-297.09", "--lever-arm=3.5,-2.0,-7.0",
            "--method", "lsq",
            "--sigma-heading", "0.1", "--sigma-pitch-roll", "0.01", "--sigma-gnss", "0.01", "0.02"]
    capsys.readouterr()
    assert main([*args, "--svp", str(svp), "--solve-array-sound-speed", "--json", str(tmp_path / "r.json"),
                 "--report", str(tmp_path / "r.html")]) == 0
    text = capsys.readouterr().out
    assert "fixes through the profile" in text and "array_sound_speed_mps" in text and "m/s" in text
    assert "chi-square test of the variance factor" in text and "consistent with the stated noise" in text
    assert "Refraction geometry" in text and "modelled here" in text
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["variance_test"]["verdict"] == "consistent" and r["sound_speed"]["array_sound_speed_solved"]
    assert abs(r["parameters"]["array_sound_speed_mps"] - 1555.0) < 4 * r["sigma"]["array_sound_speed_mps"]
    for k in ("alpha", "beta", "gamma"):
        assert abs(r[f"{k}_deg"] - truth[f"{k}_deg"]) < 4 * r["sigma"][f"{k}_deg"]
    html = (tmp_path / "r.html").read_text()
    assert "variance test" in html and "consistent with the stated noise" in html
    assert "horizontal offset / depth" in html
    assert main([*args, "--json", str(tmp_path / "b.json")]) == 0
    captured = capsys.readouterr()
    b = json.loads((tmp_path / "b.json").read_text())
    assert b["variance_test"]["verdict"] == "too_large" and b["sound_speed"]["model"] is None
    assert "INCONSISTENT" in captured.out and "inconsistent with the stated noise" in captured.err + captured.out
    assert math.isfinite(b["variance_test"]["chi2"]) and b["variance_test"]["dof"] > 9000
