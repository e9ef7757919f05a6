"""The compiled reader engine: the glue between the reader and the C scanner (``_scan.c``).

One C scan per chunk, in a thread of its own without the GIL (:func:`scan_start` /
:func:`scan_finish`), finds the lines, the logger stamps, the checksums and the telegrams,
and puts each telegram's lines side by side with their fields split, numbers cast,
converted and checked; two chunks are scanned ahead of the one whose records Python makes
(:func:`scanned_records`). The scanner is configured at import with the tables of
:mod:`rules` (the field operations, conversion limits and line flags both engines share),
and at each read with the registry's field specs and addresses (:class:`ScanTables`); a scan
is given one :class:`ScanJob`, whose attributes it reads once, with its arrays in a
:class:`ScanArrays` (their names, extents and types are the scanner's ``_scan.ARRAYS``).
"""

from __future__ import annotations

import logging
import struct
import threading
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol

import numpy as np
import polars as pl

from .errors import ErrorPolicy, IngestSummary
from .framing import IN_FLIGHT, MAX_AHEAD, Chunk, finish_stamps
from .layouts import _ISO, _NAVIPAC, Layout, fast_stamps
from .records import Sink, convert_rows, count_chunk, report_bad
from .rules import (
    FLAG_BLANK,
    FLAG_CK_OK,
    FLAG_HAS_CK,
    FLAG_LAYOUT_BAD,
    KINDS,
    SCANNER_OPS,
    framing_rejections,
    scanner_choices,
    scanner_config,
    scanner_final,
    scanner_op,
    sentence_rejections,
    too_long,
)
from .tables import TELEGRAMS, ReaderOptions, ScannedFields, gather_text, n_fields, parse_fields, parse_pattern

__all__ = ["compiled_available", "unavailable_reason", "ScanTables", "ScanArrays", "ScanJob", "ScanBuffers",
           "ScannedChunk", "CompiledEngine", "scan_start", "scan_finish", "scanned_records"]

_log = logging.getLogger(__name__)

#: One field spec as the scanner reads it (``_scan.c`` FieldSpec): operation code, choice
#: count, 4 choice lengths, (keep, set by the scanner), pad; lo, hi, largest degrees; 4 choices.
_FIELD_SPEC = struct.Struct("<BB4BBxddd4Q")

_cscan: ModuleType | None       # the compiled splitter and caster, None when not built
try:  # the compiled splitter and caster (built at install; optional)
    from . import _scan
    _cscan = _scan
except ImportError as exc:  # pragma: no cover - depends on the installation
    _cscan = None
    _why = f"it was not built at installation (is a C compiler installed?): {exc}"
else:
    _why = ""
    try:
        if _cscan.FIELD_SPEC_SIZE != _FIELD_SPEC.size:
            raise ValueError(f"its field specs are {_cscan.FIELD_SPEC_SIZE} bytes, not {_FIELD_SPEC.size}")
        _cscan.configure(**scanner_config())
    except (AttributeError, TypeError, ValueError) as exc:  # pragma: no cover - a stale build
        _why = f"the built extension does not match this version (rebuild it: pip install -e .): {exc}"
        _log.warning("compiled log reader not used: %s", _why)
        _cscan = None


def compiled_available() -> bool:
    """Whether the compiled splitter and caster was built at installation."""
    return _cscan is not None


def unavailable_reason() -> str:
    """Why the compiled reader is not available ('' when it is)."""
    return "" if _cscan is not None else (_why or "it was turned off")


# ----------------------------------------------------------------------------- what a scan is given

def _pack(text: str) -> int:
    """A text as the scanner packs it: its first 8 bytes, little-endian."""
    return int.from_bytes(text.encode("ascii")[:8].ljust(8, b"\0"), "little")


def _field_specs(nf: int) -> tuple[bytes, bytes]:
    """For the compiled scanner: each telegram's field count, and per (telegram, field) its
    FieldSpec: the code of its operation (:func:`rules.scanner_op`), lo/hi and the largest
    degrees where the scanner converts it, and its choices where the scanner checks them
    (:func:`rules.scanner_choices`). What the scanner leaves (date6, hex, signed, fields past
    the masks', longer choice lists) :func:`tables.parse_fields`'s checks finish."""
    per_code = bytes(min(len(t.fields), nf) for t in TELEGRAMS.values())
    out = bytearray()
    nan = float("nan")
    for t in TELEGRAMS.values():
        for j in range(nf):
            f = t.fields[j] if j < len(t.fields) else None
            op = scanner_op(f, j)
            lo = hi = deg = nan
            choices: list[str] = []
            if f is not None and scanner_final(f, j):
                lo = f.lo if f.lo is not None else nan
                hi = f.hi if f.hi is not None else nan
                d_max = KINDS[f.kind].degrees_max
                deg = d_max if d_max is not None else nan
                choices = list(f.choices) if f.choices is not None and scanner_choices(f) else []
            packed = [_pack(ch) for ch in choices] + [0] * (4 - len(choices))
            lens = [len(ch) for ch in choices] + [0] * (4 - len(choices))
            out += _FIELD_SPEC.pack(SCANNER_OPS.index(op), len(choices), *lens, 0, lo, hi, deg, *packed)
    return per_code, bytes(out)


