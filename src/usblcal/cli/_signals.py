"""SIGINT and SIGTERM during a command: remove the run's temporaries, then die of the signal.

The handler deletes every live temporary (``usblcal._io.remove_temporaries``), so an
interrupted run leaves neither a partial output nor an orphan ``.NAME.PID.N.part`` file,
restores the default action and re-raises the signal: the process ends as killed by it
(exit status 128 + signal number in a shell: 130 for SIGINT, 143 for SIGTERM).
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from .._io import remove_temporaries, signals_deferred

__all__ = ["cleanup_on_signals", "SIGNALS"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _handler(signum, frame) -> None:
    if signals_deferred(signum):       # a run is renaming its outputs: the signal is raised again after
        return
    remove_temporaries()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


@contextmanager
def cleanup_on_signals() -> Iterator[None]:
    """Install the handler for the duration of a command (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
