"""How wrong are the straight-line sound-speed models? Measured against ray tracing.

Run: /work/venv/bin/python benchmarks/boxin_model_errors.py
Profile: usblcal.simulate.pings.layered_profile('strong') (a 60 m/s thermocline over
~150 m, a sound-channel minimum near 900 m, pressure gradient below). Transducer 6 m deep.

Table 1: one-way range error (m) = (model time - ray-traced time) x harmonic-mean speed, at
horizontal offsets that are multiples of the depth. 'constant' uses the harmonic mean speed
of the whole profile (one number for the job), 'harmonic' the harmonic mean between the two
depths (exact for a vertical ray).

Table 2: box-in position error (mm, worst of E, N, U) on noise-free ray-traced pings when the
solver uses each model, with the turn-around delay and the sound-speed scale free (they
absorb part of the model error), circles at 0, 0.5 and 1 x depth.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.correct.soundspeed import make_model, mean_slowness  # noqa: E402
from usblcal.estimate.boxin import BoxIn  # noqa: E402
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings  # noqa: E402

PROFILE = layered_profile("strong")
DEPTHS = (60.0, 300.0, 1000.0, 2000.0)
OFFSETS = (0.0, 0.25, 0.5, 1.0, 2.0)


def table1():
    rt = make_model("raytrace", PROFILE)
    print("Table 1: one-way range error of the straight-line models against ray tracing (m)")
    print(f"{'depth m':>8} {'model':>9} " + " ".join(f"{f'X={k:g}D':>9}" for k in OFFSETS))
    for D in DEPTHS:
        A = np.array([[k * D, 0.0, -6.0] for k in OFFSETS])
        B = np.array([[0.0, 0.0, -D]])
        t_rt = rt.one_way(A, B).time_s
        c_h = 1.0 / mean_slowness(PROFILE, 6.0, D)[0]
        for name in ("constant", "harmonic"):
            t = make_model(name, PROFILE).one_way(A, B).time_s
            print(f"{D:>8.0f} {name:>9} " + " ".join(f"{v:>9.3f}" for v in (t - t_rt) * c_h))


def table2():
    print("\nTable 2: box-in error on noise-free ray-traced pings, bias and scale free (mm, worst axis)")
    print(f"{'depth m':>8} " + " ".join(f"{m:>10}" for m in ("constant", "harmonic", "raytrace")))
    for D in (60.0, 300.0, 1500.0):
        sc = PingScenario([PingTransponder("T", (0.0, 0.0, -D), 0.01)], radii_m=(0.0, 0.5 * D, 1.0 * D),
                          pings_per_circle=40)
        sim = simulate_pings(sc, PROFILE, np.random.default_rng(0))
        row = []
        for name in ("constant", "harmonic", "raytrace"):
            r = BoxIn(sound_model=name, solve_travel_time_bias=True, solve_sound_speed_scale=True,
                      reject_sigma=None).fit(sim.pings, PROFILE, sc.lever_arm_b).result_
            row.append(np.max(np.abs(np.subtract(r.transponders[0].transponder_n, (0.0, 0.0, -D)))) * 1e3)
        print(f"{D:>8.0f} " + " ".join(f"{v:>10.1f}" for v in row))


def table3():
    """Thinning a dense cast (SoundSpeedProfile.thinned): samples kept and the worst one-way
    range error against ray tracing through the full cast (offsets 0-2 x depth, depths 60-2000 m)."""
    from usblcal.correct.soundspeed import RayTrace
    from usblcal.read.svp import SoundSpeedProfile
    z = np.arange(0.0, 2501.0, 1.0)
    smooth = PROFILE.speed_at(z)
    noisy = smooth + 0.05 * np.random.default_rng(1).standard_normal(len(z))
    A = np.array([[k * d, 0.0, -6.0] for d in DEPTHS for k in (0.0, 0.5, 1.0, 2.0)])
    B = np.array([[0.0, 0.0, -d] for d in DEPTHS for k in (0.0, 0.5, 1.0, 2.0)])
    print("\nTable 3: thinning a 1 m cast (2501 samples): samples kept, worst one-way range error (mm)")
    print(f"{'tol m/s':>8} {'smooth cast':>18} {'cast + 0.05 m/s noise':>24}")
    for tol in (0.01, 0.05, 0.1, 0.2, 0.5):
        cells = []
        for c in (smooth, noisy):
            cast = SoundSpeedProfile(z, c)
            ref = RayTrace(cast).one_way(A, B).time_s
            th = cast.thinned(tol)
            err = np.max(np.abs(RayTrace(th).one_way(A, B).time_s - ref)) / mean_slowness(cast, 6.0, 1000.0)[0]
            cells.append(f"{len(th):>6} {err * 1e3:>8.2f}")
        print(f"{tol:>8g} {cells[0]:>18} {cells[1]:>24}")


if __name__ == "__main__":
    table1()
    table2()
    table3()
