"""Running independent tasks: in this process, on local processes, or on a Dask cluster.

:func:`run_tasks` calls ``fn(item)`` for every item and returns the results in the order
of the items, whichever engine ran them and in whatever order they finished:

- ``workers=1`` (and no scheduler): one after the other in this process;
- ``workers=N``: on N local processes (``concurrent.futures.ProcessPoolExecutor``, started
  with ``forkserver`` so the children do not inherit the parent's threads);
- ``scheduler=ADDRESS``: on the Dask distributed cluster whose scheduler is at ADDRESS
  (``tcp://host:8786``), through ``dask.distributed.Client``; ``dask`` is imported only
  then (it is the optional extra ``usblcal[dask]``). The workers must have usblcal
  installed, and the paths of the tasks must be the same on them.

A task's result must not depend on where it ran: callers seed each task from its own
index (e.g. ``numpy.random.SeedSequence(seed, spawn_key=(i,))``), never from a shared
generator, so the serial run, the local processes and the cluster give the same results.

``progress(n)``, when given, is called in this process with the weight of each finished
task (for a progress bar); ``on_result(index, result)`` with each task's result as it
arrives. ``on_error(index, exc)``, when given, turns a task that raised (or whose worker
died) into a result; without it the first failure is raised.

**Nothing is left running.** When the caller is interrupted while tasks run (an exception
in this process: KeyboardInterrupt, or the command line's ``Interrupted`` on SIGINT or
SIGTERM), the local pool is stopped before the exception goes on: every worker process is
sent SIGTERM (a usblcal command running there removes its temporaries and ends; its
outputs are whole or absent), killed if it has not ended after :data:`STOP_SECONDS`, and
the pool's forkserver and resource tracker are stopped, so no process of the run remains.
The workers ignore SIGINT (a Ctrl-C reaches the whole process group): the parent stops
them. On a Dask cluster the tasks not yet finished are cancelled (a task already running
on a remote worker runs to its end there).
"""

from __future__ import annotations

import multiprocessing
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any

from . import _check

if TYPE_CHECKING:
    from ._types import Progress

__all__ = ["run_tasks", "chunks", "task_chunks", "DaskUnavailable", "check_scheduler", "WORKERS", "STOP_SECONDS"]

#: Plausible numbers of local worker processes.
WORKERS = _check.Range(1, 1024, integer=True)
#: How long an interrupted run's workers have to end after SIGTERM before they are killed (s).
STOP_SECONDS = 10.0


class DaskUnavailable(ImportError):
    """``scheduler`` was given but ``dask.distributed`` is not installed."""


def check_scheduler(address: str) -> str:
    """A Dask scheduler address as given (``tcp://host:port``, ``host:port``, ...), stripped;
    refuses an empty one."""
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"scheduler must be the address of a Dask scheduler (tcp://host:8786), got {address!r}")
    return address.strip()


def _client(scheduler):
    try:
        from dask.distributed import Client
    except ImportError:
        raise DaskUnavailable("--scheduler needs dask.distributed: install usblcal with the dask extra "
                              "(pip install 'usblcal[dask]')") from None
    try:
        return Client(scheduler)
    except OSError as exc:
        raise OSError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None


