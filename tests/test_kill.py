"""Kill test: SIGTERM and SIGKILL at seeded random points of ``usblcal calibrate --json
--report`` and ``usblcal ingest``, 50 trials (tests/kill_harness.py runs them).

After every trial each target is whole and either the old file or the new one; the
targets of one run all carry one run id, so a set mixed from two runs shows as two ids;
after SIGTERM no temporary is left and the set is never mixed (the renames of a run are
done with the signals held); what SIGKILL leaves is swept by the next run. Two more
trials kill the real console entry point (``python -m usblcal``) with SIGTERM and SIGINT.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ingest_sim import LEVER, T_N, simulate_logs
from usblcal.cli import main

HERE = Path(__file__).parent
TRIALS = 50
pytestmark = pytest.mark.slow       # the module's runs take minutes (CONTRIBUTING.md, Tests)
SEED = 20240909


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("kill")
    cal, ing = d / "cal", d / "ing"
    cal.mkdir()
    ing.mkdir()
    assert main(["simulate", "--out", str(cal / "s.csv"), "--seed", "3"]) == 0
    logs, _ = simulate_logs(ing)
    tp, la = ",".join(map(str, T_N)), ",".join(map(str, LEVER))
    return {
        "calibrate": {"cwd": str(cal), "argv": ["calibrate", "s.csv", f"--transponder={tp}", f"--lever-arm={la}",
                                                "--json", "r.json", "--report", "r.html"],
                      "targets": ["r.json", "r.html"]},
        "ingest": {"cwd": str(ing), "argv": ["ingest", *[p.name for p in logs], "--layout", "navipac", "--epsg", "3826",
                                             "--usbl-lever-arm", "0,0,0",
                                             "--out", "o.csv"],
                   "targets": ["o.csv", "o.csv.run.json", "o.lines.csv", "o.lines.csv.run.json", "o.lines.png"]},
    }


@pytest.fixture(scope="module")
def observed(work, tmp_path_factory):
    spec = tmp_path_factory.mktemp("spec") / "spec.json"
    spec.write_text(json.dumps({"seed": SEED, "trials": TRIALS, "commands": work}))
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "POLARS_MAX_THREADS": "2",
           "PYTHONPATH": os.pathsep.join([str(HERE.parent / "src"), str(HERE), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, str(HERE / "kill_harness.py"), str(spec)], capture_output=True, text=True,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def _ids(snapshot: dict) -> set:
    return {v["run_id"] for v in snapshot.values()}


def test_the_reference_runs_write_one_stamped_set(observed):
    for name, c in observed["commands"].items():
        assert c["reference"]["exit"] == 0, name
        assert all(v["whole"] and v["run_id"] for v in c["after"].values()), (name, c["after"])
        assert len(_ids(c["after"])) == 1, (name, c["after"])


def test_every_target_is_whole_and_old_or_new(observed):
    assert len(observed["trials"]) == TRIALS
    for t in observed["trials"]:
        assert t["signal"] in (None, t["sent"]), t
        assert t["signal"] is not None or t["exit"] == 0, t
        new_ids = set()
        for name, a in t["after"].items():
            b = t["before"][name]
            assert a["whole"], (t["i"], t["command"], name, "not whole")
            assert a["run_id"] is not None, (t["i"], name, "no run id")
            if a["run_id"] != b["run_id"]:
                new_ids.add(a["run_id"])
        assert len(new_ids) <= 1, (t["i"], "targets from more than one new run", new_ids)


def test_sigterm_leaves_no_temporary_and_never_a_mixed_set(observed):
    term = [t for t in observed["trials"] if t["sent"] == signal.SIGTERM]
    assert len(term) >= 15
    for t in term:       # (an orphan of an earlier SIGKILL stays until a run writes that target again)
        own = [n for n in t["temporaries"] if f".{t['pid']}." in n]
        assert own == [], (t["i"], t["command"], own)
        assert len(_ids(t["after"])) == 1, (t["i"], t["command"], "mixed set after SIGTERM", t["after"])
    assert any(t["signal"] == signal.SIGTERM for t in term), "no SIGTERM landed before the run ended"


def test_sigkill_mixes_are_detectable_and_swept(observed):
    kill = [t for t in observed["trials"] if t["sent"] == signal.SIGKILL]
    assert len(kill) >= 15
    # some kills landed while the run held finished temporaries (its write phase)
    assert any(f".{t['pid']}." in n for t in kill for n in t["temporaries"]), \
        "no SIGKILL landed in a write phase: make the inputs larger"
    for t in kill:
        ids = _ids(t["after"])
        if len(ids) > 1:        # a mixed set names both runs: visible, never silent
            assert all(i is not None for i in ids)
    for name, c in observed["commands"].items():
        assert c["final"]["exit"] == 0
        assert c["final"]["temporaries"] == [], (name, "orphans not swept by the next run", c["final"]["temporaries"])
        assert len(_ids(c["final"]["after"])) == 1


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_the_console_entry_point_cleans_up_on_a_signal(work, observed, sig):
    """A real ``python -m usblcal ingest`` process: the signal arrives once it is running;
    it ends as killed by that signal (128 + n in a shell) with no temporary left."""
    cmd = work["ingest"]
    cwd = Path(cmd["cwd"])
    before = {n: (cwd / n).read_bytes() for n in cmd["targets"]}     # (the tables' bytes are the same every run)
    env = {**os.environ, "PYTHONUNBUFFERED": "1",
           "PYTHONPATH": os.pathsep.join([str(HERE.parent / "src"), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.Popen([sys.executable, "-m", "usblcal", *cmd["argv"]], cwd=cwd, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    p.stdout.readline()                 # its first line: it is reading the logs
    time.sleep(0.05)
    p.send_signal(sig)
    p.stdout.read()
    p.stdout.close()                    # (an open pipe left to the garbage collector is a ResourceWarning)
    rc = p.wait(timeout=60)
    assert rc in (-sig, 0), rc
    assert not [n for n in os.listdir(cwd) if n.endswith(".part")]
    from usblcal._io import run_id_of
    ids = {run_id_of(cwd / n) for n in cmd["targets"]}
    assert len(ids) == 1 and None not in ids, ids          # all old, or all new (signals held while renaming)
    changed = {n for n in cmd["targets"] if (cwd / n).read_bytes() != before[n]}
    assert changed in (set(), {"o.csv.run.json", "o.lines.csv.run.json", "o.lines.png"}), changed
