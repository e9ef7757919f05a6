"""The composition of the current alignment with the residual, on simulated systems.

Each trial simulates a fresh Chen 2013 trial survey (default noise) and passes it through a
simulated USBL system that applies a current alignment in its own convention (every entry
of the vendor table in turn). The survey is calibrated with the line method, the result
composed with the entered values and exported in that system's convention. Per system it
prints the largest error of the new values against the true mounting, the z-scores of those
errors against the new values' 1-sigma (their RMS is about 1 when the propagated 1-sigma is
right), the same RMS with nothing entered in the system (the same surveys: what the
estimator's own 1-sigma gives, with no composition), and the error the sum of the angles
would make.

    python benchmarks/current_alignment_study.py [TRIALS]
"""

from __future__ import annotations

import sys

import numpy as np

from usblcal.api import calibrate
from usblcal.report.alignment import current_alignment
from usblcal.report.export import VENDORS, export_table, vendor
from usblcal.simulate import chen2013_trial, simulate_survey, system_applies

#: The entered alignment, in each system's own names (heading/alpha, pitch/beta, roll/gamma).
ENTERED = (-3.0, 2.0, -2.0)


def _trial(v, seed: int, entered_deg) -> tuple[list[float], list[float], list[float]]:
    """(errors, z-scores, errors of the sum) of one survey through system ``v`` holding ``entered_deg``."""
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(seed))
    t = sim.truth
    truth = vendor(v.key).convert(t["alpha_deg"], t["beta_deg"], t["gamma_deg"])
    entered = dict(zip(v.names, entered_deg))
    out = system_applies(sim.survey, vendor(v.key).applied_rotation(entered))   # the system turns every fix
    run = calibrate(out, t["transponder_n"], t["lever_arm_b"],
                    current_alignment=current_alignment(v.key, entered))
    row = export_table(run.calibration, keys=[v.key])[0]
    err = [row.values_deg[n] - truth[n] for n in v.names]
    return ([abs(e) for e in err], [e / row.sigma_deg[n] for e, n in zip(err, v.names)],
            [abs(row.residual_deg[n] + entered[n] - truth[n]) for n in v.names])


def main(trials: int = 10) -> None:
    print(f"{'system':<30} {'max |new - truth|':>18} {'RMS z':>6} {'max |z|':>8} {'RMS z (0 entered)':>18} "
          f"{'max |sum - truth|':>18}")
    for k, v in enumerate(VENDORS):
        errs, zs, z0s, sums = [], [], [], []
        for i in range(trials):
            e, z, s = _trial(v, 1000 * k + i, ENTERED)
            errs += e
            zs += z
            sums += s
            z0s += _trial(v, 1000 * k + i, (0.0, 0.0, 0.0))[1]
        z, z0 = np.array(zs), np.array(z0s)
        print(f"{v.system:<30} {max(errs):>14.4f} deg {np.sqrt(np.mean(z ** 2)):>6.2f} {np.max(np.abs(z)):>8.2f} "
              f"{np.sqrt(np.mean(z0 ** 2)):>18.2f} {max(sums):>14.4f} deg")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
