"""``usblcal export RESULT.json``: the values to enter in each target system.

The calibration of a result JSON (``calibrate --json``) in the convention of each target
system (docs/export.md), with its 1-sigma, whether the convention is confirmed and how;
``--system`` limits it to some systems (default: those the result was made for, ``calibrate
--system``), ``--json`` writes the same machine-readable (to
standard output without a file name). ``--conventions FILE`` (from ``usblcal
convention-check --save``) marks a system "confirmed on this system (date, file)" and uses
the convention confirmed there. A result whose own checks say it is not a calibration is
said so on the first line and exits with status 3 (docs/verify.md).
"""

from __future__ import annotations

from dataclasses import replace

from ._alignment import (
    add_alignment_args,
    add_conventions_arg,
    add_system_arg,
    alignment_of,
    local_conventions,
    systems_of,
)
from ._args import input_result, output_text
from ._commands import add_command
from ._errors import UsageError
from ._output import shown, write_json
from ._results import load_result


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("result", type=input_result, metavar="RESULT.json",
                   help="result written by usblcal calibrate --json ('-': standard input)")
    add_system_arg(p, from_result=True)
    p.add_argument("--json", type=output_text, nargs="?", const=output_text("-"), metavar="OUT",
                   help="write the values as JSON to OUT (no OUT or '-': standard output)")
    add_conventions_arg(p)
    add_alignment_args(p)
    return p


def run(args) -> int:
    from ..calibration import Calibration
    from ..report._markup import block
    from ..report.alignment import alignment_block, alignment_text
    from ..report.export import DOUBLE_CORRECTION_WARNING, REQUIRE_DEG, RESIDUAL_NOTE, export_table, export_text
    from ._output import shown_input
    result = load_result(args.result)
    source = shown_input(args.result)
    local = local_conventions(args)
    stored = Calibration.from_dict(result, source=source)
    if isinstance(result.get("local_conventions"), dict):
        from ..report.conventions import conventions_from_result
        local = {**conventions_from_result(result), **local}
    current = alignment_of(args, local, stored.current_alignment)
    cal = stored if current is None else replace(stored, current_alignment=current)
    a, b, g = stored.misalignment_deg
    require = float(args.require_deg if args.require_deg is not None else
                    block(result, "alignment").get("require_deg", REQUIRE_DEG))
    sanity = block(result, "sanity")
    bad = sanity.get("verdict") == "not a calibration"
    if bad:
        codes = [str(f.get("code")) for f in sanity.get("findings", []) if isinstance(f, dict)
                 and f.get("severity") == "error"]
        print(f"NOT A CALIBRATION: {source}: the result's own checks say it cannot be right "
              f"({', '.join(codes) or 'see its sanity findings'}); do not enter these values")
    if current is None and not bad:
        raise UsageError(f"{source}: the current alignment of the USBL system is not given, so its angles "
                         f"(alpha {a:+.4f}, beta {b:+.4f}, gamma {g:+.4f} deg) are a residual, not values to enter. "
                         "Give what the system holds: --current-alignment heading=H,pitch=P,roll=R --current-system "
                         "SYSTEM (heading=0,pitch=0,roll=0 when the fixes were uncorrected)")
    rows = export_table(result, keys=systems_of(args, result), local=local, require_deg=require, current=current)
    ablock = alignment_block(cal, require)
    print(f"usblcal export: {source}: residual alpha {a:+.4f}, beta {b:+.4f}, gamma {g:+.4f} deg (usblcal's "
          "convention, docs/conventions.md)")
    print()
    print(alignment_text(ablock))
    print()
    print(export_text(rows))
    if args.json:
        write_json(args.json, {"result": source, "convention": result.get("convention"),
                               "misalignment_deg": {"alpha": a, "beta": b, "gamma": g},
                               "warning": DOUBLE_CORRECTION_WARNING if current is not None else RESIDUAL_NOTE,
                               "verdict": "not a calibration" if bad else "calibration",
                               "alignment": ablock,
                               "values_to_enter": [r.to_dict() for r in rows]})
        print(f"\nwrote {shown(args.json)}")
    if bad:
        from ..verify.sanity import NOT_A_CALIBRATION_EXIT
        return NOT_A_CALIBRATION_EXIT
    return 0