@dataclass(frozen=True, eq=False)
class ScanTables:
    """The registry as the scanner reads it, made once per read (for the registry as it is at
    the read's first chunk): n_fields per line, each telegram's field count and field specs,
    and its address by match kind, as (telegram code, bytes) pairs."""

    n_fields: int
    fields_per_code: bytes
    field_specs: bytes
    address: tuple
    talker: tuple
    literal: tuple
    lead: tuple

    @classmethod
    def of_registry(cls, nf: int) -> ScanTables:
        out: dict[str, list] = {"address": [], "talker": [], "literal": [], "lead": []}
        for code, t in enumerate(TELEGRAMS.values()):
            key = t.lead if t.match == "lead" else t.name
            assert key is not None  # a "lead" telegram has its lead
            out[t.match].append((code, key.encode("ascii")))
        per_code, specs = _field_specs(nf)
        return cls(nf, per_code, specs, *(tuple(out[k]) for k in ("address", "talker", "literal", "lead")))


class ScanArrays:
    """The arrays one scan fills, as attributes named as in ``_scan.ARRAYS``: per line (room
    lines) starts, ends, s0, aend, flags, code, stamps; per (field, position) values, packed,
    offset, length; per position of a known telegram's line (capacity) ndata, line_of,
    empty_bits, bad_bits, range_bits, known_flags; per telegram counts, base. ``sizes``:
    another length for some arrays (tests)."""

    starts: np.ndarray
    ends: np.ndarray
    s0: np.ndarray
    aend: np.ndarray
    flags: np.ndarray
    code: np.ndarray
    stamps: np.ndarray
    values: np.ndarray
    packed: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    ndata: np.ndarray
    line_of: np.ndarray
    empty_bits: np.ndarray
    bad_bits: np.ndarray
    range_bits: np.ndarray
    known_flags: np.ndarray
    counts: np.ndarray
    base: np.ndarray

    def __init__(self, room: int, capacity: int, nf: int, ncodes: int, sizes: dict[str, int] | None = None) -> None:
        self.room, self.capacity, self.nf = room, capacity, nf
        assert _cscan is not None  # the compiled engine runs only when it was built
        for name, extent, dtype in _cscan.ARRAYS:
            m = {"line": room, "position": capacity, "field": capacity, "code": ncodes}[extent]
            m = (sizes or {}).get(name, m)
            setattr(self, name, np.empty((nf, m) if extent == "field" else m, dtype))


@dataclass(eq=False)
class ScanJob:
    """Everything one scan is given (``_scan.scan`` / ``_scan.start`` read these attributes
    once): the chunk, its layout's prefix and stamp templates, the room of the per-line arrays
    and the capacity of the per-position ones, each telegram's room (caps; None: the scanner
    counts first), the registry's tables and the arrays to fill."""

    buf: bytes | memoryview
    prefix_spaces: int
    stamp_mode: int
    templates: list[bytes]
    room: int
    capacity: int
    caps: np.ndarray | None
    tables: ScanTables
    arrays: ScanArrays


def _stamp_templates(lay: Layout) -> tuple[int, list[bytes]]:
    """(stamp mode, templates) of a layout for the compiled scanner: 1 = the ISO forms by the
    prefix's length, 2 = the NaviPac form ending at the prefix, 0 = none (numpy/polars)."""
    if lay.name == "iso" and lay.prefix_spaces == 1:
        return 1, [tmpl.encode("ascii") for tmpl in _ISO.values()]
    if lay.name == "navipac":
        return 2, [_NAVIPAC.encode("ascii")]
    return 0, []


