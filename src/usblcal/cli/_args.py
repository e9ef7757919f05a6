"""Argument parsing helpers shared by the sub-commands."""

from __future__ import annotations

import argparse

__all__ = ["triple"]


def triple(text: str) -> tuple[float, float, float]:
    """Parse 'A,B,C' into three floats (argparse type)."""
    parts = text.replace(" ", "").split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    try:
        a, b, c = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from None
    return a, b, c
