"""``usblcal convention-check --system SYSTEM --zero ZERO.csv --offset OFF.csv --entered roll=3 ...``:
which sign, axis and order a target system uses for its alignment angles, from the fixes.

Log one survey (a calibration pattern over a known transponder) with the system's
alignment at zero (ZERO), and one or more with a known deliberate offset entered in that
system (``--offset FILE --entered NAME=DEG[,NAME=DEG...]``, once per survey, in the order
given; NAME is one of the system's angles: heading, pitch, roll). Each survey is fitted
with usblcal's estimator; the rotation the system applied between them is compared with
what every candidate convention predicts for the entered values (docs/export.md,
"Confirming a convention on your system"). One offset survey with all three angles, unequal
and a few degrees each (e.g. heading 4, pitch 5, roll 6), settles everything; single-angle
offsets settle the signs but not the order.

Each fit goes through calibrate's result checks (docs/verify.md): a survey whose fit is not
a calibration is refused, naming the file. Exit status 0 when one convention is decided
(``--save FILE`` then writes the local conventions file that ``export``, ``calibrate`` and
``report`` take with ``--conventions``), 3 when the surveys cannot decide it (the message
says what stays open and how large an offset would settle it; nothing is saved), 2 on bad
input.
"""

from __future__ import annotations

import argparse

from .. import _check
from ..estimate.line import OLD_METHODS
from ._args import (
    add_comment_arg,
    add_fixes_args,
    add_table_args,
    add_transponder_args,
    input_file,
    lever_arm,
    number,
    output_file,
    output_text,
    read_table,
    survey_reading,
)
from ._commands import add_command
from ._errors import UsageError
from ._output import shown, write_json
from ._renamed import renamed_value

#: Exit status when the surveys cannot decide the convention.
UNDECIDED_EXIT = 3


def entered_values(text: str) -> dict[str, float]:
    """argparse type: 'roll=3' or 'heading=4,pitch=5,roll=6' (degrees; the system's names
    are checked with the system, ``usblcal.report.conventions``)."""
    try:
        return _check.named_values("", text, None, _check.ANGLE_DEG, example="roll=3")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(sub):
    from ..report.conventions import K_SIGMA
    from ..report.export import system_keys
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--system", required=True, choices=system_keys(), metavar="SYSTEM",
                   help=f"the system the offset was entered in ({', '.join(system_keys())})")
    p.add_argument("--zero", required=True, type=input_file, metavar="ZERO.csv",
                   help="survey table logged with the system's alignment at zero")
    p.add_argument("--offset", required=True, type=input_file, action="append", metavar="OFF.csv",
                   help="survey table logged with a deliberate offset entered (repeatable, each with its --entered)")
    p.add_argument("--entered", required=True, type=entered_values, action="append", metavar="NAME=DEG,...",
                   help="the values entered in the system for the --offset survey at the same position (degrees)")
    add_transponder_args(p, required=True)
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z", required=True,
                   help="GNSS antenna -> transceiver in the body frame (x starboard, y forward, z up), m")
    add_fixes_args(p, tables="the tables'")
    p.add_argument("--method", choices=("line", "lsq"), default="line", type=renamed_value("--method", OLD_METHODS),
                   help="the estimator each survey is fitted with (default line; lsq for patterns without lines)")
    p.add_argument("--k-sigma", type=number(_check.K_SIGMA), default=K_SIGMA, metavar="K",
                   help=f"two conventions are told apart when their predictions differ by K sigma "
                        f"(default {K_SIGMA:g})")
    p.add_argument("--save", type=output_file, metavar="CONV.json",
                   help="write the decided convention as a local conventions file (not written when undecided)")
    p.add_argument("--json", type=output_text, metavar="OUT", help="write the check's findings as JSON ('-': stdout)")
    add_comment_arg(p)
    add_table_args(p, main="survey")
    return p


def _fit(args, path):
    from ..api import calibrate
    from ..read.survey import read_survey
    survey = read_table(read_survey, str(path), path, **survey_reading(args))
    from ..verify.fixes_form import check_fixes_form
    form = check_fixes_form(survey, args.transponder, args.lever_arm)
    if form.refused:
        raise UsageError(f"{path}: {form.message}")
    if form.verdict == "cannot tell apart":
        print(f"warning: {path}: {form.message}")
    run = calibrate(survey, args.transponder, args.lever_arm, method=args.method)
    from ..verify.sanity import check_result, errors
    found = check_result(run)
    bad = errors(found)
    if bad:
        raise UsageError(f"{path}: the fit is not a calibration, so it cannot tell a convention: "
                         + "; ".join(f"[{f.code}] {f.message}" for f in bad))
    for f in found:
        print(f"warning: {path}: [{f.code}] {f.message}")
    c = run.calibration
    sig = [c.sigma(k) for k in ("alpha_deg", "beta_deg", "gamma_deg")]
    print(f"  {path}: {len(survey)} fixes, alpha {c.alpha_deg:+.4f}, beta {c.beta_deg:+.4f}, gamma {c.gamma_deg:+.4f} "
          "deg" + ("" if None in sig else " (1-sigma " + ", ".join(f"{s:.4f}" for s in sig) + ")"))
    return c


def run(args) -> int:
    from ..report.conventions import LocalConvention, OffsetSurvey, check_convention, file_sha256, write_conventions
    if len(args.offset) != len(args.entered):
        raise UsageError(f"--offset given {len(args.offset)} time(s) but --entered {len(args.entered)}: give one "
                         "--entered NAME=DEG,... after each --offset FILE")
    print(f"usblcal convention-check: {args.system}, fitting {1 + len(args.offset)} survey(s) with method "
          f"{args.method} (usblcal's convention, docs/conventions.md)")
    zero = _fit(args, args.zero)
    offsets = [OffsetSurvey(_fit(args, path), entered, str(path)) for path, entered in zip(args.offset, args.entered)]
    check = check_convention(args.system, zero, offsets, k_sigma=args.k_sigma)
    print()
    print(check.summary())
    if args.json:
        write_json(args.json, check.to_dict())
        print(f"\nwrote {shown(args.json)}")
    if not check.decided:
        if args.save:
            print(f"\n{args.save} not written: the convention is not decided")
        return UNDECIDED_EXIT
    if args.save:
        inputs = [{"role": "zero", "path": str(args.zero), "sha256": file_sha256(args.zero)}]
        inputs += [{"role": "offset", "path": str(p), "sha256": file_sha256(p), "entered_deg": e}
                   for p, e in zip(args.offset, args.entered)]
        local = LocalConvention.from_check(check, inputs=inputs, command=getattr(args, "command_line", None))
        write_conventions(args.save, [local])
        print(f"\nwrote {args.save}: {check.system} confirmed on this system ({local.date})")
    return 0
