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

from ._args import input_file, output_text
from ._commands import add_command
from ._output import shown, write_json


def add_conventions_arg(p) -> None:
    """--conventions FILE (repeatable): conventions confirmed on the crew's own systems."""
    p.add_argument("--conventions", type=input_file, action="append", metavar="FILE",
                   help="a local conventions file written by usblcal convention-check --save: that system's values "
                        "follow the convention confirmed on it, marked 'confirmed on this system (date, file)' "
                        "(repeatable)")


def add_system_arg(p, *, from_result: bool = False) -> None:
    """--system SYSTEM (repeatable): the crew's own target systems, the only ones shown.
    ``from_result``: without it, the systems the result was made for (its
    ``export_systems``), else all."""
    from ..report.export import system_keys
    default = "the result's --system, else all" if from_result else "all"
    p.add_argument("--system", action="append", choices=system_keys(), metavar="SYSTEM",
                   help=f"only this target system in the values to enter (repeatable; one of "
                        f"{', '.join(system_keys())}); default: {default}")


def systems_of(args, result: dict | None = None) -> list[str] | None:
    """The target systems to show: --system, else the result's ``export_systems``, else
    None (all) (:func:`usblcal.report.export.shown_systems`)."""
    from ..report.export import shown_systems
    return shown_systems(result or {}, getattr(args, "system", None))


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
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("result", type=input_file, metavar="RESULT.json", help="result written by usblcal calibrate --json")
    add_system_arg(p, from_result=True)
    p.add_argument("--json", type=output_text, nargs="?", const=output_text("-"), metavar="OUT",
                   help="write the values as JSON to OUT (no OUT or '-': standard output)")
    add_conventions_arg(p)
    return p


def run(args) -> int:
    from ..calibration import Calibration
    from ..report._markup import block
    from ..report.export import DOUBLE_CORRECTION_WARNING, export_table, export_text
    from .verify import load_result
    result = load_result(args.result)
    a, b, g = Calibration.from_dict(result, source=str(args.result)).misalignment_deg
    rows = export_table(result, keys=systems_of(args, result), local=local_conventions(args))
    sanity = block(result, "sanity")
    bad = sanity.get("verdict") == "not a calibration"
    if bad:
        codes = [str(f.get("code")) for f in sanity.get("findings", []) if isinstance(f, dict)
                 and f.get("severity") == "error"]
        print(f"NOT A CALIBRATION: {args.result}: the result's own checks say it cannot be right "
              f"({', '.join(codes) or 'see its sanity findings'}); do not enter these values")
    print(f"usblcal export: {args.result}: alpha {a:+.4f}, beta {b:+.4f}, gamma {g:+.4f} deg (usblcal's convention, "
          "docs/conventions.md)")
    print()
    print(export_text(rows))
    if args.json:
        write_json(args.json, {"result": str(args.result), "convention": result.get("convention"),
                               "misalignment_deg": {"alpha": a, "beta": b, "gamma": g},
                               "warning": DOUBLE_CORRECTION_WARNING,
                               "verdict": "not a calibration" if bad else "calibration",
                               "values_to_enter": [r.to_dict() for r in rows]})
        print(f"\nwrote {shown(args.json)}")
    if bad:
        from ..verify.sanity import NOT_A_CALIBRATION_EXIT
        return NOT_A_CALIBRATION_EXIT
    return 0
