"""``usblcal simulate``: write a simulated survey table and its truth JSON."""

from __future__ import annotations

import argparse

from .. import _check
from .._io import write_json_atomic, write_table_atomic
from ..simulate.names import ATTITUDE_TELEGRAMS, FIXES_FORM_NAMES, NOISE_NAMES, OLD_NAMES, PATTERNS, TELEGRAM_FAMILIES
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
from ._grid import add_grid_args, grid_place_of
from ._output import truth_path
from ._renamed import renamed_value
from ._sound import add_fix_model_args, fix_model, print_profile_notes


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--out", required=True, type=output_table, help="survey table to write (.csv or .parquet)")
    p.add_argument("--truth", type=output_file, help="truth JSON to write (default: OUT with .truth.json)")
    p.add_argument("--scenario", choices=["chen2013"], default="chen2013", type=renamed_value("--scenario", OLD_NAMES),
                   help="chen2013: the Chen 2013 sea trial: its transponder, misalignment and lever arm (default)")
    g = p.add_argument_group("the pattern sailed (docs/simulate.md, 'Field patterns')")
    g.add_argument("--pattern", choices=PATTERNS, default="lines",
                   help="lines: the 8 lines of the Chen 2013 sea trial; spin: one station over the transponder; "
                        "cardinal: 4 stations N/E/S/W; box: 4 lines round the transponder; star: lines through it "
                        "(default lines)")
    g.add_argument("--size", type=number(_check.DISTANCE_M), metavar="M",
                   help="the pattern's size: lines' and star's half-length (default 300 m x depth / 297.09 m, and "
                        "the depth), the cardinal stations' offset and the box's half side (default depth / 2)")
    g.add_argument("--headings", type=integer(_check.Range(2, 72)), metavar="N",
                   help="headings of each station (spin 8, cardinal 4) or lines of a star (8)")
    g.add_argument("--station-fixes", type=integer(_check.Range(2, 100_000)), metavar="N",
                   help="fixes at each heading of a station (default 100)")
    g = p.add_argument_group("what the system outputs")
    g.add_argument("--current-alignment", metavar="heading=H,pitch=P,roll=R",
                   help="the alignment entered in the USBL system (deg, in --current-system's convention): the "
                        "system applies it to every fix before output; a name left out is 0")
    g.add_argument("--current-system", default="usblcal", metavar="NAME",
                   help="the convention of --current-alignment: usblcal (alpha,beta,gamma; heading,pitch,roll "
                        "stand for them), kongsberg, sonardyne, qinsy, eiva (default usblcal)")
    g.add_argument("--fixes", choices=FIXES_FORM_NAMES, default="raw",
                   help="the fixes' form in the table: raw transceiver-frame x,y,z; levelled head-up x,y,z; "
                        "north-up fix_east,fix_north,fix_up; or the transponder position fix_easting,fix_northing,"
                        "fix_height (default raw)")
    add_grid_args(g, "the table", "calibrate it with --crs EPSG (fixes raw, levelled or position)")
    p.add_argument("--seed", type=integer(_check.SEED), default=0, help="random seed (numpy Generator)")
    p.add_argument("--misalignment", type=angles, metavar="A,B,G", help="true alpha,beta,gamma (deg)")
    p.add_argument("--depth", type=number(_check.DEPTH_M), metavar="M",
                   help="transponder depth below the sea surface (default 297.09)")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z", help="antenna -> transceiver, body frame (m)")
    p.add_argument("--ship-motion", action=argparse.BooleanOptionalAction, default=False,
                   help="the ship moves during the ping: a fix's range is the mean of its transmit and receive legs "
                        "(default --no-ship-motion: both legs from the receive pose; docs/simulate.md)")
    p.add_argument("--noise", choices=NOISE_NAMES, default="field", type=renamed_value("--noise", OLD_NAMES),
                   help="instrument noise: field (a present-day survey spread), chen2013 (the Chen 2013 sea trial's) "
                        "or none (default field; docs/simulate.md)")
    p.add_argument("--noise-free", action="store_true", help="no instrument noise (the same as --noise none)")
    p.add_argument("--outliers", type=number(_check.FRACTION), default=0.0, metavar="FRACTION",
                   help="fraction of gross outliers")
    p.add_argument("--line-extent", type=line_extent, metavar="START,END",
                   help="run every line from START to END m along its course from the closest approach to the "
                        "transponder (default -300,300; e.g. -400,800 for unbalanced lines)")
    g.add_argument("--telegrams", choices=TELEGRAM_FAMILIES, metavar="FAMILY",
                   help="also write the survey as a raw log that usblcal ingest reads: OUT with .log, and the legs "
                        "as line windows, OUT with .windows.csv; FAMILY: " + ", ".join(TELEGRAM_FAMILIES) +
                        " (docs/simulate.md gives each one's telegrams)")
    g.add_argument("--attitude-telegrams", choices=ATTITUDE_TELEGRAMS, metavar="NAME",
                   help="with --telegrams: the heading and attitude telegrams instead of the family's: "
                        + ", ".join(ATTITUDE_TELEGRAMS) + " (em3000: a binary file, OUT with .em3000.bin)")
    g = p.add_argument_group("fixes through a water column (docs/sound-speed.md)")
    g.add_argument("--svp", type=input_file, metavar="SVP.csv", help="form the fixes through this sound-velocity "
                   "profile (depth m down, speed m/s), as a USBL without ray-bending compensation does")
    add_fix_model_args(g)
    add_svp_extend_arg(g)
    add_comment_arg(p)
    add_table_args(p, main=None, svp=True)
    return p


