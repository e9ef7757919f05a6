"""``usblcal report RESULT.json --survey SURVEY``: the calibration report as one HTML file.

The transponder and lever arm are taken from the result JSON (transponder_n,
lever_arm_b) unless --transponder / --lever-arm are given; so are the job's metadata (over
which the job file's [job] and --meta KEY=VALUE go) and the thresholds (each option given
replaces the result's). Without --survey the report
has the summary, the values to enter and the tables, but no figures or data quality.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..verify import CalibrationThresholds, VerifyThresholds
from ._args import (
    add_comment_arg,
    add_meta_arg,
    add_pdf_arg,
    add_table_args,
    add_threshold_args,
    add_transponder_args,
    as_output,
    input_file,
    input_table,
    job_of,
    lever_arm,
    output_file,
    threshold_origins,
    thresholds_of,
)
from ._commands import add_command
from .export import add_conventions_arg, add_system_arg


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("result", type=input_file, metavar="RESULT.json", help="result written by usblcal calibrate --json")
    p.add_argument("--survey", type=input_table,
                   help="the calibration survey table (for figures and data quality; '-': standard input)")
    add_transponder_args(p, required=False, what="override the result's transponder_n: ")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z", help="override the result's lever_arm_b")
    p.add_argument("--levelled", action="store_true", help="the survey's x, y, z are levelled head-up fixes")
    p.add_argument("--verification", type=input_file, metavar="CHECKS.json",
                   help="checks written by usblcal verify --json")
    p.add_argument("--out", type=output_file, metavar="OUT.html", help="report to write (default: RESULT with .html)")
    add_conventions_arg(p)
    add_system_arg(p, from_result=True)
    add_meta_arg(p)
    add_threshold_args(p.add_argument_group("calibration QC thresholds (docs/verify.md)"), CalibrationThresholds,
                       prefix="qc_", from_result=True)
    add_threshold_args(p.add_argument_group("spin and transit checks on the calibration survey (docs/verify.md)"),
                       VerifyThresholds, prefix="th_", from_result=True)
    add_pdf_arg(p)
    add_comment_arg(p)
    add_table_args(p, main="survey")
    return p


def prepare(args) -> None:
    """The default report path, RESULT with .html (checked before the run like --out)."""
    if not args.out:
        args.out = as_output(Path(args.result).with_suffix(".html"))


def run(args) -> int:
    from ..report._markup import block
    from ..report.export import export_table, export_text
    from ..report.html import write_report
    from .calibrate import read_survey_of
    from .export import conventions_block, local_conventions, systems_of
    from .verify import load_result
    result = load_result(args.result)
    local = local_conventions(args)
    if local:
        result["local_conventions"] = {**(result.get("local_conventions") or {}), **conventions_block(local)}
    if args.transponder:
        result["transponder_n"] = list(args.transponder)
    if args.lever_arm:
        result["lever_arm_b"] = list(args.lever_arm)
    result["job"] = job_of(args, block(result, "job"))
    if args.system:
        result["export_systems"] = systems_of(args)
    stored = block(result, "thresholds")
    set_by = block(stored, "set_by")
    result["thresholds"] = {**stored,
                            "calibration": thresholds_of(args, CalibrationThresholds, prefix="qc_",
                                                         stored=stored.get("calibration")).to_dict(),
                            "verify": thresholds_of(args, VerifyThresholds, prefix="th_",
                                                    stored=stored.get("verify")).to_dict(),
                            "set_by": {**threshold_origins(args, CalibrationThresholds, prefix="qc_",
                                                           group="calibration", stored=set_by),
                                       **threshold_origins(args, VerifyThresholds, prefix="th_", group="verify",
                                                           stored=set_by)}}
    survey = read_survey_of(args, keep_columns=True) if args.survey else None
    verification = None
    if args.verification:
        with open(args.verification, encoding="utf-8") as fh:
            verification = json.load(fh)
    if not args.out:
        prepare(args)
    out = Path(args.out)
    write_report(out, result, survey, verification=verification, source=str(args.result), pdf=args.pdf,
                     command=getattr(args, "command_line", None))
    print(export_text(export_table(result, keys=systems_of(args, result))))
    print(f"\nwrote {out}" + (f", {args.pdf}" if args.pdf else ""))
    return 0
