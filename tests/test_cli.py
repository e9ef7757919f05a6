"""The command line: simulate -> calibrate -> apply, the JSON contract, the demo."""

import json

import pytest

from usblcal.cli import main


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "4"]) == 0
    return d, json.loads((d / "s.truth.json").read_text())


def _tp(truth):
    return ",".join(map(str, truth["transponder_n"])), ",".join(map(str, truth["lever_arm_b"]))


def test_calibrate_writes_the_public_json_contract(simulated, capsys):
    d, truth = simulated
    tp, la = _tp(truth)
    assert main(["calibrate", str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}", "--json", str(d / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "Per-line estimates" in out and "DRMS" in out
    r = json.loads((d / "r.json").read_text())
    for k in ("alpha_deg", "beta_deg", "gamma_deg", "method", "convention", "lines"):
        assert k in r
    assert r["convention"].startswith("usblcal-1")
    assert [ln["line"] for ln in r["lines"]] == [f"L{i}" for i in range(1, 9)]
    for ln in r["lines"]:
        for k in ("line", "alpha_deg", "beta_deg", "gamma_deg", "iterations", "converged", "course_deg", "d_m"):
            assert k in ln
    for k in ("alpha", "beta", "gamma"):
        assert abs(r[f"{k}_deg"] - truth[f"{k}_deg"]) < 0.05
    assert r["positioning"]["after"]["drms_m"] < r["positioning"]["before"]["drms_m"] / 5


def test_apply_with_the_result_improves_positioning(simulated, capsys):
    d, truth = simulated
    tp, la = _tp(truth)
    main(["calibrate", str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}", "--json", str(d / "r2.json")])
    capsys.readouterr()
    assert main(["apply", str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}", "--calibration",
                 str(d / "r2.json"), "--out", str(d / "pos.csv")]) == 0
    assert "2DRMS" in capsys.readouterr().out
    assert (d / "pos.csv").read_text().startswith("time,line,easting,northing,height")


def test_bad_file_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("time,easting\n1,2\n")
    assert main(["calibrate", str(p), "--transponder=0,0,-100"]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "missing column" in err


def test_bad_triple_is_a_usage_error():
    with pytest.raises(SystemExit):
        main(["calibrate", "x.csv", "--transponder=1,2"])


@pytest.mark.slow
def test_demo_prints_the_line_method_tables_and_writes_figures(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    for s in ("Table 2", "Table 3", "Table 4", "before", "after, roll x", "DRMS"):
        assert s in out
    figs = sorted(p.name for p in (tmp_path / "demo").glob("*.png"))
    assert len(figs) >= 9 and all((tmp_path / "demo" / f).stat().st_size > 10_000 for f in figs)
    r = json.loads((tmp_path / "demo" / "result_roll_x.json").read_text())
    t = json.loads((tmp_path / "demo" / "truth.json").read_text())
    assert abs(r["gamma_deg"] - t["gamma_deg"]) < 0.05


def test_simulate_options_reach_the_truth(tmp_path):
    assert main(["simulate", "--out", str(tmp_path / "d.parquet"), "--depth", "1000", "--lever-arm=1,2,-3",
                 "--misalignment=1,-2,3", "--noise-free", "--seed", "2"]) == 0
    t = json.loads((tmp_path / "d.truth.json").read_text())
    assert t["transponder_n"][2] == -1000 and t["lever_arm_b"] == [1, 2, -3] and t["gamma_deg"] == 3
    from usblcal import calibrate, read_survey
    cal = calibrate(read_survey(tmp_path / "d.parquet"), t["transponder_n"], t["lever_arm_b"], tol_deg=1e-9)
    assert abs(cal.result.gamma_deg - 3) < 1e-6 and abs(cal.result.alpha_deg - 1) < 1e-6
