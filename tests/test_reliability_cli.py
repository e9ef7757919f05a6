"""Nothing lost, nothing silently wrong: output safety and option checks of every command.

- no output may be an input (same path, symbolic or hard link) or another output of the
  run, checked for every sub-command and every input/output option before anything is read;
- the writer goes through symbolic links to regular files and refuses anything else;
  ``-`` is standard output for text outputs;
- a failed write (disk full, read-only folder, a folder or a file in the way) is one line
  naming the path and the cause, exit 2, with nothing partial left and no target changed;
- every output of a run carries its run id; the report names the result's run id;
- every numeric option of every sub-command and every setting of the estimators, the
  design and the study refuses nan, inf and implausible values, naming the option;
- what the CLI echoes from data is terminal-safe.
"""

from __future__ import annotations

import errno
import inspect
import itertools
import json
import math
import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

from usblcal import _io
from usblcal.cli import build_parser, main
from usblcal.cli._args import input_file, input_result, input_table, output_dir
from usblcal.cli._sound import svp_file
from usblcal.cli._sanitize import printable

TP = "--transponder=163780.57,2489603.35,-297.09"
LA = "--lever-arm=3.5,-2.0,-7.0"


def _sub(name: str):
    return build_parser()._subparsers._group_actions[0].choices[name]


def _output_actions(name: str) -> list:
    return [a for a in _sub(name)._actions if getattr(a.type, "__name__", "") == "output" or a.type is output_dir]


def _input_actions(name: str) -> list:
    return [a for a in _sub(name)._actions if a.type in (input_file, input_table, input_result, svp_file)]


def _opt(a) -> str:
    return max(a.option_strings, key=len)


def _files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.is_symlink()}


@pytest.fixture
def no_figures(monkeypatch):
    """The report without its figures (fast; how the report is written does not change)."""
    import usblcal.report.html as html
    monkeypatch.setattr(html, "report_figures", lambda *a, **k: [])


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("rel")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "5"]) == 0
    assert main(["calibrate", str(d / "s.csv"), TP, LA, "--json", str(d / "r.json")]) == 0
    return d


# ---- 1. an output is never an input ----------------------------------------------------------------

# Every command with inputs: its argv with one slot per input (the order of INPUT_SLOTS), and
# its required outputs (given a fresh name unless the case names them).
INPUTS = {
    "calibrate": (["calibrate", "{survey}", "{tfrom}", "--pings", "{pings}", "--svp", "{svp}", "--method", "lsq",
                   "--conventions", "{conv}", "--tide", "{tide}"],
                  {"survey": "SURVEY", "tfrom": "--transponder-from", "pings": "--pings", "svp": "--svp",
                   "conv": "--conventions", "tide": "--tide"}),
    "apply": (["apply", "{survey}", TP, "--calibration", "{cal}"], {"survey": "SURVEY", "cal": "--calibration"}),
    "boxin": (["boxin", "{pings}", "--svp", "{svp}"], {"pings": "PINGS", "svp": "--svp"}),
    "verify": (["verify", "{survey}", "--calibration", "{cal}"], {"survey": "SURVEY", "cal": "--calibration"}),
    "report": (["report", "{result}", "--survey", "{survey}", "--verification", "{checks}", "--conventions", "{conv}"],
               {"result": "RESULT.json", "survey": "--survey", "checks": "--verification", "conv": "--conventions"}),
    "export": (["export", "{result}", "--conventions", "{conv}"], {"result": "RESULT.json", "conv": "--conventions"}),
    "convention-check": (["convention-check", "--system", "apos", "--zero", "{zero}", "--offset", "{off}", "--entered",
                          "roll=1", TP, "--lever-arm", "0,0,0"], {"zero": "--zero", "off": "--offset"}),
    "ingest": (["ingest", "{log1}", "{log2}", "--lines", "{lines}", "--em3000", "{em},0,50"],
               {"log1": "LOG", "log2": "LOG", "lines": "--lines", "em": "--em3000"}),
    "simulate": (["simulate", "--svp", "{svp}"], {"svp": "--svp"}),
    "batch": (["batch", "{manifest}"], {"manifest": "MANIFEST"}),
}
REQUIRED_OUT = {"ingest": "--out", "simulate": "--out", "batch": "--out"}


def test_the_table_covers_every_input_option_of_every_command():
    names = build_parser()._subparsers._group_actions[0].choices
    for cmd in names:
        declared = {(a.metavar if isinstance(a.metavar, str) else a.dest.upper()) if not a.option_strings else _opt(a)
                    for a in _input_actions(cmd)}
        listed = set(INPUTS.get(cmd, ([], {}))[1].values()) - {"--lines", "--em3000"}   # those two: ingest.paths()
        assert declared - {"--config"} == listed, (cmd, declared, listed)   # --config: test_job_file.py


def _cases():
    for cmd, (argv, slots) in INPUTS.items():
        for slot in slots:
            # a folder option (batch --out) cannot be a file; the files a batch writes in it are
            # checked against its inputs in tests/test_batch.py
            for out in [a for a in _output_actions(cmd) if a.type is not output_dir]:
                for how in ("same", "symlink", "hardlink"):
                    yield pytest.param(cmd, slot, _opt(out), how, id=f"{cmd}-{slot}-{_opt(out)}-{how}")


