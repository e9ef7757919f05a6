"""``usblcal verify SURVEY --calibration RESULT.json``: spin and transit checks of a calibration.

Spin stations (legs that stay within a small area while turning) and pairs of lines run
on opposite courses are found automatically unless --spin / --transit name them. The
transponder, lever arm and any solved range scale come from the result JSON unless given. Exit code 0 when every
check passes, 1 when any fails (or nothing could be checked), 2 on bad input.
"""

from __future__ import annotations

from .._text import comma_fields
from ..verify import VerifyThresholds
from ._args import (
    add_comment_arg,
    add_fixes_args,
    add_limit_arg,
    add_pdf_arg,
    add_table_args,
    add_transponder_args,
    input_result,
    input_table,
    lever_arm,
    output_file,
    output_text,
    thresholds_of,
)
from ._commands import add_command
from ._grid import epsg_code, print_grid
from ._output import shown, write_json
from ._results import calibration_of, load_result
from ._survey import read_survey_of


def _pair(text: str) -> tuple[str, str]:
    parts = comma_fields(text)
    if len(parts) != 2 or not all(parts):
        import argparse
        raise argparse.ArgumentTypeError(f"expected two line labels A,B, got {text!r}")
    return parts[0], parts[1]


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("survey", type=input_table,
                   help="verification survey, CSV or Parquet ('-': stdin)")
    p.add_argument("--calibration", required=True, type=input_result, metavar="RESULT.json",
                   help="a calibrate --json result ('-': stdin)")
    add_transponder_args(p, required=False, what=" (default: the result's)")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z",
                   help="antenna -> transceiver (default: the result's)")
    add_fixes_args(p)
    p.add_argument("--crs", type=epsg_code, metavar="EPSG",
                   help="the survey's grid EPSG (default: result's)")
    p.add_argument("--spin", action="append", metavar="LEG", help="leg to use as a spin check (repeatable)")
    p.add_argument("--transit", action="append", type=_pair, metavar="A,B",
                   help="pair of reciprocal lines (repeatable)")
    add_limit_arg(p, "verify")
    p.add_argument("--json", type=output_text, metavar="OUT", help="write the checks as JSON ('-': standard output)")
    p.add_argument("--report", type=output_file, metavar="OUT.html", help="write the HTML report with the verification")
    add_pdf_arg(p)
    add_comment_arg(p)
    add_table_args(p, main="survey")
    return p


def run(args) -> int:
    from ..verify import verify
    from ._output import shown_input
    cal = calibration_of(args)
    result = load_result(args.calibration)
    th = thresholds_of(args, VerifyThresholds, prefix="th_")
    survey = read_survey_of(args, keep_columns=bool(args.report))
    cal = cal.with_grid(args.crs, survey)
    if cal.grid is not None and result.get("grid") is None:
        result = {**result, "grid": cal.grid}        # the report of --report draws in the same plane
    res = verify(survey, cal, th, spin_legs=args.spin, transit_pairs=args.transit,
                 calibration_survey=result.get("survey_fingerprint"))
    print(f"usblcal verify: {shown_input(args.survey)} ({len(survey)} fixes) with {cal!r} from {args.calibration}")
    print_grid(cal, "transponder")
    print(res.table())
    from ._args import threshold_origins
    checked = {**res.to_dict(), **({"grid": cal.grid} if cal.grid is not None else {}),
               "result_run_id": result.get("run_id"),
               "thresholds_set_by": threshold_origins(args, VerifyThresholds, prefix="th_", group="verify")}
    if args.json:
        write_json(args.json, checked)
        print(f"wrote {shown(args.json)}")
    if args.report or args.pdf:
        from ..report.html import write_report
        write_report(args.report, result, survey, verification=checked, pdf=args.pdf,
                     command=getattr(args, "command_line", None))
        print("wrote " + ", ".join(str(p) for p in (args.report, args.pdf) if p))
    return 0 if res.passed else 1
