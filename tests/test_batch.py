"""usblcal batch (docs/batch.md): manifests (CSV, TOML, a folder of job files) read with the
job file's machinery; a broken survey is reported and the others finish; serial, local
processes and a Dask LocalCluster give the same summary; progress only on a terminal."""

from __future__ import annotations

import io
import json
from dataclasses import replace

import numpy as np
import polars as pl
import pytest

from usblcal._io import write_table_atomic
from usblcal.batch import BatchEntry, SurveyOutcome, batch_exit_status, summary_table, system_of
from usblcal.cli import build_parser, main
from usblcal.cli._config import ConfigError
from usblcal.cli._manifest import read_manifest
from usblcal.simulate import chen2013_trial, simulate_survey

T = "163780.57,2489603.35,297.09"        # the Chen (2013) trial's transponder, E,N,depth
LEVER = "3.5,-2,-7"
#: Columns that are the calibration (not where this run put its files).
RESULT_COLUMNS = ["index", "name", "status", "exit_status", "error", "vessel", "system", "date", "survey", "method",
                  "alpha_deg", "beta_deg", "gamma_deg", "sigma_alpha_deg", "sigma_beta_deg", "sigma_gamma_deg",
                  "drms_before_m", "drms_after_m", "n_fixes", "n_lines", "flags", "warnings"]


def _small_survey(path, seed: int) -> None:
    base = chen2013_trial()
    sc = replace(base, lines=[replace(ln, half_length_m=90.0) for ln in base.lines[:4]])
    write_table_atomic(simulate_survey(sc, np.random.default_rng(seed)).survey.to_frame(), path)


@pytest.fixture(scope="module")
def surveys(tmp_path_factory):
    d = tmp_path_factory.mktemp("surveys")
    for i in range(3):
        _small_survey(d / f"s{i}.csv", 100 + i)
    return d


def _csv(folder, rows, name="manifest.csv"):
    head = "name,vessel,date,usbl_model,usbl_serial,survey,transponder_depth,lever_arm"
    text = head + "\n" + "\n".join(",".join(f'"{c}"' for c in r) for r in rows) + "\n"
    (folder / name).write_text(text)
    return folder / name


def _good_rows():
    return [("a", "MV One", "2021-03-01", "HiPAP 502", "1234", "s0.csv", T, LEVER),
            ("b", "MV One", "2022-03-01", "HiPAP 502", "1234", "s1.csv", T, LEVER),
            ("c", "MV Two", "2022-05-01", "GAPS", "77", "s2.csv", T, LEVER)]


def _summary(out):
    return pl.read_csv(out / "summary.csv", infer_schema_length=0).select(RESULT_COLUMNS)


@pytest.mark.slow
def test_broken_survey_is_reported_and_the_others_finish(surveys, tmp_path, capsys):
    # a broken survey first, a good one (with its HTML report: the slow part) after it, another broken one
    rows = [("missing", "MV One", "2021-09-01", "HiPAP 502", "1234", "nowhere.csv", T, LEVER), _good_rows()[0],
            ("badlever", "MV Two", "2023-01-01", "GAPS", "77", "s2.csv", T, "3.5,-2,7000")]
    m = _csv(surveys, rows, "broken.csv")
    out = tmp_path / "out"
    code = main(["batch", str(m), "--out", str(out), "--workers", "1"])
    printed = capsys.readouterr().out
    assert code == 1
    s = pl.read_csv(out / "summary.csv", infer_schema_length=0)
    assert s["name"].to_list() == ["missing", "a", "badlever"]     # manifest order
    assert s["status"].to_list() == ["failed", "calibration", "failed"]
    err = dict(zip(s["name"], s["error"]))
    assert "broken.csv line 2" in err["missing"] and "nowhere.csv" in err["missing"] and "not found" in err["missing"]
    assert "broken.csv line 4" in err["badlever"] and "lever_arm" in err["badlever"]
    assert (out / "a" / "report.html").is_file()
    for name in ("a",):
        res = json.loads((out / name / "result.json").read_text())
        assert res["sanity"]["verdict"] == "calibration"
        assert "Calibration (mean over lines)" in (out / name / "calibrate.txt").read_text()
        row = s.filter(pl.col("name") == name)
        assert float(row["alpha_deg"][0]) == res["alpha_deg"]
        assert float(row["drms_after_m"][0]) == res["positioning"]["after"]["drms_m"]
        assert float(row["drms_after_m"][0]) < float(row["drms_before_m"][0])
        assert float(row["sigma_alpha_deg"][0]) > 0
    assert not (out / "missing" / "result.json").exists()
    assert s["result"].to_list()[1] == "a/result.json" and s["log"].to_list()[0] == "missing/calibrate.txt"
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "summary.csv.run.json").is_file()
    assert s.filter(pl.col("name") == "a")["vessel"][0] == "MV One"
    assert s.filter(pl.col("name") == "a")["system"][0] == "HiPAP 502 1234"
    assert "1 calibration(s), 0 not a calibration, 2 failed" in printed
    assert "nowhere.csv" in printed


