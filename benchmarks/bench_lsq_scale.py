"""Benchmark: the joint least squares (LsqCalibrator.fit, defaults as `calibrate --method lsq`)
on 1 M and 10 M simulated fixes: wall time, CPU time and peak memory, each fit in its own process.

Run on demand:
    python benchmarks/bench_lsq_scale.py [--fixes 1000000 10000000] [--old-tree DIR] [--old-max 1000000]

Each survey (lines of 10,000 fixes at 5 Hz, 1.5 km long, 1 % outliers, the transponder of Chen's (2013) trial depth) is
simulated in a child process and saved to a temporary .npz; the fit then runs in a fresh
process that loads it, so that the simulation's memory is not counted. That process reports:
the resident memory with the survey loaded, the peak resident memory of the fit itself (the
kernel's high-water mark reset after loading, /proc/self/clear_refs), the process's peak
(getrusage ru_maxrss), wall and CPU seconds, and the estimates and 1-sigmas.

``--old-tree DIR``: a source tree of another version (e.g. `git archive <commit> src | tar -x
-C DIR`), fitted side by side on the same surveys up to ``--old-max`` fixes (the former fit
takes about 13 minutes and 17 GB at 10 M fixes: leave it out there). The largest differences
between the two (angles in degrees, sigmas) are printed.

Goal (issue 14): 10 M fixes within 60 s and 2 GB on the project's 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PER_LINE = 10_000


def _rss_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def child_simulate(n: int, path: str, ship_motion: bool = False) -> None:
    import numpy as np

    from usblcal.simulate import LinePlan, Noise, Scenario, simulate_survey
    rng = np.random.default_rng(14)
    dt, v = 0.2, 1.5
    lines = max(1, round(n / PER_LINE))
    per = n // lines
    half = (per - 1) * dt * v / 2
    plans = [LinePlan(f"L{i + 1:04d}", float(rng.uniform(0, 360)), float(rng.uniform(-50, 50)), half_length_m=half,
                      speed_mps=v, wander_m=5.0, crab_deg=2.0) for i in range(lines)]
    sc = Scenario(lines=plans, fix_interval_s=dt, line_gap_s=60.0, noise=Noise(outlier_fraction=0.01),
                  ship_motion=ship_motion)
    s = simulate_survey(sc, rng).survey
    np.savez(path, time=s.time, line=s.line.astype(str), p_n=s.p_n, heading=s.heading, pitch=s.pitch, roll=s.roll,
             r_t=s.r_t, transponder_n=np.array(sc.transponder_n), lever_arm_b=np.array(sc.lever_arm_b))


def child_fit(path: str) -> None:
    import resource

    import numpy as np

    from usblcal.estimate.lsq import LsqCalibrator
    from usblcal.read.survey import Survey
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    survey = Survey(time=d["time"], line=d["line"], p_n=d["p_n"], heading=d["heading"], pitch=d["pitch"],
                    roll=d["roll"], r_t=d["r_t"], source=path)
    del d["time"], d["line"], d["p_n"], d["heading"], d["pitch"], d["roll"], d["r_t"]
    loaded = _rss_kb("VmRSS")
    try:
        with open("/proc/self/clear_refs", "w") as f:      # reset the high-water mark
            f.write("5")
        reset = True
    except OSError:
        reset = False
    t0, c0 = time.perf_counter(), time.process_time()
    est = LsqCalibrator(ship_motion=False).fit(survey, d["transponder_n"], d["lever_arm_b"])   # one-pose fixes
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    r = est.result_
    print(json.dumps({"n": len(survey), "wall_s": wall, "cpu_s": cpu, "loaded_mb": loaded / 1024,
                      "fit_peak_mb": _rss_kb("VmHWM") / 1024 if reset else None,
                      "process_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "parameters": r.parameters, "sigma": r.sigma, "iterations": r.iterations,
                      "rejected": r.rejected["total"], "converged": r.converged}))


def _run(args: list[str], src: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, __file__, *args], env=env, check=True, capture_output=True, text=True)
    return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fixes", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--old-tree", type=Path, default=None, help="a source tree of the version to compare with")
    ap.add_argument("--old-max", type=int, default=1_000_000, help="largest survey the old version is fitted to")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'version':8s} {'fixes':>11s} {'wall s':>8s} {'cpu s':>7s} {'loaded MB':>10s} {'fit peak MB':>12s} "
          f"{'process peak MB':>16s} {'iter':>5s} {'rejected':>9s}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in a.fixes:
            path = str(Path(tmp) / f"survey_{n}.npz")
            _run(["--child-simulate", str(n), path], SRC)
            runs = [("new", SRC)]
            if a.old_tree is not None and n <= a.old_max:
                runs.insert(0, ("old", a.old_tree / "src" if (a.old_tree / "src").is_dir() else a.old_tree))
            res = {}
            for name, src in runs:
                r = json.loads(_run(["--child-fit", path], src))
                res[name] = r
                fp = "-" if r["fit_peak_mb"] is None else f"{r['fit_peak_mb']:.0f}"
                print(f"{name:8s} {r['n']:>11,d} {r['wall_s']:8.1f} {r['cpu_s']:7.1f} {r['loaded_mb']:10.0f} "
                      f"{fp:>12s} {r['process_peak_mb']:16.0f} {r['iterations']:5d} {r['rejected']:9d}", flush=True)
            if len(res) == 2:
                o, w = res["old"], res["new"]
                dang = max(abs(o["parameters"][k] - w["parameters"][k]) for k in ("alpha_deg", "beta_deg", "gamma_deg"))
                dsig = max(abs(o["sigma"][k] - w["sigma"][k]) for k in o["sigma"])
                print(f"         old - new: angles {dang:.2g} deg, sigmas {dsig:.2g} (output units); "
                      f"angle 1-sigma {w['sigma']['alpha_deg']:.2g} deg")
            os.remove(path)
    print("goal: 10 M fixes within 60 s and 2 GB")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child-simulate":
        child_simulate(int(sys.argv[2]), sys.argv[3])
    elif len(sys.argv) > 1 and sys.argv[1] == "--child-fit":
        child_fit(sys.argv[2])
    else:
        main()
