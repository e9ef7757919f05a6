"""Old values of options, kept for one release (docs/limits.md, "Old names").

``--method seed`` is ``--method line``, and ``seed`` as the Chen 2013 sea trial's
scenario, pattern, noise or study variation is ``chen2013``. An old value works, in a job
file too, and prints one line on standard error: ``usblcal: --method seed is deprecated:
use --method line``.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping

__all__ = ["renamed_value"]


def renamed_value(option: str, old: Mapping[str, str]):
    """An argparse ``type`` for ``option`` that reads each old value (a key of ``old``) as its
    new one and says so on standard error. A pattern spec combined with ``+`` is renamed part
    by part, each by its name before ``:`` (``seed+box:150`` is ``chen2013+box:150``)."""

    def one(part: str) -> str:
        name, colon, rest = part.partition(":")
        new = old.get(name.strip().lower())
        return part if new is None else new + colon + rest

    def convert(text: str) -> str:
        out = "+".join(one(p) for p in text.split("+"))
        if out != text:
            print(f"usblcal: {option} {text} is deprecated: use {option} {out}", file=sys.stderr)
        return out

    convert.__name__ = option.lstrip("-")       # argparse names the type in its errors
    return convert
