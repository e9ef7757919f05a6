"""Monte Carlo: the seed's method through a sound-velocity profile, with and without it.

Run: python benchmarks/bench_refraction.py [--trials 40] [--seed 2024]

The seed's trial (8 lines at 297 m, the seed's offsets, misalignment and noise) with every
line run from 400 m before to 800 m past the closest approach, its fixes formed through a
linear profile 1540 -> 1500 m/s by a USBL without ray-bending compensation
(usblcal.correct.refraction). Cases:

  profile        the fixes as formed through the profile (face speed = the profile's);
  face +1 %      the same with the true speed at the array face 1 % above the profile's
                 there (the USBL reads it correctly at its face).

Each case is calibrated by the seed method without the profile (today's fit) and with it
(--svp; for "face +1 %" also --array-sound-speed given correctly, and the profile alone
without it). Trial i uses numpy.random.default_rng([seed, i]): every trial is reproducible
on its own. Prints the mean error (estimate - truth) of alpha, beta, gamma over the trials,
its standard error, and whether each mean is within 0.01 deg.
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
from usblcal.estimate.seed import SeedEstimator  # noqa: E402
from usblcal.read.svp import SoundSpeedProfile  # noqa: E402
from usblcal.simulate import seed_trial, simulate_survey  # noqa: E402

PROFILE = SoundSpeedProfile(np.array([0.0, 297.09]), np.array([1540.0, 1500.0]), source="<linear 1540 -> 1500 m/s>")
EXTENT = (-400.0, 800.0)
#: the transceiver's nominal depth in the seed trial: antenna 3 m up, lever arm z -7 m
FACE_DEPTH_M = 4.0
FACE_SPEED = float(PROFILE.speed_at(FACE_DEPTH_M)) * 1.01


def scenario(model: FixModel):
    sc = replace(seed_trial(), refraction=model)
    sc.lines = [replace(ln, start_m=EXTENT[0], end_m=EXTENT[1]) for ln in sc.lines]
    return sc


CASES = {
    "profile": (FixModel(PROFILE), {"no profile (today)": None, "--svp": FixModel(PROFILE)}),
    "face +1 %": (FixModel(PROFILE, array_sound_speed_mps=FACE_SPEED),
                  {"no profile (today)": None, "--svp only": FixModel(PROFILE),
                   "--svp --array-sound-speed": FixModel(PROFILE, array_sound_speed_mps=FACE_SPEED)}),
}


def trial(i: int, seed: int, truth_model: FixModel, fits: dict) -> dict:
    """One simulated survey (its own generator) calibrated by every fit of the case."""
    sc = scenario(truth_model)
    sim = simulate_survey(sc, np.random.default_rng([seed, i]))
    truth = np.array(sc.misalignment_deg)
    out = {}
    for name, model in fits.items():
        r = SeedEstimator(refraction=model).fit(sim.survey, sc.transponder_n, sc.lever_arm_b).result_
        out[name] = np.array([r.alpha_deg, r.beta_deg, r.gamma_deg]) - truth
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2024)
    a = ap.parse_args()
    print(f"seed trial, lines {EXTENT[0]:+.0f} m to {EXTENT[1]:+.0f} m along track, profile {PROFILE.source}; "
          f"{a.trials} trials, seed {a.seed}; face +1 %: {FACE_SPEED:.2f} m/s at the face")
    print(f"{'case':<11} {'fit':<27} {'alpha':>16} {'beta':>16} {'gamma':>16}   within 0.01 deg")
    for case, (truth_model, fits) in CASES.items():
        t0 = time.perf_counter()
        errs = {name: [] for name in fits}
        for i in range(a.trials):
            for name, e in trial(i, a.seed, truth_model, fits).items():
                errs[name].append(e)
        for name, e in errs.items():
            e = np.array(e)
            mean, se = e.mean(axis=0), e.std(axis=0, ddof=1) / np.sqrt(len(e))
            cells = " ".join(f"{m:+8.4f} +-{s:6.4f}" for m, s in zip(mean, se))
            ok = "yes" if np.all(np.abs(mean) < 0.01) else "no"
            print(f"{case:<11} {name:<27} {cells}   {ok}")
        print(f"{'':<11} ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
