"""Output helpers: every file usblcal writes is written whole or not at all.

- :func:`atomic_path` writes into a temporary file beside the final target
  (``.NAME.PID.N.part``) and renames it over the target once it is complete and synced.
  A symbolic link is written through (the file it points to is replaced, the link stays);
  a target that is not a regular file (a directory, a device such as ``/dev/full``, a
  FIFO, a socket) is refused with :class:`OutputError`, as is a target under a file or in
  a directory that cannot be written. Any failure while writing (disk full, ...) raises
  :class:`OutputError` naming the target and the cause; the temporary file is removed and
  the target is left as it was.
- Live temporaries are registered: :func:`remove_temporaries` deletes them (the command
  line calls it from its SIGINT/SIGTERM handler). A temporary left by a process that was
  killed outright (SIGKILL) is removed by the next write to the same target.
- :func:`run_scope` is one run of a command: it has a run id (:func:`current_run_id`)
  stamped into every output (a ``run_id`` key in JSON objects, Parquet key-value metadata
  ``usblcal_run_id``, a PNG text chunk ``usblcal-run-id``, the HTML report's meta tag and,
  for a CSV table, the side file ``NAME.run.json`` with the table's size and SHA-256), and
  it holds every output of the run as a finished temporary until the run succeeds, then
  renames them all together (SIGINT and SIGTERM held for those few renames). A run that
  fails leaves every target as it was. :func:`run_id_of` reads a file's run id back, so a
  set of outputs mixed from two runs (only possible when a process is killed outright
  between two renames) is detectable.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import itertools
import json
import logging
import math
import os
import re
import secrets
import signal
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["OutputError", "check_output_target", "atomic_path", "write_text_atomic", "write_json_atomic", "json_text",
           "write_table_atomic", "csv_safe", "sidecar_path", "run_scope", "current_run_id", "new_run_id",
           "commit_outputs",
           "png_metadata", "run_id_of", "remove_temporaries", "live_temporaries", "stamped", "spooled",
           "RUN_ID_KEY", "SIDECAR_SUFFIX", "signals_deferred"]

#: The key of the run id in JSON objects and in Parquet key-value metadata (``usblcal_run_id``).
RUN_ID_KEY = "run_id"
_PARQUET_KEY = "usblcal_run_id"
_PNG_KEY = "usblcal-run-id"
SIDECAR_SUFFIX = ".run.json"


class OutputError(OSError):
    """An output that cannot be written (its message names the path and the cause)."""


# ---- targets ---------------------------------------------------------------------------------

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def check_output_target(path: str | os.PathLike) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself or, through symbolic links,
    the file they point to. Raises :class:`OutputError` when that is not a regular file,
    lies under a file, or its directory (or the nearest one that exists) cannot be written."""
    p = Path(path)
    if str(path) == "":
        raise OutputError("empty output path")
    target = Path(os.path.realpath(p))
    via = f" (the symbolic link {p} points to {target})" if p.is_symlink() else ""
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        st = None      # reported below: a parent is a file
    except OSError as exc:
        raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputError(f"cannot write {p}: it is {_kind(st.st_mode)}, not a regular file{via}")
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        if parent.is_symlink():      # a dangling link where a folder should be
            raise OutputError(f"cannot write {p}: {parent} is a broken symbolic link")
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"cannot write {p}: {parent} is not a directory{via}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {p}: the directory {parent} is not writable{via}")
    return target


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; return those created (deepest last)."""
    missing = []
    d = folder
    while not d.exists():
        missing.append(d)
        d = d.parent
    for d in reversed(missing):
        os.mkdir(d)
    return list(reversed(missing))


def _remove_dirs(created: list[Path]) -> None:
    for d in reversed(created):
        try:
            os.rmdir(d)
        except OSError:
            pass


# ---- temporaries -----------------------------------------------------------------------------

_LIVE: set[Path] = set()
_COUNTER = itertools.count()


def live_temporaries() -> list[Path]:
    """The temporaries this process is writing or holding for its run (for tests)."""
    return sorted(_LIVE)


def remove_temporaries() -> None:
    """Delete every live temporary of this process (safe to call from a signal handler)."""
    pid = f".{os.getpid()}."
    for tmp in list(_LIVE):
        if pid in tmp.name:             # a forked child leaves its parent's temporaries alone
            try:
                os.unlink(tmp)
            except OSError:
                pass
        _LIVE.discard(tmp)


@contextmanager
def spooled(stream, name: str = "stdin") -> Iterator[Path]:
    """Copy the binary ``stream`` (e.g. ``sys.stdin.buffer``) into a private temporary file
    (mode 0600, in the system's temporary folder) and yield its path; the file is removed
    afterwards, and by :func:`remove_temporaries` if a signal ends the process first."""
    import shutil
    import tempfile
    tmp = _new_temporary(Path(tempfile.gettempdir()) / f"usblcal-{name}", 0o600)
    try:
        with open(tmp, "wb") as fh:
            shutil.copyfileobj(stream, fh, 1 << 20)
        yield tmp
    finally:
        _discard(tmp)


def _sweep_stale(target: Path) -> None:
    """Remove temporaries of ``target`` left by processes that no longer exist (SIGKILL)."""
    pat = re.compile(rf"^\.{re.escape(target.name)}\.(\d+)(?:\.\d+)?\.part$")
    try:
        names = os.listdir(target.parent)
    except OSError:
        return
    for name in names:
        m = pat.match(name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
            continue                    # that process is alive: its temporary is its own
        except ProcessLookupError:
            pass
        except (PermissionError, OverflowError):
            continue
        try:
            os.unlink(target.parent / name)
        except OSError:
            pass


def _new_temporary(target: Path, mode: int | None) -> Path:
    while True:
        tmp = target.with_name(f".{target.name}.{os.getpid()}.{next(_COUNTER)}.part")
        _LIVE.add(tmp)                  # registered before it exists: a signal in between cannot orphan it
        try:
            # created with its final mode (never wider for a moment; the umask may narrow it, fchmod sets it)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 if mode is None else mode & 0o777)
        except FileExistsError:
            _LIVE.discard(tmp)
            continue
        except BaseException:
            _LIVE.discard(tmp)
            raise
        try:
            if mode is not None:
                os.fchmod(fd, mode)
        finally:
            os.close(fd)
        return tmp


def _discard(tmp: Path) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    _LIVE.discard(tmp)


def _sync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sync_dirs(dirs) -> None:
    for d in set(dirs):
        try:
            _sync(d)
        except OSError:
            pass


def _cause(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


def _is_write_error(exc: BaseException) -> bool:
    """An error of the writer itself (the disk, the file system), not a bug in the caller."""
    return isinstance(exc, OSError) or (type(exc).__module__.startswith("polars") and
                                        ("os error" in str(exc) or "IO error" in str(exc)))


_HOLDING: list[int] = []          # non-empty while a run renames its outputs; signals that arrived then
_HOLD_DEPTH = [0]


def signals_deferred(signum: int) -> bool:
    """True (and ``signum`` is kept for later) while a run is renaming its outputs: a signal
    handler calls this first and returns at once when it is True, so the set of renames is
    never cut. The signal is raised again when the renames are done."""
    if _HOLD_DEPTH[0] > 0:
        _HOLDING.append(signum)
        return True
    return False


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM (delivered afterwards) for the renames of a run.

    Two layers: the thread's signal mask, and a flag the Python-level handler checks
    (:func:`signals_deferred`), because a process-directed signal may be taken by another
    thread (the reader's), whose C handler then has the main thread run the Python handler
    whatever its mask says."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    _HOLD_DEPTH[0] += 1
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, OSError, ValueError):
        old = None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        _HOLD_DEPTH[0] -= 1
        if _HOLD_DEPTH[0] == 0 and _HOLDING:
            signum = _HOLDING[0]
            _HOLDING.clear()
            os.kill(os.getpid(), signum)


# ---- runs ------------------------------------------------------------------------------------

class _Run:
    def __init__(self, run_id: str):
        self.run_id = run_id
        self.pending: dict[Path, Path] = {}       # target -> finished temporary

    def hold(self, target: Path, tmp: Path) -> None:
        old = self.pending.pop(target, None)
        if old is not None:
            _discard(old)
        self.pending[target] = tmp

    def commit(self) -> None:
        items, self.pending = list(self.pending.items()), {}
        done: list[Path] = []
        try:
            with _signals_held():
                while items:
                    target, tmp = items[0]
                    try:
                        os.replace(tmp, target)
                    except OSError as exc:
                        raise OutputError(f"cannot write {target}: {_cause(exc)}") from None
                    _LIVE.discard(tmp)
                    done.append(target.parent)
                    items.pop(0)
        finally:
            for _, tmp in items:
                _discard(tmp)
            _sync_dirs(done)

    def discard(self) -> None:
        for tmp in self.pending.values():
            _discard(tmp)
        self.pending = {}


_RUNS: list[_Run] = []


def new_run_id() -> str:
    """A fresh run id: UTC time and 8 random hex digits, e.g. ``20260314T101502Z-3f9a0c12``."""
    return f"{_dt.datetime.now(_dt.UTC):%Y%m%dT%H%M%SZ}-{secrets.token_hex(4)}"


def current_run_id() -> str | None:
    """The id of the innermost :func:`run_scope`, or None outside one."""
    return _RUNS[-1].run_id if _RUNS else None


@contextmanager
def run_scope(run_id: str | None = None) -> Iterator[str]:
    """One run: outputs written inside it are stamped with the run id and held as finished
    temporaries; on leaving the scope normally they replace their targets together, on an
    exception they are removed and every target is left as it was. Yields the run id."""
    run = _Run(run_id or new_run_id())
    _RUNS.append(run)
    try:
        yield run.run_id
    except BaseException:
        run.discard()
        raise
    finally:
        _RUNS.remove(run)
    run.commit()


def commit_outputs() -> None:
    """Rename the outputs the current run holds over their targets now (e.g. diagnostics a
    command keeps even though it then fails); a no-op outside a run."""
    if _RUNS:
        _RUNS[-1].commit()


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside the target of ``path``; write the output there.

    On success the temporary is synced and replaces the target (at the end of the current
    :func:`run_scope`, if any); on an exception it is removed and the target is left as it
    was. Write errors become :class:`OutputError` naming ``path`` and the cause.
    """
    target = check_output_target(path)
    try:
        created = _make_parents(target.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: cannot create {exc.filename or target.parent}: "
                          f"{_cause(exc)}") from None
    _sweep_stale(target)
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode) if target.exists() else None
        tmp = _new_temporary(target, mode)
    except OSError as exc:
        _remove_dirs(created)
        raise OutputError(f"cannot write {path}: {_cause(exc)}") from None
    try:
        try:
            yield tmp
            _sync(tmp)
        except BaseException as exc:
            if _is_write_error(exc):
                raise OutputError(f"cannot write {path}: {_cause(exc)}") from None
            raise
        if _RUNS:
            _RUNS[-1].hold(target, tmp)
            return
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {_cause(exc)}") from None
        _LIVE.discard(tmp)
        _sync_dirs([target.parent])
    except BaseException:
        _discard(tmp)
        _remove_dirs(created)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    return Path(path)


