"""Box-in solve time against the number of pings (ray tracing through the strong profile).

Run: /work/venv/bin/python benchmarks/bench_boxin.py
Each row: one transponder at 1500 m, circles at 0, 750, 1500 and 2500 m, 20 us noise, bias
and scale free; the time of BoxIn.fit (robust fit, rejection, refit, covariance) and the
one-way eigenrays it traced per second.
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import usblcal.correct.soundspeed as ss  # noqa: E402
from usblcal.estimate.boxin import BoxIn  # noqa: E402
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings  # noqa: E402


def main():
    prof = layered_profile("strong")
    calls = {"rays": 0}
    orig = ss.RayTrace.one_way

    def counted(self, A, B, surface_height=0.0):
        out = orig(self, A, B, surface_height)
        calls["rays"] += len(out.time_s)
        return out

    ss.RayTrace.one_way = counted
    print(f"{'pings':>7} {'fit s':>7} {'rays traced':>12} {'rays/s':>9} {'depth err mm':>13} {'sigma mm':>9}")
    for per_circle in (50, 250, 1000):
        sc = PingScenario([PingTransponder("T", (0.0, 0.0, -1500.0), 0.01)], radii_m=(0.0, 750.0, 1500.0, 2500.0),
                          pings_per_circle=per_circle, sigma_travel_time_s=2e-5)
        sim = simulate_pings(sc, prof, np.random.default_rng(0))
        calls["rays"] = 0
        t = time.perf_counter()
        r = BoxIn(fit_bias=True, fit_scale=True, sigma_travel_time_s=2e-5).fit(sim.pings, prof, sc.lever_arm_b).result_
        dt = time.perf_counter() - t
        f = r.transponders[0]
        print(f"{len(sim.pings):>7} {dt:>7.2f} {calls['rays']:>12} {calls['rays'] / dt:>9.0f} "
              f"{(f.transponder_n[2] + 1500.0) * 1e3:>13.1f} {f.sigma_n_m[2] * 1e3:>9.1f}")


if __name__ == "__main__":
    main()
