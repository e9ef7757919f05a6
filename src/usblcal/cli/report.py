"""``usblcal report RESULT.json --survey SURVEY``: the calibration report as one HTML file.

The transponder and lever arm are taken from the result JSON (transponder_n,
lever_arm_b) unless --transponder / --lever-arm are given; so are the job's metadata (over
which the job file's [job] and --meta KEY=VALUE go) and the thresholds (each option given
replaces the result's). Without --survey the report
has the summary, the values to enter and the tables, but no figures or data quality.
"""

from __future__ import annotations

from pathlib import Path

from ..verify import CalibrationThresholds, VerifyThresholds
from ._alignment import (
    add_alignment_args,
    add_conventions_arg,
    add_system_arg,
    alignment_of,
    conventions_block,
    local_conventions,
    systems_of,
)
from ._args import (
    add_comment_arg,
    add_fixes_args,
    add_limit_arg,
    add_pdf_arg,
    add_table_args,
    add_transponder_args,
    as_output,
    input_file,
    input_result,
    input_table,
    lever_arm,
    output_file,
    threshold_origins,
    thresholds_of,
)
from ._commands import add_command
from ._config import add_meta_arg, job_of
from ._errors import UsageError
from ._grid import epsg_code
from ._results import load_result
from ._survey import read_survey_of


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("result", type=input_result, metavar="RESULT.json",
                   help="a calibrate --json result ('-': stdin)")
    p.add_argument("--survey", type=input_table,
                   help="the survey, for figures ('-': stdin)")
    add_transponder_args(p, required=False, what=" (default: the result's)")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z", help="override the result's lever_arm_b")
    add_fixes_args(p)
    p.add_argument("--crs", type=epsg_code, metavar="EPSG",
                   help="the survey's grid EPSG (default: result's)")
    p.add_argument("--verification", type=input_file, metavar="CHECKS.json",
                   help="checks written by usblcal verify --json")
    p.add_argument("--out", type=output_file, metavar="OUT.html", help="report to write (default RESULT.html)")
    add_conventions_arg(p)
    add_alignment_args(p)
    add_system_arg(p, from_result=True)
    add_meta_arg(p)
    add_limit_arg(p, "report", from_result=True)
    add_pdf_arg(p)
    add_comment_arg(p)
    add_table_args(p, main="survey")
    return p


def prepare(args) -> None:
    """The default report path, RESULT with .html (checked before the run like --out)."""
    if not args.out and getattr(args.result, "is_stdin", False):
        raise UsageError("the result is read from standard input ('-'): give the report's name with --out OUT.html")
    if not args.out:
        args.out = as_output(Path(args.result).with_suffix(".html"))


def _fixes_of_result(args, result: dict) -> None:
    """--survey is the calibration survey: read its fixes in the form the calibration read them
    (said on the terminal) unless --fixes or --levelled is given; a form given that differs is
    refused."""
    info = (result.get("survey_reading") or {}).get("fixes") or {}
    form = info.get("form")
    given = args.fixes or ("levelled" if args.levelled else None)
    if form is None or given == form:
        return
    if given is not None:
        raise UsageError(f"--fixes {given}: the calibration read this survey's fixes as {form} "
                         f"(survey_reading.fixes of {args.result}); give --fixes {form}, or leave it out")
    args.fixes = form
    if form == "position":
        if args.position_lever_arm is None and info.get("lever_arm_b") is not None:
            args.position_lever_arm = tuple(info["lever_arm_b"])
    print(f"the survey's fixes read as {form}, as the calibration read them ({args.result})")


def run(args) -> int:
    from ..report._markup import block
    from ..report.alignment import alignment_text
    from ..report.export import export_table, export_text
    from ..report.html import write_report
    from ._output import shown_input
    result = load_result(args.result)
    local = local_conventions(args)
    if local:
        result["local_conventions"] = {**(result.get("local_conventions") or {}), **conventions_block(local)}
    _with_alignment(args, result)
    if args.transponder:
        result["transponder_n"] = list(args.transponder)
    if args.lever_arm:
        result["lever_arm_b"] = list(args.lever_arm)
    from ..report.job import JobInfo
    source = shown_input(args.result)
    JobInfo.from_dict(block(result, "job") or None, where=f"{source}: job")       # the file's own, named
    result["job"] = job_of(args, block(result, "job"))
    if args.system:
        result["export_systems"] = systems_of(args)
    stored = block(result, "thresholds")
    set_by = block(stored, "set_by")
    result["thresholds"] = {**stored,
                            "calibration": thresholds_of(args, CalibrationThresholds, prefix="qc_",
                                                         stored=stored.get("calibration"),
                                                         where=f"{source}: thresholds.calibration").to_dict(),
                            "verify": thresholds_of(args, VerifyThresholds, prefix="th_",
                                                    stored=stored.get("verify"),
                                                    where=f"{source}: thresholds.verify").to_dict(),
                            "set_by": {**threshold_origins(args, CalibrationThresholds, prefix="qc_",
                                                           group="calibration", stored=set_by),
                                       **threshold_origins(args, VerifyThresholds, prefix="th_", group="verify",
                                                           stored=set_by)}}
    if args.survey:
        _fixes_of_result(args, result)
    survey = read_survey_of(args, keep_columns=True) if args.survey else None
    if args.crs is not None:
        if survey is None:
            raise ValueError("--crs says the grid of the survey's positions: give --survey SURVEY too")
        from ..calibration import Calibration
        result["grid"] = Calibration.from_dict(result, source=source).with_grid(args.crs, survey).grid
    verification = None
    if args.verification:
        from .._result import read_json
        verification = read_json(args.verification, what="a verification file")
        if not isinstance(verification, dict):
            raise ValueError(f"{args.verification}: not the checks of usblcal verify --json (a JSON object)")
    if not args.out:
        prepare(args)
    out = Path(args.out)
    write_report(out, result, survey, verification=verification, source=shown_input(args.result), pdf=args.pdf,
                     command=getattr(args, "command_line", None))
    print(alignment_text(result["alignment"]))
    print()
    print(export_text(export_table(result, keys=systems_of(args, result))))
    print(f"\nwrote {out}" + (f", {args.pdf}" if args.pdf else ""))
    return 0


def _with_alignment(args, result: dict) -> None:
    """--current-alignment / --require-deg over the result's own (its calibration block's
    ``current_alignment``, its ``alignment.require_deg``), and the ``alignment`` block again."""
    from ..calibration import Calibration
    from ..report._markup import block
    from ..report.alignment import alignment_block
    from ..report.conventions import conventions_from_result
    from ..report.export import REQUIRE_DEG
    cal = Calibration.from_dict(result, source=str(args.result))
    current = alignment_of(args, conventions_from_result(result) if result.get("local_conventions") else None,
                           cal.current_alignment)
    if current is not cal.current_alignment:
        from dataclasses import replace
        cal = replace(cal, current_alignment=current)
        # a version-1 result has no calibration block: the report reads the one made here (in memory only)
        result["calibration"] = {**(result["calibration"] if isinstance(result.get("calibration"), dict)
                                    else cal.to_dict()), "current_alignment": current.to_dict()}
    require = args.require_deg if args.require_deg is not None else block(result, "alignment").get("require_deg")
    result["alignment"] = alignment_block(cal, REQUIRE_DEG if require is None else float(require))
