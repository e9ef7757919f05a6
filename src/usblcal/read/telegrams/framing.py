"""Framing of a log, whatever the engine: chunks of whole lines, the per-line :class:`Chunk`,
logger stamps, regex layouts, and the reader's worker threads.

A file is read in chunks of whole lines into a ring of reused buffers (:func:`read_chunks`);
an engine (:mod:`engine_compiled`, :mod:`engine_numpy`) frames each chunk into a
:class:`Chunk` subclass: where each line is, whether it is blank, has the layout's logger
prefix and a readable stamp, and which telegram it is. :mod:`records` makes the records.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from ..._types import Progress
from .errors import ErrorPolicy, IngestSummary, apply_policy
from .layouts import Layout, parse_stamps
from .rules import MAX_LINE, too_long
from .tables import gather_text

__all__ = ["CHUNK_BYTES", "MAX_AHEAD", "IN_FLIGHT", "Chunk", "read_chunks", "worker", "finish_stamps",
           "regex_to_bare", "line_texts"]

#: Default chunk size (bytes) of the reader.
CHUNK_BYTES = 1 << 23
#: Chunks an engine may frame ahead of the one whose records are being made.
MAX_AHEAD = 2
#: Chunks a reader may have in use at once (being read, framed ahead, made into records): the
#: ring of read buffers is one larger.
IN_FLIGHT = MAX_AHEAD + 2


@dataclass(eq=False, kw_only=True)
class Chunk:
    """One chunk of whole lines, framed: what both engines find per line.

    buf: the chunk's bytes (valid until :data:`IN_FLIGHT` more chunks are read); n: its lines;
    starts / ends: each line's byte span (a trailing CR excluded); blank, layout_bad (no
    logger prefix of the layout), stamp_bad (a prefix whose stamp cannot be read): per-line
    masks; tel: the telegram code (index into ``TELEGRAMS``, -1 unknown); logger: the logger
    stamp (UTC epoch seconds, NaN without one); first_lineno: the 1-based line number of the
    first line in the file (set when the chunks are taken in order)."""

    buf: bytes | memoryview
    n: int
    starts: np.ndarray
    ends: np.ndarray
    blank: np.ndarray
    layout_bad: np.ndarray
    stamp_bad: np.ndarray
    tel: np.ndarray
    logger: np.ndarray
    first_lineno: int = 1
    too_long: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.too_long is None:
            self.too_long = too_long(self.starts, self.ends)

    def linenos(self) -> np.ndarray:
        return self.first_lineno + np.arange(self.n)


def finish_stamps(d: np.ndarray, starts: np.ndarray, s0: np.ndarray, logger: np.ndarray, good: np.ndarray,
                  lay: Layout) -> np.ndarray:
    """Logger stamps the fixed-width readers left NaN read by :func:`layouts.parse_stamps`
    from the prefix's text (bytes starts .. s0 - 2; ``logger`` is updated in place), for the
    lines ``good`` (with a prefix); returns the stamp_bad mask (a prefix, no stamp)."""
    slow = ~np.isfinite(logger) & good
    if slow.any():
        ii = np.flatnonzero(slow)
        logger[slow] = parse_stamps(pl.Series(gather_text(d, starts[ii], s0[ii] - 1 - starts[ii])), lay)
    return good & ~np.isfinite(logger)


def line_texts(buf, starts: np.ndarray, ends: np.ndarray, idx: np.ndarray, linenos: np.ndarray) -> list[str]:
    """Texts of the lines idx, decoded for the first few (by line number) only; others ''.
    At most the first 240 bytes of a line are decoded (an excerpt is 80 characters; a line can
    be a whole file long)."""
    out = [""] * len(idx)
    for k in np.argsort(linenos[idx], kind="stable")[:5]:
        i = idx[k]
        out[k] = bytes(buf[starts[i]:min(ends[i], starts[i] + 240)]).decode("ascii", errors="replace")
    return out


def regex_to_bare(buf: bytes, first_lineno: int, lay: Layout, path: str, summary: IngestSummary,
                  policy: ErrorPolicy) -> tuple[bytes, np.ndarray]:
    """Apply a regex layout: returns (sentences joined by newlines, logger times). Lines too
    long to read (``line_too_long``), that do not match (``layout``) or whose stamp cannot be
    read (``bad_timestamp``) are counted here and become blank lines, so line numbers stay
    aligned."""
    assert lay.regex is not None  # a regex layout
    lines = pl.Series("l", buf.decode("ascii", errors="replace").split("\n")[:-1])
    long = (lines.str.strip_suffix("\r").str.len_chars() > MAX_LINE).to_numpy()
    linenos = first_lineno + np.arange(len(lines))
    if long.any():
        ii = np.flatnonzero(long)
        apply_policy(policy, "line_too_long", path, linenos[ii], [lines[int(i)][:240] for i in ii], summary)
        lines = pl.select(pl.when(pl.lit(pl.Series(long))).then(pl.lit("")).otherwise(pl.lit(lines))).to_series()
    g = lines.str.extract_groups(lay.regex)
    sent = g.struct.field("sentence")
    logger = parse_stamps(g.struct.field("time"), lay) if "(?P<time>" in lay.regex else np.full(len(lines), np.nan)
    nonblank = (lines.str.strip_chars() != "").to_numpy()
    bad = sent.is_null().to_numpy() & nonblank
    if bad.any():
        ii = np.flatnonzero(bad)
        apply_policy(policy, "layout", path, linenos[ii], [lines[int(i)] for i in ii], summary)
    stamp_bad = ~bad & nonblank & ("(?P<time>" in lay.regex) & ~np.isfinite(logger)
    if stamp_bad.any():
        ii = np.flatnonzero(stamp_bad)
        apply_policy(policy, "bad_timestamp", path, linenos[ii], [lines[int(i)] for i in ii], summary)
    # bad lines become blank lines (already counted), so line numbers stay aligned
    shown = pl.select(pl.when(pl.lit(pl.Series(bad | stamp_bad))).then(pl.lit("")).otherwise(sent.fill_null("")))
    text = "\n".join(shown.to_series().to_list()) + "\n"
    summary.blank -= int((bad | stamp_bad | long).sum())  # counted as bad, not blank
    return text.encode("ascii", errors="replace"), logger


_POOLS: dict[tuple[str, int], ThreadPoolExecutor] = {}


def worker(role: str) -> ThreadPoolExecutor:
    """The reader's worker thread for ``role`` ("split": the next chunk's split, "checks":
    checksums and stamps beside the split, "resolve": times of half the streams), created on
    first use in each process (a forked child does not inherit the parent's threads, so it
    gets its own)."""
    key = (role, os.getpid())
    if key not in _POOLS:
        _POOLS[key] = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"usblcal-ingest-{role}")
    return _POOLS[key]


def read_chunks(path: Path, chunk_bytes: int, skip: int = 0, progress: Progress | None = None):
    """Yield chunks of whole lines of a file, each ending in a newline (the last one gets one):
    the first of 1 MiB (or ``chunk_bytes`` if less), each next twice the last, up to ``chunk_bytes``;
    the first ``skip`` bytes of the file are left out.

    The file is read into a ring of reusable buffers (no copy per chunk, no fresh pages): a
    chunk (a memoryview) stays valid until :data:`IN_FLIGHT` more chunks have been yielded,
    which the reader's pipeline (``parse._read_one``) respects. A line longer than a chunk is
    carried over to the next; of a line longer than :data:`rules.MAX_LINE` only the first
    MAX_LINE + 1 bytes are kept (the rest is read past, up to its newline), so the engines
    count it ``line_too_long``: the memory stays bounded by the chunk size and the time linear
    in the file's size, whatever its lines. ``progress(n)``, when given, is called with the
    bytes skipped and then with the bytes of each read (so with every byte of the file, the
    bytes read past a long line too)."""
    keep = MAX_LINE + 1                   # what is kept of a line too long to read
    ring: list[bytearray | None] = [None] * (IN_FLIGHT + 1)
    slot = 0
    rest = b""                            # the start of the line the last read ended in
    dropping = False                      # reading past the rest of a line too long
    size = min(chunk_bytes, 1 << 20)      # small first chunks: the pipeline fills sooner
    if progress is not None and skip:
        progress(skip)
    with open(path, "rb") as f:
        f.seek(skip)                      # a byte-order mark (check_text_log)
        while True:
            need = len(rest) + size
            size = min(2 * size, chunk_bytes)
            ba = ring[slot]
            if ba is None or len(ba) < need:
                ba = ring[slot] = bytearray(need)
            mv = memoryview(ba)
            mv[: len(rest)] = rest
            got = f.readinto(mv[len(rest): need])
            if not got:
                break
            if progress is not None:
                progress(got)
            total = len(rest) + got
            if dropping:                  # the new bytes up to the line's end are left out
                nl = ba.find(b"\n", len(rest), total)
                if nl < 0:
                    continue
                tail = total - nl
                ba[len(rest): len(rest) + tail] = ba[nl: total]
                total = len(rest) + tail
                dropping = False
            cut = ba.rfind(b"\n", 0, total) + 1
            rest = bytes(mv[cut: min(total, cut + keep)])
            dropping = total - cut > keep
            if cut:
                yield mv[:cut]
                slot = (slot + 1) % len(ring)
    if rest:
        yield rest + b"\n"
