"""``usblcal limits``: every QC limit that ``--limit NAME=VALUE`` and a job file's
``[limits]`` take, with its default, unit, meaning and the commands that use it.

The list is the library's (:mod:`usblcal.verify.limits`); ``--json`` writes it as JSON
(no OUT or '-': standard output).
"""

from __future__ import annotations

from ._args import LIMIT_COMMANDS, output_text
from ._commands import add_command
from ._output import shown, write_json


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--json", type=output_text, nargs="?", const=output_text("-"), metavar="OUT",
                   help="write the limits as JSON to OUT (no OUT or '-': standard output)")
    return p


def _commands_of(group: str) -> list[str]:
    return [c for c, groups in LIMIT_COMMANDS.items() if group in groups]


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def run(args) -> int:
    from ..verify.limits import GROUP_TITLES, GROUPS, limits
    rows = limits()
    if args.json:
        write_json(args.json, {"limits": [{**lim.to_dict(), "commands": _commands_of(lim.group)} for lim in rows]})
        if not getattr(args.json, "is_stdout", False):
            print(f"wrote {shown(args.json)}")
        return 0
    print("QC limits: --limit NAME=VALUE on the command line, NAME = VALUE in a job file's [limits] "
          "(docs/verify.md)")
    width = max(len(lim.name) for lim in rows)
    for group in GROUPS:
        print()
        print(f"{GROUP_TITLES[group]} ({', '.join(_commands_of(group))})")
        print(f"  {'name':<{width}}  {'default':>8}  {'unit':<4}  meaning")
        for lim in (x for x in rows if x.group == group):
            print(f"  {lim.name:<{width}}  {_shown(lim.default):>8}  {lim.unit or '-':<4}  {lim.meaning}")
    return 0