class ScanBuffers:
    """Reusable arrays of the compiled scanner, for the chunks of one read: fresh arrays of
    this size cost page faults every chunk; a few sets are recycled instead."""

    def __init__(self) -> None:
        self.free: list[ScanArrays] = []
        self.lock = threading.Lock()
        self.share: np.ndarray | None = None      # each telegram's share of the last chunk's lines
        self.bytes_per_line: float | None = None
        self._tables: ScanTables | None = None     # the scanner's tables of this read

    def tables(self, nf: int) -> ScanTables:
        """The registry's field specs and address tables for the scanner, built once per read."""
        if self._tables is None or self._tables.n_fields != nf:
            self._tables = ScanTables.of_registry(nf)
        return self._tables

    def capacities(self, n: int, ncodes: int) -> np.ndarray | None:
        """Room per telegram for the scanner to place a chunk's lines block by block (from the
        last chunk's shares, with a margin); None: count first (the scanner falls back to that
        by itself when a telegram overflows its room)."""
        if self.share is None or self.share.size != ncodes:
            return None
        return np.ceil(self.share * (1.1 * n)).astype(np.int64) + np.where(self.share > 0, 64, 0)

    def learn(self, counts: np.ndarray, n: int, size: int) -> None:
        self.share = counts / max(n, 1)
        self.bytes_per_line = size / max(n, 1)

    def room(self, buf) -> int:
        """Lines to make room for in a chunk: from the last chunk's line length, with a margin
        (a chunk with more lines is scanned again); the first chunk's lines are counted."""
        if self.bytes_per_line is None:
            assert _cscan is not None  # the compiled engine runs only when it was built
            return _cscan.count_lines(buf) + 1
        return int(len(buf) / (0.9 * self.bytes_per_line)) + 64

    def take(self, n: int, nf: int, ncodes: int) -> ScanArrays:
        """Arrays with room for n lines of nf fields."""
        with self.lock:
            for i, b in enumerate(self.free):
                if b.nf == nf and b.room >= n and b.counts.size == ncodes:
                    return self.free.pop(i)
        return ScanArrays(n, n, nf, ncodes)

    def give(self, arrays: ScanArrays | None) -> None:
        """Take back a scan's arrays once nothing refers to them (a chunk's records are made)."""
        if arrays is not None:
            with self.lock:
                if len(self.free) < IN_FLIGHT:
                    self.free.append(arrays)


# ----------------------------------------------------------------------------- a chunk's scan

class _ScanJobHandle(Protocol):
    """The scanner's Job (``_scan.start``): ``wait()`` gives the lines scanned."""

    def wait(self) -> int: ...


@dataclass(eq=False)
class _Scan:
    """A scan started by :func:`scan_start`, for :func:`scan_finish`."""

    job: _ScanJobHandle    # the scanner's Job
    spec: ScanJob
    lay: Layout
    logger_times: np.ndarray | None
    pool: ScanBuffers


@dataclass(eq=False, kw_only=True)
class ScannedChunk(Chunk):
    """A chunk scanned by the compiled scanner: s0 / aend per line (where the sentence and its
    address end); counts / base per telegram (its lines, where its region of positions
    starts); per position line_of (the line), ndata (data fields), known_flags (the line's
    flags); scanned: the fields; arrays: the scanner's arrays all these are views of (given
    back to the pool, :meth:`ScanBuffers.give`, once the records are made)."""

    s0: np.ndarray
    aend: np.ndarray
    counts: np.ndarray
    base: np.ndarray
    line_of: np.ndarray
    ndata: np.ndarray
    known_flags: np.ndarray
    scanned: ScannedFields
    arrays: ScanArrays | None


def scan_start(buf, lay: Layout, buffers: ScanBuffers, logger_times: np.ndarray | None = None,
               room: int | None = None) -> _Scan | None:
    """Start the compiled scan of a chunk in a thread of its own (C, no GIL): framing, logger
    stamps, checksums, telegram codes, then each telegram's lines side by side with their
    fields split and numbers cast. :func:`scan_finish` waits for it."""
    if len(buf) == 0:
        return None
    nf = n_fields()
    ncodes = len(TELEGRAMS)
    arrays = buffers.take(room or buffers.room(buf), nf, ncodes)
    n = arrays.room                 # the room: the scanner counts the lines itself
    mode, templates = _stamp_templates(lay)
    spec = ScanJob(buf, lay.prefix_spaces, mode, templates, n, n, buffers.capacities(n, ncodes),
                   buffers.tables(nf), arrays)
    assert _cscan is not None  # the compiled engine runs only when it was built
    return _Scan(_cscan.start(spec), spec, lay, logger_times, buffers)


