"""Benchmark: ``usblcal batch`` over many simulated Chen 2013 trial surveys, 1 and 2 workers.

Writes N small Chen 2013 trial surveys (the simulate room: Chen's (2013) first four lines,
+-90 m long, each survey its own seed), a CSV manifest of them, runs ``usblcal batch
--no-report`` on 1 and on 2 local processes, checks the two summaries are identical (but
for where the files went) and prints the throughput of each and their ratio.

    .venv/bin/python benchmarks/bench_batch.py [--surveys 1000] [--repeat 1] [--keep DIR]

(The HTML reports are left out: their figures cost far more than the calibration; see
docs/batch.md for what a cluster would give.)
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np
import polars as pl

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from usblcal._io import write_table_atomic  # noqa: E402
from usblcal.cli import main  # noqa: E402
from usblcal.simulate import chen2013_trial, simulate_survey  # noqa: E402

TRANSPONDER = "163780.57,2489603.35,297.09"
LEVER = "3.5,-2,-7"
KEEP = ["index", "name", "status", "alpha_deg", "beta_deg", "gamma_deg", "sigma_alpha_deg", "sigma_beta_deg",
        "sigma_gamma_deg", "drms_before_m", "drms_after_m", "n_fixes", "flags"]


def write_surveys(folder: pathlib.Path, n: int) -> pathlib.Path:
    base = chen2013_trial()
    sc = replace(base, lines=[replace(ln, half_length_m=90.0) for ln in base.lines[:4]])
    rows = ["name,vessel,date,survey,transponder_depth,lever_arm"]
    for i in range(n):
        sim = simulate_survey(sc, np.random.default_rng(np.random.SeedSequence(2024, spawn_key=(i,))))
        write_table_atomic(sim.survey.to_frame(), folder / f"s{i:04d}.csv")
        rows.append(f's{i:04d},MV Bench {i % 3},{2000 + i // 365:04d}-{1 + (i // 30) % 12:02d}-{1 + i % 28:02d},'
                    f's{i:04d}.csv,"{TRANSPONDER}","{LEVER}"')
    (folder / "manifest.csv").write_text("\n".join(rows) + "\n")
    return folder / "manifest.csv"


def run(manifest: pathlib.Path, out: pathlib.Path, workers: int) -> tuple[float, pl.DataFrame]:
    t0 = time.perf_counter()
    code = main(["batch", str(manifest), "--out", str(out), "--workers", str(workers), "--no-report", "-q"])
    dt = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"batch on {workers} worker(s) ended with exit status {code}")
    return dt, pl.read_csv(out / "summary.csv").select(KEEP)


def main_() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--surveys", type=int, default=1000)
    ap.add_argument("--keep", type=pathlib.Path, help="keep the surveys and outputs in this folder")
    ap.add_argument("--repeat", type=int, default=1, help="run 1 and 2 workers alternately this many times; best kept")
    args = ap.parse_args()
    root = args.keep or pathlib.Path(tempfile.mkdtemp(prefix="usblcal-bench-batch-"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        t0 = time.perf_counter()
        manifest = write_surveys(root, args.surveys)
        print(f"{args.surveys} simulated surveys written in {time.perf_counter() - t0:.1f} s "
              f"({os.cpu_count()} CPU(s) on this machine, load average {os.getloadavg()[0]:.1f})", flush=True)
        times, tables = {1: float("inf"), 2: float("inf")}, {}
        for k in range(args.repeat):
            for w in (1, 2):
                dt, tables[w] = run(manifest, root / f"out{w}", w)
                times[w] = min(times[w], dt)
                print(f"  run {k + 1}, {w} worker(s): {dt:.1f} s", flush=True)
        same = tables[1].equals(tables[2])
        print()
        print("| workers | wall time (s) | surveys/s | ms per survey | speed-up |")
        print("|---:|---:|---:|---:|---:|")
        for w in (1, 2):
            print(f"| {w} | {times[w]:.1f} | {args.surveys / times[w]:.2f} | {1000 * times[w] / args.surveys:.0f} | "
                  f"{times[1] / times[w]:.2f} |")
        print()
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
        print(f"summaries identical on 1 and 2 workers: {same}; "
              f"{(tables[1]['status'] == 'calibration').sum()} of {args.surveys} calibrations")
        return 0 if same else 1
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main_())
