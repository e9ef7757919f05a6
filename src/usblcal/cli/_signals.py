"""SIGINT and SIGTERM during a command: remove the run's temporaries, then die of the signal.

The handler deletes every live temporary (``usblcal._io.remove_temporaries``), so an
interrupted run leaves neither a partial output nor an orphan ``.NAME.PID.N.part`` file,
restores the default action and re-raises the signal: the process ends as killed by it
(exit status 128 + signal number in a shell: 130 for SIGINT, 143 for SIGTERM).

A command that runs work on other processes (``batch``, ``study``) marks that part
:func:`interruptible`: there the signal raises :class:`Interrupted` in the main thread
instead, so the work's engine (``usblcal._parallel``) stops its worker processes and the
command says what finished; the outermost :func:`cleanup_on_signals` then ends the process
as killed by the signal, as above. A second signal while it stops is ignored.

A signal that was ignored when the command started (``nohup``, a shell's background job,
the worker processes of ``usblcal._parallel`` for SIGINT) stays ignored.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from .._io import remove_temporaries, signals_deferred

__all__ = ["cleanup_on_signals", "interruptible", "Interrupted", "SIGNALS"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)

_DEPTH = [0]               # nesting of cleanup_on_signals (a batch runs commands in its own process)
_INTERRUPTIBLE = [0]       # nesting of interruptible()
_RECEIVED: list[int] = []  # the signal being handled as Interrupted


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived inside :func:`interruptible` (``signum``: which)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


def _die(signum: int) -> None:
    remove_temporaries()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)
    try:                               # another thread may take it: wait here until it ends the process
        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signum])
    except (AttributeError, OSError, ValueError):
        pass
    for _ in range(200):
        time.sleep(0.01)


def _handler(signum, frame) -> None:
    if signals_deferred(signum):       # a run is renaming its outputs: the signal is raised again after
        return
    if _INTERRUPTIBLE[0] > 0:
        if _RECEIVED:                  # already stopping: the first signal decides
            return
        _RECEIVED.append(signum)
        raise Interrupted(signum)
    _die(signum)


@contextmanager
def interruptible() -> Iterator[None]:
    """Inside it, SIGINT and SIGTERM raise :class:`Interrupted` (module docstring)."""
    _INTERRUPTIBLE[0] += 1
    try:
        yield
    finally:
        _INTERRUPTIBLE[0] -= 1


@contextmanager
def cleanup_on_signals() -> Iterator[None]:
    """Install the handler for the duration of a command (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    for s in SIGNALS:
        if old[s] is not signal.SIG_IGN:
            signal.signal(s, _handler)
    _DEPTH[0] += 1
    try:
        yield
    except Interrupted as exc:
        if _DEPTH[0] > 1:              # a command run inside another (a batch's survey): the outer one ends it
            raise
        _die(exc.signum)
        raise                          # (only if the signal did not end the process)
    finally:
        _DEPTH[0] -= 1
        if _DEPTH[0] == 0:
            _RECEIVED.clear()
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
