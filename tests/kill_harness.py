"""Kill harness for tests/test_kill.py: run usblcal commands and kill them at random points.

Run as ``python kill_harness.py SPEC.json``; prints one JSON object (the observations).
The harness imports usblcal once and forks a child per trial that runs
``usblcal.cli.main(argv)`` exactly as the console script does (signal handlers, run scope,
writers); the parent sleeps a seeded random time, sends SIGTERM or SIGKILL, reaps the
child and records, for every target file, its SHA-256, whether it is whole and its run id,
plus any temporary ``.part`` file left in the folder. Forking saves the 2-3 s of imports
per trial that a fresh interpreter costs, and the two commands' trials run side by side
(each in its own folder), so 50 trials fit in well under a minute.

To keep a trial short, the report's figures are replaced by one small figure in the
children (the figures' content plays no part in how the report is written).

The parent never touches polars before forking (its thread pool starts lazily in each
child), and checks wholeness without it: JSON parses, HTML ends with ``</html>``, PNG ends
with its IEND chunk, a CSV table has the bytes of the uninterrupted reference run (the
commands are deterministic apart from the run id, which tables keep in side files).
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import sys
import time
from pathlib import Path


def _few_figures(result, survey, *_):
    from matplotlib.figure import Figure
    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot()
    ax.plot(survey.p_n[:, 0], survey.p_n[:, 1], ".", ms=1)
    return [("kill-test", "survey track (kill test: one figure instead of the report's set)", fig)]


def _sha(p: Path) -> str | None:
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except FileNotFoundError:
        return None


def _whole(p: Path, ref_sha: str | None) -> bool:
    data = p.read_bytes()
    kind = p.suffix.lower()
    if p.name.endswith(".run.json") or kind == ".json":
        try:
            json.loads(data)
            return True
        except ValueError:
            return False
    if kind == ".html":
        return data.endswith(b"</html>\n") and b'name="usblcal-run-id"' in data[:4096]
    if kind == ".png":
        return data.endswith(b"IEND\xaeB`\x82")
    return ref_sha is not None and hashlib.sha256(data).hexdigest() == ref_sha


def _snapshot(targets: list[Path], refs: dict) -> dict:
    from usblcal._io import run_id_of
    out = {}
    for t in targets:
        sha = _sha(t)
        if sha is None:
            out[t.name] = {"sha": None, "whole": False, "run_id": None}
            continue
        whole = _whole(t, refs.get(t.name))
        try:
            rid = run_id_of(t) if whole else None
        except ValueError:
            rid = None
        out[t.name] = {"sha": sha, "whole": whole, "run_id": rid}
    return out


def _temporaries(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if n.endswith(".part"))


def _child(argv: list[str], cwd: str) -> None:
    try:
        os.chdir(cwd)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        from usblcal.cli import main
        rc = main(argv)
    except BaseException:
        rc = 99
    os._exit(rc)


def _status(pid: int, status: int, dt: float) -> dict:
    if os.WIFSIGNALED(status):
        return {"pid": pid, "signal": os.WTERMSIG(status), "exit": None, "seconds": dt}
    return {"pid": pid, "signal": None, "exit": os.WEXITSTATUS(status), "seconds": dt}


def _run_together(jobs) -> list[dict]:
    """Run (argv, cwd, delay, sig) jobs at once (one per command: they use their own
    folders), each child killed with ``sig`` after ``delay`` s (None: left to finish)."""
    t0 = time.perf_counter()
    pids = []
    for argv, cwd, _, _ in jobs:
        pid = os.fork()
        if pid == 0:
            _child(argv, cwd)
        pids.append(pid)
    for k in sorted((k for k in range(len(jobs)) if jobs[k][2] is not None), key=lambda k: jobs[k][2]):
        time.sleep(max(0.0, jobs[k][2] - (time.perf_counter() - t0)))
        try:
            os.kill(pids[k], jobs[k][3])
        except ProcessLookupError:
            pass
    out = []
    for pid in pids:
        _, status = os.waitpid(pid, 0)
        out.append(_status(pid, status, time.perf_counter() - t0))
    return out


def main(spec_path: str) -> None:
    t_start = time.perf_counter()
    spec = json.loads(Path(spec_path).read_text())
    import usblcal.cli  # noqa: F401  (imports every command once, before forking)
    import usblcal.report.html as html
    html.report_figures = _few_figures
    rng = random.Random(spec["seed"])
    cmds = spec["commands"]
    names = list(cmds)
    targets = {n: [Path(c["cwd"]) / t for t in c["targets"]] for n, c in cmds.items()}
    report = {"commands": {}, "trials": []}
    ref = _run_together([(cmds[n]["argv"], cmds[n]["cwd"], None, None) for n in names])
    refs = {n: {t.name: _sha(t) for t in targets[n] if t.suffix.lower() == ".csv"} for n in names}
    for n, r in zip(names, ref):
        # a run takes about this long (the two side by side): the kills are drawn over 1.1 times it
        report["commands"][n] = {"reference": r, "after": _snapshot(targets[n], refs[n])}
    for i in range(0, spec["trials"], len(names)):
        batch = names[:spec["trials"] - i]
        draws = []
        for n in batch:
            sig = signal.SIGTERM if rng.random() < 0.5 else signal.SIGKILL
            dur = report["commands"][n]["reference"]["seconds"]
            # half the kills anywhere in the run, half in its last third, where it writes
            draws.append((sig, rng.uniform(0.0, 1.1 * dur) if rng.random() < 0.5 else rng.uniform(0.65 * dur, 1.05 * dur)))
        before = {n: _snapshot(targets[n], refs[n]) for n in batch}
        res = _run_together([(cmds[n]["argv"], cmds[n]["cwd"], d, s) for n, (s, d) in zip(batch, draws)])
        for k, (n, (sig, d), r) in enumerate(zip(batch, draws, res)):
            report["trials"].append({"i": i + k, "command": n, "sent": int(sig), "delay": d, **r, "before": before[n],
                                     "after": _snapshot(targets[n], refs[n]),
                                     "temporaries": _temporaries(Path(cmds[n]["cwd"]))})
    final = _run_together([(cmds[n]["argv"], cmds[n]["cwd"], None, None) for n in names])
    for n, r in zip(names, final):      # a last whole run sweeps what SIGKILL left
        report["commands"][n]["final"] = {**r, "after": _snapshot(targets[n], refs[n]),
                                          "temporaries": _temporaries(Path(cmds[n]["cwd"]))}
    report["seconds"] = time.perf_counter() - t_start
    print(json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1])


def session_processes(sid: int) -> list[tuple[int, str]]:
    """(pid, command line) of every live process of session ``sid`` (read from /proc;
    zombies, which are only waiting to be reaped, are left out)."""
    out = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        pid = int(name)
        try:
            if os.getsid(pid) != sid:
                continue
            with open(f"/proc/{pid}/stat") as fh:
                state = fh.read().rsplit(")", 1)[1].split()[0]
            if state == "Z":
                continue
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                out.append((pid, fh.read().replace(b"\0", b" ").decode(errors="replace").strip()))
        except (OSError, IndexError):
            continue
    return out