def stamped(obj: Any) -> Any:
    """``obj`` with the current run id under ``run_id`` when it is a dict and a run is active."""
    rid = current_run_id()
    if rid is not None and isinstance(obj, dict):
        return {**obj, RUN_ID_KEY: rid}
    return obj


def _finite_or_null(obj: Any, where: str, found: list[str]) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        found.append(where or "the value")
        return None
    if isinstance(obj, dict):
        return {k: _finite_or_null(v, f"{where}.{k}" if where else str(k), found) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(v, f"{where}[{i}]", found) for i, v in enumerate(obj)]
    return obj


def json_text(obj: Any, *, stamp: bool = True, name: str = "JSON") -> str:
    """``obj`` as indented JSON text (with ``stamp``, :func:`stamped`), as every JSON output
    of usblcal is written, to a file or to standard output. A NaN or infinity is written as
    null, as the HTML report shows it (an empty cell), and logged as a warning naming
    ``name`` and the keys: the output is written, never lost to a non-finite value, and
    never holds a literal JSON cannot read (a result reader refuses a null where a value is
    needed, docs/json-result.md)."""
    body = stamped(obj) if stamp else obj
    try:
        return json.dumps(body, indent=2, allow_nan=False) + "\n"
    except ValueError:
        pass
    found: list[str] = []
    clean = _finite_or_null(body, "", found)
    shown = ", ".join(found[:10]) + (f", ... ({len(found) - 10} more)" if len(found) > 10 else "")
    logging.getLogger(__name__).warning("%s: %d value(s) not finite, written as null: %s", name, len(found), shown)
    return json.dumps(clean, indent=2, allow_nan=False) + "\n"


