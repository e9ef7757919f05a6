"""``usblcal apply SURVEY --calibration RESULT.json``: georeference every fix with a calibration."""

from __future__ import annotations

import polars as pl

from ..api import load_calibration
from ..frames import misalignment2C_bt
from ..read.survey import read_survey
from ..geometry import georeference_survey, positioning_stats
from ..report.tables import positioning_table
from ._args import add_comment_arg, angles, comment_prefix, input_file, output
from ._output import shown, write_table
from .calibrate import add_survey_args


def register(sub):
    p = sub.add_parser("apply", help="georeference fixes with a calibration; positioning before/after",
                       description=__doc__)
    add_survey_args(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--calibration", type=input_file, metavar="RESULT.json", help="a result written by usblcal calibrate --json")
    g.add_argument("--angles", type=angles, metavar="A,B,G", help="alpha,beta,gamma in degrees (conventions.md)")
    p.add_argument("--out", type=output(stdout=True, table=True),
                   help="write the georeferenced transponder positions (CSV or Parquet; '-': CSV to standard output)")
    return p


def run(args) -> int:
    survey = read_survey(args.survey, levelled=args.levelled, comment_prefix=comment_prefix(args))
    angles = load_calibration(args.calibration) if args.calibration else args.angles
    C_bt = misalignment2C_bt(*angles)
    before = positioning_stats(survey, args.transponder, args.lever_arm, None)
    after = positioning_stats(survey, args.transponder, args.lever_arm, C_bt)
    print(f"usblcal apply: alpha={angles[0]:.4f} beta={angles[1]:.4f} gamma={angles[2]:.4f} deg to {len(survey)} fixes")
    print(positioning_table(before, after))
    if args.out:
        P = georeference_survey(survey, args.lever_arm, C_bt)
        df = pl.DataFrame({"time": survey.time, "line": survey.line.astype(str), "easting": P[:, 0],
                           "northing": P[:, 1], "height": P[:, 2]})
        write_table(df, args.out)
        print(f"wrote {shown(args.out)}")
    return 0
