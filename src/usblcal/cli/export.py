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

from ._args import input_file, input_result, output_text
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


def _alignment_values(text) -> dict[str, float]:
    """argparse type: NAME=DEG,... (a job file may give a TOML table {heading = H, ...})."""
    import argparse

    from ..report.alignment import parse_alignment
    if isinstance(text, dict):
        text = ",".join(f"{k}={v}" for k, v in text.items())
    try:
        return parse_alignment(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_alignment_values.__dict__["mapping"] = True


def add_alignment_args(p) -> None:
    """--current-alignment, --current-system, --require-deg (calibrate, export, report;
    docs/export.md, "The alignment already in the system")."""
    from .._check import Range
    from ..report.export import REQUIRE_DEG, system_keys
    from ._args import number
    g = p.add_argument_group("the alignment already in the USBL system (docs/export.md)")
    g.add_argument("--current-alignment", type=_alignment_values, metavar="NAME=DEG,...",
                   help="the alignment entered in the USBL system when the fixes were logged, in --current-system's "
                        "convention (e.g. heading=H,pitch=P,roll=R for apos; alpha=,beta=,gamma= for usblcal; "
                        "heading=0,pitch=0,roll=0: the fixes are uncorrected). Without it the values are residuals "
                        "and export gives no value to enter")
    g.add_argument("--current-system", choices=system_keys(), metavar="SYSTEM",
                   help=f"the convention of --current-alignment (one of {', '.join(system_keys())}); default usblcal")
    g.add_argument("--require-deg", type=number(Range(0.0, 10.0, lo_open=True, unit="deg")), metavar="DEG",
                   help=f"the job's accuracy requirement (1-sigma, deg): a value less well determined is not offered "
                        f"to enter (default: the result's, else {REQUIRE_DEG:g}, the published APOS report's accuracy)")


def alignment_of(args, local: dict | None = None, stored=None):
    """The CurrentAlignment of --current-alignment / --current-system (None when not given:
    ``stored``, the result's own, stays). --current-system alone is refused."""
    from ..report.alignment import current_alignment
    from . import UsageError
    values = getattr(args, "current_alignment", None)
    system = getattr(args, "current_system", None)
    if values is None:
        if system is not None:
            raise UsageError("--current-system names the convention of --current-alignment: give the values too "
                             "(--current-alignment heading=H,pitch=P,roll=R)")
        return stored
    try:
        return current_alignment(system or "usblcal", values, source="--current-alignment", local=local)
    except ValueError as exc:
        raise UsageError(f"--current-alignment: {exc}") from None


def conventions_block(local: dict) -> dict:
    """The result JSON's ``local_conventions`` block of ``local`` (docs/json-result.md)."""
    return {k: v.to_dict() for k, v in local.items()}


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
    from . import UsageError
    from ._output import shown_input
    from .verify import load_result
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
