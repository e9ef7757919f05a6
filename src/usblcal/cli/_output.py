"""Output helpers shared by the sub-commands."""

from __future__ import annotations

from .._io import write_json_atomic

__all__ = ["print_warnings_and_write_json"]


def print_warnings_and_write_json(args, warnings: list[str], result) -> None:
    """Print ``warnings`` and write ``result.to_dict()`` to ``--json`` (calibrate and boxin)."""
    for w in warnings:
        print(f"warning: {w}")
    if args.json:
        write_json_atomic(args.json, result.to_dict())
        print(f"\nwrote {args.json}")
