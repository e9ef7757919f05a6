"""Joint least squares from USBL fixes and travel times (calibrate --method lsq with pings)."""

import numpy as np
import pytest

from usblcal.estimate.joint import JointCalibrator, PingBlock
from usblcal.estimate.boxin import PingObservations
from usblcal.estimate.lsq import PARAM_NAMES, LsqCalibrator
from usblcal.correct.soundspeed import RayTrace
from usblcal.simulate import (
    CHEN2013_MISALIGNMENT_DEG,
    CHEN2013_TRANSPONDER_N,
    NOISE_FREE,
    Noise,
    chen2013_trial,
    simulate_survey,
)
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings

PROFILE = layered_profile("strong")
LEVER = (3.5, -2.0, -7.0)


def data(noisy: bool, seed: int = 0):
    survey = simulate_survey(chen2013_trial(noise=Noise() if noisy else NOISE_FREE), np.random.default_rng(seed)).survey
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01),
                       PingTransponder("OTHER", (163900.0, 2489700.0, -310.0))],
                      radii_m=(0.0, 150.0, 300.0, 450.0), pings_per_circle=30, lever_arm_b=LEVER, speed_scale=1.003,
                      sigma_travel_time_s=3e-5 if noisy else 0.0, outlier_fraction=0.03 if noisy else 0.0)
    return survey, simulate_pings(sc, PROFILE, np.random.default_rng(seed + 1))


def test_noise_free_joint_recovery():
    survey, sim = data(False)
    T0 = np.add(CHEN2013_TRANSPONDER_N, (3.0, -2.0, 5.0))
    est = JointCalibrator(solve_travel_time_bias=True, solve_sound_speed_scale=True, solve_range_scale=True)
    r = est.fit(survey, T0, LEVER, pings=sim.pings, svp=PROFILE, transponder_id="B01").result_
    np.testing.assert_allclose((r.alpha_deg, r.beta_deg, r.gamma_deg), CHEN2013_MISALIGNMENT_DEG, atol=1e-6)
    np.testing.assert_allclose(r.transponder_n, CHEN2013_TRANSPONDER_N, atol=1e-3)
    assert abs(r.parameters["travel_time_bias_s"] - 0.01) < 1e-8
    assert abs(r.parameters["sound_speed_scale"] - 1.003) < 1e-7
    assert r.residuals["pings"]["n_used"] == 120 and r.rejected["pings"]["total"] == 0


def test_ping_block_jacobian_matches_finite_differences():
    _, sim = data(False)
    mine = sim.pings.subset(np.flatnonzero(sim.pings.transponder == "B01")[::5])
    blk = PingBlock(PingObservations(mine, RayTrace(PROFILE)), 3e-5)
    x = np.zeros(len(PARAM_NAMES))
    x[3:6] = np.add(CHEN2013_TRANSPONDER_N, (2.0, -1.0, 3.0))
    x[6] = 1.0
    x[7:10] = LEVER
    x[PARAM_NAMES.index("travel_time_bias_s")] = 0.01
    x[PARAM_NAMES.index("sound_speed_scale")] = 1.001
    _, J = blk.residuals(x)
    for k, name in enumerate(PARAM_NAMES):
        h = {"travel_time_bias_s": 1e-5, "sound_speed_scale": 1e-5}.get(name, 0.05)
        e = np.zeros_like(x)
        e[k] = h
        fd = (blk.residuals(x + e, jac=False)[0] - blk.residuals(x - e, jac=False)[0])[:, 0] / (2 * h)
        np.testing.assert_allclose(J[:, 0, k], fd, rtol=1e-5, atol=1e-6, err_msg=name)


def test_travel_times_tighten_the_transponder_and_outlier_pings_are_counted():
    survey, sim = data(True)
    T0 = np.add(CHEN2013_TRANSPONDER_N, (3.0, -2.0, 5.0))
    fixes_only = LsqCalibrator().fit(survey, T0, LEVER).result_
    joint = JointCalibrator(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=3e-5).fit(
        survey, T0, LEVER, pings=sim.pings, svp=PROFILE, transponder_id="B01")
    r = joint.result_
    for axis in ("transponder_e_m", "transponder_n_m"):
        assert r.sigma[axis] < 0.5 * fixes_only.sigma[axis]
    err = np.subtract(r.transponder_n, CHEN2013_TRANSPONDER_N)
    assert np.all(np.abs(err) < 4 * np.array([r.sigma[a] for a in ("transponder_e_m", "transponder_n_m", "transponder_u_m")]))
    mine = sim.outlier_mask[sim.pings.transponder == "B01"]
    assert r.rejected["pings"]["total"] == int(mine.sum()) > 0
    np.testing.assert_array_equal(~joint.ping_used_, mine)


