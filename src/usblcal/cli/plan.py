"""``usblcal plan --pattern chen2013 --depth 300``: the Cramer-Rao bound of each parameter for a
planned pattern, depth and noise model (docs/least-squares.md, "Survey design")."""

from __future__ import annotations

from .. import _check
from ..simulate.names import OLD_NAMES
from ._args import angles, integer, lever_arm, number, output_text
from ._commands import add_command
from ._lsq import add_lsq_model_args, lsq_options
from ._output import shown, write_json
from ._renamed import renamed_value


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--pattern", action="append", metavar="SPEC", type=renamed_value("--pattern", OLD_NAMES),
                   help="a pattern (repeatable; default chen2013)")
    p.add_argument("--depth", type=number(_check.DEPTH_M), default=297.09, metavar="M",
                   help="transponder depth below the surface (m)")
    p.add_argument("--misalignment", type=angles, default=(0.9908, 5.6575, 1.9697), metavar="A,B,G",
                   help="misalignment assumed, deg (matters little)")
    p.add_argument("--lever-arm", type=lever_arm, default=(3.5, -2.0, -7.0), metavar="X,Y,Z", help="lever arm (b, m)")
    p.add_argument("--fix-interval", type=number(_check.FIX_INTERVAL_S), metavar="S",
                   help="seconds between fixes (2 s x depth/297 m)")
    p.add_argument("--seed", type=integer(_check.SEED), default=0, help="seed of the simulated vessel motion")
    p.add_argument("--json", type=output_text, metavar="OUT", help="write the bound as JSON ('-': standard output)")
    p.add_argument("--compare", action="store_true",
                   help="one Markdown table row per --pattern")
    add_lsq_model_args(p.add_argument_group("parameters and noise model"))
    return p


def run(args) -> int:
    from ..design.plan import compare_patterns, cramer_rao, crb_table, plan_scenario
    from ..estimate.lsq import LsqCalibrator
    patterns = args.pattern or ["chen2013"]
    if args.compare:
        print(f"Cramer-Rao bound (1-sigma; deg, m) at {args.depth:g} m depth, noise {args.sigma_range:g} m / "
              f"{args.sigma_angle:g} deg\n")
        print(compare_patterns(patterns, args.depth, LsqCalibrator(**lsq_options(args)), seed=args.seed,
                               misalignment_deg=args.misalignment, lever_arm_b=args.lever_arm,
                               fix_interval_s=args.fix_interval))
        return 0
    sc = plan_scenario(patterns, args.depth, misalignment_deg=args.misalignment, lever_arm_b=args.lever_arm,
                       fix_interval_s=args.fix_interval)
    crb = cramer_rao(sc, LsqCalibrator(**lsq_options(args)), seed=args.seed)
    print(f"usblcal plan: {' + '.join(patterns)} at {args.depth:g} m depth, {len(sc.lines)} leg(s), "
          f"{crb.n_fixes} fixes, noise {args.sigma_range:g} m / {args.sigma_angle:g} deg")
    print()
    print(crb_table(crb))
    for w in crb.warnings:
        print(f"warning: {w}")
    if args.json:
        d = crb.to_dict()
        d["patterns"] = patterns
        write_json(args.json, d)
        print(f"\nwrote {shown(args.json)}")
    return 0