def write_json_atomic(path: str | os.PathLike, obj: Any, *, stamp: bool = True) -> Path:
    """Write ``obj`` as indented JSON (:func:`json_text`) to ``path`` whole or not at all
    (with ``stamp``, a dict gets the current run id, :func:`stamped`; a caller whose keys
    are data stamps its entries itself)."""
    return write_text_atomic(path, json_text(obj, stamp=stamp, name=str(path)))


def sidecar_path(path: str | os.PathLike) -> Path:
    """The run-stamp side file of a CSV table: ``NAME.run.json`` beside it."""
    p = Path(path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def _sha256(path: Path) -> tuple[str, int]:
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            n += len(block)
    return h.hexdigest(), n


#: The control characters a CSV cell never holds raw (C0 but tab, newline and carriage
#: return, which CSV quotes; DEL; C1): a NUL or ESC from an input's label.
_CSV_CONTROL = "[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]"


def csv_safe(df):
    """``df`` with every control character of its text columns (:data:`_CSV_CONTROL`)
    written as a visible escape (``usblcal._text.printable``: ``\\x00``), as the console
    and the HTML report show it; columns without one are untouched (no copy of the data)."""
    import polars as pl

    from ._text import printable
    fix = [c for c, t in df.schema.items() if t == pl.Utf8 and df[c].str.contains(_CSV_CONTROL).any()]
    if not fix:
        return df
    return df.with_columns(pl.col(c).map_elements(lambda v: printable(v, max_chars=None), return_dtype=pl.Utf8)
                           for c in fix)


def write_table_atomic(df, path: str | os.PathLike) -> Path:
    """Write a polars DataFrame to CSV or Parquet (by suffix) whole or not at all, stamped
    with the current run id: Parquet key-value metadata ``usblcal_run_id``; for CSV the side
    file :func:`sidecar_path` (run id, size, SHA-256 of the table), so the table itself
    keeps its contract. CSV text passes through :func:`csv_safe`; Parquet keeps it as read."""
    p = Path(path)
    rid = current_run_id()
    parquet = p.suffix.lower() in (".parquet", ".pq")
    with atomic_path(p) as tmp:
        if parquet:
            df.write_parquet(tmp, metadata={_PARQUET_KEY: rid} if rid else None)
        else:
            csv_safe(df).write_csv(tmp)
        digest = None if parquet or rid is None else _sha256(tmp)
    if digest is not None:
        from . import __version__
        write_json_atomic(sidecar_path(p), {"table": p.name, "bytes": digest[1], "sha256": digest[0],
                                            "usblcal_version": __version__})
    return p


def png_metadata() -> dict:
    """PNG text chunks for ``savefig(metadata=...)``: the current run id, if any."""
    rid = current_run_id()
    return {_PNG_KEY: rid} if rid else {}


_META_RE = re.compile(rb'<meta name="?usblcal-run-id"? content="([^"]*)"')
_MD_RE = re.compile(r"<!-- usblcal run id: (\S+) -->")


def _png_text(path: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    with open(path, "rb") as fh:
        if fh.read(8) != b"\x89PNG\r\n\x1a\n":
            return out
        while True:
            head = fh.read(8)
            if len(head) < 8:
                return out
            n, kind = int.from_bytes(head[:4], "big"), head[4:]
            data = fh.read(n)
            fh.read(4)
            if kind == b"tEXt" and b"\0" in data:
                k, v = data.split(b"\0", 1)
                out[k.decode("latin-1")] = v.decode("latin-1")
            if kind == b"IEND":
                return out


def run_id_of(path: str | os.PathLike) -> str | None:
    """The run id stamped into an output usblcal wrote, or None when it has none (or, for a
    CSV table, when its side file is missing or describes other content: the table then
    did not come from the run the side file names)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".json":
        with open(p, encoding="utf-8") as fh:
            d = json.load(fh)
        return d.get(RUN_ID_KEY) if isinstance(d, dict) else None
    if suffix in (".html", ".htm"):
        with open(p, "rb") as fh:
            mb = _META_RE.search(fh.read(4096))
        return mb.group(1).decode() if mb else None
    if suffix in (".parquet", ".pq"):
        import polars as pl
        return pl.read_parquet_metadata(p).get(_PARQUET_KEY)
    if suffix == ".png":
        return _png_text(p).get(_PNG_KEY)
    if suffix in (".md", ".markdown"):
        m = _MD_RE.search(p.read_text(encoding="utf-8"))
        return m.group(1) if m else None
    side = sidecar_path(p)
    if not side.exists():
        return None
    with open(side, encoding="utf-8") as fh:
        meta = json.load(fh)
    digest, n = _sha256(p)
    if meta.get("sha256") != digest or meta.get("bytes") != n:
        return None
    return meta.get(RUN_ID_KEY)
