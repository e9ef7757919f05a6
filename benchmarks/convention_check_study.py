"""How often ``convention-check`` decides, and decides right, on simulated systems.

Each trial simulates a fresh pair of Chen 2013 trial surveys (default noise): one at zero
alignment, one through a simulated system that applies the entered offset in its own
convention (cycling over every vendor entry and variants: the exact inverse of APOS's, a
roll-first order, other signs). Counts right / wrong / undecided per offset size.

    python benchmarks/convention_check_study.py [TRIALS]
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from usblcal.api import calibrate
from usblcal.report.conventions import OffsetSurvey, check_convention
from usblcal.report.export import VENDORS, vendor
from usblcal.simulate import chen2013_trial, simulate_survey, system_applies

_K = vendor("kongsberg")
SYSTEMS = [(v.key, v) for v in VENDORS if v.key != "usblcal"] + [
    ("qinsy", dataclasses.replace(_K, inverse=True)),
    ("kongsberg", dataclasses.replace(_K, sequence="XYZ", names=("roll", "pitch", "heading"))),
    ("eiva", dataclasses.replace(vendor("eiva"), signs=(-1.0, 1.0, -1.0))),
    ("sonardyne", dataclasses.replace(vendor("sonardyne"), signs=(1.0, -1.0, 1.0), inverse=True)),
]
OFFSETS = ({"heading": 4.0, "pitch": 5.0, "roll": 6.0}, {"heading": 0.6, "pitch": 0.7, "roll": 0.8},
           {"roll": 0.05})


def _same(a, b) -> bool:
    return all(np.allclose(list(a.convert(*x).values()), [b.convert(*x)[n] for n in a.names], atol=1e-9)
               for x in ((0.99, 5.66, 1.97), (-3.0, 2.0, 7.5)))


def main(trials: int = 30) -> None:
    counts = {str(o): {"right": 0, "wrong": 0, "undecided": 0} for o in OFFSETS}
    for k in range(trials):
        key, conv = SYSTEMS[k % len(SYSTEMS)]
        z = simulate_survey(chen2013_trial(), np.random.default_rng(100 + k))
        o = simulate_survey(chen2013_trial(), np.random.default_rng(200 + k))
        t = z.truth
        c0 = calibrate(z.survey, t["transponder_n"], t["lever_arm_b"]).calibration
        for ent in OFFSETS:
            c1 = calibrate(system_applies(o.survey, conv.applied_rotation(ent)), t["transponder_n"],
                           t["lever_arm_b"]).calibration
            chk = check_convention(key, c0, [OffsetSurvey(c1, ent)])
            c = counts[str(ent)]
            c["undecided" if not chk.decided else "right" if _same(chk.convention, conv) else "wrong"] += 1
    for ent, c in counts.items():
        print(f"{ent}: {c}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
