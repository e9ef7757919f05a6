"""``usblcal simulate-pings``: write simulated box-in pings, their sound-velocity profile and truth."""

from __future__ import annotations

import numpy as np

from .._io import atomic_path, write_json_atomic
from ..read.pings import write_pings
from ..simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
from ._args import triple


def register(sub):
    p = sub.add_parser("simulate-pings", help="simulate box-in pings with known truth", description=__doc__)
    p.add_argument("--out", required=True, help="ping table to write (.csv or .parquet)")
    p.add_argument("--svp-out", required=True, help="sound-velocity profile to write (CSV: depth, speed)")
    p.add_argument("--truth", help="truth JSON to write (default: OUT with .truth.json)")
    p.add_argument("--transponder", type=triple, default=(0.0, 0.0, -1500.0), metavar="E,N,U",
                   help="transponder position (default 0,0,-1500)")
    p.add_argument("--radii", default="0,750,1500", metavar="R1,R2,...", help="circle radii about it, m")
    p.add_argument("--lever-arm", type=triple, default=(1.5, -2.0, -6.0), metavar="X,Y,Z", help="true lever arm (b), m")
    p.add_argument("--turnaround", type=float, default=0.0, metavar="S", help="true turn-around delay, s")
    p.add_argument("--scale", type=float, default=1.0, help="true sound speed / profile speed")
    p.add_argument("--noise", type=float, default=0.0, metavar="S", help="two-way time noise sigma, s")
    p.add_argument("--outliers", type=float, default=0.0, metavar="FRACTION", help="fraction of late (multipath) replies")
    p.add_argument("--seed", type=int, default=0, help="random seed (numpy Generator)")
    return p


def run(args) -> int:
    radii = tuple(float(v) for v in args.radii.split(","))
    sc = PingScenario([PingTransponder("T1", args.transponder, args.turnaround)], radii_m=radii,
                      lever_arm_b=args.lever_arm, speed_scale=args.scale, sigma_travel_time_s=args.noise,
                      outlier_fraction=args.outliers)
    depth = max(2500.0, 1.2 * (-args.transponder[2]))
    profile = layered_profile("strong", max_depth_m=depth)
    sim = simulate_pings(sc, profile, np.random.default_rng(args.seed))
    write_pings(sim.pings, args.out)
    with atomic_path(args.svp_out) as tmp:
        profile.to_frame().write_csv(tmp)
    truth_path = args.truth or str(args.out).rsplit(".", 1)[0] + ".truth.json"
    write_json_atomic(truth_path, sim.truth)
    print(f"wrote {args.out} ({sim.truth['n_pings']} pings, {sim.truth['n_outliers']} outliers), {args.svp_out} "
          f"({len(profile)} samples) and {truth_path}")
    return 0
