"""Benchmark: this tree against another revision of usblcal, side by side in one run.

Run on demand:

    git worktree add --detach /tmp/before REV && (cd /tmp/before && python3 -m venv .venv && \\
        .venv/bin/pip install -q -e .)
    python benchmarks/bench_before_after.py --before /tmp/before [--rounds 3]

Four workloads, each the same code run against both trees (their own interpreter and their
own src/, so the compiled reader of each is the one it built), alternated round by round
so that the machine's drift falls on both alike; the best and the median of the rounds and
the after/before ratio are printed, of the wall time and of the process's CPU time (the
steadier of the two when other work shares the machine):

- seed: the line-method estimator on 200,000 fixes (20 wandering, crabbing lines), one fit;
- reader: `read_logs` on a 400,000-line NMEA log (GGA, HDT, PASHR, PSIMSSB), the default engine;
- boxin: `BoxIn.fit` of 1,000 ray-traced pings through the strong layered profile;
- study: 40 Monte Carlo trials of the Chen (2013) trial (`run_study`, one worker, no bound).

Only the public API both revisions share is used.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

#: per workload (set-up, the timed statement); both run in a fresh interpreter of each tree
SNIPPETS = {
    "line": ("""
        import numpy as np
        from usblcal.simulate import LinePlan, Scenario, simulate_survey
        try:
            from usblcal.estimate.line import LineMethodEstimator
        except ImportError:                 # a tree from before the rename (usblcal 0.1.0)
            from usblcal.estimate.seed import SeedEstimator as LineMethodEstimator
        rng = np.random.default_rng(0)
        plans = [LinePlan(f"L{i:02d}", float(rng.uniform(0, 360)), float(rng.uniform(-50, 50)), half_length_m=1500.0,
                          speed_mps=1.5, wander_m=5.0, crab_deg=2.0) for i in range(20)]
        sc = Scenario(lines=plans, fix_interval_s=0.2, line_gap_s=60.0)
        s = simulate_survey(sc, rng).survey
        LineMethodEstimator().fit(s, sc.transponder_n, sc.lever_arm_b)
    """, "LineMethodEstimator().fit(s, sc.transponder_n, sc.lever_arm_b)"),
    "reader": ("""
        from usblcal.read.telegrams import read_logs
        read_logs([LOG])
    """, "read_logs([LOG])"),
    "boxin": ("""
        import numpy as np
        from usblcal.estimate.boxin import BoxIn
        from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
        prof = layered_profile("strong")
        sc = PingScenario([PingTransponder("T", (0.0, 0.0, -1500.0), 0.01)], radii_m=(0.0, 750.0, 1500.0, 2500.0),
                          pings_per_circle=250, sigma_travel_time_s=2e-5)
        sim = simulate_pings(sc, prof, np.random.default_rng(0))
        import inspect   # the settings' names of either tree (solve_* since issue 22)
        new = "solve_travel_time_bias" in inspect.signature(BoxIn).parameters
        kw = (dict(solve_travel_time_bias=True, solve_sound_speed_scale=True) if new else
              dict(fit_bias=True, fit_scale=True))
    """, "BoxIn(**kw, sigma_travel_time_s=2e-5).fit(sim.pings, prof, sc.lever_arm_b)"),
    "study": ("""
        from usblcal.design.study import StudyConfig, run_study
    """, "run_study(StudyConfig(), 40, workers=1, crb=False)"),
}

#: the timed statement's wall time and the process's CPU time over it (the CPU time is the
#: steadier figure on a machine shared with other work)
_TIMER = """
import time
t, c = time.perf_counter(), time.process_time()
{stmt}
print(time.perf_counter() - t, time.process_time() - c)
"""


def _log(path: Path, n_lines: int) -> None:
    """A plain NMEA log of GGA, HDT, PASHR and PSIMSSB lines, 1 s apart, with checksums."""
    def ck(s: str) -> str:
        c = 0
        for ch in s:
            c ^= ord(ch)
        return f"${s}*{c:02X}"
    out = []
    for i in range(n_lines // 4):
        h, m, s = (i // 3600) % 24, (i // 60) % 60, i % 60
        t = f"{h:02d}{m:02d}{s:02d}.00"
        out += [ck(f"GPGGA,{t},2230.1234,N,12000.5678,E,4,12,0.8,3.0,M,20.1,M,,"), ck(f"HEHDT,{(i * 0.1) % 360:.2f},T"),
                ck(f"PASHR,{t},{(i * 0.1) % 360:.2f},T,1.20,-0.50,0.10,0.01,0.01,0.02,1,1"),
                ck(f"PSIMSSB,{t},B01,A,,C,H,M,{(i % 50) - 25:.3f},{(i % 40) - 20:.3f},297.000,0.500,N,,")]
    path.write_text("\n".join(out) + "\n")


def run(python: str, src: Path, snippet: tuple[str, str], log: Path) -> tuple[float, float]:
    """(wall s, CPU s) of one timed statement in a fresh interpreter of one tree."""
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    setup, stmt = snippet
    code = textwrap.dedent(setup) + _TIMER.format(stmt=stmt)
    out = subprocess.run([python, "-c", code.replace("LOG", repr(str(log)))], env=env, capture_output=True,
                         text=True, check=True)
    wall, cpu = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="a checkout of the other revision, with its own .venv")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--only", nargs="*", choices=list(SNIPPETS), help="run these workloads only")
    a = ap.parse_args()
    before = Path(a.before).resolve()
    trees = {"before": (str(before / ".venv" / "bin" / "python"), before / "src"),
             "after": (sys.executable, HERE / "src")}
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "bench.log"
        _log(log, 400_000)
        print(f"{'workload':<8} {'clock':<5} {'before best':>12} {'after best':>11} {'ratio':>6}   {'before med':>10} "
              f"{'after med':>10} {'ratio':>6}")
        for name in a.only or SNIPPETS:
            times: dict[str, list[tuple[float, float]]] = {"before": [], "after": []}
            for k in range(a.rounds):
                order = ("before", "after") if k % 2 == 0 else ("after", "before")
                for tree in order:
                    times[tree].append(run(*trees[tree], SNIPPETS[name], log))
            for j, clock in enumerate(("wall", "cpu")):
                b, f = [t[j] for t in times["before"]], [t[j] for t in times["after"]]
                print(f"{name:<8} {clock:<5} {min(b):>11.3f}s {min(f):>10.3f}s {min(f) / min(b):>6.2f}   "
                      f"{statistics.median(b):>9.3f}s {statistics.median(f):>9.3f}s "
                      f"{statistics.median(f) / statistics.median(b):>6.2f}", flush=True)


if __name__ == "__main__":
    main()
