"""``usblcal simulate``: write a simulated survey table and its truth JSON."""

from __future__ import annotations

from dataclasses import replace

from .. import _check
from .._io import write_json_atomic, write_table_atomic
from ._args import (
    add_comment_arg,
    add_svp_extend_arg,
    add_table_args,
    angles,
    as_output,
    input_file,
    integer,
    lever_arm,
    line_extent,
    number,
    output_file,
    output_table,
    read_table,
    svp_reading,
)
from ._commands import add_command
from .calibrate import add_fix_model_args


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--out", required=True, type=output_table, help="survey table to write (.csv or .parquet)")
    p.add_argument("--truth", type=output_file, help="truth JSON to write (default: OUT with .truth.json)")
    p.add_argument("--scenario", choices=["seed"], default="seed", help="the seed's sea trial (8 lines at 297 m)")
    p.add_argument("--seed", type=integer(_check.SEED), default=0, help="random seed (numpy Generator)")
    p.add_argument("--misalignment", type=angles, metavar="A,B,G", help="true alpha,beta,gamma (deg)")
    p.add_argument("--depth", type=number(_check.DEPTH_M), metavar="M",
                   help="transponder depth below the sea surface (default 297.09)")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z", help="antenna -> transceiver, body frame (m)")
    p.add_argument("--noise-free", action="store_true", help="no instrument noise")
    p.add_argument("--outliers", type=number(_check.FRACTION), default=0.0, metavar="FRACTION",
                   help="fraction of gross outliers")
    p.add_argument("--line-extent", type=line_extent, metavar="START,END",
                   help="run every line from START to END m along its course from the closest approach to the "
                        "transponder (default -300,300; e.g. -400,800 for unbalanced lines)")
    g = p.add_argument_group("fixes through a water column (docs/sound-speed.md)")
    g.add_argument("--svp", type=input_file, metavar="SVP.csv", help="form the fixes through this sound-velocity "
                   "profile (depth m down, speed m/s), as a USBL without ray-bending compensation does")
    add_fix_model_args(g)
    add_svp_extend_arg(g)
    add_comment_arg(p)
    add_table_args(p, main=None, svp=True)
    return p


def truth_path(out) -> str:
    """The default truth JSON of a table OUT: OUT with .truth.json."""
    return str(out).rsplit(".", 1)[0] + ".truth.json"


def prepare(args) -> None:
    if not args.truth:
        args.truth = as_output(truth_path(args.out))


def run(args) -> int:
    import numpy as np

    from ..read.svp import read_svp
    from ..simulate import NOISE_FREE, Noise, seed_trial, simulate_survey
    from .calibrate import fix_model
    noise = NOISE_FREE if args.noise_free else Noise(outlier_fraction=args.outliers)
    overrides = {}
    if args.misalignment:
        overrides["misalignment_deg"] = args.misalignment
    if args.lever_arm:
        overrides["lever_arm_b"] = args.lever_arm
    if args.depth is not None:
        if not args.depth > 0:
            raise ValueError(f"--depth must be positive, got {args.depth}")
        e, n, _ = seed_trial().transponder_n
        overrides["transponder_n"] = (e, n, -args.depth)
    svp = read_table(read_svp, str(args.svp), args.svp, **svp_reading(args)) if args.svp else None
    if svp is not None:
        from .boxin import print_profile_notes
        print_profile_notes(args, svp)
    model = fix_model(args, svp)
    if model is not None:
        overrides["refraction"] = model
    sc = seed_trial(noise=noise, **overrides)
    if args.line_extent:
        sc.lines = [replace(ln, start_m=args.line_extent[0], end_m=args.line_extent[1]) for ln in sc.lines]
    sim = simulate_survey(sc, np.random.default_rng(args.seed))
    write_table_atomic(sim.survey.to_frame(), args.out)
    truth = args.truth or truth_path(args.out)
    write_json_atomic(truth, sim.truth)
    t = sim.truth
    print(f"wrote {args.out} ({t['n_fixes']} fixes, {len(sim.survey.line_labels)} lines, {t['n_outliers']} outliers) "
          f"and {truth}")
    print(f"truth: alpha={t['alpha_deg']} beta={t['beta_deg']} gamma={t['gamma_deg']} deg; "
          f"transponder {','.join(map(str, t['transponder_n']))}; lever arm {','.join(map(str, t['lever_arm_b']))}")
    return 0