def log_path(out) -> str:
    """The raw log of ``--telegrams`` beside a table OUT: OUT with .log."""
    return str(out).rsplit(".", 1)[0] + ".log"


def paths(args) -> tuple[list, list]:
    """The outputs no option types: the raw log and its line windows (``--telegrams``)."""
    if not args.telegrams:
        return [], []
    from ..simulate.telegrams import em3000_file, windows_file
    log = log_path(args.out)
    out = [("--telegrams (log)", log), ("--telegrams (line windows)", windows_file(log))]
    if args.attitude_telegrams == "em3000":
        out.append(("--attitude-telegrams em3000", em3000_file(log)))
    return [], out


def prepare(args) -> None:
    if not args.truth:
        args.truth = as_output(truth_path(args.out))


def _check_args(args) -> None:
    """Settings that only make sense together, checked before anything is simulated."""
    from ..simulate import alignment_values
    if args.noise_free and args.noise not in ("field", "none"):
        raise ValueError(f"--noise-free and --noise {args.noise} contradict each other")
    if args.current_alignment is not None:
        alignment_values(args.current_alignment, args.current_system)
    elif args.current_system != "usblcal":
        raise ValueError("--current-system says how to read --current-alignment: give the alignment too")
    if args.attitude_telegrams and not args.telegrams:
        raise ValueError("--attitude-telegrams says which attitude telegrams the raw log holds: give --telegrams too")
    if args.crs is not None and args.telegrams:
        raise ValueError("--crs and --telegrams: a raw log holds latitude and longitude, not a grid (ingest projects "
                         "it: docs/ingest.md); give one")


def run(args) -> int:
    import numpy as np

    from ..read.svp import read_svp
    from ..simulate import field_output, field_scenario, simulate_survey
    _check_args(args)
    overrides = {}
    if args.misalignment:
        overrides["misalignment_deg"] = args.misalignment
    if args.lever_arm:
        overrides["lever_arm_b"] = args.lever_arm
    overrides["ship_motion"] = bool(args.ship_motion)
    svp = read_table(read_svp, str(args.svp), args.svp, **svp_reading(args)) if args.svp else None
    if svp is not None:
        print_profile_notes(args, svp)
    model = fix_model(args, svp)
    if model is not None:
        overrides["refraction"] = model
    sc = field_scenario(args.pattern, args.depth, size_m=args.size, headings=args.headings,
                        station_fixes=args.station_fixes, noise="none" if args.noise_free else args.noise,
                        line_extent_m=args.line_extent, outlier_fraction=args.outliers, **overrides)
    sim = simulate_survey(sc, np.random.default_rng(args.seed))
    place = grid_place_of(args)
    if place is None:
        out = field_output(sim, current_alignment=args.current_alignment, system=args.current_system, fixes=args.fixes)
    else:
        from ..simulate.grid import field_output_in_grid
        out = field_output_in_grid(sim, args.crs, *place, current_alignment=args.current_alignment,
                                   system=args.current_system, fixes=args.fixes)
    write_table_atomic(out.table, args.out)
    truth = args.truth or truth_path(args.out)
    write_json_atomic(truth, out.truth)
    t = out.truth
    if args.telegrams:
        from ..simulate.telegrams import write_telegram_log
        lp = log_path(args.out)
        log = write_telegram_log(lp, out, args.telegrams, attitude=args.attitude_telegrams)
        print(f"wrote {lp} ({len(log.lines)} lines, {args.telegrams}) and its line windows; read it with:\n"
              f"  usblcal ingest {lp} --out SURVEY.csv {' '.join(log.ingest_args)}")
    print(f"wrote {args.out} ({t['n_fixes']} fixes, {len(sim.survey.line_labels)} legs of pattern {args.pattern}, "
          f"{t['n_outliers']} outliers, {args.fixes} fixes) and {truth}")
    print(f"truth: alpha={t['alpha_deg']} beta={t['beta_deg']} gamma={t['gamma_deg']} deg; "
          f"transponder {','.join(map(str, t['transponder_n']))}; lever arm {','.join(map(str, t['lever_arm_b']))}")
    if t["current_alignment"] is not None:
        vals = ", ".join(f"{k}={v:g}" for k, v in t["current_alignment"]["values_deg"].items())
        res = ", ".join(f"{v:.4f}" for v in t["residual_deg"])
        print(f"the system applied {vals} ({t['current_alignment']['system']}); a calibration of these fixes "
              f"should find alpha,beta,gamma = {res} deg")
    return 0