@pytest.mark.parametrize("cmd,slot,out,how", list(_cases()))
def test_an_output_that_is_an_input_is_refused_before_reading(tmp_path, capsys, cmd, slot, out, how):
    argv, slots = INPUTS[cmd]
    paths = {}
    for s in slots:        # garbage content: had anything been read, the error would be about it
        paths[s] = tmp_path / f"in_{s}.csv"
        paths[s].write_text("not a table at all\n")
    target = paths[slot]
    out_path = {"same": target, "symlink": tmp_path / "link.csv", "hardlink": tmp_path / "hard.csv"}[how]
    if how == "symlink":
        out_path.symlink_to(target)
    elif how == "hardlink":
        os.link(target, out_path)
    args = [a.format(**{k: str(v) for k, v in paths.items()}) for a in argv] + [out, str(out_path)]
    if REQUIRED_OUT.get(cmd) and REQUIRED_OUT[cmd] != out:
        args += [REQUIRED_OUT[cmd], str(tmp_path / "fresh.csv")]
    if cmd == "calibrate" and slot != "tfrom":
        args[2:3] = [TP]          # --transponder and --transponder-from exclude each other
    elif cmd == "calibrate":
        args[2:3] = ["--transponder-from", str(paths["tfrom"])]
    before = _files(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"refusing to write {out} {out_path}" in err and "input" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert _files(tmp_path) == before
    assert not list(tmp_path.glob(".*.part"))


def _pairs():
    for cmd in build_parser()._subparsers._group_actions[0].choices:
        outs = [a for a in _output_actions(cmd) if a.type is not output_dir]
        for a, b in itertools.combinations(outs, 2):
            yield pytest.param(cmd, _opt(a), _opt(b), id=f"{cmd}{_opt(a)}{_opt(b)}")


BASE = {"calibrate": ["calibrate", "{survey}", TP], "apply": ["apply", "{survey}", TP, "--angles", "0,0,0"],
        "verify": ["verify", "{survey}", "--calibration", "{result}"], "report": ["report", "{result}"],
        "ingest": ["ingest", "{log}"], "simulate": ["simulate"], "simulate-pings": ["simulate-pings"],
        "study": ["study"], "plan": ["plan"], "boxin": ["boxin", "{log}"],
        "convention-check": ["convention-check", "--system", "apos", "--zero", "{survey}", "--offset", "{log}",
                             "--entered", "roll=1", TP, "--lever-arm", "0,0,0"]}


@pytest.mark.parametrize("cmd,a,b", list(_pairs()))
def test_two_outputs_of_one_run_naming_the_same_file_are_refused(tmp_path, capsys, cmd, a, b):
    ins = {k: tmp_path / f"{k}.in" for k in ("survey", "result", "log")}
    for p in ins.values():
        p.write_text("x\n")
    same = tmp_path / "same.out.csv"
    args = [x.format(**{k: str(v) for k, v in ins.items()}) for x in BASE[cmd]] + [a, str(same), b, str(same)]
    required = [o for o in ("--out", "--svp-out") if any(o in act.option_strings and act.required
                                                          for act in _sub(cmd)._actions) and o not in (a, b)]
    for o in required:
        args += [o, str(tmp_path / f"other{o}.csv")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "are the same file" in err, err
    assert not same.exists()


def test_a_default_output_that_is_an_input_is_refused(tmp_path, capsys):
    """report RESULT writes RESULT with .html by default: a result called x.html is refused."""
    r = tmp_path / "x.html"
    r.write_text("{}")
    assert main(["report", str(r)]) == 2
    assert "refusing to write --out" in capsys.readouterr().err
    assert r.read_text() == "{}"


def test_the_ingest_line_table_default_is_checked_too(tmp_path, capsys):
    log = tmp_path / "a.lines.csv"        # --out a.csv puts the line table at a.lines.csv: the input
    log.write_text("$GPGGA\n")
    assert main(["ingest", str(log), "--out", str(tmp_path / "a.csv")]) == 2
    assert "refusing to write --lines-table" in capsys.readouterr().err
    assert log.read_text() == "$GPGGA\n"


def test_a_glob_pattern_is_a_path_not_a_pattern(tmp_path, capsys):
    """'*.log' names a file called '*.log' (there is none): nothing else is read or written."""
    (tmp_path / "a.log").write_text("x\n")
    (tmp_path / "b.log").write_text("y\n")
    assert main(["ingest", str(tmp_path / "*.log"), "--out", str(tmp_path / "b.log")]) == 2
    assert "not found" in capsys.readouterr().err
    assert (tmp_path / "b.log").read_text() == "y\n"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.log", "b.log"]


# ---- 2. the writer: links, non-regular targets, standard output -----------------------------------

def test_a_symlink_is_written_through_and_stays_a_link(sim, tmp_path, capsys):
    real_dir = tmp_path / "real"
    real_dir.mkdir()
    real = real_dir / "result.json"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    assert main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert json.loads(real.read_text())["alpha_deg"]
    assert stat.S_IMODE(real.stat().st_mode) == 0o640            # the file keeps its permissions
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real"]
    assert sorted(p.name for p in real_dir.iterdir()) == ["result.json"]


@pytest.mark.parametrize("kind", ["dev-full", "link-to-dev-full", "directory", "fifo", "under-a-file"])
@pytest.mark.parametrize("opt", ["--json", "--report"])
def test_a_target_that_is_not_a_regular_file_is_refused(sim, tmp_path, capsys, kind, opt):
    if kind == "dev-full":
        target = Path("/dev/full")
    elif kind == "link-to-dev-full":
        target = tmp_path / "full.json"
        target.symlink_to("/dev/full")
    elif kind == "directory":
        target = tmp_path
    elif kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)
    else:
        (tmp_path / "afile").write_text("x")
        target = tmp_path / "afile" / "out.json"
    assert main(["calibrate", str(sim / "s.csv"), TP, opt, str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"{opt}: cannot write {target}" in err
    assert any(w in err for w in ("character device", "directory", "FIFO")), err
    if kind == "dev-full":
        assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    if kind == "link-to-dev-full":
        assert target.is_symlink()
    assert not list(tmp_path.rglob(".*.part"))


def test_the_library_writer_refuses_a_device_and_leaves_it(tmp_path):
    with pytest.raises(_io.OutputError, match="character device"):
        _io.write_json_atomic("/dev/full", {"a": 1})
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    link = tmp_path / "l.json"
    link.symlink_to("/dev/null")
    with pytest.raises(_io.OutputError, match="symbolic link"):
        _io.write_text_atomic(link, "x")
    assert link.is_symlink()


def test_dash_writes_json_to_standard_output_and_messages_to_stderr(sim, capsys):
    assert main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", "-"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["alpha_deg"] and d["run_id"]
    assert "Per-line estimates" in cap.err
    assert not (Path.cwd() / "-").exists()


def test_dash_is_refused_for_binary_outputs(sim, capsys):
    with pytest.raises(SystemExit) as e:
        main(["calibrate", str(sim / "s.csv"), TP, "--report", "-"])
    assert e.value.code == 2
    assert "standard output" in capsys.readouterr().err


def test_dash_writes_the_positions_as_csv(sim, capsys):
    assert main(["apply", str(sim / "s.csv"), TP, LA, "--calibration", str(sim / "r.json"), "--out", "-"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("time,line,easting,northing,height\n") and out.count("\n") == 1609


# ---- 4. write failures: one line, exit 2, nothing partial, nothing replaced ------------------------

@pytest.fixture
def tiny_fs(tmp_path):
    """A 64 kB tmpfs (disk full for real) when this machine lets us mount one."""
    d = tmp_path / "tiny"
    d.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("cannot mount a tmpfs here")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


def test_disk_full_on_a_real_file_system(sim, tiny_fs, capsys, no_figures):
    """The JSON (about 53 kB with the diagnostics) fits, the report (28 kB) does not: neither is written."""
    old = tiny_fs / "r.json"
    old.write_text('{"old": true}\n')
    assert main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", str(old), "--report", str(tiny_fs / "r.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert "No space left on device" in err and "r.html" in err and len(err.splitlines()) == 1
    assert old.read_text() == '{"old": true}\n'             # the run's other output was not written either
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["r.json"]


@pytest.mark.parametrize("fail_at", ["write", "sync", "rename"])
def test_disk_full_anywhere_in_the_write_leaves_the_targets(sim, tmp_path, capsys, monkeypatch, fail_at, no_figures):
    (tmp_path / "r.json").write_text("old json")
    (tmp_path / "r.html").write_text("old html")
    full = OSError(errno.ENOSPC, "No space left on device")
    if fail_at == "write":
        real_open = open

        def fake_open(p, *a, **k):
            if str(p).endswith(".part") and "r.html" in str(p):
                raise full
            return real_open(p, *a, **k)
        monkeypatch.setattr("builtins.open", fake_open)
    elif fail_at == "sync":
        real_sync = _io._sync
        monkeypatch.setattr(_io, "_sync", lambda p: (_ for _ in ()).throw(full) if "r.html" in p.name else real_sync(p))
    else:
        real_replace = os.replace
        monkeypatch.setattr(_io.os, "replace", lambda a, b: (_ for _ in ()).throw(full) if "r.html" in str(b)
                            else real_replace(a, b))
    rc = main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", str(tmp_path / "r.json"), "--report",
               str(tmp_path / "r.html")])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "No space left on device" in err and "r.html" in err and len(err.splitlines()) == 1
    assert (tmp_path / "r.html").read_text() == "old html"
    if fail_at != "rename":                 # a rename failing after the first one: the JSON is new and whole
        assert (tmp_path / "r.json").read_text() == "old json"
    assert not list(tmp_path.glob(".*.part"))


@pytest.fixture
def read_only_dir(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() != 0:
        os.chmod(d, 0o555)
        yield d
        os.chmod(d, 0o755)
        return
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("root ignores permissions and no read-only mount is possible here")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


def test_a_read_only_directory(sim, read_only_dir, capsys):
    assert main(["calibrate", str(sim / "s.csv"), TP, "--json", str(read_only_dir / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not writable" in err and str(read_only_dir) in err and len(err.splitlines()) == 1


def test_a_permission_error_while_writing_is_one_line(sim, tmp_path, capsys, monkeypatch):
    real = os.open

    def deny(p, *a, **k):
        if str(p).endswith(".part"):
            raise PermissionError(errno.EACCES, "Permission denied", str(p))
        return real(p, *a, **k)
    monkeypatch.setattr(_io.os, "open", deny)
    assert main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(f"cannot write {tmp_path / 'r.json'}: Permission denied") and len(err.splitlines()) == 1


def test_demo_out_naming_an_existing_file(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("keep")
    assert main(["demo", "--out", str(f), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "exists and is not a directory" in err and str(f) in err
    assert f.read_text() == "keep"


def test_read_errors_are_one_line_naming_the_path(sim, tmp_path, capsys, monkeypatch):
    assert main(["calibrate", str(tmp_path / "missing.csv"), TP]) == 2
    err = capsys.readouterr().err.strip()
    assert "missing.csv" in err and len(err.splitlines()) == 1 and "Traceback" not in err

    def denied(path, **kw):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))
    monkeypatch.setattr("usblcal.read.survey.read_survey", denied)   # read_survey_of imports it when it runs
    assert main(["calibrate", str(sim / "s.csv"), TP]) == 2
    assert capsys.readouterr().err.strip().endswith(f"{sim / 's.csv'}: Permission denied")


def test_a_failing_run_replaces_none_of_its_outputs(sim, tmp_path, capsys, monkeypatch):
    """--json is finished before the report fails: it is not written either."""
    import usblcal.report.html as html
    (tmp_path / "r.json").write_text("old")
    monkeypatch.setattr(html, "build_report", lambda *a, **k: (_ for _ in ()).throw(ValueError("report broke")))
    assert main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", str(tmp_path / "r.json"), "--report",
                 str(tmp_path / "r.html")]) == 2
    assert "report broke" in capsys.readouterr().err
    assert (tmp_path / "r.json").read_text() == "old" and not (tmp_path / "r.html").exists()
    assert not list(tmp_path.glob(".*.part"))


def test_ingest_writes_nothing_when_the_survey_is_refused(tmp_path, capsys):
    """A refusal writes nothing, the line table and plot included: the console lists the lines."""
    from ingest_sim import simulate_logs
    logs, truth = simulate_logs(tmp_path, half_length=150.0)
    t0 = float(truth["time"][0])
    windows = tmp_path / "w.csv"                     # a window of three fixes: a line too short to fit
    windows.write_text(f"line,start,end\nW1,{t0 - 0.5},{t0 + 2.5}\n")
    out = tmp_path / "o.csv"
    assert main(["ingest", "--usbl-lever-arm", "0,0,0",
                 *map(str, logs), "--layout", "navipac", "--epsg", "3826", "--out", str(out),
                 "--lines", str(windows)]) == 2
    assert "nothing written" in capsys.readouterr().err
    assert not out.exists()
    assert not (tmp_path / "o.lines.csv").exists() and not (tmp_path / "o.lines.png").exists()
    assert not list(tmp_path.glob(".*.part"))


def test_orphan_temporaries_of_dead_processes_are_swept(tmp_path):
    p = subprocess.Popen(["true"])
    p.wait()
    orphan = tmp_path / f".r.json.{p.pid}.0.part"
    old_style = tmp_path / f".r.json.{p.pid}.part"
    alive = tmp_path / f".r.json.{os.getppid()}.0.part"
    for f in (orphan, old_style, alive):
        f.write_text("partial")
    _io.write_json_atomic(tmp_path / "r.json", {"a": 0})
    assert not orphan.exists() and not old_style.exists() and alive.exists()
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 0}


def test_remove_temporaries_deletes_what_is_being_written(tmp_path):
    with pytest.raises(RuntimeError):
        with _io.atomic_path(tmp_path / "x.csv") as tmp:
            tmp.write_text("half")
            assert tmp in _io.live_temporaries()
            _io.remove_temporaries()
            assert not tmp.exists()
            raise RuntimeError("stop")
    assert not list(tmp_path.iterdir())


# ---- 3. run ids --------------------------------------------------------------------------------------

def test_one_run_id_on_the_json_and_the_report_which_names_its_result(sim, tmp_path, capsys, no_figures):
    j, h = tmp_path / "r.json", tmp_path / "r.html"
    assert main(["calibrate", str(sim / "s.csv"), TP, LA, "--json", str(j), "--report", str(h)]) == 0
    rid = json.loads(j.read_text())["run_id"]
    assert _io.run_id_of(j) == _io.run_id_of(h) == rid
    page = h.read_text()
    assert f'<meta name="usblcal-result-run-id" content="{rid}">' in page
    assert f"Run id of this report: <code>{rid}</code>" in page and "(written by the same run)" in page
    # a later report of that result: its own run id, the result's named
    out = tmp_path / "again.html"
    assert main(["report", str(j), "--out", str(out)]) == 0
    page = out.read_text()
    assert _io.run_id_of(out) != rid and f"it shows the result of run <code>{rid}</code>" in page


def test_every_file_of_the_demo_has_the_one_run_id(tmp_path, capsys, no_figures):
    d = tmp_path / "demo"
    assert main(["demo", "--out", str(d), "--no-figures"]) == 0
    ids = {p.name: _io.run_id_of(p) for p in d.iterdir() if not p.name.endswith(".run.json")}
    assert set(ids) == {"survey.csv", "truth.json", "result_roll_x.json", "result_roll_z.json", "result_roll_both.json",
                        "report.html"}
    assert len(set(ids.values())) == 1 and None not in ids.values()
    assert "(written by the same run)" in (d / "report.html").read_text()


def test_tables_carry_the_run_id_without_changing_the_table(tmp_path, capsys):
    import polars as pl
    assert main(["simulate", "--out", str(tmp_path / "s.csv"), "--seed", "1"]) == 0
    assert main(["simulate", "--out", str(tmp_path / "s.parquet"), "--seed", "1", "--truth", str(tmp_path / "t.json")]) == 0
    rid_csv, rid_pq = _io.run_id_of(tmp_path / "s.csv"), _io.run_id_of(tmp_path / "s.parquet")
    assert rid_csv and rid_pq and rid_csv != rid_pq
    assert rid_csv == _io.run_id_of(tmp_path / "s.truth.json")
    assert pl.read_csv(tmp_path / "s.csv").columns == pl.read_parquet(tmp_path / "s.parquet").columns
    assert (tmp_path / "s.csv").read_text().startswith("time,")
    # a table changed after its run no longer matches its stamp: it is not that run's
    with open(tmp_path / "s.csv", "a") as fh:
        fh.write("\n")
    assert _io.run_id_of(tmp_path / "s.csv") is None


def test_study_and_plan_and_verify_outputs_are_stamped(sim, tmp_path, capsys):
    assert main(["plan", "--json", str(tmp_path / "p.json")]) == 0
    assert _io.run_id_of(tmp_path / "p.json")
    assert main(["study", "--trials", "2", "--workers", "1", "--markdown", str(tmp_path / "t.md"),
                 "--json", str(tmp_path / "t.json")]) == 0
    js = json.loads((tmp_path / "t.json").read_text())
    rid = _io.run_id_of(tmp_path / "t.md")
    assert rid and all(v["run_id"] == rid for v in js.values())
    assert main(["verify", str(sim / "s.csv"), "--calibration", str(sim / "r.json"), "--json",
                 str(tmp_path / "v.json")]) in (0, 1)
    v = json.loads((tmp_path / "v.json").read_text())
    assert v["run_id"] and v["result_run_id"] == json.loads((sim / "r.json").read_text())["run_id"]


# ---- 5. numbers: every option of every command ------------------------------------------------------

def _numeric_actions():
    for cmd, sub in build_parser()._subparsers._group_actions[0].choices.items():
        for a in sub._actions:
            if getattr(a.type, "__name__", "") in ("number", "integer", "vector3") or a.type in (float, int):
                yield pytest.param(cmd, a, id=f"{cmd}{_opt(a)}")


def _required_argv(cmd: str) -> list[str]:
    return {"calibrate": ["calibrate", "s.csv", TP], "apply": ["apply", "s.csv", TP, "--angles", "0,0,0"],
            "verify": ["verify", "s.csv", "--calibration", "r.json"], "report": ["report", "r.json"],
            "ingest": ["ingest", "a.log", "--out", "o.csv"], "simulate": ["simulate", "--out", "o.csv"],
            "simulate-pings": ["simulate-pings", "--out", "o.csv", "--svp-out", "v.csv"], "boxin": ["boxin", "p.csv"],
            }.get(cmd, [cmd])


def _valid(r) -> str:
    """A value inside range r."""
    if not r.lo_open and math.isfinite(r.lo):
        return repr(r.lo)
    return repr((r.lo + r.hi) / 2) if math.isfinite(r.lo) and math.isfinite(r.hi) else "1.0"


def _value(a, v: str) -> list[str]:
    """``v`` in every place of the option's value (each component of a vector in turn)."""
    n = a.nargs if isinstance(a.nargs, int) else 1
    if getattr(a.type, "__name__", "") == "vector3":
        fill = [_valid(r) for r in a.type.range]
        return [",".join(v if k == i else fill[k] for k in range(3)) for i in range(3)]
    return [" ".join([v] * n)]


def _arg(action, v: str) -> list[str]:
    """--opt=V (so a negative V is not taken for an option), or --opt V1 V2 for nargs=2."""
    if isinstance(action.nargs, int) and action.nargs > 1:
        return [_opt(action), *v.split(" ")]
    return [f"{_opt(action)}={v}"]


# ingest's reader and geometry options belong to another change: they are held to finiteness
# by main's last guard here, their ranges are checked there.
OTHERS = {"ingest"}


@pytest.mark.parametrize("cmd,action", list(_numeric_actions()))
def test_every_numeric_option_refuses_nan_and_inf(cmd, action, capsys):
    for bad in ("nan", "inf", "-inf", "NaN"):
        for v in _value(action, bad):
            argv = _required_argv(cmd) + _arg(action, v)
            with pytest.raises(SystemExit) as e:
                main(argv)
            assert e.value.code == 2
            err = capsys.readouterr().err
            assert _opt(action) in err and any(w in err for w in ("finite", "invalid", "expected")), (argv, err)
            assert "Traceback" not in err


@pytest.mark.parametrize("cmd,action", [p for p in _numeric_actions() if p.values[0] not in OTHERS])
def test_every_numeric_option_has_a_plausible_range(cmd, action, capsys):
    assert action.type not in (float, int), f"{cmd} {_opt(action)}: a plain {action.type.__name__} type"
    rngs = action.type.range if isinstance(action.type.range, list) else [action.type.range]
    for i, rng in enumerate(rngs):
        assert math.isfinite(rng.lo) and math.isfinite(rng.hi), (cmd, _opt(action), rng)
        for bad in (rng.hi * 10 + 1, rng.lo - abs(rng.lo) - 1) + ((rng.lo,) if rng.lo_open else ()):
            text = str(int(bad)) if rng.integer else repr(float(bad))
            vals = [_valid(r) for r in rngs] if len(rngs) == 3 else None
            if vals:
                vals[i] = text
                v = [",".join(vals)]
            else:
                v = [" ".join([text] * (action.nargs if isinstance(action.nargs, int) else 1))]
            argv = _required_argv(cmd) + _arg(action, v[0])
            with pytest.raises(SystemExit) as e:
                main(argv)
            assert e.value.code == 2
            err = capsys.readouterr().err
            assert _opt(action) in err and "must be" in err, (argv, err)


def test_the_quoted_cases(sim, capsys, tmp_path):
    for argv in (["plan", "--fix-interval", "0"], ["calibrate", str(sim / "s.csv"), "--transponder=nan,nan,nan"],
                 ["apply", str(sim / "s.csv"), TP, "--angles", "nan,0,0", "--out", str(tmp_path / "p.csv")]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        assert "Traceback" not in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()
    assert main(["plan", "--pattern", "circle:nan"]) == 2
    assert "radius must be a finite number" in capsys.readouterr().err


def test_a_result_json_with_nan_angles_is_refused(sim, tmp_path, capsys):
    r = json.loads((sim / "r.json").read_text())
    r["alpha_deg"] = float("nan")
    (tmp_path / "nan.json").write_text(json.dumps(r))          # json writes NaN; usblcal never does
    assert main(["apply", str(sim / "s.csv"), TP, "--calibration", str(tmp_path / "nan.json"), "--out",
                 str(tmp_path / "p.csv")]) == 2
    assert "alpha_deg must be a finite number" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()


def test_an_option_of_the_other_method_is_refused(sim, capsys):
    assert main(["calibrate", str(sim / "s.csv"), TP, "--method", "lsq", "--roll-from", "z"]) == 2
    assert "--roll-from" in capsys.readouterr().err
    assert main(["calibrate", str(sim / "s.csv"), TP, "--sigma-range", "0.5"]) == 2
    assert "--sigma-range: only for --method lsq" in capsys.readouterr().err


# ---- 5. the Python API: every setting of every estimator and design tool ----------------------------

from usblcal.design.plan import cramer_rao, plan_scenario  # noqa: E402
from usblcal.design.study import StudyConfig, run_study  # noqa: E402
from usblcal.estimate.boxin import BoxIn  # noqa: E402
from usblcal.estimate.joint import JointCalibrator  # noqa: E402
from usblcal.estimate.line import LineMethodEstimator  # noqa: E402
from usblcal.estimate.lsq import LsqCalibrator  # noqa: E402
from usblcal.estimate.line import LineMethodEstimator  # noqa: E402
from usblcal.noise import NavigationNoise  # noqa: E402
from usblcal.verify import VerifyThresholds  # noqa: E402

NAN, INF = float("nan"), float("inf")
# (callable, {parameter: [bad values]}); every parameter of each must be listed
BAD = {
    "LineMethodEstimator": (LineMethodEstimator, {"roll_from": ["nonsense", 1], "tol_deg": [-5, 0, NAN, INF, 10],
                                                  "max_iter": [0, 2.5, NAN, "9"],
                                                  "ill_conditioned_ratio": [0, -1, NAN, INF],
                                      "min_aspect": [-1, NAN, INF], "refraction": ["svp.csv", 1540.0]}),
    "LsqCalibrator": (LsqCalibrator, {
        "estimate_transponder": ["loose"], "sigma_transponder_m": [-1, (1, NAN, 1), (1, 2), "a"],
        "solve_range_scale": ["yes"], "solve_lever_arm": ["no", 1], "sigma_lever_arm_m": [0, NAN, (1, 1, INF)],
        "solve_latency": ["true"],
        "sigma_range_m": [0, -0.2, NAN, INF, 1e6], "sigma_angle_deg": [0, NAN, 180], "loss": ["l2"],
        "loss_scale": [0, NAN, INF], "reject_sigma": [0, -4, NAN], "max_iter": [0, NAN, 1.5], "tol": [0, NAN, -1],
        "warn_sigma": [{"angle_deg": NAN}, {"nope": 1}, "x"], "warn_correlation": [NAN, 1.5, -0.1],
        "start_deg": [(NAN, 0, 0), (0, 0), (1e4, 0, 0)], "navigation_noise": ["loud", (0.1, 0, 0, 0, 0)],
        "chunk_size": [0, 2.5, NAN], "refraction": ["svp.csv", 1540.0], "solve_array_sound_speed": ["yes", 1, True],
        "ship_motion": ["yes", 1]}),
    "JointCalibrator": (JointCalibrator, {
        "sound_model": ["sonar"], "speed_mps": [NAN, 0, 15.0, 1e5], "solve_travel_time_bias": ["yes"],
        "bias_s": [NAN, 100], "solve_sound_speed_scale": [2], "sigma_travel_time_s": [0, NAN, -1],
        "lsq_settings": [{"sigma_range_m": NAN}, {"bogus": 1}]}),
    "BoxIn": (BoxIn, {
        "sound_model": ["sonar"], "speed_mps": [NAN, 10.0], "solve_travel_time_bias": ["no"],
        "solve_sound_speed_scale": [1], "solve_lever_arm": ["x"],
        "sigma_travel_time_s": [0, NAN], "loss": ["l2"], "loss_scale": [0, NAN], "reject_sigma": [0, -1, NAN],
        "max_iter": [0, NAN], "warn_correlation": [NAN, 2], "tol": [0, -1, NAN], "warn_sigma": [{"nope": 1}],
        "chunk_size": [0, 2.5], "initial_n": [{"T1": (NAN, 0, 0)}, [1, 2, 3]],
        "bias_s": [NAN, {"T1": INF}, 1e3], "ray_table": ["yes"], "extend_profile": ["yes", 1],
        "ship_motion": ["on", 1], "duplicates": ["last", 1], "duplicate_tolerance_s": [NAN, -1, 2.0]}),
    "NavigationNoise": (NavigationNoise, {
        "sigma_heading_deg": [-1, NAN], "sigma_pitch_deg": [-1, INF], "sigma_roll_deg": [NAN, 100],
        "sigma_gnss_h_m": [-1, NAN], "sigma_gnss_v_m": [INF, -0.1]}),
    "StudyConfig": (StudyConfig, {
        "name": [3], "depth_m": [0, NAN, -300, 1e6], "d_ratio": [NAN, -0.1], "n_lines": [0, 9, 2.5], "sigma_range_m": [0, NAN],
        "sigma_angle_deg": [0, INF], "outlier_fraction": [-0.1, 1.5, NAN], "range_error": [NAN, 3], "latency_s": [NAN, 1e4],
        "transponder_error_m": [-1, NAN], "lsq": [(("lsq", {"loss": "l2"}),), 5], "seed": [-1, 2.5],
        "model_nav_noise": ["yes"]}),
    "VerifyThresholds": (VerifyThresholds, {
        "spin_share_pct": [0, 150, NAN], "spin_radius_pct": [0, NAN], "surface_error_m": [-1, NAN],
        "spin_heading_mean_pct": [0, INF], "transit_agree_pct": [-1, NAN], "transit_min_extent_pct_depth": [-1, NAN],
        "transit_max_speed_kn": [0, NAN], "heading_gap_deg": [0, 400, NAN], "min_fixes_per_heading": [0, 2.5, NAN],
        "reciprocal_tol_deg": [0, 100, NAN], "station_max_extent_pct_depth": [0, NAN],
        "line_min_aspect": [-1, NAN], "reference": ["median"]}),
    "plan_scenario": (lambda **kw: plan_scenario(**{"patterns": "chen2013", **kw}), {
        "patterns": [["circle:nan"], ["line:0,0,-5"], [], [3], "lines:2.5", "spin:0", "box:inf"],
        "depth_m": [0, NAN, 1e6], "noise": ["loud"], "misalignment_deg": [(NAN, 0, 0), (1, 2)], "lever_arm_b": [(0, 0, INF), (1e6, 0, 0)],
        "fix_interval_s": [0, -1, NAN, 1e-9]}),
}
SIGNATURE_OF = {"plan_scenario": plan_scenario}


def _bad_cases():
    for name, (fn, table) in BAD.items():
        for param, values in table.items():
            for v in values:
                yield pytest.param(name, param, v, id=f"{name}-{param}-{v!r}")


def test_the_table_lists_every_setting():
    for name, (fn, table) in BAD.items():
        target = SIGNATURE_OF.get(name, fn)
        params = {p for p in inspect.signature(target).parameters if p != "self"}
        assert params == set(table), (name, params ^ set(table))


@pytest.mark.parametrize("name,param,value", list(_bad_cases()))
def test_every_setting_refuses_bad_values_naming_it(name, param, value):
    fn, _ = BAD[name]
    kw = dict(value) if param == "lsq_settings" else {param: value}
    if name == "LsqCalibrator" and param == "sigma_transponder_m":
        kw["estimate_transponder"] = "prior"
    with pytest.raises((ValueError, TypeError)) as e:
        fn(**kw)
    label = next(iter(value)) if param == "lsq_settings" else ("pattern" if param == "patterns" else param)
    assert label in str(e.value) or (param == "patterns" and "pattern" in str(e.value)), str(e.value)


def test_the_defaults_are_valid():
    for name, (fn, _) in BAD.items():
        if name != "plan_scenario":
            fn()
    plan_scenario("chen2013")


def test_calibrate_validates_its_options(sim):
    from usblcal import calibrate, read_survey
    s = read_survey(sim / "s.csv")
    T = (163780.57, 2489603.35, -297.09)
    with pytest.raises(ValueError, match="roll_from"):
        calibrate(s, T, method="lsq", roll_from="nonsense", tol_deg=-5)
    with pytest.raises(ValueError, match="roll_from must be one of"):
        calibrate(s, T, roll_from="nonsense")
    with pytest.raises(ValueError, match="tol_deg"):
        calibrate(s, T, tol_deg=-5)
    with pytest.raises(ValueError, match="method"):
        calibrate(s, T, method="magic")
    with pytest.raises(ValueError, match=r"transponder_n\[0\] must be a finite number"):
        calibrate(s, (NAN, 0.0, -300.0))
    with pytest.raises(ValueError, match="lever_arm_b"):
        calibrate(s, T, (0.0, 1e7, 0.0), method="lsq")
    with pytest.raises(ValueError, match="misalignment_deg"):
        __import__("usblcal").Calibration((NAN, 0, 0), T)


def test_study_and_bound_runners_validate(sim):
    cfg = StudyConfig()
    for kw, name in (({"n_trials": 1}, "n_trials"), ({"n_trials": 2.5}, "n_trials"), ({"n_trials": 3, "workers": 0}, "workers")):
        with pytest.raises(ValueError, match=name):
            run_study(cfg, **kw)
    with pytest.raises(ValueError, match="seed"):
        cramer_rao(plan_scenario("chen2013"), seed=-1)


# ---- 6. what the CLI echoes is terminal-safe ------------------------------------------------------

def test_printable_escapes_controls_and_keeps_text():
    assert printable("L1 ± 0.5 m\tok\n") == "L1 ± 0.5 m\tok\n"
    assert printable("\x1b[31mred\x1b[0m\r") == "\\x1b[31mred\\x1b[0m\\r"
    assert printable("a\u202eb\u200bc\x7f\x9b") == "a\\u202eb\\u200bc\\x7f\\x9b"
    assert printable("two\nlines", newlines=False) == "two\\nlines"


def test_labels_with_escape_codes_are_printed_escaped(sim, tmp_path, capsys):
    import polars as pl
    df = pl.read_csv(sim / "s.csv")
    df = df.with_columns(pl.when(pl.col("line") == "L1").then(pl.lit("\x1b[2J\x1b[31mL1")).otherwise(pl.col("line"))
                         .alias("line"))
    bad = tmp_path / "ansi\x1bM.csv"          # (no '[': the survey reader would take it for a glob)
    df.write_csv(bad)
    assert main(["calibrate", str(bad), TP, LA, "--history"]) == 0
    cap = capsys.readouterr()
    assert "\x1b" not in cap.out + cap.err
    assert "\\x1b[2J\\x1b[31mL1" in cap.out and "ansi\\x1bM.csv" in cap.out
    assert main(["calibrate", str(tmp_path / "no\x1b]0;pwned\x07.csv"), TP]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\x07" not in err and "\\x1b]0;pwned\\x07" in err


def test_argparse_errors_are_escaped_too(capsys):
    with pytest.raises(SystemExit):
        main(["calibrate", "s.csv", TP, "extra\x1b[31m"])
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\\x1b[31m" in err


# ---- tables with comment lines: refused unless the user names a comment prefix ----------------

@pytest.mark.slow
def test_comment_prefix_is_opt_in_for_every_table_command(sim, tmp_path, capsys):
    """A '#' line is data unless --comment-prefix says otherwise (calibrate, apply, verify, report)."""
    text = (sim / "s.csv").read_text()
    commented = tmp_path / "c.csv"
    commented.write_text("# logged by the survey computer\n" + text)
    runs = {
        "calibrate": ["calibrate", str(commented), TP, LA],
        "apply": ["apply", str(commented), TP, LA, "--angles", "1,5,2"],
        "verify": ["verify", str(commented), "--calibration", str(sim / "r.json")],
        "report": ["report", str(sim / "r.json"), "--survey", str(commented), "--out", str(tmp_path / "r.html")],
    }
    for name, argv in runs.items():
        assert main(argv) == 2, name
        assert "comment" in capsys.readouterr().err, name
        assert main(argv + ["--comment-prefix", "#"]) in (0, 1), name     # verify: 1 = a check failed
        capsys.readouterr()


def test_comment_prefix_reaches_the_profile_and_ping_readers(tmp_path, capsys):
    pings, svp = tmp_path / "p.csv", tmp_path / "svp.csv"
    assert main(["simulate-pings", "--out", str(pings), "--svp-out", str(svp), "--seed", "3"]) == 0
    for f in (pings, svp):
        f.write_text("# logged 2026-12-01\n" + f.read_text())
    capsys.readouterr()
    argv = ["boxin", str(pings), "--svp", str(svp)]
    assert main(argv) == 2
    assert "comment" in capsys.readouterr().err
    assert main(argv + ["--comment-prefix", "#"]) == 0


def test_a_signal_taken_by_another_thread_does_not_cut_the_renames(tmp_path, monkeypatch):
    """A process-directed signal can land in a reader thread, whose C handler makes the main
    thread run the Python handler whatever its mask: the handler then waits for the renames
    (every output new) and the signal is raised again afterwards."""
    import signal as _signal

    from usblcal.cli import _signals
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for f in (a, b):
        f.write_text('{"old": true}\n')
    raised, real_replace, calls = [], os.replace, []

    def replace_then_signal(src, dst):
        calls.append(dst)
        real_replace(src, dst)
        if len(calls) == 1:
            _signals._handler(_signal.SIGTERM, None)      # as if delivered between the two renames
    monkeypatch.setattr(_io.os, "replace", replace_then_signal)
    monkeypatch.setattr(_io.os, "kill", lambda pid, sig: raised.append(sig))
    with _io.run_scope() as rid:
        _io.write_json_atomic(a, {"new": 1})
        _io.write_json_atomic(b, {"new": 2})
    assert json.loads(a.read_text())["new"] == 1 and json.loads(b.read_text())["new"] == 2
    assert _io.run_id_of(a) == _io.run_id_of(b) == rid
    assert raised == [_signal.SIGTERM] and len(calls) == 2
