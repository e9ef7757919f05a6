"""Reading logger files: the public entry (:func:`read_logs`, :func:`read_log_text`) and the
pipeline that ties the reader's stages together.

A file is read in chunks of whole lines (:mod:`framing`), each framed and split by one of two
engines with the same results (tests/test_ingest_engines.py): the compiled scanner
(:mod:`engine_compiled`, ``_scan.c``) or numpy and polars (:mod:`engine_numpy`). Either way no
Python loop runs over lines: each telegram's rows are taken through its field table
(:func:`tables.parse_fields`), the checks of :mod:`rules` and its converter
(:mod:`records`). Then :mod:`timing` gives every record its UTC time (dates from
ZDA/RMC/dated telegrams or the logger's date, with midnight rollover; each stream takes the
sentence's time or the logger's, minus its latency), and :func:`_frames` makes one polars
table per telegram.
"""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from ..._types import Progress
from .engine_compiled import CompiledEngine, compiled_available
from .engine_numpy import NumpyEngine
from .errors import ErrorPolicy, IngestSummary, LogError
from .framing import CHUNK_BYTES, read_chunks, regex_to_bare
from .layouts import Layout
from .layouts import layout as _layout
from .records import Part, Sink, apply_phinf
from .settings import ENGINES, LogData, ReadSettings, StreamSettings
from .sniff import HEAD_BYTES, check_distinct, check_text_log
from .tables import TELEGRAMS
from .timing import KEYED, resolve

__all__ = ["StreamSettings", "ReadSettings", "LogData", "read_logs", "read_log_text", "CHUNK_BYTES",
           "ENGINES", "compiled_available"]

_RELEASED = np.empty(0, dtype=np.int64)     # a part's line numbers once copied into its frame


def _read_one(chunks, path: str, settings: ReadSettings) -> tuple[dict[str, list[Part]], IngestSummary]:
    """The records of one file (its chunks, in order), timed, and its summary.

    The engine frames up to ``engine.ahead`` chunks ahead (in threads of their own) of the one
    whose records are made, so at most :data:`framing.IN_FLIGHT` chunks are in use at once
    (read, framed, made into records). With a regex layout each chunk is first turned into
    bare sentences and counted in order, so it is framed without reading ahead."""
    policy = ErrorPolicy(settings.policy)
    lay = _layout(settings.layout, settings.time_format)
    summary = IngestSummary(files=[path])
    sink = Sink()
    # the two engines share their methods, each with its own chunk type
    engine: Any = CompiledEngine(path) if settings.compiled() else NumpyEngine(path)
    lineno = 1

    def finish(job) -> None:
        nonlocal lineno
        c = engine.finish(job)
        if c is not None:
            c.first_lineno = lineno       # chunks are finished in order
            lineno += c.n
        engine.records(c, settings.options, path, sink, summary, policy)
        engine.release(c)

    pending: deque = deque()
    ahead = 0 if lay.regex is not None else engine.ahead
    for chunk in chunks:
        if lay.regex is not None:
            bare, logger = regex_to_bare(bytes(chunk), lineno, lay, path, summary, policy)
            pending.append(engine.start(bare, Layout("bare"), logger))
        else:
            pending.append(engine.start(chunk, lay))
        if len(pending) > ahead:
            finish(pending.popleft())
    while pending:
        finish(pending.popleft())
    parts = sink.flush()
    apply_phinf(parts, path, summary, policy)
    return resolve(parts, settings, path, summary, policy), summary


def _frames(per_file: list[tuple[str, dict[str, list[Part]]]]) -> dict[str, pl.DataFrame]:
    """One DataFrame per telegram: the parts' numpy arrays are taken without copying (polars
    chunks), sorted by time only if they are not already. (Within one file, the records of a
    stream that is not keyed by transponder are in strictly increasing time already: the
    records that are not were rejected as time_backwards or duplicate_time.)"""
    out: dict[str, list[pl.DataFrame]] = {}
    for path, tables in per_file:
        file_col = pl.Series("file", [path], dtype=pl.Categorical)
        for name, plist in tables.items():
            for p in plist:
                n = len(p)
                cols = [pl.Series("time", p.time), file_col.new_from_index(0, n), pl.Series("lineno", p.lineno)]
                p.time, p.lineno = None, _RELEASED      # copied into the frame: let the arrays go
                for k in list(p.columns):
                    v = p.columns.pop(k)
                    cols.append(pl.Series(k, v.astype(str) if v.dtype == object else v))
                out.setdefault(name, []).append(pl.DataFrame(cols))
    res = {}
    for k in list(out):
        parts = out.pop(k)
        df = pl.concat(parts, how="diagonal_relaxed", rechunk=False) if len(parts) > 1 else parts[0]
        del parts
        ok = len(per_file) == 1 and TELEGRAMS[k].kind not in KEYED
        ok = ok or df.select((pl.col("time").diff().fill_null(0.0) >= 0).all()).item()
        res[k] = df if ok else df.sort("time", maintain_order=True)
    return res


def read_logs(paths: list[str | os.PathLike] | str | os.PathLike, settings: ReadSettings | None = None,
              progress: Progress | None = None) -> LogData:
    """Read logger files (text telegram logs) into per-telegram tables, counting every bad line.

    Files are only read. Raises :class:`LogError` (policy ``"raise"``) on the first bad
    line, and whatever the policy for a missing file, a file given twice (by another name or
    as a copy) and a file that is not a text log (UTF-16, CR line endings, gzip; the message
    says how to convert it). A UTF-8 byte-order mark is skipped (a note says so).
    ``progress(n)``, when given, is called with the bytes of each chunk as it is read.
    """
    settings = settings or ReadSettings()
    given = [paths] if isinstance(paths, (str, os.PathLike)) else paths
    summary = IngestSummary()
    per_file = []
    files = [Path(p) for p in given]
    for p in files:
        if not p.is_file():
            raise LogError("file not found", path=str(p))
    check_distinct(files)
    for p in files:
        with open(p, "rb") as f:
            skip = check_text_log(f.read(HEAD_BYTES), str(p))
        tables, s = _read_one(read_chunks(p, settings.chunk_bytes, skip, progress), str(p), settings)
        if skip:
            s.notes.append(f"{p}: the UTF-8 byte-order mark at its start was skipped")
        summary.merge(s)
        per_file.append((str(p), tables))
    return LogData(_frames(per_file), summary)


def read_log_text(text: str | bytes, settings: ReadSettings | None = None, name: str = "<text>") -> LogData:
    """Read a log given as text (tests, pipes): same as :func:`read_logs` on one file."""
    settings = settings or ReadSettings()
    data = text.encode("ascii", errors="replace") if isinstance(text, str) else text
    if data and not data.endswith(b"\n"):
        data += b"\n"
    chunks = [data] if data else []
    tables, s = _read_one(iter(chunks), name, settings)
    return LogData(_frames([(name, tables)]), s)
