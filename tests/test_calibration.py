"""One Calibration, applied the same way by every consumer (issue: apply used only the angles).

A least-squares result with a solved range scale, lever arm and latency must give the same
transponder positions through `usblcal apply`, `usblcal verify`, the report and the Python
API; noise-free fixes made by the model at the truth must land on the transponder with the
whole calibration applied, and miss it when any part is dropped."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import polars as pl
import pytest

from usblcal import Calibration, calibrate, read_survey, write_survey
from usblcal.calibration import Provenance
from usblcal.cli import main
from usblcal.estimate.lsq import PARAM_NAMES, FixBlock
from usblcal.frames import CONVENTION
from usblcal.simulate.survey import NOISE_FREE, Scenario, cardinal_points, chen2013_trial, simulate_survey, spin

TRUE_SCALE, TRUE_TAU, LEVER_OFF = 1.01, 0.03, np.array([0.04, -0.03, 0.05])


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """Noise-free fixes made by the lsq model at the truth (range scale 1.01, latency 30 ms),
    a pattern of lines plus a spin and cardinal stations, calibrated by `usblcal calibrate
    --method lsq` with the scale, latency and lever arm solved (started 5 cm off)."""
    d = tmp_path_factory.mktemp("calibration")
    base = chen2013_trial(noise=NOISE_FREE)
    sc = dataclasses.replace(base, lines=base.lines + [spin()] + cardinal_points(150.0))
    sim = simulate_survey(sc, np.random.default_rng(4))
    x = np.zeros(len(PARAM_NAMES))
    x[:3], x[3:6], x[6], x[7:10], x[10] = np.deg2rad(sc.misalignment_deg), sc.transponder_n, TRUE_SCALE, \
        sc.lever_arm_b, TRUE_TAU
    survey = dataclasses.replace(sim.survey, r_t=FixBlock(sim.survey, 0.2, 0.25).predict(x, None, jac=False)[0])
    path = write_survey(survey, d / "s.parquet")
    T, L0 = np.asarray(sc.transponder_n), np.asarray(sc.lever_arm_b) + LEVER_OFF
    opts = [f"--transponder={T[0]},{T[1]},{T[2]}", f"--lever-arm={L0[0]},{L0[1]},{L0[2]}"]
    rj = d / "r.json"
    assert main(["calibrate", str(path), *opts, "--method", "lsq", "--solve-range-scale", "--solve-latency",
                 "--solve-lever-arm", "--lever-arm-sigma", "1000", "--no-ship-motion", "--json", str(rj)]) == 0   # one-pose fixes
    return dict(dir=d, sc=sc, survey=read_survey(path), path=path, json=rj, T=T, opts=opts)


def test_the_whole_calibration_puts_every_fix_on_the_transponder(case):
    cal = Calibration.from_json(case["json"])
    assert abs(cal.range_scale - TRUE_SCALE) < 1e-7 and abs(cal.latency_s - TRUE_TAU) < 1e-6
    T = np.asarray(cal.transponder_n)
    np.testing.assert_allclose(T, case["T"], atol=1e-5)
    np.testing.assert_allclose(cal.lever_arm_b, case["sc"].lever_arm_b, atol=1e-5)
    P, ok = cal.georeference(case["survey"])
    assert ok.all() and np.abs(P - T).max() < 1e-4
    # drop any one part and the fixes miss the transponder: each part is really applied
    for part in ({"range_scale": 1.0}, {"latency_s": 0.0}, {"lever_arm_b": tuple(cal.lever_arm_b + LEVER_OFF)}):
        P2, _ = dataclasses.replace(cal, **part).georeference(case["survey"])
        assert np.abs(P2 - T).max() > 5e-3, part


def test_apply_verify_report_and_api_give_the_same_positions(case, monkeypatch, tmp_path):
    cal = Calibration.from_json(case["json"])
    P_api = cal.georeference(case["survey"])[0]
    # the API's calibrate() returns the same calibration
    run = calibrate(case["survey"], case["T"], tuple(np.asarray(case["sc"].lever_arm_b) + LEVER_OFF), method="lsq",
                    solve_range_scale=True, solve_latency=True, solve_lever_arm=True, sigma_lever_arm_m=1000.0,
                    ship_motion=False)
    np.testing.assert_allclose(run.calibration.georeference(case["survey"])[0], P_api, atol=1e-7)
    # apply --out: no --transponder or --lever-arm needed, the result's are used
    out = tmp_path / "p.csv"
    assert main(["apply", str(case["path"]), "--calibration", str(case["json"]), "--out", str(out)]) == 0
    got = pl.read_csv(out).select("easting", "northing", "height").to_numpy()
    np.testing.assert_allclose(got, P_api, atol=1e-6)
    # verify and the report georeference through Calibration.georeference and nothing else
    seen = []
    orig = Calibration.georeference

    def spy(self, survey, *, calibrated=True):
        P, ok = orig(self, survey, calibrated=calibrated)
        if calibrated:
            seen.append(P)
        return P, ok
    monkeypatch.setattr(Calibration, "georeference", spy)
    main(["verify", str(case["path"]), "--calibration", str(case["json"])])
    assert seen and all(np.allclose(P, P_api, atol=1e-9) for P in seen)
    seen.clear()
    from usblcal.report.html import build_report
    result = {k: v for k, v in json.loads(case["json"].read_text()).items() if k != "positioning"}
    html = build_report(result, case["survey"], run_checks=False, figures=False)
    assert seen and all(np.allclose(P, P_api, atol=1e-9) for P in seen)
    assert "latency 0.0300 s" in html and "range scale 1.01000" in html


def test_json_round_trip_and_refusals(case, tmp_path):
    d = json.loads(case["json"].read_text())
    cal = Calibration.from_dict(d)
    again = Calibration.from_dict({"calibration": cal.to_dict()})
    assert again.misalignment_deg == cal.misalignment_deg and again.parameter_names == cal.parameter_names
    np.testing.assert_array_equal(again.covariance, cal.covariance)
    assert cal.provenance.command.startswith("usblcal calibrate ") and cal.provenance.run_id == d["run_id"]
    assert cal.provenance.inputs["survey"] == str(case["path"]) and d["result_version"] == 2
    assert cal.sigma("alpha_deg") == pytest.approx(d["sigma"]["alpha_deg"])
    # a version-1 file (no block) reads the same angles, scale, latency and sigmas
    v1 = Calibration.from_dict({k: v for k, v in d.items() if k not in ("calibration", "result_version")})
    assert v1.misalignment_deg == cal.misalignment_deg and v1.range_scale == pytest.approx(cal.range_scale)
    assert v1.latency_s == pytest.approx(cal.latency_s) and v1.sigma("beta_deg") == pytest.approx(cal.sigma("beta_deg"))
    # an edited file whose flat angles disagree with its block, another convention, nonsense values
    with pytest.raises(ValueError, match="disagree"):
        Calibration.from_dict(dict(d, alpha_deg=d["alpha_deg"] + 1.0), source="edited.json")
    with pytest.raises(ValueError, match="convention"):
        Calibration.from_dict(dict(d, convention="other"))
    block = dict(d["calibration"], range_scale=-2.0)
    with pytest.raises(ValueError, match="range_scale"):
        Calibration.from_dict({"calibration": block})
    assert "lsq" in repr(cal) and "range_scale=1.01" in repr(cal)


def test_a_line_method_calibration_has_the_covariance_of_its_mean():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(3))
    sc = chen2013_trial()
    run = calibrate(sim.survey, sc.transponder_n, sc.lever_arm_b)
    cov = run.calibration.angle_covariance()
    A = np.array([[ln.alpha_deg, ln.beta_deg, ln.gamma_deg] for ln in run.result.lines])
    np.testing.assert_allclose(cov, np.cov(A, rowvar=False) / len(A), rtol=1e-12)
    assert run.calibration.method == "line-iterative" and run.calibration.convention == CONVENTION
    assert "standard error of the mean of 8" in run.calibration.covariance_source


def test_a_calibration_through_a_profile_carries_it(tmp_path):
    """The result JSON holds the profile's samples: apply needs no --svp to georeference the
    fixes the same way the calibration did."""
    from usblcal.correct.refraction import FixModel
    from usblcal.read.svp import svp_from_frame
    prof = svp_from_frame(pl.DataFrame({"depth": [0.0, 100.0, 400.0], "speed": [1540.0, 1520.0, 1500.0]}))
    model = FixModel(prof)
    # one pose a fix: the georeferencing takes the range as it is (the two-leg error stays in it)
    sc = dataclasses.replace(chen2013_trial(noise=NOISE_FREE, ship_motion=False), refraction=model)
    sim = simulate_survey(sc, np.random.default_rng(1))
    run = calibrate(sim.survey, sc.transponder_n, sc.lever_arm_b, refraction=model, tol_deg=1e-9, max_iter=200)
    back = Calibration.from_dict(run.to_dict())
    assert back.fix_model is not None and np.array_equal(back.fix_model.profile.speed_mps, prof.speed_mps)
    P1, ok1 = run.calibration.georeference(sim.survey)
    P2, ok2 = back.georeference(sim.survey)
    assert ok1.all() and np.array_equal(ok1, ok2) and np.allclose(P1, P2, atol=1e-9)
    assert np.abs(P1 - np.asarray(sc.transponder_n)).max() < 1e-4
    with pytest.raises(ValueError, match="transponder"):
        dataclasses.replace(back, transponder_n=None).georeference(sim.survey)


def test_provenance_and_checks_of_a_hand_made_calibration():
    cal = Calibration((1.0, 5.0, 2.0), (0.0, 0.0, -300.0), provenance=Provenance("0.1.0", command="test"))
    assert cal.sigma("alpha_deg") is None and cal.angle_covariance() is None and cal.method == "given"
    with pytest.raises(ValueError, match="covariance"):
        Calibration((1.0, 5.0, 2.0), None, covariance=np.eye(2))
    with pytest.raises(ValueError, match="misalignment_deg"):
        Calibration((float("nan"), 0.0, 0.0), None)
