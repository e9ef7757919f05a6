"""The alignment already in the USBL system, its target systems and their conventions:
the options calibrate, export and report share (docs/export.md) and what they give.

``--current-alignment``/``--current-system``/``--require-deg`` (:func:`add_alignment_args`,
:func:`alignment_of`), ``--conventions`` (:func:`add_conventions_arg`,
:func:`local_conventions`, :func:`conventions_block`) and ``--system``
(:func:`add_system_arg`, :func:`systems_of`).
"""

from __future__ import annotations

from ._args import input_file
from ._errors import UsageError

__all__ = ["add_conventions_arg", "add_system_arg", "systems_of", "local_conventions", "add_alignment_args",
           "alignment_of", "conventions_block"]


def add_conventions_arg(p) -> None:
    """--conventions FILE (repeatable): conventions confirmed on the crew's own systems."""
    p.add_argument("--conventions", type=input_file, action="append", metavar="FILE",
                   help="confirmed conventions (repeatable)")


def add_system_arg(p, *, from_result: bool = False) -> None:
    """--system SYSTEM (repeatable): the crew's own target systems, the only ones shown.
    ``from_result``: without it, the systems the result was made for (its
    ``export_systems``), else all."""
    from ..report.export import system_keys
    default = "or the result's" if from_result else "default all"
    p.add_argument("--system", action="append", choices=system_keys(), metavar="SYSTEM",
                   help=f"only this target system ({default})")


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


def add_alignment_args(p):
    """--current-alignment, --current-system, --require-deg (calibrate, export, report;
    docs/export.md, "The alignment already in the system")."""
    from .._check import Range
    from ..report.export import REQUIRE_DEG, system_keys
    from ._args import number
    g = p.add_argument_group("the alignment in the USBL system and its targets (docs/export.md)")
    g.add_argument("--current-alignment", type=_alignment_values, metavar="NAME=DEG,...",
                   help="what the system held: heading=H,...")
    g.add_argument("--current-system", choices=system_keys(), metavar="SYSTEM",
                   help="its convention (default usblcal)")
    g.add_argument("--require-deg", type=number(Range(0.0, 10.0, lo_open=True, unit="deg")), metavar="DEG",
                   help=f"the job's 1-sigma requirement ({REQUIRE_DEG:g})")
    return g


def alignment_of(args, local: dict | None = None, stored=None):
    """The CurrentAlignment of --current-alignment / --current-system (None when not given:
    ``stored``, the result's own, stays). --current-system alone is refused."""
    from ..report.alignment import current_alignment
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
