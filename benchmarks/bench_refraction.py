"""Monte Carlo: the seed's method and the least squares through a sound-velocity profile.

Run: python benchmarks/bench_refraction.py [--trials 40] [--coverage-trials 200] [--seed 2024]

The seed's trial (8 lines at 297 m, the seed's offsets, misalignment and noise) with every
line run from 400 m before to 800 m past the closest approach, its fixes formed through a
linear profile 1540 -> 1500 m/s by a USBL without ray-bending compensation
(usblcal.correct.refraction). Cases:

  profile        the fixes as formed through the profile (face speed = the profile's);
  face +1 %      the same with the true speed at the array face 1 % above the profile's
                 there (the USBL reads it correctly at its face).

Each case is calibrated by the seed method and by the least squares (transponder free,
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
from usblcal.estimate.lsq import LsqCalibrator  # noqa: E402
from usblcal.estimate.seed import SeedEstimator  # noqa: E402
from usblcal.read.svp import SoundSpeedProfile  # noqa: E402
from usblcal.simulate import Noise, seed_trial, simulate_survey  # noqa: E402

PROFILE = SoundSpeedProfile(np.array([0.0, 297.09]), np.array([1540.0, 1500.0]), source="<linear 1540 -> 1500 m/s>")
EXTENT = (-400.0, 800.0)
#: the transceiver's nominal depth in the seed trial: antenna 3 m up, lever arm z -7 m
FACE_DEPTH_M = 4.0
FACE_SPEED = float(PROFILE.speed_at(FACE_DEPTH_M)) * 1.01
ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")
_NZ = Noise()
#: the least squares' noise model: the simulated one (USBL, heading, attitude, GNSS)
NAV = dict(sigma_heading_deg=_NZ.sigma_heading_deg, sigma_pitch_deg=_NZ.sigma_pitch_deg, sigma_roll_deg=_NZ.sigma_roll_deg,
           sigma_gnss_h_m=_NZ.sigma_gnss_h_m, sigma_gnss_v_m=_NZ.sigma_gnss_v_m)


def scenario(model: FixModel, fix_interval_s: float | None = None):
    sc = replace(seed_trial(), refraction=model)
    if fix_interval_s is not None:
        sc = replace(sc, fix_interval_s=fix_interval_s)
    sc.lines = [replace(ln, start_m=EXTENT[0], end_m=EXTENT[1]) for ln in sc.lines]
    return sc


def seed_fit(model):
    def fit(survey, sc):
        r = SeedEstimator(refraction=model).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
        return np.array([r.alpha_deg, r.beta_deg, r.gamma_deg]), None, None
    return fit


def lsq_fit(model, solve_face: bool = False):
    def fit(survey, sc):
        est = LsqCalibrator(refraction=model, array_sound_speed=solve_face, **NAV).fit(survey, sc.transponder_n,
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
    print(f"seed trial, lines {EXTENT[0]:+.0f} m to {EXTENT[1]:+.0f} m along track, profile {PROFILE.source}; "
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--coverage-trials", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2024)
    a = ap.parse_args()
    _mean_table(a)
    _coverage(a)
    _timing()


if __name__ == "__main__":
    main()
