"""Sound speed that changes in time: the bias of one cast, and the casts in time.

The Chen 2013 trial, noise-free, in water warming linearly by 0.3 % from the first fix to
the last (the truth traced in 1000 time bins). The USBL forms ranges and reads its face
with 1541 m/s, as set at the start. Each fit is timed. Prints the error estimate - truth
(degrees) of the line method and the least squares, through the first cast alone and
through the casts at the start and end in 1, 5 and 20 time bins
(docs/sound-speed.md, "Sound speed that changes in time").

    python benchmarks/svp_time_bias.py
"""

from __future__ import annotations

import time

import numpy as np

from usblcal.api import calibrate
from usblcal.correct.refraction import FixModel
from usblcal.correct.timed import TimedProfiles
from usblcal.read.svp import SoundSpeedProfile
from usblcal.simulate import NOISE_FREE, chen2013_trial, simulate_survey

Z = np.array([0.0, 25.0, 70.0, 140.0, 210.0, 330.0])
C = np.array([1541.0, 1539.0, 1503.0, 1492.0, 1499.0, 1504.0])
USBL = dict(usbl_sound_speed_mps=1541.0, array_assumed_speed_mps=1541.0)
WARMING = 1.003


def main() -> None:
    t = simulate_survey(chen2013_trial(noise=NOISE_FREE), np.random.default_rng(1)).survey.time
    first, last = SoundSpeedProfile(Z, C, source="first cast"), SoundSpeedProfile(Z, C * WARMING, source="last cast")
    casts = [(float(t.min()), first), (float(t.max()), last)]
    sc = chen2013_trial(noise=NOISE_FREE, refraction=FixModel.timed(TimedProfiles.of(casts, n_bins=1000), **USBL))
    survey = simulate_survey(sc, np.random.default_rng(1)).survey
    print(f"Chen 2013 trial, noise-free, {len(survey)} fixes over {(t.max() - t.min()) / 3600:.2f} h; water warming "
          f"{100 * (WARMING - 1):.1f} % linearly")
    print(f"{'model':<20} {'method':<7} {'alpha':>9} {'beta':>9} {'gamma':>9} {'fit s':>7}")
    models = [("first cast only", FixModel(first, **USBL))] + [
        (f"two casts, {k} bin{'s' if k > 1 else ''}", FixModel.timed(TimedProfiles.of(casts, n_bins=k), **USBL))
        for k in (1, 5, 20)]
    for name, model in models:
        for method in ("line", "lsq"):
            t0 = time.perf_counter()
            run = calibrate(survey, sc.transponder_n, sc.lever_arm_b, method=method, refraction=model)
            dt = time.perf_counter() - t0
            e = np.subtract(run.calibration.misalignment_deg, sc.misalignment_deg)
            print(f"{name:<20} {method:<7} " + " ".join(f"{v:+9.5f}" for v in e) + f" {dt:7.2f}")


if __name__ == "__main__":
    main()
