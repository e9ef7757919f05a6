"""``usblcal apply SURVEY --calibration RESULT.json``: georeference every fix with a calibration."""

from __future__ import annotations

import polars as pl

from ..api import load_calibration
from ..frames import misalignment2C_bt
from ..report.positioning import georeference_survey, positioning_stats
from ..report.tables import positioning_table
from ._args import angles, input_file, output
from ._output import shown, write_table
from .calibrate import add_survey_args, read_survey_of


def register(sub):
    p = sub.add_parser("apply", help="georeference fixes with a calibration; positioning before/after",
                       description=__doc__)
    add_survey_args(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--calibration", type=input_file, metavar="RESULT.json", help="a result written by usblcal calibrate --json")
    g.add_argument("--angles", type=angles, metavar="A,B,G", help="alpha,beta,gamma in degrees (conventions.md)")
    p.add_argument("--out", type=output(stdout=True, table=True),
                   help="write the georeferenced transponder positions (CSV or Parquet; '-': CSV to standard output), "
                        "with the survey's columns not used carried through after them")
    return p


#: The columns of ``apply --out`` before the survey's own columns that were carried through.
OUT_COLUMNS = ("time", "line", "easting", "northing", "height")


def with_extra_columns(df: pl.DataFrame, survey) -> pl.DataFrame:
    """``df`` (one row per fix of ``survey``) with the survey table's columns that were not
    used appended as read; one whose name is taken (whatever the case) is written as
    ``input_NAME``."""
    extra = survey.meta.get("_extra_columns")
    if extra is None or extra.width == 0 or extra.height != df.height:
        return df
    taken = {c.casefold() for c in df.columns}
    renamed = {}
    for c in extra.columns:
        name = c
        while name.casefold() in taken:
            name = f"input_{name}"
        taken.add(name.casefold())
        renamed[c] = name
    return pl.concat([df, extra.rename(renamed)], how="horizontal")


def run(args) -> int:
    survey = read_survey_of(args, keep_columns=bool(args.out))
    angles = load_calibration(args.calibration) if args.calibration else args.angles
    C_bt = misalignment2C_bt(*angles)
    before = positioning_stats(survey, args.transponder, args.lever_arm, None)
    after = positioning_stats(survey, args.transponder, args.lever_arm, C_bt)
    print(f"usblcal apply: alpha={angles[0]:.4f} beta={angles[1]:.4f} gamma={angles[2]:.4f} deg to {len(survey)} fixes")
    print(positioning_table(before, after))
    if args.out:
        P = georeference_survey(survey, args.lever_arm, C_bt)
        df = pl.DataFrame(dict(zip(OUT_COLUMNS, (survey.time, survey.line.astype(str), P[:, 0], P[:, 1], P[:, 2]))))
        write_table(with_extra_columns(df, survey), args.out)
        print(f"wrote {shown(args.out)}")
    return 0
