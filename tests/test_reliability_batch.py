"""Batch and study safety (docs/batch.md): no output of a batch overwrites an input or
another output (every output kind, every input kind, through links, regardless of case,
under --out unless --allow-outside-out); an interrupted batch or study leaves no process
running and only whole outputs, and --resume runs only the unfinished surveys; the summary
table never holds a formula or raw control characters; a manifest with nothing to run and
job dates that are not ISO are refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest
from kill_harness import session_processes
from test_batch import _small_survey

from usblcal._text import formula_safe
from usblcal.cli import build_parser, main
from usblcal.cli._config import ConfigError, load_job_file
from usblcal.cli._manifest import read_manifest

HERE = Path(__file__).parent
T = "163780.57,2489603.35,297.09"
LEVER = "3.5,-2,-7"
HEAD = "name,survey,transponder_depth,lever_arm"


@pytest.fixture(scope="module")
def surveys(tmp_path_factory):
    """Six small simulated surveys (test_batch's) and a sound-velocity profile."""
    d = tmp_path_factory.mktemp("rb")
    (d / "svp.csv").write_text("depth,speed\n0,1500\n400,1490\n")
    for i in range(6):
        _small_survey(d / f"s{i}.csv", 200 + i)
    return d


def _rows(*rows, head=HEAD):
    """A CSV manifest's text: ``head`` and the rows (every cell quoted, as CSV quotes)."""
    return head + "\n" + "\n".join(",".join('"' + str(c).replace('"', '""') + '"' for c in r) for r in rows) + "\n"


def _refused(capsys, argv, *words):
    """The batch is refused (exit 2) before anything runs, the message holding ``words``."""
    out = Path(argv[argv.index("--out") + 1])
    assert main(argv) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)
    assert "Traceback" not in err
    assert not (out / "summary.csv").exists()
    assert not list(out.glob("*/result.json")) if out.exists() else True
    return err


# ---- outputs against inputs and outputs ------------------------------------------------------

