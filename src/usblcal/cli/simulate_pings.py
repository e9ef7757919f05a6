"""``usblcal simulate-pings``: write simulated box-in pings, their sound-velocity profile and truth."""

from __future__ import annotations

import argparse

from .. import _check
from .._io import write_json_atomic, write_table_atomic
from .._text import comma_fields
from ._args import as_output, integer, lever_arm, number, output_file, output_table, position
from ._commands import add_command
from ._grid import add_grid_args, grid_place_of
from ._output import truth_path

_RADIUS = _check.Range(0.0, 1e5, unit="m")


def _radii(text: str) -> tuple[float, ...]:
    """argparse type: 'R1,R2,...' circle radii, m (0: over the transponder)."""
    out = []
    for part in comma_fields(text):
        try:
            v = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated radii in m, got {text!r}") from None
        why = _RADIUS.problem(v)
        if why is not None:
            raise argparse.ArgumentTypeError(f"radius {part} {why}, got {text!r}")
        out.append(v)
    return tuple(out)


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--out", required=True, type=output_table, help="ping table to write (.csv or .parquet)")
    p.add_argument("--svp-out", required=True, type=output_table,
                   help="sound-velocity profile to write (CSV: depth, speed)")
    p.add_argument("--truth", type=output_file, help="truth JSON to write (default: OUT with .truth.json)")
    p.add_argument("--transponder", type=position, default=(0.0, 0.0, -1500.0), metavar="E,N,U",
                   help="transponder position (default 0,0,-1500)")
    p.add_argument("--radii", type=_radii, default=(0.0, 750.0, 1500.0), metavar="R1,R2,...",
                   help="circle radii about it, m")
    p.add_argument("--lever-arm", type=lever_arm, default=(1.5, -2.0, -6.0), metavar="X,Y,Z",
                   help="true lever arm (b), m")
    p.add_argument("--turnaround", type=number(_check.Range(0.0, 10.0, unit="s")), default=0.0, metavar="S",
                   help="true turn-around delay, s")
    p.add_argument("--scale", type=number(_check.Range(0.5, 2.0)), default=1.0, help="true sound speed / profile speed")
    p.add_argument("--noise", type=number(_check.Range(0.0, 1.0, unit="s")), default=0.0, metavar="S",
                   help="two-way time noise sigma, s")
    p.add_argument("--outliers", type=number(_check.FRACTION), default=0.0, metavar="FRACTION",
                   help="fraction of late (multipath) replies")
    add_grid_args(p, "the pings", "box them in with boxin --crs EPSG")
    p.add_argument("--seed", type=integer(_check.SEED), default=0, help="random seed (numpy Generator)")
    return p


def prepare(args) -> None:
    if not args.truth:
        args.truth = as_output(truth_path(args.out))


def run(args) -> int:
    import numpy as np

    from ..simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
    radii = tuple(args.radii)
    sc = PingScenario([PingTransponder("T1", args.transponder, args.turnaround)], radii_m=radii,
                      lever_arm_b=args.lever_arm, speed_scale=args.scale, sigma_travel_time_s=args.noise,
                      outlier_fraction=args.outliers)
    depth = max(2500.0, 1.2 * (-args.transponder[2]))
    profile = layered_profile("strong", max_depth_m=depth)
    sim = simulate_pings(sc, profile, np.random.default_rng(args.seed))
    place = grid_place_of(args)
    if place is not None:
        from ..simulate.grid import pings_in_grid
        sim = pings_in_grid(sim, args.crs, *place)
    write_table_atomic(sim.pings.to_frame(), args.out)
    write_table_atomic(profile.to_frame(), args.svp_out)
    truth = args.truth or truth_path(args.out)
    write_json_atomic(truth, sim.truth)
    print(f"wrote {args.out} ({sim.truth['n_pings']} pings, {sim.truth['n_outliers']} outliers), {args.svp_out} "
          f"({len(profile)} samples) and {truth}")
    return 0
