"""What travel times add to the joint least squares: fixes alone against fixes + pings.

Run: /work/venv/bin/python benchmarks/joint_vs_fixes.py
The Chen (2013) sea trial (8 lines over a transponder at 297 m, Chen's (2013) instrument noise, lever
arm known), and a box-in of the same transponder (circles at 0-450 m, 30 pings each, 30 us
noise, 3 % late replies, 10 ms turn-around and a 0.3 % sound-speed error, both solved).
Prints the 1-sigma of each parameter and the error against the truth, for one seed.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.estimate.joint import JointCalibrator  # noqa: E402
from usblcal.estimate.lsq import LsqCalibrator  # noqa: E402
from usblcal.simulate import CHEN2013_MISALIGNMENT_DEG, CHEN2013_TRANSPONDER_N, Noise, chen2013_trial, simulate_survey  # noqa: E402
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings  # noqa: E402

LEVER = (3.5, -2.0, -7.0)


def main(seed: int = 0):
    prof = layered_profile("strong")
    survey = simulate_survey(chen2013_trial(noise=Noise()), np.random.default_rng(seed)).survey
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0, 450.0),
                      pings_per_circle=30, lever_arm_b=LEVER, speed_scale=1.003, sigma_travel_time_s=3e-5,
                      outlier_fraction=0.03)
    sim = simulate_pings(sc, prof, np.random.default_rng(seed + 1))
    start = np.add(CHEN2013_TRANSPONDER_N, (3.0, -2.0, 5.0))
    a = LsqCalibrator().fit(survey, start, LEVER).result_
    j = JointCalibrator(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=3e-5).fit(
        survey, start, LEVER, pings=sim.pings, svp=prof).result_
    truth = dict(zip(("alpha_deg", "beta_deg", "gamma_deg"), CHEN2013_MISALIGNMENT_DEG))
    truth.update(zip(("transponder_e_m", "transponder_n_m", "transponder_u_m"), CHEN2013_TRANSPONDER_N))
    truth.update(travel_time_bias_s=0.01, sound_speed_scale=1.003)
    print(f"{'parameter':<20} {'fixes: sigma':>13} {'error':>10} {'+ pings: sigma':>15} {'error':>10}")
    for name in j.parameters:
        cells = []
        for r in (a, j):
            if name in r.parameters:
                cells.append(f"{r.sigma[name]:>13.5f} {r.parameters[name] - truth[name]:>+10.5f}")
            else:
                cells.append(f"{'-':>13} {'-':>10}")
        print(f"{name:<20} {cells[0]} {cells[1]:>26}")
    print(f"pings used {j.residuals['pings']['n_used']}, rejected {j.rejected['pings']}")


if __name__ == "__main__":
    main()