def test_a_pdf_naming_another_surveys_input_is_refused(surveys, tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text(_rows(("a", surveys / "s0.csv", T, LEVER, surveys / "s1.csv"),
                       ("b", surveys / "s1.csv", T, LEVER, ""), head=HEAD + ",pdf"))
    before = (surveys / "s1.csv").read_bytes()
    err = _refused(capsys, ["batch", str(m), "--out", str(tmp_path / "o"), "--allow-outside-out"],
                   "m.csv line 2", "--pdf", "s1.csv", "m.csv line 3", "input")
    assert "nothing was run" in err
    assert (surveys / "s1.csv").read_bytes() == before


@pytest.mark.parametrize("what", ["svp", "manifest", "link"])
def test_every_input_kind_is_protected(surveys, tmp_path, capsys, what):
    """An svp of one survey, the manifest itself, a file reached through a symbolic link."""
    out = tmp_path / "o"
    out.mkdir()
    m = tmp_path / "m.csv"
    if what == "svp":
        target = surveys / "svp.csv"
    elif what == "manifest":
        target = m
    else:
        (out / "link.pdf").symlink_to(surveys / "s2.csv")
        target = out / "link.pdf"
    m.write_text(_rows(("a", surveys / "s0.csv", T, LEVER, surveys / "svp.csv", ""),
                       ("b", surveys / "s2.csv", T, LEVER, "", target), head=HEAD + ",svp,pdf"))
    before = {p: p.read_bytes() for p in (surveys / "svp.csv", surveys / "s2.csv", m)}
    _refused(capsys, ["batch", str(m), "--out", str(out), "--allow-outside-out"], "m.csv line 3", "it is the input")
    assert {p: p.read_bytes() for p in before} == before


def test_a_pdf_default_for_every_survey_is_refused(surveys, tmp_path, capsys):
    m = tmp_path / "m.toml"
    m.write_text(f'[calibrate]\npdf = "report.pdf"\ntransponder_depth = [{T}]\nlever_arm = [3.5, -2.0, -7.0]\n'
                 f'[[survey]]\nname = "a"\n[survey.calibrate]\nsurvey = "{surveys / "s0.csv"}"\n'
                 f'[[survey]]\nname = "b"\n[survey.calibrate]\nsurvey = "{surveys / "s1.csv"}"\n')
    err = _refused(capsys, ["batch", str(m), "--out", str(tmp_path / "o")], "[[survey]] 1", "[[survey]] 2",
                   str(tmp_path / "report.pdf"), "both write")
    assert "outside --out" in err            # and it is outside --out, too


@pytest.mark.parametrize("where", ["absolute", "dotdot"])
def test_outputs_stay_under_out_unless_allowed(surveys, tmp_path, capsys, where):
    out = tmp_path / "o"
    pdf = str(tmp_path / "elsewhere.pdf") if where == "absolute" else "../../elsewhere.pdf"
    m = tmp_path / "m.csv"
    m.write_text(_rows(("a", surveys / "s0.csv", T, LEVER, pdf), head=HEAD + ",pdf"))
    _refused(capsys, ["batch", str(m), "--out", str(out)], "m.csv line 2", "outside --out", "--allow-outside-out")
    # the planning alone, with the flag: nothing collides, the batch would run
    from usblcal.cli.batch import SurveyJob, _parser, _plan
    entries = read_manifest(m, _parser())
    for e in entries:
        e.out_dir = str(out / e.name)
        e.payload = SurveyJob(e.payload)
    _plan(entries, _parser(), out, m, allow_outside=True)
    assert entries[0].payload.outputs == (os.path.abspath(m.parent / pdf),)


@pytest.mark.parametrize("names", [("X", "x"), ("Survey", "sURVEY")])
def test_names_that_differ_in_case_are_refused(surveys, tmp_path, capsys, names):
    m = tmp_path / "m.csv"
    m.write_text(_rows((names[0], surveys / "s0.csv", T, LEVER), (names[1], surveys / "s1.csv", T, LEVER)))
    with pytest.raises(ConfigError, match="differ only in case"):
        read_manifest(m, build_parser())
    _refused(capsys, ["batch", str(m), "--out", str(tmp_path / "o")], "m.csv line 2", "m.csv line 3")


@pytest.mark.parametrize("name", ["summary.csv", "summary.png", "summary.csv.run.json", "SUMMARY.CSV"])
def test_a_survey_named_like_the_summary_is_refused(surveys, tmp_path, capsys, name):
    m = tmp_path / "m.csv"
    m.write_text(_rows((name, surveys / "s0.csv", T, LEVER)))
    _refused(capsys, ["batch", str(m), "--out", str(tmp_path / "o")], "m.csv line 2", "rename the survey")


def test_a_pdf_into_another_surveys_folder_is_refused(surveys, tmp_path, capsys):
    out = tmp_path / "o"
    m = tmp_path / "m.csv"
    m.write_text(_rows(("a", surveys / "s0.csv", T, LEVER, out / "b" / "result.json"),
                       ("b", surveys / "s1.csv", T, LEVER, ""), head=HEAD + ",pdf"))
    _refused(capsys, ["batch", str(m), "--out", str(out)], "m.csv line 2", "m.csv line 3", "both write")


# ---- the summary table -----------------------------------------------------------------------

@pytest.mark.parametrize("text,want", [
    ("=HYPERLINK(\"http://x\",\"y\")", "'=HYPERLINK(\"http://x\",\"y\")"), ("@SUM(A1:A2)", "'@SUM(A1:A2)"),
    ("+1+1", "'+1+1"), ("-2+3", "'-2+3"), ("\tx", "'\tx"), ("\rx", "'\rx"), ("-12.5", "-12.5"), ("+3", "+3"),
    ("-1e-3", "-1e-3"), ("MV One", "MV One"), ("-", "'-")])
def test_formula_safe(text, want):
    assert formula_safe(text) == want


def test_the_summary_holds_no_formula_and_no_raw_control_character(surveys, tmp_path):
    (surveys / "esc.csv").write_text("ti\x1b[2Jme;x\n1;2\n")
    m = tmp_path / "m.csv"
    m.write_text(_rows(("f1", "=HYPERLINK(\"http://evil\",\"x\")", surveys / "nowhere.csv", T, LEVER),
                       ("f2", "@SUM(1+1)", surveys / "no\x1b[2Jwhere.csv", T, LEVER),
                       ("f4", "MV Four", surveys / "esc.csv", T, LEVER),
                       ("f3", "-12.5", "+cmd|' /C calc'!A0", T, LEVER),
                       head="name,vessel,survey,transponder_depth,lever_arm"))
    out = tmp_path / "o"
    assert main(["batch", str(m), "--out", str(out), "--workers", "1", "--no-report"]) == 1
    text = (out / "summary.csv").read_text()
    assert "\x1b" not in text
    s = pl.read_csv(out / "summary.csv", infer_schema_length=0)
    for col in s.columns:
        for cell in s[col].to_list():
            if cell:
                assert not cell.startswith(("=", "@", "+", "\t", "\r")), (col, cell)
                assert not cell.startswith("-") or cell == "-12.5", (col, cell)
    assert s["vessel"].to_list() == ["'=HYPERLINK(\"http://evil\",\"x\")", "'@SUM(1+1)", "MV Four", "-12.5"]
    assert s["survey"][3] == "'+cmd|' /C calc'!A0"
    assert "no\\x1b[2Jwhere.csv" in s["error"][1] and "not found" in s["error"][1]
    assert "esc.csv" in s["error"][2] and s["error"][2].endswith("more characters)")
    assert all(len(e) <= 460 for e in s["error"].to_list())


# ---- manifests and dates ---------------------------------------------------------------------

@pytest.mark.parametrize("text", [HEAD + "\n", HEAD + "\n\n,,,\n"])
def test_a_manifest_with_nothing_to_run_is_refused(tmp_path, capsys, text):
    m = tmp_path / "m.csv"
    m.write_text(text)
    _refused(capsys, ["batch", str(m), "--out", str(tmp_path / "o")], "m.csv line 1", "nothing to run")


def test_a_date_that_is_not_iso_is_refused_naming_the_row(surveys, tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text(_rows(("a", "2021-03-01", surveys / "s0.csv", T, LEVER),
                       ("b", "yesterday", surveys / "s1.csv", T, LEVER),
                       ("c", "2021-13-45", surveys / "s2.csv", T, LEVER),
                       head="name,date,survey,transponder_depth,lever_arm"))
    jobs = read_manifest(m, build_parser())
    assert jobs[0].error is None
    assert "m.csv line 3" in jobs[1].error and "date" in jobs[1].error and "'yesterday'" not in jobs[1].error
    assert "yesterday" in jobs[1].error and "ISO" in jobs[1].error
    assert "m.csv line 4" in jobs[2].error and "ISO" in jobs[2].error


@pytest.mark.parametrize("key,value,ok", [
    ("date", '"yesterday"', False), ("date", '"2021-04-20"', True), ("date", "2021-04-20", True),
    ("date", '"2021-04-20T10:30:00Z"', True), ("date", '"20/04/2021"', False), ("prepared_date", '"soon"', False),
    ("checked_date", '"2021-02-30"', False), ("client_rep_date", "2021-04-21", True),
    ("svp_time", '"noon"', False), ("svp_time", '"10:30"', True), ("svp_time", "2021-04-20T10:30:00", True),
    ("vessel", '"yesterday"', True)])
def test_job_file_dates_must_be_iso(tmp_path, capsys, key, value, ok):
    f = tmp_path / "job.toml"
    f.write_text(f"[job]\n{key} = {value}\n")
    if ok:
        load_job_file(f, ("calibrate",))
        return
    with pytest.raises(ConfigError, match=rf"\[job\] {key}: .* is not an ISO date"):
        load_job_file(f, ("calibrate",))
    assert main(["calibrate", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"[job] {key}" in err and "Traceback" not in err


# ---- interrupted runs ------------------------------------------------------------------------

def _env():
    return {**os.environ, "PYTHONUNBUFFERED": "1", "OPENBLAS_NUM_THREADS": "1", "POLARS_MAX_THREADS": "2",
            "PYTHONPATH": os.pathsep.join([str(HERE.parent / "src"), os.environ.get("PYTHONPATH", "")])}


def _interrupt(argv, cwd, sig, ready, timeout=120.0, group=False):
    """Start ``python -m usblcal ARGV`` in its own session, send ``sig`` to it (``group``:
    to its whole process group, as a terminal's Ctrl-C does) once ``ready()`` (bounded),
    wait for it; (exit status, stdout, stderr, processes of its session left a moment
    after it ended)."""
    p = subprocess.Popen([sys.executable, "-m", "usblcal", *argv], cwd=cwd, env=_env(), start_new_session=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while not ready() and p.poll() is None and time.monotonic() - t0 < timeout:
            time.sleep(0.05)
        assert p.poll() is None, "the run ended before the signal: " + p.stderr.read()[-2000:]
        if group:
            os.killpg(p.pid, sig)
        else:
            p.send_signal(sig)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    time.sleep(0.3)
    left = session_processes(p.pid)
    for pid, _ in left:                  # (a failing test leaves nothing behind either)
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return p.returncode, out, err, left


def _whole(folder: Path) -> None:
    assert not [p for p in folder.rglob("*") if p.name.endswith(".part")]
    for p in folder.rglob("*.json"):
        json.loads(p.read_text())
    for p in folder.rglob("calibrate.txt"):
        assert p.read_text().startswith("# usblcal batch:")


@pytest.fixture(scope="module")
def manifest(surveys):
    m = surveys / "six.csv"
    m.write_text(_rows(*[(f"s{i}", f"s{i}.csv", T, LEVER) for i in range(6)]))
    return m


@pytest.mark.parametrize("sig,group,workers", [(signal.SIGTERM, False, 2), (signal.SIGINT, False, 2),
                                               (signal.SIGINT, True, 2), (signal.SIGINT, False, 1)])
@pytest.mark.slow
def test_an_interrupted_batch_stops_every_process_and_resume_finishes_it(manifest, tmp_path, sig, group, workers):
    out = tmp_path / "o"
    argv = ["batch", str(manifest), "--out", str(out), "--workers", str(workers), "--no-report"]
    rc, _, err, left = _interrupt(argv, tmp_path, sig, lambda: bool(list(out.glob("*/batch-record.json"))),
                                  group=group)
    assert rc == -sig, (rc, err)
    assert left == [], left
    assert "Traceback" not in err
    _whole(out)
    assert not (out / "summary.csv").exists()
    done = sorted(p.parent.name for p in out.glob("*/batch-record.json"))
    assert 1 <= len(done) < 6, done
    assert f"interrupted by {signal.Signals(sig).name}" in err and f"{len(done)} of 6 survey(s) finished" in err
    assert all(n in err for n in done) and "--resume" in err
    if sig == signal.SIGINT:
        return
    stamps = {n: json.loads((out / n / "result.json").read_text())["run_id"] for n in done}
    r = subprocess.run([sys.executable, "-m", "usblcal", *argv, "--resume"], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"--resume: {len(done)} finished before (whole and current), {6 - len(done)} to run" in r.stdout
    assert {n: json.loads((out / n / "result.json").read_text())["run_id"] for n in done} == stamps   # not rerun
    ref = tmp_path / "ref"
    assert main(["batch", str(manifest), "--out", str(ref), "--workers", "1", "--no-report"]) == 0
    assert pl.read_csv(out / "summary.csv").equals(pl.read_csv(ref / "summary.csv"))


def test_resume_runs_a_survey_again_when_its_input_or_outputs_change(surveys, tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    for i in range(3):
        (d / f"s{i}.csv").write_bytes((surveys / f"s{i}.csv").read_bytes())
    m = d / "m.csv"
    m.write_text(_rows(*[(f"s{i}", f"s{i}.csv", T, LEVER) for i in range(3)]))
    out = tmp_path / "o"
    argv = ["batch", str(m), "--out", str(out), "--workers", "1", "--no-report", "--resume"]
    assert main(argv) == 0
    assert "--resume: 0 finished before" in capsys.readouterr().out
    first = (out / "summary.csv").read_bytes()
    assert main(argv) == 0
    assert "--resume: 3 finished before (whole and current), 0 to run" in capsys.readouterr().out
    assert (out / "summary.csv").read_bytes() == first
    (d / "s0.csv").write_bytes((surveys / "s3.csv").read_bytes())        # another survey's bytes
    (out / "s1" / "result.json").write_text((out / "s1" / "result.json").read_text() + " ")   # not what was written
    m.write_text(_rows(("s0", "s0.csv", T, LEVER), ("s1", "s1.csv", T, LEVER), ("s2", "s2.csv", T, "3.5,-2,-7.1")))
    assert main(argv) == 0
    assert "--resume: 0 finished before (whole and current), 3 to run" in capsys.readouterr().out


def test_an_interrupted_study_stops_every_process(tmp_path):
    rc, _, err, left = _interrupt(["study", "--workers", "2", "--trials", "4000", "--json", "st.json"], tmp_path,
                                  signal.SIGTERM, _after(6.0))
    assert rc == -signal.SIGTERM, (rc, err)
    assert left == [], left
    assert "interrupted by SIGTERM" in err and "trial(s) done" in err and "Traceback" not in err
    assert not (tmp_path / "st.json").exists() and not list(tmp_path.glob("*.part"))


def _after(seconds: float):
    t0 = time.monotonic()
    return lambda: time.monotonic() - t0 > seconds


def test_a_hard_link_to_an_input_is_refused(surveys, tmp_path, capsys):
    src = tmp_path / "mine.csv"
    src.write_bytes((surveys / "s0.csv").read_bytes())
    out = tmp_path / "o"
    (out / "b").mkdir(parents=True)
    os.link(src, out / "b" / "calibrate.txt")            # where survey b's printed text goes
    m = tmp_path / "m.csv"
    m.write_text(_rows(("a", src, T, LEVER), ("b", surveys / "s1.csv", T, LEVER)))
    _refused(capsys, ["batch", str(m), "--out", str(out)], "m.csv line 3", "calibrate.txt", "it is the input",
             "mine.csv", "m.csv line 2")
    assert src.read_bytes() == (surveys / "s0.csv").read_bytes()


def test_out_inside_a_folder_of_job_files_is_no_collision(surveys, tmp_path, capsys):
    d = tmp_path / "jobs"
    d.mkdir()
    (d / "a.toml").write_text(f'[calibrate]\nsurvey = "{surveys / "s0.csv"}"\ntransponder_depth = [{T}]\n'
                              f'lever_arm = [3.5, -2.0, -7.0]\n')
    assert main(["batch", str(d), "--out", str(d / "out"), "--workers", "1", "--no-report"]) == 0
    assert pl.read_csv(d / "out" / "summary.csv")["status"].to_list() == ["calibration"]
    capsys.readouterr()
    (d / "b.toml").write_text(f'[calibrate]\nsurvey = "{surveys / "s1.csv"}"\ntransponder_depth = [{T}]\n'
                              f'lever_arm = [3.5, -2.0, -7.0]\npdf = "a.toml"\n')
    _refused(capsys, ["batch", str(d), "--out", str(d / "out2"), "--allow-outside-out"], "b.toml", "a.toml",
             "it is the input")


def test_the_figure_refuses_a_date_it_cannot_place(tmp_path):
    from usblcal.batch import BatchEntry, SurveyOutcome, write_summary_figure
    res = {"alpha_deg": 1.0, "beta_deg": 2.0, "gamma_deg": 3.0, "sanity": {"verdict": "calibration"}}
    good = SurveyOutcome.from_result(BatchEntry(0, "a", "m.csv line 2", meta={"date": "2021-03-01"}), res,
                                     exit_status=0)
    aware = SurveyOutcome.from_result(BatchEntry(1, "b", "m.csv line 3", meta={"date": "2021-04-01T10:00:00+02:00"}),
                                      res, exit_status=0)
    write_summary_figure([good, aware], tmp_path / "ok.png")          # a date and a zoned date-time, one axis
    bad = SurveyOutcome.from_result(BatchEntry(2, "c", "m.csv line 4", meta={"date": "yesterday"}), res,
                                    exit_status=0)
    with pytest.raises(ValueError, match=r"m.csv line 4: date 'yesterday' is not an ISO date"):
        write_summary_figure([good, bad], tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_meta_dates_on_the_command_line_are_iso_too(capsys):
    with pytest.raises(SystemExit) as ei:          # argparse refuses it, as any bad option value
        main(["calibrate", "s.csv", "--transponder-depth", T, "--lever-arm", LEVER, "--meta", "date=yesterday"])
    assert ei.value.code == 2
    err = capsys.readouterr().err
    assert "argument --meta: date: yesterday is not an ISO date" in err and "Traceback" not in err


def test_resume_runs_a_failed_survey_again(surveys, tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text(_rows(("a", "later.csv", T, LEVER)))
    argv = ["batch", str(m), "--out", str(tmp_path / "o"), "--workers", "1", "--no-report", "--resume"]
    assert main(argv) == 1
    assert not (tmp_path / "o" / "a" / "batch-record.json").exists()
    (tmp_path / "later.csv").write_bytes((surveys / "s0.csv").read_bytes())     # what it lacked, mended
    capsys.readouterr()
    assert main(argv) == 0
    assert "--resume: 0 finished before (whole and current), 1 to run" in capsys.readouterr().out
    assert main(argv) == 0
    assert "--resume: 1 finished before (whole and current), 0 to run" in capsys.readouterr().out
