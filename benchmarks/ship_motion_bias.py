"""The ship moves during the ping: how far the one-pose model is off, and the two-leg model.

Noise-free surveys whose fixes have the exact two-leg range (Scenario.ship_motion) at 2-5 kn:
the Chen 2013 sea trial (eight lines over 297 m, reciprocal pairs), its four lines L1, L3,
L5, L7 alone (no reciprocal), the same at 4 km (the lines pattern scaled to the depth),
and a 4 km-deep box-in (simulate_pings: circles and a spin)
whose ping table has transmit poses only. For each: the least squares with the ship-motion
model off (the model before it) and on, the line method (which does not model it), the
errors of the angles (deg), of the transponder (m) and the DRMS (m) of the fixes
georeferenced with the result about the true transponder. Last, 60 seeded trials with the
Chen 2013 trial's noise on lines L1, L3, L5, L7 at 3 kn: the mean error and the spread of
the estimates over their reported 1-sigma, for both models. Run:

    python benchmarks/ship_motion_bias.py          (about 30 s)
    python benchmarks/ship_motion_bias.py --cost   (the fit's CPU and memory at 200,000 fixes)
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from usblcal.estimate.boxin import BoxIn
from usblcal.estimate.lsq import LsqCalibrator
from usblcal.estimate.line import LineMethodEstimator
from usblcal.frames import misalignment2C_bt
from usblcal.geometry import positioning_stats
from usblcal.simulate import NOISE_FREE, field_scenario, chen2013_lines, chen2013_trial, simulate_survey
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings

KN = 1852.0 / 3600.0


def _row(name, kn, angles, truth, T, T_true, survey, lever):
    err = np.subtract(angles, truth)
    drms = positioning_stats(survey, T_true, lever, misalignment2C_bt(*angles)).drms_m
    print(f"{name:<26} {kn:>3.0f} kn  d(alpha, beta, gamma) = {err[0]:+.5f} {err[1]:+.5f} {err[2]:+.5f} deg   "
          f"|dT| = {np.linalg.norm(np.subtract(T, T_true)):.4f} m   DRMS {drms:.4f} m")


def usbl():
    for pattern, lines in (("chen2013", chen2013_lines()), ("chen2013 L1,L3,L5,L7", chen2013_lines()[::2])):
        for kn in (2.0, 3.0, 4.0, 5.0):
            sc = chen2013_trial(noise=NOISE_FREE, ship_motion=True, lines=[replace(ln, speed_mps=kn * KN) for ln in lines])
            sim = simulate_survey(sc, np.random.default_rng(1))
            s, t = sim.survey, sim.truth
            truth = sc.misalignment_deg
            for on in (False, True):
                r = LsqCalibrator(ship_motion=on).fit(s, t["transponder_n"], t["lever_arm_b"]).result_
                _row(f"{pattern} lsq " + ("two-leg" if on else "one-pose"), kn,
                     (r.alpha_deg, r.beta_deg, r.gamma_deg), truth, r.transponder_n, t["transponder_n"], s,
                     t["lever_arm_b"])
            e = LineMethodEstimator().fit(s, t["transponder_n"], t["lever_arm_b"]).result_
            _row(f"{pattern} line method", kn, (e.alpha_deg, e.beta_deg, e.gamma_deg), truth, t["transponder_n"],
                 t["transponder_n"], s, t["lever_arm_b"])
            worst = max(abs(ln.beta_deg - truth[1]) for ln in e.lines)
            print(f"{'':<26}          line method: worst single-line beta error {worst:.4f} deg")


def usbl_4km():
    """USBL fixes at 4 km: the lines pattern scaled to the depth (usblcal simulate --depth 4000)."""
    for kn in (2.0, 5.0):
        base = field_scenario("lines", 4000.0, noise="none", ship_motion=True)
        for name, legs in (("4 km, 8 lines", base.lines), ("4 km, L1,L3,L5,L7", base.lines[::2])):
            sc = replace(base, lines=[replace(ln, speed_mps=kn * KN) for ln in legs])
            sim = simulate_survey(sc, np.random.default_rng(1))
            s, t = sim.survey, sim.truth
            for on in (False, True):
                r = LsqCalibrator(ship_motion=on, sigma_range_m=0.5, sigma_angle_deg=0.1).fit(
                    s, t["transponder_n"], t["lever_arm_b"]).result_
                _row(f"{name} lsq " + ("two-leg" if on else "one-pose"), kn, (r.alpha_deg, r.beta_deg, r.gamma_deg),
                     sc.misalignment_deg, r.transponder_n, t["transponder_n"], s, t["lever_arm_b"])
                print(f"{'':<26}          rejected of {len(s)}: {r.rejected['by_reason']}")


def boxin():
    prof = layered_profile("strong", max_depth_m=4100.0)
    T = (0.0, 0.0, -4000.0)
    for kn in (2.0, 5.0):
        sc = PingScenario([PingTransponder("T", T, 0.0)], radii_m=(0.0, 1500.0, 3000.0), speed_mps=kn * KN,
                          pings_per_circle=240)
        p = simulate_pings(sc, prof, np.random.default_rng(1)).pings
        one = replace(p, p_rx=p.p_tx.copy(), attitude_rx=p.attitude_tx.copy(),
                      meta={**p.meta, "receive_pose_given": False})
        for name, pings, on in (("receive poses given", p, True), ("transmit only, one pose", one, False),
                                ("transmit only, interpolated", one, True)):
            r = BoxIn(ship_motion=on, reject_sigma=None).fit(pings, prof, sc.lever_arm_b).result_
            d = np.subtract(r.transponders[0].transponder_n, T)
            print(f"box-in 4 km {name:<28} {kn:>3.0f} kn  dT (E, N, U) = {d[0]:+.4f} {d[1]:+.4f} {d[2]:+.4f} m  "
                  f"rejected {r.rejected['by_reason']}")


def noisy(trials: int = 60):
    est: dict[bool, list] = {True: [], False: []}
    sig: dict[bool, list] = {True: [], False: []}
    for k in range(trials):
        sc = chen2013_trial(ship_motion=True, lines=[replace(ln, speed_mps=3 * KN) for ln in chen2013_lines()[::2]])
        sim = simulate_survey(sc, np.random.default_rng(1000 + k))
        t = sim.truth
        for on in (True, False):
            r = LsqCalibrator(ship_motion=on).fit(sim.survey, t["transponder_n"], t["lever_arm_b"]).result_
            est[on].append(np.subtract([r.alpha_deg, r.beta_deg, r.gamma_deg], sc.misalignment_deg))
            sig[on].append([r.sigma["alpha_deg"], r.sigma["beta_deg"], r.sigma["gamma_deg"]])
    for on in (True, False):
        e, s = np.array(est[on]), np.array(sig[on])
        print(f"{trials} trials, {'two-leg' if on else 'one-pose'} model: mean error (alpha, beta, gamma) "
              f"{np.round(e.mean(0), 4)} deg, mean 1-sigma {np.round(s.mean(0), 4)} deg, "
              f"spread / sigma {np.round(e.std(0, ddof=1) / s.mean(0), 2)}")


def cost(n: int = 200_000) -> None:
    """CPU and memory of the fit on bench_lsq_scale.py's lines, each model on its own fixes
    (one-pose fixes for the one-pose model), then the one-pose model on two-leg fixes; each
    in a fresh process."""
    import subprocess
    import sys
    for data, model in (("off", "off"), ("on", "on"), ("on", "off")):
        out = subprocess.run([sys.executable, __file__, "--cost-child", str(n), data, model],
                             capture_output=True, text=True, check=True).stdout
        print(out.strip())


def _cost_child(n: int, data_two_leg: bool, on: bool) -> None:
    import os
    import sys
    import tempfile
    import time
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_lsq_scale import _rss_kb, child_simulate

    from usblcal.read.survey import Survey
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "s.npz")
        child_simulate(n, path, ship_motion=data_two_leg)
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
    survey = Survey(time=d["time"], line=d["line"], p_n=d["p_n"], heading=d["heading"], pitch=d["pitch"],
                    roll=d["roll"], r_t=d["r_t"], source="bench")
    loaded = _rss_kb("VmRSS") / 1024
    with open("/proc/self/clear_refs", "w") as f:      # reset the high-water mark (Linux)
        f.write("5")
    c0 = time.process_time()
    r = LsqCalibrator(ship_motion=on).fit(survey, d["transponder_n"], d["lever_arm_b"]).result_
    cpu = time.process_time() - c0
    peak = _rss_kb("VmHWM") / 1024
    print(f"{n} {'two-leg' if data_two_leg else 'one-pose'} fixes, {'two-leg' if on else 'one-pose'} model: "
          f"{cpu:.1f} s of CPU, "
          f"{r.iterations} iterations, memory {loaded:.0f} MB before the fit, peak {peak:.0f} MB, "
          f"rejected {r.rejected['by_reason']}")


if __name__ == "__main__":
    import sys
    if sys.argv[1:2] == ["--cost"]:
        cost()
        sys.exit(0)
    if sys.argv[1:2] == ["--cost-child"]:
        _cost_child(int(sys.argv[2]), sys.argv[3] == "on", sys.argv[4] == "on")
        sys.exit(0)
    usbl()
    usbl_4km()
    boxin()
    noisy()
