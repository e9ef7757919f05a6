"""Benchmark: the line-method estimator end to end on 1,000,000 fixes (100 lines of 10,000).

Run on demand:  python benchmarks/bench_line.py [--lines 100] [--fixes 10000]

Prints, measured in one run: fixes per second for reading the Parquet survey table, for
estimating (course fit, corrections, moments, iterations), and the estimator's time as a
ratio of one vectorised pass over all the fix arrays (a bound no estimator beats: each
of the ten fix arrays read once and added into one accumulator), then where the
estimator's time goes (the same public steps LineMethodEstimator.fit runs, timed one by one).
The estimator and the pass are alternated round by round, by themselves; then, in rounds of
their own, the numpy path (the compiled loops of correct/_linepass.c switched off, as where
they were not built) and the compiled one storing every fix's matrices (matrices=True, as
before the fit stopped keeping them), alternated: the numpy path's BLAS threads go on
spinning after it and would slow whatever ran next. Wall and CPU (process) time, best of
the rounds.
Goals: at least 2 million fixes per second for the estimator on a 2-core machine, and the
estimator within 10 times one pass (issue 14).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.correct import course  # noqa: E402
from usblcal.correct.course import line_geometry, line_pass  # noqa: E402
from usblcal.correct.refraction import geometry_check, geometry_check_of  # noqa: E402
from usblcal.estimate import line as line_method  # noqa: E402
from usblcal.estimate.line import LineMethodEstimator, line_moments, moments_of_sums  # noqa: E402
from usblcal.read.survey import read_survey, write_survey  # noqa: E402
from usblcal.simulate import LinePlan, Scenario, simulate_survey  # noqa: E402


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def clocked(fn):
    """(wall s, CPU s of this process, result) of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


