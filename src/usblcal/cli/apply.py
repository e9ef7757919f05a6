"""``usblcal apply SURVEY --calibration RESULT.json``: georeference every fix with a calibration.

The whole calibration is applied, as ``verify`` and ``report`` apply it: the angles, the
lever arm and transponder it used or solved, a solved range scale and latency, and the
sound-velocity profile its fixes went through (:class:`usblcal.calibration.Calibration`).
``--transponder`` / ``--lever-arm`` override the result's (said in the output).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._args import (
    add_comment_arg,
    add_fixes_args,
    add_table_args,
    add_transponder_args,
    angles,
    input_result,
    input_table,
    lever_arm,
    output,
)
from ._commands import add_command
from ._grid import epsg_code, print_grid
from ._output import shown, write_table
from ._results import calibration_of
from ._survey import read_survey_of

if TYPE_CHECKING:
    import polars as pl


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("survey", type=input_table,
                   help="survey table (CSV or Parquet, see docs/survey-table.md; '-': read it from standard input)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--calibration", type=input_result, metavar="RESULT.json",
                   help="a result written by usblcal calibrate --json ('-': standard input)")
    g.add_argument("--angles", type=angles, metavar="A,B,G", help="alpha,beta,gamma in degrees (conventions.md) "
                   "with --transponder and --lever-arm (no scale, latency or profile)")
    add_transponder_args(p, required=False, what=" (default: the result's)")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z",
                   help="GNSS antenna -> transceiver in the body frame, m (default: the result's; 0,0,0 with --angles)")
    add_fixes_args(p)
    p.add_argument("--crs", type=epsg_code, metavar="EPSG",
                   help="the survey's grid EPSG (default: result's)")
    p.add_argument("--out", type=output(stdout=True, table=True),
                   help="write the georeferenced transponder positions (CSV or Parquet; '-': CSV to standard output), "
                        "with the survey's columns not used carried through after them")
    add_comment_arg(p)
    add_table_args(p, main="survey")
    return p


#: The columns of ``apply --out`` before the survey's own columns that were carried through.
OUT_COLUMNS = ("time", "line", "easting", "northing", "height")


def with_extra_columns(df: pl.DataFrame, survey) -> pl.DataFrame:
    """``df`` (one row per fix of ``survey``) with the survey table's columns that were not
    used appended as read; one whose name is taken (whatever the case) is written as
    ``input_NAME``."""
    import polars as pl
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
    import polars as pl

    from ..report.tables import positioning_table
    cal = calibration_of(args)
    survey = read_survey_of(args, keep_columns=bool(args.out))
    cal = cal.with_grid(args.crs, survey)
    before = cal.positioning(survey, calibrated=False)
    after = cal.positioning(survey)
    print(f"usblcal apply: {cal!r} to {len(survey)} fixes")
    print_grid(cal, "positions")
    print(positioning_table(before, after))
    if args.out:
        P, ok = cal.georeference(survey)
        df = pl.DataFrame(dict(zip(OUT_COLUMNS, (survey.time, survey.line.astype(str), P[:, 0], P[:, 1], P[:, 2]))))
        if not ok.all():
            df = df.with_columns(pl.Series("has_position", ok))
            print(f"note: {int((~ok).sum())} fixes have no position through the profile (has_position false)")
        write_table(with_extra_columns(df, survey), args.out)
        print(f"wrote {shown(args.out)}")
    return 0
