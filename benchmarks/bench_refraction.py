"""Monte Carlo: the line method and the least squares through a sound-velocity profile.

Run: python benchmarks/bench_refraction.py [--trials 40] [--coverage-trials 200] [--seed 2024]
     python benchmarks/bench_refraction.py --samples     (only the long-profile table, below)

The Chen (2013) sea trial (8 lines at 297 m, the offsets of Chen's (2013) trial, misalignment and noise) with every
line run from 400 m before to 800 m past the closest approach, its fixes formed through a
linear profile 1540 -> 1500 m/s by a USBL without ray-bending compensation
(usblcal.correct.refraction). Cases:

  profile        the fixes as formed through the profile (face speed = the profile's);
  face +1 %      the same with the true speed at the array face 1 % above the profile's
                 there (the USBL reads it correctly at its face).

Each case is calibrated by the line method and by the least squares (transponder free,
the simulated heading, attitude and GNSS noise in its noise model), without the profile
(today's fit) and with it (--svp); for "face +1 %" also with the profile alone, with the
face speed given correctly (seed: --array-sound-speed) and solved (lsq:
--solve-array-sound-speed, started from the profile's speed at the face). Trial i uses
numpy.random.default_rng([seed, i]): every trial is reproducible on its own.

Prints, per fit, the mean error (estimate - truth) of alpha, beta, gamma over the trials,
its standard error, whether each mean is within 0.01 deg, and for the least squares how
often the chi-square test of its variance factor flagged the fit (p < 0.001). Then the
coverage of the least squares' 1-sigma with the profile given over ``--coverage-trials``
trials (68.3 % when the sigmas are right; required 60-76 %), and the time of one least
squares with the profile on a 4,808-fix survey (the same lines, a fix every 4/3 s;
goal: under 3 s).

``--samples``: the cost of a long profile. A smooth layered cast to 320 m (mixed layer,
thermocline, channel) sampled at 10^2 .. 10^6 depths, through which the Chen (2013) trial's fixes
are formed; per size, the thinning (samples kept, tolerance, time), then the line method
and the least squares with that profile (wall time, and the peak of Python's allocations by
tracemalloc in a second run), and for sizes up to 10^4 one prediction of every fix through
the profile as given (every sample a layer, the reference) beside the same through the
thinned profile: time, peak and the largest difference of the fixes (mm, deg).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.correct.refraction import FixModel  # noqa: E402
from usblcal.estimate.line import LineMethodEstimator  # noqa: E402
from usblcal.estimate.lsq import LsqCalibrator  # noqa: E402
from usblcal.read.svp import SoundSpeedProfile  # noqa: E402
from usblcal.simulate import Noise, chen2013_trial, simulate_survey  # noqa: E402

PROFILE = SoundSpeedProfile(np.array([0.0, 297.09]), np.array([1540.0, 1500.0]), source="<linear 1540 -> 1500 m/s>")
EXTENT = (-400.0, 800.0)
#: the transceiver's nominal depth in the Chen (2013) trial: antenna 3 m up, lever arm z -7 m
FACE_DEPTH_M = 4.0
FACE_SPEED = float(PROFILE.speed_at(FACE_DEPTH_M)) * 1.01
ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")
_NZ = Noise()
#: the least squares' noise model: the simulated one (USBL, heading, attitude, GNSS)
NAV = dict(navigation_noise=_NZ.navigation)


def scenario(model: FixModel, fix_interval_s: float | None = None):
    sc = replace(chen2013_trial(), refraction=model)
    if fix_interval_s is not None:
        sc = replace(sc, fix_interval_s=fix_interval_s)
    sc.lines = [replace(ln, start_m=EXTENT[0], end_m=EXTENT[1]) for ln in sc.lines]
    return sc


def seed_fit(model):
    def fit(survey, sc):
        r = LineMethodEstimator(refraction=model).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
        return np.array([r.alpha_deg, r.beta_deg, r.gamma_deg]), None, None
    return fit


def lsq_fit(model, solve_face: bool = False):
    def fit(survey, sc):
        est = LsqCalibrator(refraction=model, solve_array_sound_speed=solve_face, **NAV).fit(survey, sc.transponder_n,
                                                                                        sc.lever_arm_b)
        r = est.result_
        return np.array(est.misalignment_), np.array([r.sigma[a] for a in ANGLES]), r.variance_test["verdict"]
    return fit


CASES = {
    "profile": (FixModel(PROFILE), {
        "seed, no profile (today)": seed_fit(None), "seed --svp": seed_fit(FixModel(PROFILE)),
        "lsq, no profile (today)": lsq_fit(None), "lsq --svp": lsq_fit(FixModel(PROFILE))}),
    "face +1 %": (FixModel(PROFILE, array_sound_speed_mps=FACE_SPEED), {
        "seed, no profile (today)": seed_fit(None), "seed --svp only": seed_fit(FixModel(PROFILE)),
        "seed --svp --array-sound-speed": seed_fit(FixModel(PROFILE, array_sound_speed_mps=FACE_SPEED)),
        "lsq, no profile (today)": lsq_fit(None), "lsq --svp only": lsq_fit(FixModel(PROFILE)),
        "lsq --svp --solve-array-sound-speed": lsq_fit(FixModel(PROFILE), solve_face=True)}),
}


def trial(i: int, seed: int, truth_model: FixModel, fits: dict) -> dict:
    """One simulated survey (its own generator) calibrated by every fit of the case:
    {fit: (error (3,), sigma (3,) or None, chi-square verdict or None)}."""
    sc = scenario(truth_model)
    sim = simulate_survey(sc, np.random.default_rng([seed, i]))
    truth = np.array(sc.misalignment_deg)
    out = {}
    for name, fit in fits.items():
        est, sig, verdict = fit(sim.survey, sc)
        out[name] = (est - truth, sig, verdict)
    return out


def _mean_table(a) -> None:
    print(f"Chen (2013) trial, lines {EXTENT[0]:+.0f} m to {EXTENT[1]:+.0f} m along track, profile {PROFILE.source}; "
          f"{a.trials} trials, seed {a.seed}; face +1 %: {FACE_SPEED:.2f} m/s at the face")
    print(f"{'case':<11} {'fit':<37} {'alpha':>16} {'beta':>16} {'gamma':>16}   within 0.01 deg   chi-square flag")
    for case, (truth_model, fits) in CASES.items():
        t0 = time.perf_counter()
        rows = {name: [] for name in fits}
        for i in range(a.trials):
            for name, res in trial(i, a.seed, truth_model, fits).items():
                rows[name].append(res)
        for name, res in rows.items():
            e = np.array([r[0] for r in res])
            mean, se = e.mean(axis=0), e.std(axis=0, ddof=1) / np.sqrt(len(e))
            cells = " ".join(f"{m:+8.4f} +-{s:6.4f}" for m, s in zip(mean, se))
            ok = "yes" if np.all(np.abs(mean) < 0.01) else "no"
            verdicts = [r[2] for r in res if r[2] is not None]
            flag = f"{sum(v == 'too_large' for v in verdicts)}/{len(verdicts)}" if verdicts else "-"
            print(f"{case:<11} {name:<37} {cells}   {ok:<17} {flag}")
        print(f"{'':<11} ({time.perf_counter() - t0:.1f} s)")


def _coverage(a) -> None:
    fit = lsq_fit(FixModel(PROFILE))
    hits, flagged = [], 0
    t0 = time.perf_counter()
    for i in range(a.coverage_trials):
        (e, s, verdict), = trial(i, a.seed, FixModel(PROFILE), {"lsq --svp": fit}).values()
        hits.append(np.abs(e) <= s)
        flagged += verdict != "consistent"
    cov = 100 * np.mean(hits, axis=0)
    print(f"\nlsq --svp, 1-sigma coverage over {a.coverage_trials} trials ({time.perf_counter() - t0:.1f} s; "
          f"68.3 % when right, required 60-76 %):")
    for ang, c in zip(("alpha", "beta", "gamma"), cov):
        print(f"  {ang:<6} {c:5.1f} %   {'yes' if 60 <= c <= 76 else 'NO'}")
    print(f"  chi-square test flagged {flagged} of {a.coverage_trials} fits (expected about "
          f"{2 * 1e-3 * a.coverage_trials:.1f} at p < 0.001 per tail)")


def _timing() -> None:
    sc = scenario(FixModel(PROFILE), fix_interval_s=4.0 / 3.0)
    survey = simulate_survey(sc, np.random.default_rng([2024, 0])).survey
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        est = LsqCalibrator(refraction=FixModel(PROFILE), **NAV).fit(survey, sc.transponder_n, sc.lever_arm_b)
        times.append(time.perf_counter() - t0)
    r = est.result_
    best = min(times)
    print(f"\nlsq --svp on {len(survey)} fixes: {best:.2f} s (best of 3: "
          f"{', '.join(f'{t:.2f}' for t in times)} s; {r.iterations} iterations; goal < 3 s: "
          f"{'yes' if best < 3.0 else 'NO'})")


def _cast_speed(z):
    """A smooth layered cast: mixed layer into a thermocline, a channel, the pressure gradient."""
    return 1500.0 + 25.0 * np.exp(-z / 150.0) + 0.016 * z - 12.0 * np.exp(-((z - 800.0) / 150.0) ** 2)


def _measured(fn):
    """(result, wall time s, tracemalloc peak MB): the time from one run, the peak from another."""
    import tracemalloc
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    tracemalloc.start()
    try:
        fn()
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    finally:
        tracemalloc.stop()
    return out, dt, peak


def _as_given(profile) -> FixModel:
    """A FixModel tracing the profile as given (every sample a layer): the reference."""
    from usblcal.correct.soundspeed import Layers
    model = FixModel(profile)
    z, c = profile.depth_m, profile.speed_mps
    model.__dict__["layers"] = Layers(np.r_[-1e5, z], np.r_[z, 1e5], np.r_[c[0], c],
                                      np.r_[0.0, np.diff(c) / np.diff(z), 0.0])
    return model


def _samples(a) -> None:
    from usblcal.correct.refraction import predict_fixes
    from usblcal.frames import attitude2C_nb
    base = SoundSpeedProfile(np.linspace(0.0, 320.0, 321), _cast_speed(np.linspace(0.0, 320.0, 321)))
    sc = replace(chen2013_trial(), refraction=FixModel(base))
    survey = simulate_survey(sc, np.random.default_rng([a.seed, 0])).survey
    C_nb = attitude2C_nb(survey.heading, survey.pitch, survey.roll)
    p_tr = survey.p_n + np.einsum("nij,j->ni", C_nb, np.asarray(sc.lever_arm_b))
    print(f"long profiles: the Chen trial ({len(survey)} fixes, transponder at {-sc.transponder_n[2]:g} m) through "
          f"a smooth cast to 320 m of K samples")
    print(f"{'samples':>9} {'kept':>5} {'tol m/s':>8} {'thin s':>7} {'seed s':>7} {'seed MB':>8} {'lsq s':>7} "
          f"{'lsq MB':>8} | {'given s':>8} {'given MB':>9} {'thinned s':>9} {'thinned MB':>10} {'d mm':>8} "
          f"{'d deg':>8}")
    for k in (10 ** 2, 10 ** 3, 10 ** 4, 10 ** 5, 10 ** 6):
        z = np.linspace(0.0, 320.0, k)
        c = _cast_speed(z)
        t0 = time.perf_counter()
        prof = SoundSpeedProfile(z, c, source=f"<cast of {k} samples>")
        used = prof.modelled
        thin_s = time.perf_counter() - t0
        model = FixModel(prof)
        _, seed_s, seed_mb = _measured(
            lambda m=model: LineMethodEstimator(refraction=m).fit(survey, sc.transponder_n, sc.lever_arm_b))
        _, lsq_s, lsq_mb = _measured(
            lambda m=model: LsqCalibrator(refraction=m, **NAV).fit(survey, sc.transponder_n, sc.lever_arm_b))
        tol = used.meta.get("thin_tol_mps")
        row = (f"{k:>9} {len(used):>5} {'-' if tol is None else f'{tol:g}':>8} {thin_s:>7.2f} {seed_s:>7.2f} "
               f"{seed_mb:>8.1f} {lsq_s:>7.2f} {lsq_mb:>8.1f} |")
        if k <= 10 ** 4:
            mis = sc.misalignment_deg
            given = _as_given(prof)
            full, dt_full, mb_full = _measured(lambda g=given, a=mis: predict_fixes(g, sc.transponder_n, p_tr, C_nb, a))
            fast, dt_fast, mb_fast = _measured(lambda m=model, a=mis: predict_fixes(m, sc.transponder_n, p_tr, C_nb, a))
            d = np.linalg.norm(full.r_t - fast.r_t, axis=1)
            ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(full.r_t, fast.r_t), axis=1),
                                        np.sum(full.r_t * fast.r_t, axis=1)))
            row += (f" {dt_full:>8.3f} {mb_full:>9.1f} {dt_fast:>9.3f} {mb_fast:>10.1f} {1e3 * np.nanmax(d):>8.4f} "
                    f"{np.nanmax(ang):>8.1e}")
        print(row, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--coverage-trials", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--samples", action="store_true", help="only the long-profile table (samples 10^2 .. 10^6)")
    a = ap.parse_args()
    if a.samples:
        _samples(a)
        return
    _mean_table(a)
    _coverage(a)
    _timing()


if __name__ == "__main__":
    main()