class numpy_path:
    """Within the block, the numpy path (as where the compiled loops were not built)."""

    def __enter__(self):
        self.saved, course._cpass = course._cpass, None

    def __exit__(self, *exc):
        course._cpass = self.saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=100)
    ap.add_argument("--fixes", type=int, default=10_000, help="fixes per line")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    dt, v = 0.2, 1.5
    half = (a.fixes - 1) * dt * v / 2
    plans = [LinePlan(f"L{i + 1:03d}", float(rng.uniform(0, 360)), float(rng.uniform(-50, 50)), half_length_m=half,
                      speed_mps=v, wander_m=5.0, crab_deg=2.0) for i in range(a.lines)]
    sc = Scenario(lines=plans, fix_interval_s=dt, line_gap_s=60.0)
    sim = simulate_survey(sc, rng)
    n = len(sim.survey)
    with tempfile.TemporaryDirectory() as d:
        path = write_survey(sim.survey, Path(d) / "bench.parquet")
        t_read, survey = best_of(lambda: read_survey(path), a.repeat)
    est = LineMethodEstimator()
    s = survey
    cols = tuple(np.ascontiguousarray(c) for c in (s.time, s.p_n[:, 0], s.p_n[:, 1], s.p_n[:, 2], s.heading, s.pitch,
                                                   s.roll, s.r_t[:, 0], s.r_t[:, 1], s.r_t[:, 2]))

    def one_pass():
        acc = np.zeros(n)
        for c in cols:
            acc += c
        return acc

    def fit():
        return est.fit(survey, sc.transponder_n, sc.lever_arm_b)
    def fit_stored():
        """fit with the loops storing every fix's matrices (matrices=True: C_nb9 and A9 written)"""
        lean = line_method.line_pass

        def stored(*args, store=None, **kw):     # (the fit's store is sized for the lean arrays: none)
            return lean(*args, **{**kw, "matrices": True})
        line_method.line_pass = stored
        try:
            return fit()
        finally:
            line_method.line_pass = lean
    runs: dict[str, list] = {"compiled": [], "stored": [], "numpy": [], "pass": []}
    # first the estimator against one pass alone, alternated, so that a change in the machine's
    # load hits both; the comparisons after, in rounds of their own: the numpy path's BLAS
    # threads go on spinning after a product and would slow (and be counted against) whatever
    # runs next
    for _ in range(a.repeat):
        runs["pass"].append(min(clocked(one_pass)[:2] for _ in range(5)))
        runs["compiled" if course.compiled_available() else "numpy"].append(clocked(fit)[:2])
    for _ in range(a.repeat if course.compiled_available() else 0):
        runs["stored"].append(clocked(fit_stored)[:2])
        with numpy_path():
            runs["numpy"].append(clocked(fit)[:2])
    best = {k: (min(w for w, _ in v), min(c for _, c in v)) for k, v in runs.items() if v}
    t_pass, c_pass = best["pass"]
    t_est, c_est = best["compiled" if course.compiled_available() else "numpy"]
    est.fit(survey, sc.transponder_n, sc.lever_arm_b)
    conv = sum(ln.converged for ln in est.result_.lines)
    print(f"fixes: {n:,} in {a.lines} lines; {conv} converged; mean iterations "
          f"{np.mean([ln.iterations for ln in est.result_.lines]):.1f}")
    print(f"read (Parquet -> validated Survey): {t_read * 1e3:8.1f} ms  {n / t_read / 1e6:6.2f} M fixes/s")
    print(f"compiled loops: {'built' if course.compiled_available() else 'NOT built (the numpy path runs)'}; "
          f"best of {a.repeat} rounds, wall (CPU)")
    print(f"estimate (seed, roll from X):       {t_est * 1e3:8.1f} ms ({c_est * 1e3:.1f})  "
          f"{n / t_est / 1e6:6.2f} M fixes/s")
    print(f"one vectorised pass over the 10 fix arrays: {t_pass * 1e3:8.2f} ms ({c_pass * 1e3:.2f}) "
          f"({t_pass / n * 1e9 * 1e6 / 1e6:.2f} ms per million fixes)")
    print(f"estimator / one pass ratio: {t_est / t_pass:6.1f} (CPU {c_est / c_pass:.1f})")
    if course.compiled_available():
        t_st, c_st = best["stored"]
        print(f"the same, every fix's matrices stored: {t_st * 1e3:8.1f} ms ({c_st * 1e3:.1f}); ratio "
              f"{t_st / t_pass:.1f} (CPU {c_st / c_pass:.1f}); lean / stored {t_est / t_st:.2f} "
              f"(CPU {c_est / c_st:.2f})")
        t_np, c_np = best["numpy"]
        print(f"numpy path, same rounds:            {t_np * 1e3:8.1f} ms ({c_np * 1e3:.1f})  "
              f"{n / t_np / 1e6:6.2f} M fixes/s; ratio {t_np / t_pass:.1f} (CPU {c_np / c_pass:.1f}); "
              f"compiled / numpy {t_est / t_np:.2f} (CPU {c_est / c_np:.2f})")
    print(f"goal >= 2 M fixes/s for the estimator: {'met' if n / t_est >= 2e6 else 'NOT met'}")
    print(f"goal estimator within 10 x one pass: {'met' if t_est <= 10 * t_pass else 'NOT met'}")
    T, lever = np.asarray(sc.transponder_n), np.asarray(sc.lever_arm_b)
    sel = s.line_selectors()
    if course.compiled_available():
        def passes():
            scratch = np.empty(9 * max(len(s.time[i]) for i in sel.values()))
            return {k: line_pass(s.p_n[i], s.heading[i], s.pitch[i], s.roll[i], T, lever, time=s.time[i], r_t=s.r_t[i],
                                 kstep=max(1, len(s.time[i]) // 500), matrices=False, scratch=scratch)
                    for k, i in sel.items()}
        t_lp, lps = best_of(passes, a.repeat)
        geoms = {k: lp.geometry for k, lp in lps.items()}
        ns, sums = [len(g.cross_track_m) for g in geoms.values()], np.array([lp.moment_sums for lp in lps.values()])
        t_mom, moms = best_of(lambda: dict(zip(lps, moments_of_sums(ns, sums))), a.repeat)
        t_iter, _ = best_of(lambda: [est.fit_line(k, geoms[k], moms[k]) for k in sel], a.repeat)
        t_start, _ = best_of(lambda: est._closed_form(sum(lp.start_sum for lp in lps.values())), a.repeat)
        t_check, _ = best_of(lambda: geometry_check_of({k: lp.balance for k, lp in lps.items()}, geoms), a.repeat)
        t_rest = t_est - t_lp - t_mom - t_iter - t_start - t_check
        print("where the estimator's time goes (x one pass): " + ", ".join(
            f"{name} {t / t_pass:.1f}" for name, t in (
                ("the compiled loops (attitude, course, corrections, moments, start and check sums)", t_lp),
                ("moments from their sums", t_mom), ("iterations", t_iter), ("closed-form start", t_start),
                ("refraction geometry check", t_check), ("the rest", t_rest))))
    with numpy_path():
        def geometries():
            return {k: line_geometry(s.p_n[i], s.heading[i], s.pitch[i], s.roll[i], T, lever, time=s.time[i])
                    for k, i in sel.items()}
        t_geom, geoms = best_of(geometries, a.repeat)
        t_mom, moms = best_of(lambda: {k: line_moments(geoms[k], s.r_t[i]) for k, i in sel.items()}, a.repeat)
        t_iter, _ = best_of(lambda: [est.fit_line(k, geoms[k], moms[k]) for k in sel], a.repeat)
        t_start, _ = best_of(lambda: est.start_(s, T, lever, geoms, sel), a.repeat)
        t_check, _ = best_of(lambda: geometry_check(geoms, T), a.repeat)
    t_np = best["numpy"][0]
    t_rest = t_np - t_geom - t_mom - t_iter - t_start - t_check
    print("the numpy path's time (x one pass): " + ", ".join(
        f"{name} {t / t_pass:.1f}" for name, t in (
            ("course, attitude and corrections", t_geom), ("moments", t_mom), ("iterations", t_iter),
            ("closed-form start", t_start), ("refraction geometry check", t_check), ("the rest", t_rest))))


if __name__ == "__main__":
    main()
