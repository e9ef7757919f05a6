"""What the verification checks measure at 300 m depth: a spin (8 headings x 50 fixes) and two
pairs of reciprocal lines (+-160 m, 1 m/s) over the transponder, HiPAP-class noise (0.05 deg,
0.1 m), verified with the exact calibration and with a 1 deg residual in each angle.

    /work/venv/bin/python benchmarks/verify_sensitivity.py [TRIALS]

Prints, per case, the range (over trials and legs) of each check's measured figure, its
limit and how many trials passed overall. Trial i uses its own seed (SeedSequence(2026).spawn).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.simulate import LinePlan, Noise, Scenario, simulate_survey, spin  # noqa: E402
from usblcal.verify import verify  # noqa: E402

T = (1000.0, 2000.0, -300.0)
MIS = (1.2, -0.8, 2.5)


def main(trials: int = 20) -> None:
    lines = [spin(fixes_per_heading=50)] + [LinePlan(lab, c, 0.0, half_length_m=160.0, speed_mps=1.0)
                                            for lab, c in (("N", 0.0), ("S", 180.0), ("E", 90.0), ("W", 270.0))]
    sc = Scenario(lines=lines, transponder_n=T, misalignment_deg=MIS,
                  noise=Noise(sigma_range_m=0.1, sigma_angle_deg=0.05, sigma_heading_deg=0.05))
    cases = {"exact": (0, 0, 0), "alpha +1": (1, 0, 0), "beta +1": (0, 1, 0), "gamma +1": (0, 0, 1)}
    seeds = np.random.SeedSequence(2026).spawn(trials)
    t0 = time.perf_counter()
    sims = [simulate_survey(sc, np.random.default_rng(s)) for s in seeds]
    vals: dict = {k: {} for k in cases}
    passed = {k: 0 for k in cases}
    for sim in sims:
        for name, res in cases.items():
            r = verify(sim.survey, np.add(MIS, res), T, sc.lever_arm_b)
            passed[name] += r.passed
            for c in r.checks:
                vals[name].setdefault(c.check, ([], c.threshold, c.unit))[0].append(c.measured)
    dt = time.perf_counter() - t0
    print(f"{trials} trials, {len(sims[0].survey)} fixes each, {dt:.2f} s in total "
          f"({1e3 * dt / (trials * len(cases)):.1f} ms per verify incl. simulation)")
    for name in cases:
        print(f"\n{name}: {passed[name]} of {trials} trials passed; measured min .. max over checks and trials")
        for key, (v, lim, unit) in vals[name].items():
            print(f"  {key:<28} {min(v):8.3f} .. {max(v):8.3f}   limit {lim:6.3f} {unit}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