def run_tasks(fn: Callable[[Any], Any], items: Sequence, *, workers: int = 1, scheduler: str | None = None,
              progress: Progress | None = None, weights: Sequence[int] | None = None,
              on_error: Callable[[int, BaseException], Any] | None = None,
              on_result: Callable[[int, Any], None] | None = None) -> list:
    """``[fn(item) for item in items]``, run by the engine the arguments choose (module
    docstring); ``fn`` must be a module-level function and the items picklable for the
    processes and the cluster. ``weights``: what each task counts for ``progress`` (1)."""
    items = list(items)
    workers = _check.integer("workers", workers, WORKERS)
    weights = [1] * len(items) if weights is None else [int(w) for w in weights]
    if len(weights) != len(items):
        raise ValueError(f"{len(weights)} weights for {len(items)} tasks")
    out: list = [None] * len(items)

    def done(i: int, get) -> None:
        """Record task i's result (``get()``), or its failure through on_error."""
        try:
            out[i] = get()
        except Exception as exc:        # the task's own error, or its worker's death
            if on_error is None:
                raise
            out[i] = on_error(i, exc)
        if on_result is not None:
            on_result(i, out[i])
        if progress is not None:
            progress(weights[i])

    if scheduler is not None:
        client = _client(check_scheduler(scheduler) if isinstance(scheduler, str) else scheduler)
        try:
            from dask.distributed import as_completed as dask_completed
            futures = client.map(fn, items, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            try:
                for f in dask_completed(futures):
                    done(index[f.key], f.result)
            except BaseException:
                client.cancel(futures)
                raise
        finally:
            client.close()
        return out
    if workers == 1 or len(items) <= 1:
        for i, item in enumerate(items):
            done(i, lambda item=item: fn(item))
        return out
    # a worker that dies breaks its pool: without on_error that is raised; with it, the tasks
    # left run again one at a time, so the one that kills its worker is known and reported
    pending, width = list(range(len(items))), workers
    while pending:
        pending = _pool_round(fn, items, pending, width, done, retry=on_error is not None)
        width = 1
    return out


def _pool_round(fn, items, pending: list[int], width: int, done, *, retry: bool) -> list[int]:
    """Run ``pending`` on a pool of ``width`` processes. When a worker dies (the pool is then
    broken) and ``retry``: returns the tasks left; on one process (tasks run in order) the
    task running then is the first unfinished one: it is reported failed, not returned."""
    finished: set[int] = set()
    ex = ProcessPoolExecutor(max_workers=min(width, len(pending)), mp_context=multiprocessing.get_context("forkserver"),
                             initializer=_ignore_sigint)
    try:
        futures = {ex.submit(fn, items[i]): i for i in pending}
        for f in as_completed(futures):
            i = futures[f]
            exc = f.exception()
            if isinstance(exc, BrokenProcessPool) and retry:
                break
            done(i, f.result)
            finished.add(i)
    except BaseException:
        _stop_pool(ex)
        raise
    ex.shutdown(wait=True)
    left = [i for i in pending if i not in finished]
    if left and width == 1:
        culprit = left.pop(0)
        done(culprit, _raiser(BrokenProcessPool(f"the worker process died while running task {culprit}")))
    return left


def _ignore_sigint() -> None:
    """A worker's start: SIGINT (Ctrl-C reaches the whole process group) is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_pool(ex: ProcessPoolExecutor) -> None:
    """Stop an interrupted pool now (module docstring): SIGTERM to its workers, SIGKILL to
    those alive after STOP_SECONDS, then its forkserver and resource tracker."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.terminate()
        except (OSError, ValueError):
            pass
    deadline = time.monotonic() + STOP_SECONDS
    for p in procs:
        try:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(2.0)
        except (OSError, ValueError, AssertionError):
            pass
    ex.shutdown(wait=False, cancel_futures=True)
    _stop_helpers()


def _stop_helpers() -> None:
    """Stop the forkserver and the resource tracker this process started (if any); the next
    pool starts new ones."""
    from multiprocessing import forkserver, resource_tracker
    for helper in (getattr(forkserver, "_forkserver", None), getattr(resource_tracker, "_resource_tracker", None)):
        stop = getattr(helper, "_stop", None)
        if stop is None:
            continue
        try:
            stop()
        except (OSError, ChildProcessError, ValueError, AttributeError, TypeError):
            pass


def _raiser(exc: BaseException):
    def get():
        raise exc
    return get


def chunks(n: int, size: int) -> list[list[int]]:
    """0..n-1 in consecutive chunks of at most ``size``."""
    size = max(1, int(size))
    return [list(range(k, min(k + size, n))) for k in range(0, n, size)]



def task_chunks(n: int, workers: int, scheduler=None) -> list[list[int]]:
    """0..n-1 cut into tasks for :func:`run_tasks`: about four per local worker, at most 25
    items each (so a progress bar moves and a cluster can spread them)."""
    per = 25 if scheduler is not None else max(1, min(25, -(-n // (4 * max(1, workers)))))
    return chunks(n, per)
