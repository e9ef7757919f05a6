"""The alignment already in the system: a simulated USBL system applies a current alignment in
its own convention before it outputs fixes (the rotation built from the convention's
definition); the calibration of its output is a residual, and the composition (never the sum)
gives the true mounting, for every system of the export table. A value the survey did not
determine to the requirement is not offered; export refuses to give values to enter without
the current alignment."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from rotations import Rx, Ry, Rz
from test_convention_check import system_rotation

from usblcal.api import calibrate
from usblcal.calibration import Calibration
from usblcal.cli import main
from usblcal.frames import (
    C_bt2misalignment,
    compose_misalignment,
    composition_jacobian,
    misalignment2C_bt,
)
from usblcal.read.survey import write_survey
from usblcal.report.alignment import alignment_block, current_alignment, parse_alignment
from usblcal.report.export import NOT_DETERMINED, VENDORS, export_table, export_text, vendor
from usblcal.simulate import NOISE_FREE, Noise, Scenario, chen2013_trial, simulate_survey, spin, system_applies

OLD, TRUE = (3.0, 2.0, -2.0), (0.99, 5.66, 1.97)


def system_output(survey, entered, key):
    """The survey as system ``key`` outputs it with ``entered`` ({its angle name: deg}) in it:
    every raw fix r_t becomes C_e r_t, C_e built here from the convention's definition
    (test-local rotation matrices, tests/test_convention_check.py), not by the code under test."""
    return system_applies(survey, system_rotation(vendor(key), entered))


def _C(a, b, g):
    """C_bt from the definition (test-local rotation matrices): Rz(alpha) Rx(beta) Ry(gamma)."""
    return Rz(math.radians(a)) @ Rx(math.radians(b)) @ Ry(math.radians(g))


def test_the_issue_numbers_the_sum_is_wrong_the_composition_exact():
    res = np.array(C_bt2misalignment(_C(*TRUE) @ _C(*OLD).T))   # what a calibration of the corrected fixes sees
    off = res + np.array(OLD) - np.array(TRUE)
    np.testing.assert_allclose(np.abs(off), [0.14, 0.21, 0.17], atol=0.005)
    np.testing.assert_allclose(compose_misalignment(res, OLD), TRUE, atol=1e-9)


def test_the_order_with_unit_vectors():
    """A system holding Rz(90) (alpha 90: the transceiver's forward axis to port) outputs C_cur r_t;
    with the transceiver truly pitched 90 deg (forward axis up), the fixes show C_true C_cur^T, and
    the composition turns the transceiver's forward axis up again, not to port."""
    cur, true = (90.0, 0.0, 0.0), (0.0, 90.0 - 1e-7, 0.0)
    res = C_bt2misalignment(_C(*true) @ _C(*cur).T)
    new = compose_misalignment(res, cur)
    np.testing.assert_allclose(misalignment2C_bt(*new) @ [0, 1, 0], [0, 0, 1], atol=1e-8)
    np.testing.assert_allclose(misalignment2C_bt(*cur) @ [0, 1, 0], [-1, 0, 0], atol=1e-12)
    # the other order (C_cur C_res) turns it elsewhere: the order matters
    wrong = C_bt2misalignment(_C(*cur) @ _C(*res))
    assert np.max(np.abs(misalignment2C_bt(*wrong) @ [0, 1, 0] - [0, 0, 1])) > 0.5


@pytest.mark.parametrize("res,cur", [((1.0, -2.0, 0.5), (3.0, 2.0, -2.0)), ((-8.0, 6.0, -5.0), (20.0, -15.0, 30.0)),
                                     ((0.0, 0.0, 0.0), (170.0, 40.0, -60.0))])
def test_the_jacobian_against_finite_differences(res, cur):
    h = 1e-5
    J = np.column_stack([(np.array(compose_misalignment(np.add(res, h * e), cur))
                          - np.array(compose_misalignment(np.subtract(res, h * e), cur))) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(composition_jacobian(res, cur), J, atol=1e-7)


def test_composed_covariance_is_propagated():
    cov = np.diag([0.02, 0.01, 0.005]) ** 2
    cal = Calibration(misalignment_deg=(-1.8, 3.4, 4.1), transponder_n=None, covariance=cov,
                      current_alignment=current_alignment("apos", {"heading": -3, "pitch": 2, "roll": -2}))
    new = cal.composed()
    J = composition_jacobian(cal.misalignment_deg, cal.current_alignment.misalignment_deg)
    np.testing.assert_allclose(new.angle_covariance(), J @ cov @ J.T, atol=1e-15)
    assert not np.allclose(J, np.eye(3), atol=1e-3)      # at these angles the composition mixes the sigmas
    assert new.current_alignment is None


def _scenario(noise=NOISE_FREE):
    return chen2013_trial(noise=noise)


@pytest.fixture(scope="module")
def noise_free():
    return simulate_survey(_scenario(), np.random.default_rng(3))


def _values(key, x):
    v = vendor(key)
    return dict(zip(v.names, x))


@pytest.mark.parametrize("key", [v.key for v in VENDORS])
def test_every_system_calibrate_compose_export_gives_the_truth(noise_free, key):
    sim, t = noise_free, noise_free.truth
    truth = (t["alpha_deg"], t["beta_deg"], t["gamma_deg"])
    entered = _values(key, OLD)                          # what the crew typed, in the system's own convention
    out = system_output(sim.survey, entered, key)
    cur = current_alignment(key, entered)
    run = calibrate(out, t["transponder_n"], t["lever_arm_b"], tol_deg=1e-9,    # iterated to the fixed point
                    current_alignment=cur)
    cal = run.calibration
    assert run.to_dict()["calibration"]["current_alignment"] == cur.to_dict()
    assert Calibration.from_dict(run.to_dict()).current_alignment == cur            # the JSON round trip
    # the fixes hold a residual far from the truth; the composition is the truth
    assert max(abs(a - b) for a, b in zip(cal.misalignment_deg, truth)) > 1.0
    np.testing.assert_allclose(cal.composed().misalignment_deg, truth, atol=1e-6)
    row = export_table(cal, keys=[key])[0]
    want = vendor(key).convert(*truth)
    assert row.kind == "new"
    for n in row.values_deg:
        assert row.values_deg[n] == pytest.approx(want[n], abs=1e-6)
        assert row.enter(n) == row.values_deg[n]
        assert row.current_deg[n] == pytest.approx(entered[n], abs=1e-9)
    # apply on the raw fixes: the composed calibration georeferences as the truth does
    P_new, _ = cal.composed().georeference(sim.survey)
    P_true, _ = dataclasses.replace(run.calibration, misalignment_deg=truth).georeference(sim.survey)
    np.testing.assert_allclose(P_new, P_true, atol=1e-6)


@pytest.mark.parametrize("key", [v.key for v in VENDORS])
def test_with_noise_the_composition_is_the_truth_to_the_noise(key):
    sim = simulate_survey(_scenario(Noise()), np.random.default_rng(11))
    t = sim.truth
    truth = (t["alpha_deg"], t["beta_deg"], t["gamma_deg"])
    entered = _values(key, (-4.0, 1.5, 2.5))
    run = calibrate(system_output(sim.survey, entered, key), t["transponder_n"], t["lever_arm_b"])
    cal = dataclasses.replace(run.calibration, current_alignment=current_alignment(key, entered))
    row = export_table(cal, keys=[key])[0]
    want = vendor(key).convert(*truth)
    for n in row.values_deg:
        assert abs(row.values_deg[n] - want[n]) < 4 * row.sigma_deg[n] + 1e-3, (n, row.values_deg[n], want[n])


def test_current_alignment_names_and_zeros():
    assert parse_alignment("Heading=1.5, pitch=-0.2,roll=0.3") == {"heading": 1.5, "pitch": -0.2, "roll": 0.3}
    assert parse_alignment("heading=270,pitch=0,roll=0")["heading"] == 270.0     # a turned transceiver
    for bad in ("heading", "heading=x", "heading=1,heading=2", "heading=400", "heading=nan", "=1"):
        with pytest.raises(ValueError):
            parse_alignment(bad)
    with pytest.raises(ValueError, match="missing roll"):
        current_alignment("apos", {"heading": 1.0, "pitch": 2.0})
    with pytest.raises(ValueError, match="no angle named 'yaw'"):
        current_alignment("apos", {"heading": 1.0, "pitch": 2.0, "yaw": 3.0})
    with pytest.raises(ValueError, match="alpha, beta, gamma"):
        current_alignment("usblcal", {"alpha": 1.0, "pitch": 0.0, "roll": 0.0})
    # usblcal's own convention: heading, pitch, roll name alpha, beta, gamma (--current-system's default)
    own = current_alignment("usblcal", {"heading": 3.0, "pitch": 2.0, "roll": -2.0})
    assert own.misalignment_deg == pytest.approx(OLD, abs=1e-12)
    assert own.values_deg == {"alpha": 3.0, "beta": 2.0, "gamma": -2.0}
    zero = current_alignment("usblcal", {"heading": 0, "pitch": 0, "roll": 0})      # zero is zero in any convention
    assert zero.uncorrected and zero.values_deg == {"alpha": 0.0, "beta": 0.0, "gamma": 0.0}
    apos = current_alignment("hipap", {"heading": 2.0, "pitch": 1.0, "roll": -1.0})
    assert apos.system == "kongsberg"
    np.testing.assert_allclose(apos.misalignment_deg, (-2.0, 1.0, -1.0), atol=1e-12)   # APOS heading = -alpha


def test_an_old_result_without_the_fields_is_a_residual(noise_free):
    t = noise_free.truth
    d = calibrate(noise_free.survey, t["transponder_n"], t["lever_arm_b"]).to_dict()
    d["calibration"].pop("current_alignment")
    cal = Calibration.from_dict(d)
    assert cal.current_alignment is None
    rows = export_table(d)
    assert {r.kind for r in rows} == {"residual"} and all(r.enter(n) is None for r in rows for n in r.values_deg)
    assert "NOT values to enter" in export_text(rows)
    with pytest.raises(ValueError, match="not given"):
        cal.composed()
    block = alignment_block(cal)
    assert block["current_given"] is False and block["new_deg"] is None and "RESIDUALS" in block["statement"]


def test_a_spin_only_survey_does_not_offer_heading():
    sc = Scenario(lines=[spin()], noise=Noise())
    sim = simulate_survey(sc, np.random.default_rng(5))
    t = sim.truth
    run = calibrate(sim.survey, t["transponder_n"], t["lever_arm_b"], method="lsq")
    cal = dataclasses.replace(run.calibration, current_alignment=current_alignment("apos", _values("apos", OLD)))
    for row in export_table(cal):
        h = next(n for n in row.values_deg if n in ("heading", "alpha"))
        assert row.sigma_deg[h] > 0.05 and row.enter(h) is None
        assert "exceeds the required 0.05 deg" in row.reasons[h]
        assert row.to_dict()["enter_deg"][h] is None
    assert NOT_DETERMINED.upper() in export_text(export_table(cal, keys=["apos"]))
    block = alignment_block(cal)
    assert block["determined"]["alpha"]["determined"] is False
    # a looser requirement offers it
    loose = export_table(cal, keys=["apos"], require_deg=5.0)[0]
    assert loose.enter("heading") is not None


@pytest.fixture(scope="module")
def tables(tmp_path_factory, noise_free):
    d = tmp_path_factory.mktemp("ca")
    t = noise_free.truth
    sim = simulate_survey(_scenario(Noise()), np.random.default_rng(21))
    write_survey(system_output(sim.survey, {"heading": -3.0, "pitch": 2.0, "roll": -2.0}, "apos"), d / "apos.csv")
    geo = [f"--transponder={','.join(map(str, t['transponder_n']))}",
           f"--lever-arm={','.join(map(str, t['lever_arm_b']))}"]
    return d, geo, sim.truth


def test_cli_calibrate_export_with_and_without_the_current_alignment(tables, capsys):
    d, geo, t = tables
    res, bare = d / "r.json", d / "bare.json"
    cur = ["--current-alignment", "heading=-3,pitch=2,roll=-2", "--current-system", "apos"]
    assert main(["calibrate", str(d / "apos.csv"), *geo, "--json", str(res), *cur]) == 0
    out = capsys.readouterr().out
    last = out.strip().splitlines()[-1]
    assert last.startswith("VERDICT: calibration QC passed") and "enter in Kongsberg APOS / HiPAP: heading" in last
    doc = json.loads(res.read_text())
    al = doc["alignment"]
    assert al["current"]["as_given_deg"] == {"heading": -3.0, "pitch": 2.0, "roll": -2.0}
    truth = (t["alpha_deg"], t["beta_deg"], t["gamma_deg"])
    for n, v in zip(("alpha", "beta", "gamma"), truth):
        assert abs(al["new_deg"][n] - v) < 4 * al["new_sigma_deg"][n]
        assert abs(al["residual_deg"][n] - v) > 0.5
    assert doc["calibration"]["current_alignment"]["system"] == "kongsberg"
    assert doc["verdict"]["exit_status"] == 0
    # export reads the current alignment from the result
    assert main(["export", str(res), "--system", "apos", "--json", str(d / "e.json")]) == 0
    out = capsys.readouterr().out
    assert "current -3.0000" in out and "ENTER" in out
    row = json.loads((d / "e.json").read_text())["values_to_enter"][0]
    assert row["kind"] == "new" and row["current_deg"] == pytest.approx({"heading": -3, "pitch": 2, "roll": -2})
    assert row["enter_deg"]["heading"] == pytest.approx(-truth[0], abs=4 * row["sigma_deg"]["heading"])
    # without it: residuals in the console, and export refuses (exit 2), naming the option
    assert main(["calibrate", str(d / "apos.csv"), *geo, "--json", str(bare)]) == 0
    out = capsys.readouterr().out
    assert "RESIDUALS" in out and "enter nothing until" in out.strip().splitlines()[-1]
    assert main(["export", str(bare)]) == 2
    err = capsys.readouterr().err
    assert "current alignment of the USBL system is not given" in err and "--current-alignment" in err
    assert main(["export", str(bare), *cur, "--system", "qinsy"]) == 0
    assert "QPS Qinsy" in capsys.readouterr().out
    # a tight requirement: nothing offered; the report says so too
    assert main(["export", str(res), "--require-deg", "0.001", "--system", "apos"]) == 0
    assert capsys.readouterr().out.count(NOT_DETERMINED.upper()) == 3
    assert main(["report", str(bare), *cur, "--out", str(d / "r.html")]) == 0
    html = (d / "r.html").read_text()
    assert "composed with the residual" in html and "current -3.0000" in html
    assert main(["report", str(bare), "--out", str(d / "b.html")]) == 0
    assert "Residuals (not values to enter)" in (d / "b.html").read_text()


def test_cli_bad_current_alignment_and_qc_failure(tables, capsys):
    d, geo, _ = tables
    base = ["calibrate", str(d / "apos.csv"), *geo]
    assert main(base + ["--current-alignment", "heading=1,pitch=2", "--current-system", "apos"]) == 2
    assert "missing roll" in capsys.readouterr().err
    assert main(base + ["--current-system", "apos"]) == 2
    assert "give the values too" in capsys.readouterr().err
    rc = main(base + ["--current-alignment", "heading=0,pitch=0,roll=0", "--limit", "residual_sd_m=0.01",
                      "--limit", "residual_sd_pct=0"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert rc == 0 and last.startswith("VERDICT: calibration QC FAILED (calibration: residual SD)")
    assert last.endswith("enter nothing")


def test_job_file_system_table(tables, tmp_path, capsys):
    d, geo, _ = tables
    bare = d / "bare-job.json"
    assert main(["calibrate", str(d / "apos.csv"), *geo, "--json", str(bare)]) == 0
    job = tmp_path / "job.toml"
    job.write_text('[system]\ncurrent_alignment = { heading = -3.0, pitch = 2.0, roll = -2.0 }\n'
                   'current_system = "apos"\nrequire-deg = 0.05\n\n[export]\nsystem = ["apos"]\n')
    capsys.readouterr()
    assert main(["export", str(bare), "--config", str(job), "--json", str(tmp_path / "e.json")]) == 0
    row = json.loads((tmp_path / "e.json").read_text())["values_to_enter"][0]
    assert row["kind"] == "new" and row["current_deg"] == pytest.approx({"heading": -3, "pitch": 2, "roll": -2})
    # the command line overrides [system]; a misspelt key is refused naming the table
    capsys.readouterr()
    assert main(["export", str(bare), "--config", str(job), "--current-alignment", "heading=0,pitch=0,roll=0"]) == 0
    assert "current -3.0000" not in capsys.readouterr().out
    job.write_text('[system]\ncurrent_alinment = "heading=1,pitch=0,roll=0"\n')
    assert main(["export", str(bare), "--config", str(job)]) == 2
    assert "[system]: unknown key 'current_alinment' (did you mean 'current_alignment'?)" in capsys.readouterr().err


def test_the_installation_check_judges_the_mounting_not_the_residual():
    from usblcal.report.alignment import mounting_view
    from usblcal.verify import calibration_checks
    cur = current_alignment("usblcal", {"alpha": 3.0, "beta": 2.5, "gamma": -2.5})
    res = C_bt2misalignment(_C(0.5, 0.3, -0.2) @ _C(*cur.misalignment_deg).T)     # a small true mounting
    cal = Calibration(misalignment_deg=tuple(map(float, res)), transponder_n=None, current_alignment=cur)
    result = {"alpha_deg": cal.alpha_deg, "beta_deg": cal.beta_deg, "gamma_deg": cal.gamma_deg,
              "alignment": alignment_block(cal)}
    check = next(c for c in calibration_checks(result) if c.check == "installation: misalignment")
    assert not check.passed                                   # the residual is over 2 deg
    check = next(c for c in calibration_checks(mounting_view(result)) if c.check == "installation: misalignment")
    assert check.passed and check.measured == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("key", ["sonardyne", "eiva"])
def test_cli_apply_with_the_composed_value_is_apply_of_the_truth(noise_free, tmp_path, key, capsys):
    import polars as pl
    sim, t = noise_free, noise_free.truth
    entered = _values(key, (-2.0, 4.0, 1.0))
    write_survey(sim.survey, tmp_path / "raw.csv")
    write_survey(system_output(sim.survey, entered, key), tmp_path / "out.csv")
    geo = [f"--transponder={','.join(map(str, t['transponder_n']))}",
           f"--lever-arm={','.join(map(str, t['lever_arm_b']))}"]
    cur = ["--current-alignment", ",".join(f"{k}={v}" for k, v in entered.items()), "--current-system", key]
    assert main(["calibrate", str(tmp_path / "out.csv"), *geo, "--tol", "1e-9", "--json", str(tmp_path / "r.json"),
                 *cur]) == 0
    new = json.loads((tmp_path / "r.json").read_text())["alignment"]["new_deg"]
    outs = {}
    for name, ang in (("new", [new["alpha"], new["beta"], new["gamma"]]),
                      ("truth", [t["alpha_deg"], t["beta_deg"], t["gamma_deg"]])):
        assert main(["apply", str(tmp_path / "raw.csv"), "--angles", ",".join(f"{v:.12f}" for v in ang), *geo,
                     "--out", str(tmp_path / f"{name}.csv")]) == 0
        outs[name] = pl.read_csv(tmp_path / f"{name}.csv")
    capsys.readouterr()
    cols = [c for c in outs["new"].columns if outs["new"][c].dtype.is_float()]
    assert cols
    for c in cols:
        np.testing.assert_allclose(outs["new"][c].to_numpy(), outs["truth"][c].to_numpy(), atol=1e-5)


def test_cli_spin_only_verdict_keeps_heading(tmp_path, capsys):
    sim = simulate_survey(Scenario(lines=[spin()], noise=Noise()), np.random.default_rng(5))
    t = sim.truth
    write_survey(sim.survey, tmp_path / "spin.csv")
    rc = main(["calibrate", str(tmp_path / "spin.csv"), f"--transponder={','.join(map(str, t['transponder_n']))}",
               f"--lever-arm={','.join(map(str, t['lever_arm_b']))}", "--method", "lsq", "--current-alignment",
               "heading=0,pitch=0,roll=0", "--current-system", "apos", "--json", str(tmp_path / "r.json")])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert rc == 0
    assert "enter in Kongsberg APOS / HiPAP: pitch" in last and f"heading: {NOT_DETERMINED}" in last
    assert "heading -" not in last and "heading +" not in last
    al = json.loads((tmp_path / "r.json").read_text())["alignment"]
    assert al["determined"]["alpha"]["determined"] is False and al["determined"]["beta"]["determined"] is True


@pytest.mark.parametrize("key", [v.key for v in VENDORS])
def test_a_kept_heading_leaves_pitch_and_roll_exact(key):
    """Heading is the outermost factor of every convention: entering the new pitch and roll with
    the current heading differs from the new rotation by a turn about the vertical only."""
    v = vendor(key)
    new, cur = (0.66, 5.66, 1.96), (3.0, 2.0, -2.0)
    vals = v.convert(*new)
    h = v.names[0] if v.names[0] in ("heading", "alpha") else None
    assert h is not None
    kept = {**vals, h: v.convert(*cur)[h]}
    D = v.applied_rotation(kept) @ misalignment2C_bt(*new).T        # what is entered vs what should be
    np.testing.assert_allclose(D @ [0, 0, 1], [0, 0, 1], atol=1e-12)  # a rotation about up


def test_cli_report_of_a_version_1_result_with_the_current_alignment(tables, capsys):
    d, geo, _ = tables
    res = d / "v2.json"
    assert main(["calibrate", str(d / "apos.csv"), *geo, "--json", str(res)]) == 0
    v1 = {k: v for k, v in json.loads(res.read_text()).items() if k not in ("calibration", "result_version",
                                                                             "alignment", "verdict")}
    (d / "v1.json").write_text(json.dumps(v1))
    before = (d / "v1.json").read_text()
    assert main(["report", str(d / "v1.json"), "--current-alignment", "heading=-3,pitch=2,roll=-2", "--current-system",
                 "apos", "--out", str(d / "v1.html")]) == 0
    assert "current -3.0000" in (d / "v1.html").read_text() and "ENTER" in capsys.readouterr().out
    assert (d / "v1.json").read_text() == before                                       # the input is not modified
