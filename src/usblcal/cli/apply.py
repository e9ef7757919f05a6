"""``usblcal apply SURVEY --calibration RESULT.json``: georeference every fix with a calibration.

The whole calibration is applied, as ``verify`` and ``report`` apply it: the angles, the
lever arm and transponder it used or solved, a solved range scale and latency, and the
sound-velocity profile its fixes went through (:class:`usblcal.calibration.Calibration`).
``--transponder`` / ``--lever-arm`` override the result's (said in the output).
"""

from __future__ import annotations

import polars as pl

from ..api import load_calibration
from ..calibration import Calibration
from ..read.survey import read_survey
from ..report.tables import positioning_table
from ._args import add_comment_arg, angles, comment_prefix, input_file, lever_arm, output, position
from ._output import shown, write_table


def register(sub):
    p = sub.add_parser("apply", help="georeference fixes with a calibration; positioning before/after",
                       description=__doc__)
    p.add_argument("survey", type=input_file, help="survey table (CSV or Parquet, see docs/survey-table.md)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--calibration", type=input_file, metavar="RESULT.json", help="a result written by usblcal calibrate --json")
    g.add_argument("--angles", type=angles, metavar="A,B,G", help="alpha,beta,gamma in degrees (conventions.md) "
                   "with --transponder and --lever-arm (no scale, latency or profile)")
    p.add_argument("--transponder", type=position, metavar="E,N,U",
                   help="transponder in the survey's grid, U up (default: the result's)")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z",
                   help="GNSS antenna -> transceiver in the body frame, m (default: the result's; 0,0,0 with --angles)")
    p.add_argument("--levelled", action="store_true",
                   help="x, y, z are levelled head-up fixes: undo the levelling with each row's pitch and roll")
    p.add_argument("--out", type=output(stdout=True, table=True),
                   help="write the georeferenced transponder positions (CSV or Parquet; '-': CSV to standard output)")
    add_comment_arg(p)
    return p


def calibration_of(args, path_attr: str = "calibration") -> Calibration:
    """The calibration of --calibration RESULT.json (or --angles), with --transponder and
    --lever-arm overriding its own; the overrides are said on the terminal."""
    from . import UsageError
    path = getattr(args, path_attr, None)
    if path:
        cal = load_calibration(path)
        for opt, given, own in (("--transponder", args.transponder, cal.transponder_n),
                                ("--lever-arm", args.lever_arm, cal.lever_arm_b)):
            if given is not None and own is not None and tuple(given) != tuple(own):
                print(f"note: {opt} {','.join(f'{v:g}' for v in given)} replaces the result's "
                      f"{','.join(f'{v:g}' for v in own)}")
        cal = cal.with_geometry(transponder_n=args.transponder, lever_arm_b=args.lever_arm)
    else:
        cal = Calibration(misalignment_deg=args.angles, transponder_n=args.transponder,
                          lever_arm_b=args.lever_arm or (0.0, 0.0, 0.0))
    if cal.transponder_n is None:
        raise UsageError(f"{path or '--angles'}: no transponder position; give --transponder E,N,U")
    return cal


def run(args) -> int:
    cal = calibration_of(args)
    survey = read_survey(args.survey, levelled=args.levelled, comment_prefix=comment_prefix(args))
    before = cal.positioning(survey, calibrated=False)
    after = cal.positioning(survey)
    print(f"usblcal apply: {cal!r} to {len(survey)} fixes")
    print(positioning_table(before, after))
    if args.out:
        P, ok = cal.georeference(survey)
        df = pl.DataFrame({"time": survey.time, "line": survey.line.astype(str), "easting": P[:, 0],
                           "northing": P[:, 1], "height": P[:, 2]})
        if not ok.all():
            df = df.with_columns(pl.Series("has_position", ok))
            print(f"note: {int((~ok).sum())} fixes have no position through the profile (has_position false)")
        write_table(df, args.out)
        print(f"wrote {shown(args.out)}")
    return 0
