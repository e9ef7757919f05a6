"""The error of a command-line argument that cannot be used: one line, exit status 2.

:class:`UsageError` is also importable as ``usblcal.cli.UsageError``. A job file's
``ConfigError`` is ``cli._config``'s.
"""

from __future__ import annotations

__all__ = ["UsageError"]


class UsageError(Exception):
    """A command-line argument that cannot be used (printed without a traceback)."""
