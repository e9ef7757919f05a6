"""``usblcal calibrate SURVEY --transponder=E,N,U``: the seed's line-survey calibration."""

from __future__ import annotations

from ..api import calibrate
from .._io import write_json_atomic
from ..estimate.seed import ROLL_FROM
from ..read.survey import read_survey
from ..report.tables import iteration_table, lines_table, positioning_table
from ._args import triple


def add_survey_args(p, transponder_from: bool = False) -> None:
    p.add_argument("survey", help="survey table (CSV or Parquet, see docs/survey-table.md)")
    g = p.add_mutually_exclusive_group(required=True) if transponder_from else p
    g.add_argument("--transponder", type=triple, required=not transponder_from, metavar="E,N,U",
                   help="known transponder position in the survey's grid, U up (negative below the surface)")
    if transponder_from:
        g.add_argument("--transponder-from", metavar="BOXIN.json",
                       help="take the transponder position from a box-in result (usblcal boxin --json)")
        p.add_argument("--transponder-id", metavar="ID", help="with --transponder-from: which transponder of the box-in")
    p.add_argument("--lever-arm", type=triple, default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="GNSS antenna -> transceiver in the body frame (x starboard, y forward, z up), m")
    p.add_argument("--levelled", action="store_true",
                   help="x, y, z are levelled head-up fixes: undo the levelling with each row's pitch and roll")


def register(sub):
    p = sub.add_parser("calibrate", help="estimate the transceiver misalignment from a line survey",
                       description=__doc__)
    add_survey_args(p, transponder_from=True)
    p.add_argument("--roll-from", choices=ROLL_FROM, default="x",
                   help="roll from mean X (eq 12, default), mean Z (eq 13) or both")
    p.add_argument("--tol", type=float, default=1e-3, metavar="DEG", help="stop when all increments are below (deg)")
    p.add_argument("--max-iter", type=int, default=50, help="iteration limit per line")
    p.add_argument("--json", metavar="OUT", help="write the result (docs/json-result.md) to OUT")
    p.add_argument("--history", action="store_true", help="print every line's iteration history")
    return p


def resolve_transponder(args) -> tuple[float, float, float]:
    """--transponder E,N,U, or the position from --transponder-from BOXIN.json [--transponder-id]."""
    if getattr(args, "transponder_id", None) and not getattr(args, "transponder_from", None):
        from . import UsageError
        raise UsageError("--transponder-id goes with --transponder-from")
    if getattr(args, "transponder_from", None):
        from ..estimate.boxin import load_boxin_transponder
        args.transponder = load_boxin_transponder(args.transponder_from, args.transponder_id)
        print(f"transponder {', '.join(f'{v:.3f}' for v in args.transponder)} from the box-in {args.transponder_from}")
    return args.transponder


def run(args) -> int:
    resolve_transponder(args)
    survey = read_survey(args.survey, levelled=args.levelled)
    cal = calibrate(survey, args.transponder, args.lever_arm, roll_from=args.roll_from, tol_deg=args.tol,
                    max_iter=args.max_iter)
    r = cal.result
    print(f"usblcal calibrate: {args.survey}: {len(survey)} fixes in {len(r.lines)} line(s), method {r.method}")
    print()
    if args.history:
        for ln in r.lines:
            print(iteration_table(ln))
            print()
    print(lines_table(r))
    print()
    print(f"Calibration (mean over lines): alpha = {r.alpha_deg:.4f} deg, beta = {r.beta_deg:.4f} deg, "
          f"gamma = {r.gamma_deg:.4f} deg   [{r.convention.split(':')[0]}: see docs/conventions.md]")
    print()
    print(positioning_table(cal.before, cal.after))
    for w in r.warnings:
        print(f"warning: {w}")
    if args.json:
        write_json_atomic(args.json, cal.to_dict())
        print(f"\nwrote {args.json}")
    return 0