@pytest.mark.slow
def test_serial_processes_and_dask_give_the_same_summary(surveys, tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    m = _csv(surveys, _good_rows(), "good.csv")
    runs = {}
    assert main(["batch", str(m), "--out", str(tmp_path / "serial"), "--workers", "1", "--no-report"]) == 0
    runs["serial"] = _summary(tmp_path / "serial")
    assert main(["batch", str(m), "--out", str(tmp_path / "procs"), "--workers", "2", "--no-report"]) == 0
    runs["procs"] = _summary(tmp_path / "procs")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as c:
        assert main(["batch", str(m), "--out", str(tmp_path / "dask"), "--scheduler", c.scheduler_address,
                     "--no-report"]) == 0
    runs["dask"] = _summary(tmp_path / "dask")
    assert "on the Dask cluster at" in capsys.readouterr().out
    assert runs["serial"]["status"].to_list() == ["calibration"] * 3
    assert runs["serial"].equals(runs["procs"]) and runs["serial"].equals(runs["dask"])
    assert not (tmp_path / "serial" / "a" / "report.html").exists()        # --no-report
    for k in ("serial", "procs", "dask"):
        r = json.loads((tmp_path / k / "b" / "result.json").read_text())
        assert r["alpha_deg"] == float(runs["serial"]["alpha_deg"][1])


def test_toml_manifest_defaults_and_entries(surveys):
    (surveys / "m.toml").write_text(f"""
[job]
vessel = "MV Default"
[calibrate]
transponder_depth = [{T}]
lever_arm = [3.5, -2.0, -7.0]
max_iter = 40

[[survey]]
name = "first"
[survey.job]
date = 2020-01-02
[survey.calibrate]
survey = "s0.csv"

[[survey]]
[survey.job]
vessel = "MV Other"
[[survey.job.systems]]
role = "USBL transceiver"
model = "Ranger 2"
[survey.calibrate]
survey = "s1.csv"
max-iter = 30
""")
    jobs = read_manifest(surveys / "m.toml", build_parser())
    assert [j.name for j in jobs] == ["first", "002-s1"]
    assert all(j.error is None for j in jobs)
    assert jobs[0].meta == {"vessel": "MV Default", "date": "2020-01-02"}
    assert system_of(jobs[1].meta) == "Ranger 2" and jobs[1].meta["vessel"] == "MV Other"
    assert jobs[0].payload.settings["calibrate"]["max_iter"] == 40
    assert jobs[1].payload.settings["calibrate"]["max_iter"] == 30
    assert jobs[0].payload.base == surveys


def test_folder_of_job_files(surveys, tmp_path):
    d = tmp_path / "jobs"
    d.mkdir()
    (d / "b_job.toml").write_text(f'[job]\nvessel = "V"\n[calibrate]\nsurvey = "{surveys / "s1.csv"}"\n'
                                  f'transponder_depth = [{T}]\nlever_arm = [3.5, -2.0, -7.0]\n')
    (d / "a_job.toml").write_text("[calibrate\nbroken")
    (d / "notes.txt").write_text("not a job")
    jobs = read_manifest(d, build_parser())
    assert [j.name for j in jobs] == ["a_job", "b_job"]
    assert "not a valid TOML file" in jobs[0].error and jobs[1].error is None
    out = tmp_path / "out"
    assert main(["batch", str(d), "--out", str(out), "--workers", "1", "--no-report"]) == 1
    s = pl.read_csv(out / "summary.csv", infer_schema_length=0)
    assert s["status"].to_list() == ["failed", "calibration"]
    assert "a_job.toml" in s["error"][0]


@pytest.mark.parametrize("head,row,words", [
    ("survey,transponder_depth,lever_arms", f'"s0.csv","{T}","{LEVER}"', ["lever_arms", "did you mean 'lever_arm'"]),
    ("survey,transponder_depth,lever_arm,json", f'"s0.csv","{T}","{LEVER}",r.json', ["json", "writes each survey"]),
    ("survey,survey", '"s0.csv","s1.csv"', ["given twice"]),
])
def test_a_manifest_that_cannot_be_used_is_refused_whole(surveys, tmp_path, capsys, head, row, words):
    m = surveys / "bad.csv"
    m.write_text(f"{head}\n{row}\n")
    assert main(["batch", str(m), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and all(w in err for w in words)
    assert not (tmp_path / "o" / "summary.csv").exists()


def test_duplicate_names_and_stdin_are_refused(surveys):
    m = surveys / "dup.csv"
    m.write_text(f'name,survey,transponder_depth,lever_arm\nx,s0.csv,"{T}","{LEVER}"\nx,s1.csv,"{T}","{LEVER}"\n')
    with pytest.raises(ConfigError, match="same name 'x'"):
        read_manifest(m, build_parser())
    m.write_text(f'survey,transponder_depth,lever_arm\n-,"{T}","{LEVER}"\n')
    (job,) = read_manifest(m, build_parser())
    assert "standard input" in job.error


def test_csv_cells_switches_and_lists(surveys):
    m = surveys / "cells.csv"
    m.write_text(f'survey,transponder_depth,lever_arm,levelled,sigma_gnss,method\ns0.csv,"{T}","{LEVER}",'
                 f'yes,0.02 0.05,lsq\n')
    (job,) = read_manifest(m, build_parser())
    st = job.payload.settings["calibrate"]
    assert st["levelled"] is True and st["sigma_gnss"] == ["0.02", "0.05"]
    assert job.name == "001-s0" and job.label.endswith("cells.csv line 2")


def test_outcome_status_and_exit_status():
    e = BatchEntry(0, "x", "m.csv line 2", meta={"vessel": "V", "date": "2020-01-01"})
    good = {"alpha_deg": 1.0, "beta_deg": 2.0, "gamma_deg": 3.0, "method": "line-iterative",
            "calibration": {"parameter_names": ["alpha_deg", "beta_deg", "gamma_deg"],
                            "covariance": [[0.01, 0, 0], [0, 0.04, 0], [0, 0, 0.09]]},
            "positioning": {"before": {"drms_m": 9.0}, "after": {"drms_m": 1.0, "n_fixes": 50}},
            "sanity": {"verdict": "calibration", "findings": []}}
    ok = SurveyOutcome.from_result(e, good, exit_status=0)
    assert ok.status == "calibration" and ok.sigma_beta_deg == pytest.approx(0.2)
    bad = SurveyOutcome.from_result(e, {**good, "sanity": {"verdict": "not a calibration", "findings": [
        {"code": "fixes-point-up", "severity": "error", "message": "the fixes point up"}]}}, exit_status=3)
    assert bad.status == "not a calibration" and "fixes-point-up" in bad.error and bad.flags == "fixes-point-up"
    failed = SurveyOutcome.failed(e, "m.csv line 2: no\nsuch file")
    assert failed.error == "m.csv line 2: no such file" and failed.vessel == "V"
    assert batch_exit_status([ok]) == 0
    assert batch_exit_status([ok, bad]) == 3
    assert batch_exit_status([ok, bad, failed]) == 1
    t = summary_table([ok, bad, failed])
    assert t["index"].to_list() == [1, 1, 1] and t["status"].to_list() == ["calibration", "not a calibration", "failed"]
    assert t["alpha_deg"].to_list()[2] is None


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_only_on_a_terminal(surveys, tmp_path, capsys, monkeypatch):
    m = _csv(surveys, _good_rows()[:1], "one.csv")
    assert main(["batch", str(m), "--out", str(tmp_path / "a"), "--workers", "1", "--no-report"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "survey/s" not in err and "batch:" not in err
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert main(["batch", str(m), "--out", str(tmp_path / "b"), "--workers", "1", "--no-report"]) == 0
    assert "batch:" in tty.getvalue() and "/1 " in tty.getvalue()       # the bar, of 1 survey
    tty2 = _Tty()
    monkeypatch.setattr("sys.stderr", tty2)
    assert main(["batch", str(m), "--out", str(tmp_path / "c"), "--workers", "1", "--no-report", "-q"]) == 0
    assert "batch:" not in tty2.getvalue()


def test_no_output_of_a_batch_overwrites_an_input(surveys, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    m = _csv(out, [("a", "V", "2020-01-01", "M", "1", str(surveys / "s0.csv"), T, LEVER)], "summary.csv")
    before = m.read_bytes()
    assert main(["batch", str(m), "--out", str(out)]) == 2
    assert "refusing to write --out (its summary table)" in capsys.readouterr().err
    assert m.read_bytes() == before
    (out / "x").mkdir()
    table = out / "x" / "calibrate.txt"          # a survey table where the batch writes a survey's text
    table.write_bytes((surveys / "s0.csv").read_bytes())
    m2 = _csv(tmp_path, [("x", "V", "2020-01-01", "M", "1", str(table), T, LEVER)], "m2.csv")
    assert main(["batch", str(m2), "--out", str(out), "--no-report"]) == 2
    assert "it is the input" in capsys.readouterr().err
    assert table.read_bytes() == (surveys / "s0.csv").read_bytes()


def test_a_toml_manifests_limits_reach_every_survey(surveys):
    """A top-level [limits] is each survey's, under its own [survey.limits]; a misspelt
    limit refuses the manifest, naming it."""
    from usblcal.cli._config import parse_args
    (surveys / "lim.toml").write_text(f"""
[limits]
residual_sd_m = 0.7
spin_radius_pct = 1.5
[calibrate]
transponder_depth = [{T}]
lever_arm = [3.5, -2.0, -7.0]

[[survey]]
[survey.calibrate]
survey = "s0.csv"

[[survey]]
[survey.limits]
residual_sd_m = 0.9
[survey.calibrate]
survey = "s1.csv"
""")
    parser = build_parser()
    jobs = read_manifest(surveys / "lim.toml", parser)
    assert [j.payload.limits for j in jobs] == [{"residual_sd_m": 0.7, "spin_radius_pct": 1.5},
                                                {"residual_sd_m": 0.9, "spin_radius_pct": 1.5}]
    args = [parse_args(parser, ["calibrate"], job=j.payload) for j in jobs]
    assert [a.qc_residual_sd_m for a in args] == [0.7, 0.9] and args[1].th_spin_radius_pct == 1.5
    (surveys / "bad.toml").write_text("[limits]\nresidual_sd = 1\n[[survey]]\n[survey.calibrate]\nsurvey = 's0.csv'\n")
    with pytest.raises(ConfigError, match=r"bad.toml: \[limits\]: unknown limit 'residual_sd' \(did you mean"):
        read_manifest(surveys / "bad.toml", parser)