def test_which_transponder_must_be_said():
    survey, sim = data(False)
    with pytest.raises(ValueError, match="2 transponders"):
        JointCalibrator().fit(survey, CHEN2013_TRANSPONDER_N, LEVER, pings=sim.pings, svp=PROFILE)
    with pytest.raises(ValueError, match="no transponder 'X'"):
        JointCalibrator().fit(survey, CHEN2013_TRANSPONDER_N, LEVER, pings=sim.pings, svp=PROFILE, transponder_id="X")


def test_cli_calibrate_lsq_with_pings(tmp_path, capsys):
    import json
    from usblcal.cli import main
    from usblcal.read.pings import write_pings
    from usblcal.read.survey import write_survey
    survey, sim = data(False)
    s, p, v, out = tmp_path / "s.csv", tmp_path / "p.csv", tmp_path / "svp.csv", tmp_path / "cal.json"
    write_survey(survey, s)
    write_pings(sim.pings, p)
    PROFILE.to_frame().write_csv(v)
    start = ",".join(str(c) for c in np.add(CHEN2013_TRANSPONDER_N, (3.0, -2.0, 5.0)))
    # the simulated fixes are straight lines, as a USBL that ray-traced them itself logs them:
    # --svp serves the pings and (with --fixes-raytraced) the fixes' face and range models
    assert main(["calibrate", str(s), "--method", "lsq", "--transponder", start, "--lever-arm", "3.5,-2,-7",
                 "--pings", str(p), "--svp", str(v), "--fixes-raytraced", "--transponder-id", "B01",
                 "--solve-turnaround", "--solve-sound-speed-scale", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "travel times of B01: 120 pings used, 0 rejected" in text
    d = json.loads(out.read_text())
    np.testing.assert_allclose(d["transponder_n"], CHEN2013_TRANSPONDER_N, atol=1e-3)
    np.testing.assert_allclose([d["alpha_deg"], d["beta_deg"], d["gamma_deg"]], CHEN2013_MISALIGNMENT_DEG, atol=1e-5)
    assert {"travel_time_bias_s", "sound_speed_scale"} <= set(d["parameters"])
    assert d["residuals"]["pings"]["n_used"] == 120
    assert main(["calibrate", str(s), "--transponder", start, "--pings", str(p), "--svp", str(v)]) == 2
    assert "--method lsq" in capsys.readouterr().err


def test_joint_monte_carlo_sigmas_are_honest():
    """Seeded trials (two lines of the Chen (2013) sea trial and a box-in): the reported sigmas of the
    transponder's easting and height, alpha and the delay match the spread of the estimates."""
    from dataclasses import replace
    sc0 = chen2013_trial(noise=Noise())
    sc0 = replace(sc0, lines=sc0.lines[:2])
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0, 450.0),
                      pings_per_circle=20, lever_arm_b=LEVER, speed_scale=1.003, sigma_travel_time_s=3e-5)
    errs, sig = [], []
    names = ("transponder_e_m", "transponder_u_m", "alpha_deg", "travel_time_bias_s")
    truth = (CHEN2013_TRANSPONDER_N[0], CHEN2013_TRANSPONDER_N[2], CHEN2013_MISALIGNMENT_DEG[0], 0.01)
    for s in np.random.SeedSequence(5).spawn(12):
        a, b = s.spawn(2)
        survey = simulate_survey(sc0, np.random.default_rng(a)).survey
        sim = simulate_pings(sc, PROFILE, np.random.default_rng(b))
        r = JointCalibrator(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=3e-5).fit(
            survey, CHEN2013_TRANSPONDER_N, LEVER, pings=sim.pings, svp=PROFILE).result_
        errs.append([r.parameters[n] - t for n, t in zip(names, truth)])
        sig.append([r.sigma[n] for n in names])
    ratio = np.sqrt(np.mean(np.square(errs), axis=0)) / np.mean(sig, axis=0)
    assert np.all((0.5 < ratio) & (ratio < 1.6)), ratio
