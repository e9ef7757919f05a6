"""``usblcal export RESULT.json``: the values to enter in each target system.

The calibration of a result JSON (``calibrate --json``) in the convention of each target
system (docs/export.md), with its 1-sigma, whether the convention is confirmed and how;
``--system`` limits it to some systems, ``--json`` writes the same machine-readable (to
standard output without a file name). ``--conventions FILE`` (from ``usblcal
convention-check --save``) marks a system "confirmed on this system (date, file)" and uses
the convention confirmed there. A result whose own checks say it is not a calibration is
said so on the first line and exits with status 3 (docs/verify.md).
"""

from __future__ import annotations

from ._args import input_file, input_result, output_text
from ._commands import add_command
from ._output import shown, write_json


def add_conventions_arg(p) -> None:
    """--conventions FILE (repeatable): conventions confirmed on the crew's own systems."""
    p.add_argument("--conventions", type=input_file, action="append", metavar="FILE",
                   help="a local conventions file written by usblcal convention-check --save: that system's values "
                        "follow the convention confirmed on it, marked 'confirmed on this system (date, file)' "
                        "(repeatable)")


def local_conventions(args) -> dict:
    """{system key: LocalConvention} of every --conventions file (a later file wins)."""
    from ..report.conventions import read_conventions
    out: dict = {}
    for path in getattr(args, "conventions", None) or []:
        out.update(read_conventions(path))
    return out


def conventions_block(local: dict) -> dict:
    """The result JSON's ``local_conventions`` block of ``local`` (docs/json-result.md)."""
    return {k: v.to_dict() for k, v in local.items()}


def register(sub):
    from ..report.export import system_keys
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("result", type=input_result, metavar="RESULT.json",
                   help="result written by usblcal calibrate --json ('-': standard input)")
    p.add_argument("--system", action="append", choices=system_keys(), metavar="SYSTEM",
                   help=f"only this target system (repeatable; one of {', '.join(system_keys())}); default: all")
    p.add_argument("--json", type=output_text, nargs="?", const=output_text("-"), metavar="OUT",
                   help="write the values as JSON to OUT (no OUT or '-': standard output)")
    add_conventions_arg(p)
    return p


def run(args) -> int:
    from ..calibration import Calibration
    from ..report._markup import block
    from ..report.export import DOUBLE_CORRECTION_WARNING, export_table, export_text
    from .calibrate import shown_input
    from .verify import load_result
    result = load_result(args.result)
    source = shown_input(args.result)
    a, b, g = Calibration.from_dict(result, source=source).misalignment_deg
    rows = export_table(result, keys=args.system, local=local_conventions(args))
    sanity = block(result, "sanity")
    bad = sanity.get("verdict") == "not a calibration"
    if bad:
        codes = [str(f.get("code")) for f in sanity.get("findings", []) if isinstance(f, dict)
                 and f.get("severity") == "error"]
        print(f"NOT A CALIBRATION: {source}: the result's own checks say it cannot be right "
              f"({', '.join(codes) or 'see its sanity findings'}); do not enter these values")
    print(f"usblcal export: {source}: alpha {a:+.4f}, beta {b:+.4f}, gamma {g:+.4f} deg (usblcal's convention, "
          "docs/conventions.md)")
    print()
    print(export_text(rows))
    if args.json:
        write_json(args.json, {"result": source, "convention": result.get("convention"),
                               "misalignment_deg": {"alpha": a, "beta": b, "gamma": g},
                               "warning": DOUBLE_CORRECTION_WARNING,
                               "verdict": "not a calibration" if bad else "calibration",
                               "values_to_enter": [r.to_dict() for r in rows]})
        print(f"\nwrote {shown(args.json)}")
    if bad:
        from ..verify.sanity import NOT_A_CALIBRATION_EXIT
        return NOT_A_CALIBRATION_EXIT
    return 0