def scan_finish(s: _Scan | None) -> ScannedChunk | None:
    """Wait for a scan started by :func:`scan_start`; the chunk's masks and logger times."""
    if s is None:
        return None
    got = s.job.wait()
    if got > s.spec.room:           # more lines than room: scan again with room enough
        s.pool.give(s.spec.arrays)
        again = scan_start(s.spec.buf, s.lay, s.pool, s.logger_times, room=got)
        assert again is not None  # the chunk is not empty
        s = again
        got = s.job.wait()
    n, b, lay = got, s.spec.arrays, s.lay
    s.pool.learn(b.counts, n, len(s.spec.buf))
    d = np.frombuffer(s.spec.buf, dtype=np.uint8)
    starts, s0, flags = b.starts[:n], b.s0[:n], b.flags[:n]
    blank = (flags & FLAG_BLANK) != 0
    layout_bad = (flags & FLAG_LAYOUT_BAD) != 0
    logger = np.full(n, np.nan) if s.logger_times is None else s.logger_times
    stamp_bad = np.zeros(n, bool)
    long = too_long(starts, b.ends[:n])
    if lay.prefix_spaces > 0:
        logger = b.stamps[:n] if s.spec.stamp_mode else fast_stamps(d, starts, s0 - 1, lay)
        stamp_bad = finish_stamps(d, starts, s0, logger, ~layout_bad & ~blank & ~long, lay)
    return ScannedChunk(buf=s.spec.buf, n=n, starts=starts, ends=b.ends[:n], blank=blank, layout_bad=layout_bad,
                        stamp_bad=stamp_bad, tel=b.code[:n], logger=logger, too_long=long, s0=s0, aend=b.aend[:n],
                        counts=b.counts, base=b.base, line_of=b.line_of, ndata=b.ndata, known_flags=b.known_flags,
                        scanned=ScannedFields(d, b.values, b.packed, b.offset, b.length, b.empty_bits, b.bad_bits,
                                              b.range_bits),
                        arrays=b)


def _scanned_addresses(c: ScannedChunk, idx: np.ndarray) -> pl.Series:
    """The address text (up to the first comma, or the checksum star) of lines idx of a
    scanned chunk: what the numpy path's address column holds."""
    s0 = c.s0[idx]
    return pl.Series(gather_text(c.scanned.data, s0, c.aend[idx] - s0))


def scanned_records(c: ScannedChunk | None, options: ReaderOptions, path: str, sink: Sink, summary: IngestSummary,
                    policy: ErrorPolicy) -> None:
    """The records of a scanned chunk, as :func:`engine_numpy.chunk_records` makes them: each
    telegram's lines are one contiguous slice of the field arrays, so nothing is gathered
    unless lines are rejected."""
    if c is None:
        return
    linenos = count_chunk(c, summary)
    bad, usable = framing_rejections(c.blank, c.layout_bad, c.stamp_bad, c.tel, c.too_long)
    any_stamp_bad = bool(c.stamp_bad.any())       # else every line of a known telegram is usable
    names = list(TELEGRAMS)
    for code, (cnt, start) in enumerate(zip(c.counts.tolist(), c.base.tolist())):
        if cnt == 0:
            continue
        region = slice(start, start + cnt)
        t = TELEGRAMS[names[code]]
        lines = np.array(c.line_of[region])
        fl = c.known_flags[region]
        reasons, ok = sentence_rejections(t, usable[lines] if any_stamp_bad else np.ones(cnt, bool),
                                          (fl & FLAG_HAS_CK) != 0, (fl & FLAG_CK_OK) != 0, c.ndata[region])
        bad.extend((r, lines[m]) for r, m in reasons)
        if ok.all():
            rows, idx = region, lines
        else:
            rows, idx = np.flatnonzero(ok) + region.start, lines[ok]
        if idx.size == 0:
            continue
        if t.pattern is None:
            vals, fbad = parse_fields(None, t, rows=rows, scanned=c.scanned)
        else:
            vals, fbad = parse_pattern(_scanned_addresses(c, idx), t)
        bad.extend(convert_rows(t, vals, fbad, idx, c.first_lineno, c.logger, options, sink, c.scanned.values))
    report_bad(bad, c, linenos, path, summary, policy)


class CompiledEngine:
    """The compiled engine in the reader's pipeline (``parse._read_one``): :meth:`start`
    starts a chunk's scan in a C thread, :meth:`finish` waits for it; :data:`framing.MAX_AHEAD`
    chunks are scanned ahead (both cores work); :meth:`release` gives the arrays back."""

    ahead = MAX_AHEAD
    records = staticmethod(scanned_records)

    def __init__(self, path: str) -> None:
        self.path = path
        self.buffers = ScanBuffers()

    def start(self, buf, lay: Layout, logger_times: np.ndarray | None = None) -> _Scan | None:
        return scan_start(buf, lay, self.buffers, logger_times)

    def finish(self, job: _Scan | None) -> ScannedChunk | None:
        return scan_finish(job)

    def release(self, chunk: ScannedChunk | None) -> None:
        if chunk is not None:
            self.buffers.give(chunk.arrays)
            chunk.arrays = None
