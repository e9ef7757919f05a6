"""Benchmark and acceptance check: 1000 Monte Carlo trials of the Chen (2013) sea trial.

Times the study on 1 and 2 processes (same trials, the results must be identical) and
prints, for the joint least squares, each angle's SD over its Cramer-Rao bound (required
<= 1.10) and the coverage of the reported 1-sigma (required 60-76 %), side by side with
the line-method estimator.

    /work/venv/bin/python benchmarks/bench_study.py [--trials 1000] [--serial]

(--serial also times the single-process run; the goal is 1000 trials in under 60 s on 2 cores.)
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from usblcal.design.study import StudyConfig, markdown_table, run_study, summarize  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--serial", action="store_true", help="also run on one process and compare")
    args = ap.parse_args()
    cfg = StudyConfig()
    t0 = time.perf_counter()
    res = run_study(cfg, args.trials, workers=2, crb=False)
    t_par = time.perf_counter() - t0
    print(f"{args.trials} trials of the Chen (2013) trial on 2 processes: {t_par:.1f} s "
          f"({1000 * t_par / args.trials:.1f} ms per trial; goal: 1000 trials < 60 s) -> "
          f"{'PASS' if t_par * 1000 / args.trials < 60 else 'FAIL'}")
    if args.serial:
        t0 = time.perf_counter()
        ser = run_study(cfg, args.trials, workers=1, crb=False)
        t_ser = time.perf_counter() - t0
        same = all(np.array_equal(ser.estimates[m], res.estimates[m], equal_nan=True) for m in res.estimates)
        print(f"same trials on 1 process: {t_ser:.1f} s (speed-up {t_ser / t_par:.2f}x); identical results: {same}")
    from usblcal.design.study import study_crb, study_scenario
    res.crb = study_crb(cfg, study_scenario(cfg))
    rows = summarize(res)
    print()
    print(markdown_table(rows))
    print()
    ok = True
    for r in rows:
        if r["method"] == "lsq":
            good_sd = r["sd_over_crb"] <= 1.10
            good_cov = 0.60 <= r["coverage"] <= 0.76
            ok &= good_sd and good_cov
            print(f"lsq {r['angle']:<6} SD/CRB {r['sd_over_crb']:.3f} (<= 1.10: {'yes' if good_sd else 'NO'})   "
                  f"coverage {100 * r['coverage']:.1f} % (60-76 %: {'yes' if good_cov else 'NO'})")
    print("acceptance:", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
