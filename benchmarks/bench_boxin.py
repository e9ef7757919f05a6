"""Box-in speed: eigenrays by the profile's ray table against every eigenray traced exactly,
in one run, on a SAGA-sized campaign.

Run: python benchmarks/bench_boxin.py [--before DIR] [--rounds N]

The campaign: 3,600 pings (four transponders 1,650-1,695 m deep in a 1,400 m square, each
boxed in by a spin and circles of 800 and 1,600 m, 300 pings each), 20 us timing noise,
turn-around delays free, through a 10 m cast of the strong layered profile to 3,000 m (301
samples). Printed, each the best and the median of N rounds, the two ways alternated:

1. ``BoxIn.fit`` in one process (the table built inside the fit), exact and by table, with
   the one-way rays traced and their rate, and the largest difference of the two solutions;
2. the whole process of ``usblcal boxin PINGS.csv --svp SVP.csv --solve-turnaround``, with and
   without ``--exact-rays`` (and, with ``--before DIR``, of another tree's ``usblcal``, run
   from DIR/src by this interpreter);
3. the whole process of ``usblcal --version`` (this tree, and DIR's).

Whole processes are timed by the wall clock and by their CPU time (user + system, from the
child's resource usage: the steadier figure on a shared machine); the load average is
printed before and after.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE / "src"))

import usblcal.correct.soundspeed as ss  # noqa: E402
from usblcal.estimate.boxin import BoxIn  # noqa: E402
from usblcal.read.pings import write_pings  # noqa: E402
from usblcal.read.svp import SoundSpeedProfile  # noqa: E402
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings  # noqa: E402


def campaign():
    z = np.arange(0.0, 3001.0, 10.0)
    prof = SoundSpeedProfile(z, layered_profile("strong", 3000.0).speed_at(z), source="<10 m cast>")
    corners = [(-700.0, -700.0), (700.0, -700.0), (700.0, 700.0), (-700.0, 700.0)]
    tps = [PingTransponder(f"M{i}", (e, n, -1650.0 - 15.0 * i), 0.013 + 0.001 * i, radii_m=(0.0, 800.0, 1600.0))
           for i, (e, n) in enumerate(corners)]
    sc = PingScenario(tps, pings_per_circle=300, sigma_travel_time_s=2e-5)
    return prof, sc, simulate_pings(sc, prof, np.random.default_rng(1))


def cli(tree: Path, *args: str) -> tuple[float, float]:
    """Wall and CPU time of one whole ``usblcal`` process of ``tree`` (its src/ first on the path)."""
    code = (f"import sys; sys.path.insert(0, {str(tree / 'src')!r}); sys.argv[0] = 'usblcal'; "
            "from usblcal.cli import main; sys.exit(main())")
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
    dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"usblcal {' '.join(args)} ({tree}) failed:\n{out.stderr}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def row(name: str, times: list[float], ref: float | None = None) -> str:
    best, med = min(times), statistics.median(times)
    ratio = f"{ref / best:8.1f} x" if ref else ""
    return f"{name:<46} {best:8.3f} {med:8.3f} {ratio}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, help="another usblcal tree to time side by side (its src/ is run)")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    prof, sc, sim = campaign()
    print(load())
    print(f"campaign: {len(sim.pings)} pings to {len(sc.transponders)} transponders, profile {len(prof)} samples "
          f"to {prof.depth_m[-1]:g} m")

    calls = {"rays": 0}
    orig = ss.RayTrace.one_way

    def counted(self, A, B, surface_height=0.0):
        out = orig(self, A, B, surface_height)
        calls["rays"] += len(out.time_s)
        return out

    ss.RayTrace.one_way = counted
    fit_t = {True: [], False: []}
    res, rays = {}, {}
    for _ in range(a.rounds):
        for table in (False, True):
            calls["rays"] = 0
            t = time.perf_counter()
            est = BoxIn(solve_travel_time_bias=True, sigma_travel_time_s=2e-5, ray_table=table).fit(sim.pings, prof,
                                                                                                    sc.lever_arm_b)
            fit_t[table].append(time.perf_counter() - t)
            res[table], rays[table] = est.result_, calls["rays"]
    ss.RayTrace.one_way = orig
    d_pos = max(float(np.max(np.abs(np.subtract(x.transponder_n, y.transponder_n))))
                for x, y in zip(res[True].transponders, res[False].transponders))
    d_bias = max(abs(x.travel_time_bias_s - y.travel_time_bias_s)
                 for x, y in zip(res[True].transponders, res[False].transponders))
    truth = max(float(np.max(np.abs(np.subtract(res[True].transponder(t["id"]).transponder_n, t["transponder_n"]))))
                for t in sim.truth["transponders"])
    print(f"\n1. BoxIn.fit, in one process ({a.rounds} rounds)")
    print(f"{'':<46} {'best s':>8} {'median s':>8} {'speed-up':>10}")
    print(row(f"exact eigenrays ({rays[False]} rays, "
              f"{rays[False] / min(fit_t[False]) / 1e3:.0f} k/s)", fit_t[False]))
    print(row(f"ray table ({rays[True]} rays, {rays[True] / min(fit_t[True]) / 1e3:.0f} k/s)", fit_t[True],
              min(fit_t[False])))
    s = res[True].settings
    print(f"table vs exact: positions differ by at most {d_pos * 1e3:.2e} mm, biases by {d_bias:.1e} s; "
          f"table error bound {s['ray_table_error_bound_s']:.1e} s, {s['ray_table_exact_rays']} rays traced exactly; "
          f"largest error against the truth {truth * 1e3:.1f} mm")

    with tempfile.TemporaryDirectory() as tmp:
        pings, svp = Path(tmp) / "pings.csv", Path(tmp) / "svp.csv"
        write_pings(sim.pings, pings)
        prof.to_frame().write_csv(svp)
        base = ["boxin", str(pings), "--svp", str(svp), "--lever-arm", ",".join(map(str, sc.lever_arm_b)),
                "--solve-turnaround"]
        runs = {"usblcal boxin --exact-rays": (HERE, [*base, "--exact-rays"]),
                "usblcal boxin (ray table)": (HERE, base),
                "usblcal --version": (HERE, ["--version"])}
        if a.before:
            runs = {f"before: usblcal boxin ({a.before})": (a.before, base), **runs,
                    "before: usblcal --version": (a.before, ["--version"])}
        times: dict[str, list[float]] = {k: [] for k in runs}
        cpus: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(a.rounds):
            for k, (tree, args) in runs.items():
                wall, cpu = cli(tree, *args)
                times[k].append(wall)
                cpus[k].append(cpu)
    for what, got in (("wall", times), ("CPU (user + system)", cpus)):
        print(f"\n2. whole processes, {what} ({a.rounds} rounds, alternated)")
        print(f"{'':<46} {'best s':>8} {'median s':>8} {'speed-up':>10}")
        ref = min(got[next(iter(runs))])
        for k in runs:
            print(row(k, got[k], ref if "boxin" in k and k != next(iter(runs)) else None))
        if a.before:
            print(row("usblcal --version against before", got["usblcal --version"],
                      min(got["before: usblcal --version"])))
    print(load())


if __name__ == "__main__":
    main()
