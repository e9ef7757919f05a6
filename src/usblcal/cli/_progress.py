"""Progress bars of long commands (study, boxin, ingest, batch), on standard error.

A bar is drawn with ``tqdm`` on the real standard error (``main`` sets it with
:func:`set_stream`) only when that is a terminal and the command was not given ``-q``;
otherwise :func:`bar` is a bar that draws nothing (and tqdm is not imported), so a log
file or a pipe never gets carriage returns. The library never draws: its long functions take a ``progress(n)``
callback, and the command passes ``bar.update``.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["bar", "set_stream", "enabled"]

_STREAM = None


def set_stream(stream) -> None:
    """Where bars are drawn (the real standard error; None: ``sys.stderr``)."""
    global _STREAM
    _STREAM = stream


def _stream():
    return _STREAM if _STREAM is not None else sys.stderr


def enabled(args=None) -> bool:
    """True when a bar would be drawn: standard error is a terminal and no ``-q``."""
    if args is not None and getattr(args, "quiet", False):
        return False
    isatty = getattr(_stream(), "isatty", None)
    try:
        return bool(isatty and isatty())
    except (OSError, ValueError):
        return False


class _NoBar:
    """What :func:`bar` gives when no bar is drawn: counts the steps, draws nothing, and
    needs no tqdm (a command on a pipe or a log file does not import it)."""

    def __init__(self, total: int | None) -> None:
        self.total, self.n = total, 0

    def update(self, n: int = 1) -> None:
        self.n += n


@contextmanager
def bar(args, total: int | None, desc: str, unit: str = "it", *, unit_scale: bool = False) -> Iterator:
    """A tqdm bar of ``total`` steps (``bar.update(n)``) when :func:`enabled`, else a
    :class:`_NoBar`."""
    if not enabled(args):
        yield _NoBar(total)
        return
    from tqdm import tqdm
    with tqdm(total=total, desc=desc, unit=unit, unit_scale=unit_scale, file=_stream(), leave=False,
              dynamic_ncols=True) as t:
        yield t
