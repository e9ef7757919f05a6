"""Reading logger files: framing, checksums, dispatch to the telegram tables, times.

A file is read in chunks of whole lines (a ring of reused buffers). Two engines split a
chunk, with the same results (tests/test_ingest_engines.py):

- compiled (``_scan.c``; ``_scan_start`` / ``_scan_finish`` / ``_scanned_records``): one
  C scan per chunk in a thread of its own, without the GIL, finds the lines, the logger
  stamps, the checksums and the telegrams, and puts each telegram's lines side by side
  with their fields split, numbers cast, converted and checked; two chunks are scanned
  ahead of the one whose records Python makes;
- numpy (``_split_chunk`` / ``_chunk_records``): numpy finds the lines, the logger prefix,
  the ``*hh`` checksum (an XOR prefix scan: the XOR of any byte range is two look-ups) and
  the field counts; polars' CSV reader splits all fields at once and every number column
  is cast once; the next chunk's split runs in a worker thread.

Either way no Python loop runs over lines: each telegram's rows are taken through its
field table (:func:`tables.parse_fields`) and converter. Times of day get their dates from
ZDA/RMC/dated telegrams (or the logger's date), with midnight rollover; each stream takes
the sentence's time or the logger's, minus its latency.
"""

from __future__ import annotations

import os
import struct
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from .checks import check_date, check_number
from .errors import ErrorPolicy, IngestSummary, LogError, apply_policy
from .layouts import _ISO, _NAVIPAC, Layout, fast_stamps, layout as _layout, parse_stamps
from .sniff import HEAD_BYTES, check_distinct, check_text_log
from .tables import TELEGRAMS, CastColumns, ReaderOptions, ScannedFields, Telegram, gather_text, parse_fields

try:  # the compiled splitter and caster (built at install; optional)
    from . import _scan as _cscan
except ImportError:  # pragma: no cover - depends on the installation
    _cscan = None

__all__ = ["StreamSettings", "ReadSettings", "LogData", "read_logs", "read_log_text", "CHUNK_BYTES",
           "ENGINES", "compiled_available"]

#: Reader engines: "compiled" (the C splitter and caster, _scan.c), "numpy" (numpy and
#: polars only), "auto" (compiled when it was built at installation, else numpy).
ENGINES = ("auto", "compiled", "numpy")


def compiled_available() -> bool:
    """Whether the compiled splitter and caster was built at installation."""
    return _cscan is not None

#: Default chunk size (bytes) of the reader.
CHUNK_BYTES = 1 << 23

_HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i


@dataclass
class StreamSettings:
    """Timing of one stream (one telegram name).

    time_source: ``"sentence"`` (the telegram's own UTC time of day, dated from ZDA/RMC)
    or ``"logger"`` (the logger's receive stamp); None picks the sentence's time when the
    telegram has one, else the logger's. latency: seconds from measurement to the chosen
    stamp; it is subtracted. max_gap: longest gap (s) allowed between the two samples a
    USBL epoch is interpolated from (None: the ingest default).
    """

    time_source: str | None = None
    latency: float = 0.0
    max_gap: float | None = None

    def __post_init__(self) -> None:
        if self.time_source not in (None, "sentence", "logger"):
            raise ValueError(f"time_source must be 'sentence' or 'logger', not {self.time_source!r}")
        self.latency = check_number("latency", self.latency)
        if self.max_gap is not None:
            self.max_gap = check_number("max_gap", self.max_gap)


@dataclass
class ReadSettings:
    """How to read the logs: layout, error policy, per-stream timing, reader options.

    date: ``YYYY-MM-DD`` of the first record, for logs that carry no date at all (no
    ZDA/RMC, no dated telegram, no logger date); later midnights are detected as the time
    of day going back by more than 12 h. chunk_bytes: the largest chunk a file is read in
    (1 byte to 1 GiB; small chunks are slow, tests use them). streams: by telegram name
    (a registered telegram or ``EM3000``). Everything is checked when the settings are made.
    """

    layout: str | Layout = "bare"
    time_format: str | None = None
    policy: ErrorPolicy | str = ErrorPolicy.WARN
    streams: dict[str, StreamSettings] = field(default_factory=dict)
    options: ReaderOptions = field(default_factory=ReaderOptions)
    date: str | None = None
    chunk_bytes: int = CHUNK_BYTES
    engine: str = "auto"

    def __post_init__(self) -> None:
        try:
            self.policy = ErrorPolicy(self.policy)
        except ValueError:
            raise ValueError(f"policy must be one of {[e.value for e in ErrorPolicy]}, not {self.policy!r}") from None
        _layout(self.layout, self.time_format)                     # an unknown layout or bad regex: now
        self.chunk_bytes = int(check_number("chunk_bytes", self.chunk_bytes))
        if self.date is not None:
            check_date("date", self.date)
        if not isinstance(self.options, ReaderOptions):
            raise ValueError(f"options must be a ReaderOptions, not {self.options!r}")
        for name, st in self.streams.items():
            if name not in TELEGRAMS and name != "EM3000":
                raise ValueError(f"stream {name!r} is not a telegram the reader knows (known: "
                                 f"{', '.join(sorted(TELEGRAMS))}, EM3000); use the telegram's name, e.g. GGA, not GPGGA")
            if not isinstance(st, StreamSettings):
                raise ValueError(f"streams[{name!r}] must be a StreamSettings, not {st!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, not {self.engine!r}")
        if self.engine == "compiled" and _cscan is None:
            raise ValueError("engine 'compiled' asked for, but the compiled reader (_scan) was not built at "
                             "installation (is a C compiler installed?); use engine='numpy' or 'auto'")

    def compiled(self) -> bool:
        """Whether this read uses the compiled splitter and caster."""
        return self.engine == "compiled" or (self.engine == "auto" and _cscan is not None)

    def stream(self, name: str) -> StreamSettings:
        return self.streams.get(name, StreamSettings())


@dataclass
class LogData:
    """Records of every telegram read, by telegram name: polars DataFrames with ``time``
    (UTC epoch seconds), ``file``, ``lineno`` and the telegram kind's canonical columns."""

    tables: dict[str, pl.DataFrame]
    summary: IngestSummary

    def kind(self, kind: str) -> dict[str, pl.DataFrame]:
        return {k: v for k, v in self.tables.items() if TELEGRAMS[k].kind == kind and v.height}


# ----------------------------------------------------------------------------- per chunk

def _name_expr(addr: pl.Expr) -> pl.Expr:
    """Telegram code from the address column: index into list(TELEGRAMS), -1 when unknown."""
    by_addr = [t.name for t in TELEGRAMS.values() if t.match == "address"]
    talker = [t.name for t in TELEGRAMS.values() if t.match == "talker"]
    literal = [t.name for t in TELEGRAMS.values() if t.match == "literal"]
    body = addr.str.slice(1)
    dollar = addr.str.starts_with("$") | addr.str.starts_with("!")
    e = pl.when(dollar & body.is_in(by_addr)).then(body)
    e = e.when(dollar & (body.str.len_bytes() == 5) & body.str.slice(2).is_in(talker)).then(body.str.slice(2))
    e = e.when(addr.is_in(literal)).then(addr)
    for t in TELEGRAMS.values():
        if t.match == "lead":
            e = e.when(addr.str.starts_with(t.lead)).then(pl.lit(t.name))
    names = list(TELEGRAMS)
    return e.otherwise(pl.lit(None, dtype=pl.String)).replace_strict(
        names, list(range(len(names))), default=-1, return_dtype=pl.Int32)


def _code_of(addr: str | None) -> int:
    """Telegram code of one address (as :func:`_name_expr`)."""
    if not addr:
        return -1
    names = list(TELEGRAMS)
    if addr[0] in "$!":
        body = addr[1:]
        t = TELEGRAMS.get(body)
        if t is not None and t.match == "address":
            return names.index(body)
        t = TELEGRAMS.get(body[2:]) if len(body) == 5 else None
        if t is not None and t.match == "talker":
            return names.index(body[2:])
    t = TELEGRAMS.get(addr)
    if t is not None and t.match == "literal":
        return names.index(addr)
    for i, t in enumerate(TELEGRAMS.values()):
        if t.match == "lead" and addr.startswith(t.lead):
            return i
    return -1


def _telegram_codes(addr: pl.Series) -> np.ndarray:
    """Telegram code per row: the few distinct addresses of a chunk are looked up once each
    (the polars expression :func:`_name_expr` when a chunk has very many)."""
    u = addr.unique()
    if len(u) > 4096:
        return addr.to_frame("a").select(_name_expr(pl.col("a"))).to_series().fill_null(-1).to_numpy()
    keys = [a for a in u.to_list() if a is not None]
    codes = addr.replace_strict(keys, [_code_of(a) for a in keys], default=-1, return_dtype=pl.Int32).fill_null(-1)
    return codes.to_numpy()


class _Sink:
    """Accumulates good records of one file, per telegram: the small parts of consecutive
    chunks are joined into parts of at least ``part_rows`` records (few parts keep the later
    per-part work small; joining a few at a time keeps the memory peak low)."""

    def __init__(self, part_rows: int = 1 << 15) -> None:
        self.part_rows = part_rows
        self.parts: dict[str, list[dict]] = {}
        self.small: dict[str, list[dict]] = {}

    def add(self, name: str, cols: dict) -> None:
        small = self.small.setdefault(name, [])
        small.append(cols)
        if sum(len(c["lineno"]) for c in small) >= self.part_rows:
            self._join(name)

    def _join(self, name: str) -> None:
        small = self.small.pop(name, [])
        if not small:
            return
        if len(small) == 1:
            self.parts.setdefault(name, []).append(small[0])
            return
        keys = list(dict.fromkeys(k for c in small for k in c))
        sizes = [len(c["lineno"]) for c in small]
        joined = {k: np.concatenate([c[k] if k in c else np.full(m, np.nan) for c, m in zip(small, sizes)])
                  for k in keys}
        self.parts.setdefault(name, []).append(joined)

    def flush(self) -> dict[str, list[dict]]:
        """Every part, the last small ones joined."""
        for name in list(self.small):
            self._join(name)
        return self.parts



def _texts(buf: bytes, starts: np.ndarray, ends: np.ndarray, idx: np.ndarray, linenos: np.ndarray) -> list[str]:
    """Texts of the lines idx, decoded for the first few (by line number) only; others ''.
    At most the first 240 bytes of a line are decoded (an excerpt is 80 characters; a line can
    be a whole file long)."""
    out = [""] * len(idx)
    for k in np.argsort(linenos[idx], kind="stable")[:5]:
        i = idx[k]
        out[k] = bytes(buf[starts[i]:min(ends[i], starts[i] + 240)]).decode("ascii", errors="replace")
    return out


_LOW_BYTES = np.array([(1 << (8 * (r + 1))) - 1 for r in range(8)], dtype=np.uint64)


def _xor_between(d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """XOR of the bytes d[lo+1 .. hi] (inclusive) for each pair, as int64.

    An XOR prefix scan over the buffer read as little-endian 8-byte words (8 times fewer
    elements than a byte scan): the XOR of bytes 0..i is the scan up to the previous word
    XOR the low bytes of i's own word; the 8 byte lanes are folded at the end."""
    nw = (len(d) + 7) // 8
    pad = np.zeros(8 * nw, np.uint8)
    pad[: len(d)] = d
    w = pad.view("<u8")
    scan = np.empty(nw + 1, np.uint64)
    scan[0] = 0
    np.bitwise_xor.accumulate(w, out=scan[1:])

    def upto(i: np.ndarray) -> np.ndarray:
        q, r = np.divmod(i, 8)
        return scan[q] ^ (w[q] & _LOW_BYTES[r])
    x = upto(lo) ^ upto(hi)
    x ^= x >> np.uint64(32)
    x ^= x >> np.uint64(16)
    x ^= x >> np.uint64(8)
    return (x & np.uint64(0xFF)).astype(np.int64)


def _prefix_ends(d: np.ndarray, starts: np.ndarray, ends: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Start of the sentence after the k-th space of each line, and lines without k spaces.

    Fast path for k = 1 (one fixed-width stamp): when the first line's stamp length puts a
    space at the same offset of every line, no byte scan is needed (the stamp parser then
    checks every character of the stamp)."""
    if k == 1 and starts.size:
        first = bytes(d[starts[0]:ends[0]]).find(b" ")
        if first > 0:
            pos = starts + first
            if np.all((pos < ends) & (d[np.minimum(pos, len(d) - 1)] == 32)):
                return pos + 1, np.zeros(starts.size, bool)
    sp = np.flatnonzero(d == 32)
    j = np.searchsorted(sp, starts) + (k - 1)
    ok = j < len(sp)
    pos = np.where(ok, sp[np.minimum(j, len(sp) - 1)] if len(sp) else 0, 0)
    ok &= pos < ends
    return np.where(ok, pos + 1, starts), ~ok


_POOLS: dict[tuple[str, int], ThreadPoolExecutor] = {}


def _worker(role: str) -> ThreadPoolExecutor:
    """The reader's worker thread for ``role`` ("split": the next chunk's split, "checks":
    checksums and stamps beside the split), created on first use in each process (a forked
    child does not inherit the parent's threads, so it gets its own)."""
    key = (role, os.getpid())
    if key not in _POOLS:
        _POOLS[key] = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"usblcal-ingest-{role}")
    return _POOLS[key]


def _split_chunk(buf: bytes, first_lineno: int, lay: Layout, path: str,
                 logger_times: np.ndarray | None = None) -> dict | None:
    """Framing, checksums, logger stamps, the field split and the casts of one chunk: numpy
    and polars only, no summary or policy (so the next chunk's split can run in a worker
    thread while this one's records are made)."""
    d = np.frombuffer(buf, dtype=np.uint8)
    nl = np.flatnonzero(d == 10)
    n = len(nl)
    if n == 0:
        return None
    starts = np.empty(n, dtype=np.int64)
    starts[0] = 0
    starts[1:] = nl[:-1] + 1
    ends = nl.astype(np.int64)
    cr = (ends > starts) & (d[np.maximum(ends - 1, 0)] == 13)
    ends = ends - cr
    linenos = first_lineno + np.arange(n)
    blank = ends == starts

    # logger prefix: ends at the k-th space
    k = lay.prefix_spaces
    s0 = starts.copy()
    layout_bad = np.zeros(n, bool)
    if k > 0:
        s0, layout_bad = _prefix_ends(d, starts, ends, k)
        layout_bad &= ~blank

    # checksums: XOR of bytes s0+1 .. end-4 via a prefix scan
    L = ends - s0
    lead = d[np.minimum(s0, len(d) - 1)]
    nmea = (L > 0) & ((lead == 36) | (lead == 33))
    has_ck = nmea & (L >= 4) & (d[np.maximum(ends - 3, 0)] == 42)
    h1 = _HEX[d[np.maximum(ends - 2, 0)]]
    h2 = _HEX[d[np.maximum(ends - 1, 0)]]
    has_ck &= (h1 >= 0) & (h2 >= 0)
    # the checksum scan and the logger stamps (numpy, which releases the GIL) run in a worker
    # thread while polars splits the fields
    pool = _worker("checks")
    comp_f = pool.submit(_xor_between, d, s0, np.maximum(ends - 4, 0))
    stamps_f = pool.submit(fast_stamps, d, starts, s0 - 1, lay) if k > 0 else None

    # split all fields at once: checksum star and prefix separator become commas
    n_cols = 2 + _n_fields()    # the registry may have grown since import
    names = [f"f{i}" for i in range(n_cols + 1)]
    dummy = b"," * n_cols + b"\n"
    b = np.empty(len(d) + len(dummy), dtype=np.uint8)
    b[: len(dummy)] = np.frombuffer(dummy, np.uint8)
    b[len(dummy):] = d
    off = len(dummy)
    b[off + ends[has_ck] - 3] = 44
    if k > 0:
        # commas inside a logger prefix are the logger's, not field separators
        cpos = np.flatnonzero(d == 44)
        if cpos.size:
            line = np.searchsorted(starts, cpos, side="right") - 1
            inside = cpos < s0[line] - 1
            b[off + cpos[inside]] = 59
        b[off + s0[~layout_bad & ~blank] - 1] = 44
    b[off + ends[cr]] = 44
    # control bytes (NUL, a CR inside a line, ESC, ...) and non-ASCII bytes read as "?" in
    # fields, as in the compiled reader (no field of any telegram is valid with them; polars
    # would drop a CR before a comma); the checksums were taken on the bytes as they are
    odd = (b < 32) | (b > 127)
    odd[: len(dummy)] = False
    odd[off + nl] = False                       # the line ends
    if odd.any():
        b[odd] = 63
    ascii_only = True
    pk = 1 if k > 0 else 0
    addr = f"f{pk}"
    csv = dict(has_header=False, separator=",", quote_char=None, infer_schema=False, truncate_ragged_lines=True,
               new_columns=names, encoding="utf8" if ascii_only else "utf8-lossy")
    bb = b.tobytes()
    del b
    # the logger stamp (f0 with a prefix) is read from the bytes: its column is not split out
    df = pl.read_csv(bb, columns=list(range(pk, len(names))), **csv).slice(1)
    ck_ok = has_ck & ((h1 * 16 + h2) == comp_f.result())
    if df.height != n:  # pragma: no cover - would be a framing bug, not bad input
        raise LogError(f"internal framing error: {df.height} rows for {n} lines", path=path,
                       lineno=first_lineno)
    # the last non-empty column is the checksum (when there is one): it gives the field count
    # (trailing empty fields of a sentence without checksum count as absent)
    null = [s.to_numpy() for s in df.select(pl.all().is_null()).get_columns()]
    last = np.full(n, -1)
    for i, m in enumerate(null, start=pk):
        last[~m] = i
    n_data = last - pk - has_ck
    # a line with more fields than the columns read lost its last ones (and its checksum field)
    # to the ragged-line truncation: its field count is taken from its commas, as the compiled
    # reader counts it (every field with a checksum, up to the last non-empty one without)
    if k > 0:           # the sentence's commas, from those found for the prefix
        n_commas = np.searchsorted(cpos, ends) - np.searchsorted(cpos, s0)
    else:               # the line's (no prefix; no comma after a checksum star)
        n_commas = np.add.reduceat((d == 44).view(np.uint8), starts, dtype=np.int32)
    over = n_commas >= n_cols - pk
    if over.any():
        n_data[over] = n_commas[over]
        trailing = over & ~has_ck & (d[np.maximum(ends - 1, 0)] == 44)     # empty last fields: not counted
        for i in np.flatnonzero(trailing):
            n_data[i] = bytes(d[s0[i]:ends[i]]).rstrip(b",").count(b",")
    tel = _telegram_codes(df.get_column(addr))
    logger = np.full(n, np.nan) if logger_times is None else logger_times
    stamp_bad = np.zeros(n, bool)
    if k > 0:
        logger = stamps_f.result()
        slow = ~np.isfinite(logger) & ~layout_bad & ~blank
        if slow.any():
            f0 = pl.read_csv(bb, columns=[0], **csv).slice(1).get_column("f0")
            logger[slow] = parse_stamps(f0.filter(pl.Series(slow)), lay)
        stamp_bad = ~layout_bad & ~blank & ~np.isfinite(logger)

    cast = CastColumns.of(df, df.columns[1:], null[1:])
    return dict(buf=buf, n=n, starts=starts, ends=ends, linenos=linenos, blank=blank, layout_bad=layout_bad,
                stamp_bad=stamp_bad, has_ck=has_ck, ck_ok=ck_ok, n_data=n_data, tel=tel, logger=logger, df=df,
                cast=cast, pk=pk, addr=addr)


def _n_fields() -> int:
    """Data fields the compiled scanner keeps per line: the longest telegram's, plus two."""
    return max(len(t.fields) for t in TELEGRAMS.values()) + 2


def _specs() -> tuple[list, list, list, list]:
    """The registry's address tables for the compiled scanner: (code, bytes) per match kind."""
    out: dict[str, list] = {"address": [], "talker": [], "literal": [], "lead": []}
    for code, t in enumerate(TELEGRAMS.values()):
        out[t.match].append((code, (t.lead if t.match == "lead" else t.name).encode("ascii")))
    return out["address"], out["talker"], out["literal"], out["lead"]


class _ScanBuffers:
    """Reusable arrays of the compiled scanner, for the chunks of one read: fresh arrays of
    this size cost page faults every chunk; a few sets are recycled instead."""

    #: per line, then per (field, line of a known telegram), then per line of one
    LINE = (("starts", np.int64), ("ends", np.int64), ("s0", np.int64), ("aend", np.int64),
            ("flags", np.uint8), ("code", np.int16), ("stamps", np.float64))
    FIELD = (("values", np.float64), ("packed", np.uint64), ("offset", np.uint32), ("length", np.uint16))
    KNOWN = (("ndata", np.int16), ("line_of", np.int64), ("empty_bits", np.uint32), ("bad_bits", np.uint32),
             ("range_bits", np.uint32), ("known_flags", np.uint8))

    def __init__(self) -> None:
        self.free: list[dict] = []
        self.lock = threading.Lock()
        self.share: np.ndarray | None = None      # each telegram's share of the last chunk's lines
        self.bytes_per_line: float | None = None
        self._tables: tuple | None = None          # (nf, scanner tables) of this read

    def tables(self, nf: int) -> tuple:
        """The registry's field specs and address tables for the scanner, built once per read
        (for the registry as it is at the read's first chunk)."""
        if self._tables is None or self._tables[0] != nf:
            self._tables = (nf, (_field_specs(nf), _specs()))
        return self._tables[1]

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
            return _cscan.count_lines(buf) + 1
        return int(len(buf) / (0.9 * self.bytes_per_line)) + 64

    def take(self, n: int, nf: int) -> dict:
        """Arrays (by name, as LINE, FIELD, KNOWN) with room for n lines of nf fields."""
        with self.lock:
            for i, b in enumerate(self.free):
                if b["values"].shape[0] == nf and b["values"].shape[1] >= n:
                    return self.free.pop(i)
        cap = n
        out = {k: np.empty(cap, t) for k, t in self.LINE + self.KNOWN}
        out.update({k: np.empty((nf, cap), t) for k, t in self.FIELD})
        return out

    def give(self, c: dict | None) -> None:
        """Take back a chunk's arrays once its records are made (nothing refers to them then)."""
        if c is not None and "buffers" in c:
            b = c.pop("buffers")
            with self.lock:
                if len(self.free) < _IN_FLIGHT:
                    self.free.append(b)


_C_KINDS = {"f": 1, "s": 2, "hex": 2, "signed": 2, "i": 3, "hms": 4, "lat": 5, "lon": 6, "date6": 7}


def _pack(text: str) -> int:
    """A text as the scanner packs it: its first 8 bytes, little-endian."""
    return int.from_bytes(text.encode("ascii")[:8].ljust(8, b"\0"), "little")


def _field_specs(nf: int) -> tuple[bytes, bytes]:
    """For the compiled scanner: each telegram's field count, and per (telegram, field) its
    FieldSpec (see _scan.c): the kind, lo/hi, and up to 4 choices of up to 8 bytes. Fields
    from the 33rd on, and what the C side does not do (date6, hex, signed, longer choice
    lists), are left to :func:`tables.parse_fields`'s checks (kind 7 / no choices)."""
    per_code = bytes(min(len(t.fields), nf) for t in TELEGRAMS.values())
    out = bytearray()
    nan = float("nan")
    for t in TELEGRAMS.values():
        for j in range(nf):
            f = t.fields[j] if j < len(t.fields) else None
            kind = 0 if f is None else _C_KINDS[f.kind]
            if f is not None and j >= 32 and kind != 2:
                kind = 7
            in_c = f is not None and kind not in (0, 7) and f.kind not in ("hex", "signed")
            lo = f.lo if in_c and f.lo is not None else nan
            hi = f.hi if in_c and f.hi is not None else nan
            choices = list(f.choices) if in_c and f.kind == "s" and f.choices else []
            if len(choices) > 4 or any(len(ch) > 8 or not ch.isascii() for ch in choices):
                choices = []
            packed = [_pack(ch) for ch in choices] + [0] * (4 - len(choices))
            lens = [len(ch) for ch in choices] + [0] * (4 - len(choices))
            out += struct.pack("<BB4B2xdd4Q", kind, len(choices), *lens, lo, hi, *packed)
    return per_code, bytes(out)


def _stamp_templates(lay: Layout) -> tuple[int, list]:
    """(stamp mode, templates) of a layout for the compiled scanner: 1 = the ISO forms by the
    prefix's length, 2 = the NaviPac form ending at the prefix, 0 = none (numpy/polars)."""
    if lay.name == "iso" and lay.prefix_spaces == 1:
        return 1, [(0, tmpl.encode("ascii")) for tmpl in _ISO.values()]
    if lay.name == "navipac":
        return 2, [(0, _NAVIPAC.encode("ascii"))]
    return 0, []


def _scan_start(buf, lay: Layout, buffers: _ScanBuffers, logger_times: np.ndarray | None = None,
                room: int | None = None) -> dict | None:
    """Start the compiled scan of a chunk in a thread of its own (C, no GIL): framing, logger
    stamps, checksums, telegram codes, then each telegram's lines side by side with their
    fields split and numbers cast. :func:`_scan_finish` waits for it."""
    if len(buf) == 0:
        return None
    nf = _n_fields()
    b = buffers.take(room or buffers.room(buf), nf)
    n = b["values"].shape[1]            # the room: the scanner counts the lines itself
    mode, templates = _stamp_templates(lay)
    ncodes = len(TELEGRAMS)
    counts, base = np.empty(ncodes, np.int64), np.empty(ncodes, np.int64)
    tables = buffers.tables(nf)
    job = _cscan.start(buf, lay.prefix_spaces, n, b["values"].shape[1], nf, mode, ncodes, *tables[0],
                       templates, *tables[1], b["starts"], b["ends"], b["s0"], b["flags"], b["code"], b["stamps"],
                       counts, b["line_of"], b["ndata"], b["values"], b["packed"], b["offset"], b["length"],
                       b["aend"], b["empty_bits"], b["bad_bits"], buffers.capacities(n, ncodes), base,
                       b["range_bits"], b["known_flags"])
    return dict(job=job, buf=buf, n=n, lay=lay, stamp_mode=mode, counts=counts, base=base, buffers=b,
                logger_times=logger_times, pool=buffers)


def _scan_finish(c: dict | None) -> dict | None:
    """Wait for a scan started by :func:`_scan_start`; the chunk's masks and logger times."""
    if c is None:
        return None
    n, lay, b = c["n"], c["lay"], c["buffers"]
    got = c.pop("job").wait()
    pool = c.pop("pool")
    if got > n:                         # more lines than room: scan again with room enough
        pool.give(c)
        c = _scan_start(c["buf"], lay, pool, c["logger_times"], room=got)
        n, b = c["n"], c["buffers"]
        got = c.pop("job").wait()
        c.pop("pool")
    c["n"] = n = got
    pool.learn(c["counts"], n, len(c["buf"]))
    d = np.frombuffer(c["buf"], dtype=np.uint8)
    starts, s0, flags = b["starts"][:n], b["s0"][:n], b["flags"][:n]
    blank = (flags & _cscan.FLAG_BLANK) != 0
    layout_bad = (flags & _cscan.FLAG_LAYOUT_BAD) != 0
    logger = np.full(n, np.nan) if c["logger_times"] is None else c["logger_times"]
    stamp_bad = np.zeros(n, bool)
    if lay.prefix_spaces > 0:
        good = ~layout_bad & ~blank
        logger = b["stamps"][:n] if c["stamp_mode"] else fast_stamps(d, starts, s0 - 1, lay)
        slow = ~np.isfinite(logger) & good
        if slow.any():
            ii = np.flatnonzero(slow)
            logger[slow] = parse_stamps(pl.Series(gather_text(d, starts[ii], s0[ii] - 1 - starts[ii])), lay)
        stamp_bad = good & ~np.isfinite(logger)
    c.update(starts=starts, ends=b["ends"][:n], s0=s0, aend=b["aend"][:n], blank=blank, layout_bad=layout_bad,
             stamp_bad=stamp_bad, tel=b["code"][:n], logger=logger, line_of=b["line_of"],
             ndata=b["ndata"], known_flags=b["known_flags"],
             scanned=ScannedFields(d, b["values"], b["packed"], b["offset"], b["length"], b["empty_bits"],
                                   b["bad_bits"], b["range_bits"]))
    return c


def _scanned_addresses(c: dict, idx: np.ndarray) -> pl.Series:
    """The address text (up to the first comma, or the checksum star) of lines idx of a
    scanned chunk: what the numpy path's address column holds."""
    s0 = c["s0"][idx]
    return pl.Series(gather_text(c["scanned"].data, s0, c["aend"][idx] - s0))


def _convert_rows(t: Telegram, vals: dict, fbad: dict, idx: np.ndarray, linenos: np.ndarray, logger: np.ndarray,
                  settings: ReadSettings, sink: _Sink, reused: np.ndarray | None = None
                  ) -> list[tuple[str, np.ndarray]]:
    """Convert one telegram's parsed rows (lines idx of the chunk) into records for the sink;
    returns the rejected lines, (reason, line indices), each line under its first reason.
    ``reused``: an array the parsed values may be views of (the scanner's, reused for the
    next chunk): a record column that still is one is copied."""
    with np.errstate(invalid="ignore"):
        out, cbad = t.convert(vals, settings.options, t)
    rejected = []
    taken = None                     # lines already rejected (under an earlier reason)
    for r, m in list(fbad.items()) + list(cbad.items()):
        m = np.asarray(m, bool)
        if not m.any():
            continue
        if taken is None:
            taken = m.copy()
        else:
            m = m & ~taken
            if not m.any():
                continue
            taken |= m
        rejected.append((r, idx[m]))
    all_kept = taken is None
    keep = None if all_kept else ~taken
    delay = out.pop("delay")
    out["logger"] = logger[idx]                        # a new array (a gather)
    if not (np.ndim(delay) == 0 and delay == 0):
        out["logger"] -= delay
    rec = {"lineno": linenos[0] + (idx if all_kept else idx[keep])}     # linenos: consecutive
    for kk, v in out.items():
        v = np.asarray(v) if all_kept else np.asarray(v)[keep]
        if all_kept and reused is not None and np.may_share_memory(v, reused):
            v = v.copy()
        if kk in ("tod", "day", "logger") and v.size and np.isnan(v[0]) and not np.isfinite(v).any():
            continue          # all NaN: left out, NaN-filled when the parts are joined
        rec[kk] = v
    sink.add(t.name, rec)
    return rejected


def _report_bad(bad: list[tuple[str, np.ndarray]], c: dict, linenos: np.ndarray, path: str, summary: IngestSummary,
                policy: ErrorPolicy) -> None:
    """Count (and raise or warn for) the rejected lines of a chunk, reason by reason in the
    order of each reason's first line: (reason, line indices) pairs."""
    merged: dict[str, list[np.ndarray]] = {}
    for r, ii in bad:
        if len(ii):
            merged.setdefault(r, []).append(ii)
    groups = []
    for r, parts in merged.items():
        ii = np.sort(np.concatenate(parts)) if len(parts) > 1 else np.asarray(parts[0])
        groups.append((int(ii[0]), r, ii))
    for _, r, ii in sorted(groups, key=lambda g: g[0]):
        apply_policy(policy, r, path, linenos[ii], _texts(c["buf"], c["starts"], c["ends"], ii, linenos), summary)


def _scanned_records(c: dict | None, settings: ReadSettings, path: str, sink: _Sink, summary: IngestSummary,
                     policy: ErrorPolicy) -> None:
    """:func:`_chunk_records` for a chunk from the compiled scanner: each telegram's lines are
    one contiguous slice of the field arrays, so nothing is gathered unless lines are rejected."""
    if c is None:
        return
    n, blank, layout_bad, stamp_bad = c["n"], c["blank"], c["layout_bad"], c["stamp_bad"]
    linenos = c["first_lineno"] + np.arange(n)
    summary.lines += n
    summary.blank += int(blank.sum())
    usable = ~blank & ~layout_bad & ~stamp_bad
    any_stamp_bad = bool(stamp_bad.any())       # else every line of a known telegram is usable
    bad = [("layout", np.flatnonzero(layout_bad)), ("bad_timestamp", np.flatnonzero(stamp_bad)),
           ("unknown", np.flatnonzero(usable & (c["tel"] < 0)))]
    names = list(TELEGRAMS)
    for code, (cnt, start) in enumerate(zip(c["counts"].tolist(), c["base"].tolist())):
        if cnt == 0:
            continue
        region = slice(start, start + cnt)
        t = TELEGRAMS[names[code]]
        lines = np.array(c["line_of"][region])
        ok = usable[lines] if any_stamp_bad else np.ones(cnt, bool)
        if t.checksum:
            fl = c["known_flags"][region]
            has_ck = (fl & _cscan.FLAG_HAS_CK) != 0
            ck_ok = (fl & _cscan.FLAG_CK_OK) != 0
            bad.append(("no_checksum", lines[ok & ~has_ck]))
            bad.append(("checksum", lines[ok & has_ck & ~ck_ok]))
            ok &= ck_ok
        if t.pattern is None:
            trunc = ok & (c["ndata"][region] < t.n_min)
            bad.append(("truncated", lines[trunc]))
            ok &= ~trunc
        if ok.all():
            rows, idx = region, lines
        else:
            rows, idx = np.flatnonzero(ok) + region.start, lines[ok]
        if idx.size == 0:
            continue
        if t.pattern is None:
            vals, fbad = parse_fields(None, t, rows=rows, scanned=c["scanned"])
        else:
            g = _scanned_addresses(c, idx).str.extract_groups(t.pattern).struct.unnest()
            vals, fbad = parse_fields(g, t)
            fbad["bad_field"] = fbad["bad_field"] | g.get_column(g.columns[0]).is_null().to_numpy()
        bad.extend(_convert_rows(t, vals, fbad, idx, linenos, c["logger"], settings, sink, c["scanned"].values))
    _report_bad(bad, c, linenos, path, summary, policy)


def _chunk_records(c: dict | None, settings: ReadSettings, path: str, sink: _Sink, summary: IngestSummary,
                   policy: ErrorPolicy) -> None:
    """Each telegram's rows of a split chunk: fields parsed, converted, rejections counted."""
    if c is None:
        return
    n, linenos, blank = c["n"], c["linenos"], c["blank"]
    layout_bad, stamp_bad, has_ck, ck_ok = c["layout_bad"], c["stamp_bad"], c["has_ck"], c["ck_ok"]
    n_data, tel, logger, df, cast, pk, addr = (c["n_data"], c["tel"], c["logger"], c["df"], c["cast"], c["pk"],
                                               c["addr"])
    summary.lines += n
    summary.blank += int(blank.sum())
    bad_sets: list[tuple[str, np.ndarray]] = [("layout", layout_bad), ("bad_timestamp", stamp_bad)]
    usable = ~blank & ~layout_bad & ~stamp_bad
    known = usable & (tel >= 0)
    bad_sets.append(("unknown", usable & ~known))
    rejected: list[tuple[str, np.ndarray]] = []
    names = list(TELEGRAMS)
    for code in np.flatnonzero(np.bincount(tel[known], minlength=len(names))):
        name = names[code]
        t = TELEGRAMS[name]
        rows_mask = known & (tel == code)
        reason_masks: dict[str, np.ndarray] = {}
        if t.checksum:
            reason_masks["no_checksum"] = rows_mask & ~has_ck
            reason_masks["checksum"] = rows_mask & has_ck & ~ck_ok
            rows_mask = rows_mask & ck_ok
        if t.pattern is None:
            trunc = rows_mask & (n_data < t.n_min)
            reason_masks["truncated"] = trunc
            rows_mask = rows_mask & ~trunc
        idx = np.flatnonzero(rows_mask)
        for r, m in reason_masks.items():
            bad_sets.append((r, m))
        if idx.size == 0:
            continue
        if t.pattern is None:
            vals, fbad = parse_fields(df, t, [f"f{pk + 1 + j}" for j in range(len(t.fields))], rows_mask,
                                      n_data[idx], cast)
            nomatch = np.zeros(idx.size, bool)
        else:
            sub = df.select(addr).filter(pl.Series(rows_mask))
            g = sub.select(pl.col(addr).str.extract_groups(t.pattern).alias("g")).unnest("g")
            nomatch = g.get_column(g.columns[0]).is_null().to_numpy()
            vals, fbad = parse_fields(g, t)
        fbad["bad_field"] = fbad["bad_field"] | nomatch
        rejected.extend(_convert_rows(t, vals, fbad, idx, linenos, logger, settings, sink))
    _report_bad([(r, np.flatnonzero(m)) for r, m in bad_sets] + rejected, c, linenos, path, summary, policy)


def _regex_to_bare(buf: bytes, first_lineno: int, lay: Layout, path: str, summary: IngestSummary,
                   policy: ErrorPolicy) -> tuple[bytes, np.ndarray]:
    """Apply a regex layout: returns (sentences joined by newlines, logger times)."""
    lines = pl.Series("l", buf.decode("ascii", errors="replace").split("\n")[:-1])
    g = lines.str.extract_groups(lay.regex)
    sent = g.struct.field("sentence")
    logger = parse_stamps(g.struct.field("time"), lay) if "(?P<time>" in lay.regex else np.full(len(lines), np.nan)
    nonblank = (lines.str.strip_chars() != "").to_numpy()
    bad = sent.is_null().to_numpy() & nonblank
    linenos = first_lineno + np.arange(len(lines))
    if bad.any():
        ii = np.flatnonzero(bad)
        apply_policy(policy, "layout", path, linenos[ii], [lines[int(i)] for i in ii], summary)
    stamp_bad = ~bad & nonblank & ("(?P<time>" in lay.regex) & ~np.isfinite(logger)
    if stamp_bad.any():
        ii = np.flatnonzero(stamp_bad)
        apply_policy(policy, "bad_timestamp", path, linenos[ii], [lines[int(i)] for i in ii], summary)
    # bad lines become blank lines (already counted), so line numbers stay aligned
    sent = pl.select(pl.when(pl.lit(pl.Series(bad | stamp_bad))).then(pl.lit("")).otherwise(sent.fill_null("")))
    text = "\n".join(sent.to_series().to_list()) + "\n"
    summary.blank -= int((bad | stamp_bad).sum())  # counted as bad, not blank
    return text.encode("ascii", errors="replace"), logger


# ----------------------------------------------------------------------------- times

_KEYED = ("usbl", "usbl_att", "angles")


def _date_refs(parts: dict[str, list[dict]]) -> tuple[np.ndarray, np.ndarray]:
    """(line numbers, epochs) of every record that carries both a time of day and a date."""
    lines, times = [], []
    for plist in parts.values():
        for c in plist:
            if "tod" in c and "day" in c:
                m = np.isfinite(c["tod"]) & np.isfinite(c["day"])
                lines.append(c["lineno"][m])
                times.append(c["day"][m] * 86400.0 + c["tod"][m])
    if not lines:
        return np.zeros(0, np.int64), np.zeros(0)
    ln, tt = np.concatenate(lines), np.concatenate(times)
    o = np.argsort(ln, kind="stable")
    return ln[o], tt[o]


def _last_at_or_before(ref_line: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Index of the last of the (sorted, distinct) ref_line at or before each of the (sorted)
    lines, -1 where none: ``searchsorted(ref_line, lines, "right") - 1``. Where the lines are
    dense in their span, a running count of the references over the span is faster."""
    if lines.size == 0:
        return np.zeros(0, np.int64)
    lo, hi = int(lines[0]), int(lines[-1])
    span = hi - lo + 1
    if span > 4 * lines.size + 4096:
        return np.searchsorted(ref_line, lines, side="right") - 1
    a, b = np.searchsorted(ref_line, [lo, hi + 1])
    mark = np.zeros(span, np.int64)
    mark[ref_line[a:b] - lo] = 1
    np.cumsum(mark, out=mark)
    j = mark[lines - lo]
    j += a - 1
    return j


class _Clock:
    """Per-stream state carried from one part of a file to the next."""

    def __init__(self) -> None:
        self.run_max = -np.inf       # running maximum of the times so far
        self.last_tod = np.nan       # for --date: the previous time of day
        self.days = 0                # for --date: midnights passed


def _part_times(c: dict, t: Telegram, st: StreamSettings, refs: tuple[np.ndarray, np.ndarray],
                base_date: float | None, clock: _Clock) -> tuple[np.ndarray, str]:
    """UTC epoch (NaN where it cannot be had) of one part's records, and the reason for NaN."""
    n = len(c["lineno"])
    nan = np.full(n, np.nan)
    dated = "day" in c          # a part without a day column has no date on any record
    tod, day, logger = c.pop("tod", nan), c.pop("day", nan), c.pop("logger", nan)
    src = st.time_source or ("sentence" if t.time == "tod" else "logger")
    if not (src == "sentence" and t.time == "tod"):
        return (logger - st.latency if st.latency else logger), "no_time"
    if dated:
        utc = np.where(np.isfinite(day), day * 86400.0 + tod, np.nan)
        need = np.isfinite(tod) & ~np.isfinite(day)
    else:
        utc = nan
        need = np.isfinite(tod)
    if need.any():
        ref_line, ref_t = refs
        if ref_line.size:
            j = _last_at_or_before(ref_line, c["lineno"])
            np.clip(j, 0, ref_line.size - 1, out=j)
            ref = ref_t[j]
            del j
        else:
            ref = logger
        # the day of the reference, then the nearest day (within 12 h) for the time of day
        cand = ref / 86400.0
        np.floor(cand, out=cand)
        cand *= 86400.0
        cand += tod
        cand -= ref
        cand /= 86400.0
        shift = np.round(cand)
        cand -= shift
        cand *= 86400.0
        cand += ref
        del shift, ref
        if not ref_line.size and base_date is not None:
            prev = np.r_[clock.last_tod, tod[:-1]]
            days = clock.days + np.cumsum(np.nan_to_num(tod - prev, nan=0.0) < -43200.0)
            clock.days = int(days[-1]) if n else clock.days
            clock.last_tod = tod[-1] if n else clock.last_tod
            cand = np.where(np.isfinite(cand), cand, base_date + tod + 86400.0 * days)
        utc = np.where(need, cand, utc) if dated else cand   # undated: cand is NaN where tod is
    if st.latency:
        utc = utc - st.latency
    return utc, "no_date"


def _resolve(parts: dict[str, list[dict]], settings: ReadSettings, path: str, summary: IngestSummary,
             policy: ErrorPolicy) -> dict[str, list[dict]]:
    """Give every record a UTC epoch time, part by part; flag no_time / no_date / backwards /
    duplicates. Keeps each part's arrays (no concatenation: the peak memory stays ~1x)."""
    refs = _date_refs(parts)
    base_date = None if settings.date is None else check_date("date", settings.date)
    names = list(parts)
    streams = {}
    for name in names:
        plist = parts.pop(name)
        if TELEGRAMS[name].kind in _KEYED and len(plist) > 1:   # small streams: one part, checked per transponder
            keys = list(dict.fromkeys(k for p in plist for k in p))
            sizes = [len(p["lineno"]) for p in plist]
            plist = [{k: np.concatenate([p[k] if k in p else np.full(m, np.nan) for p, m in zip(plist, sizes)])
                      for k in keys}]
        streams[name] = plist

    def times(name: str) -> list[tuple]:
        """(part, time, reason, missing, backwards, duplicate) of each part of one stream
        (numpy only, so streams are timed in two threads; the counting below is in order)."""
        t, st, clock = TELEGRAMS[name], settings.stream(name), _Clock()
        res = []
        for c in streams[name]:
            time, reason = _part_times(c, t, st, refs, base_date, clock)
            missing = ~np.isfinite(time)
            back, dup = _order_checks(time, missing, c, t, clock)
            res.append((c, time, reason, missing, back, dup))
        return res

    # the largest streams first, spread over the worker and this thread
    order = sorted(names, key=lambda n: -sum(len(c["lineno"]) for c in streams[n]))
    pool = _worker("resolve")
    futures = {n: pool.submit(times, n) for n in order[::2]}
    timed = {n: times(n) for n in order[1::2]}
    timed.update({n: f.result() for n, f in futures.items()})
    out: dict[str, list[dict]] = {}
    for name in names:                       # counted, raised and warned in the streams' order
        done = []
        for c, time, reason, missing, back, dup in timed.pop(name):
            for r, m in ((reason, missing), ("time_backwards", back), ("duplicate_time", dup)):
                if m.any():
                    apply_policy(policy, r, path, c["lineno"][m], [""] * int(m.sum()), summary)
            keep = ~(missing | back | dup)
            all_kept = bool(keep.all())
            rec = {"time": time if all_kept else time[keep]}
            for k in list(c):
                v = c.pop(k)
                rec[k] = v if all_kept else v[keep]
            summary.add_records(name, len(rec["time"]))
            done.append(rec)
        out[name] = done
    return out


def _order_checks(time: np.ndarray, missing: np.ndarray, c: dict, t: Telegram,
                  clock: _Clock) -> tuple[np.ndarray, np.ndarray]:
    """(time_backwards, duplicate_time) masks: against the running maximum of the earlier
    records of the stream (per transponder for USBL streams)."""
    n = time.size
    back = np.zeros(n, bool)
    dup = np.zeros(n, bool)
    gi = np.flatnonzero(~missing)          # records are in line order already
    if gi.size == 0:
        return back, dup
    if t.kind in _KEYED:
        key = np.asarray(c["tp"]).astype(str)
        order = gi[np.argsort(key[gi], kind="stable")]
        kk = key[order]
        first = np.r_[True, kk[1:] != kk[:-1]]
        tt = time[order]
        prevmax = _segmented_cummax_shift(tt, first)
        back[order] = ~first & (tt < prevmax)
        dup[order] = ~first & (tt == prevmax)
        return back, dup
    tt = time[gi] if gi.size < n else time
    if tt[0] > clock.run_max and (tt.size == 1 or bool(np.all(tt[1:] > tt[:-1]))):
        clock.run_max = float(tt[-1])        # strictly increasing: nothing backwards or repeated
        return back, dup
    run = np.maximum.accumulate(tt)
    prev = np.empty_like(run)
    prev[0] = clock.run_max
    prev[1:] = run[:-1]
    clock.run_max = max(clock.run_max, float(run[-1]))
    back[gi] = tt < prev
    dup[gi] = tt == prev
    return back, dup


def _segmented_cummax_shift(t: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Running maximum of the previous values within segments that start where ``first``."""
    seg = np.cumsum(first) - 1
    # offset each segment so a global running max does not leak across segments
    span = (np.nanmax(t) - np.nanmin(t)) + 1.0 if t.size else 1.0
    shifted = t + seg * span * 2.0
    run = np.maximum.accumulate(shifted)
    prev = np.empty_like(run)
    prev[0] = -np.inf
    prev[1:] = run[:-1]
    return prev - seg * span * 2.0


def _apply_phinf(parts: dict[str, list[dict]], path: str, summary: IngestSummary, policy: ErrorPolicy) -> None:
    """Octans $PHINF status: records of PHTRO (roll/pitch bits) and HDT (heading bit) after an
    invalid status word, until the next word, are invalid."""
    if "PHINF" not in parts:
        return
    ln = np.concatenate([p["lineno"] for p in parts["PHINF"]])
    if ln.size == 0:        # every status word was rejected (each counted): none applies
        return
    word = np.concatenate([p["word"] for p in parts["PHINF"]]).astype(np.int64)
    for name, bits in (("PHTRO", 0b110), ("HDT", 0b001)):
        for i, c in enumerate(parts.get(name, [])):
            j = np.searchsorted(ln, c["lineno"], side="right") - 1
            w = np.where(j >= 0, word[np.maximum(j, 0)], 0)
            bad = (w & bits) != 0
            if bad.any():
                apply_policy(policy, "invalid_status", path, c["lineno"][bad], [""] * int(bad.sum()), summary)
                parts[name][i] = {k: v[~bad] for k, v in c.items()}


def _count_lines(buf) -> int:
    if _cscan is not None:
        return _cscan.count_lines(buf)
    return int(np.count_nonzero(np.frombuffer(buf, np.uint8) == 10))


#: Chunks the compiled reader scans ahead of the one it makes records of.
_SCANS_AHEAD = 2
#: Chunks a reader may have in use at once (being read, scanned or split, made into records):
#: the ring of read buffers is one larger.
_IN_FLIGHT = _SCANS_AHEAD + 2


def _read_chunks(path: Path, chunk_bytes: int, skip: int = 0):
    """Yield chunks of whole lines of a file, each ending in a newline (the last one gets one):
    the first of 1 MiB (or ``chunk_bytes`` if less), each next twice the last, up to ``chunk_bytes``;
    the first ``skip`` bytes of the file are left out.

    The file is read into a ring of reusable buffers (no copy per chunk, no fresh pages): a
    chunk (a memoryview) stays valid until ``_IN_FLIGHT`` more chunks have been yielded, which
    :func:`_read_one`'s pipeline respects. A line longer than a chunk is carried over whole."""
    ring: list[bytearray | None] = [None] * (_IN_FLIGHT + 1)
    slot = 0
    rest = b""
    size = min(chunk_bytes, 1 << 20)      # small first chunks: the pipeline fills sooner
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
            total = len(rest) + got
            cut = ba.rfind(b"\n", 0, total) + 1
            if cut == 0:
                rest = bytes(mv[:total])
                continue
            rest = bytes(mv[cut:total])
            yield mv[:cut]
            slot = (slot + 1) % len(ring)
    if rest:
        yield rest + b"\n"


def _read_one(chunks, path: str, settings: ReadSettings) -> tuple[dict[str, list[dict]], IngestSummary]:
    policy = ErrorPolicy(settings.policy)
    lay = _layout(settings.layout, settings.time_format)
    summary = IngestSummary(files=[path])
    sink = _Sink()
    buffers = _ScanBuffers()
    compiled = settings.compiled()
    records = _scanned_records if compiled else _chunk_records
    lineno = 1

    def finish(c: dict | None) -> None:
        nonlocal lineno
        if c is not None:
            c["first_lineno"] = lineno       # chunks are finished in order
            lineno += c["n"]
        records(c, settings, path, sink, summary, policy)
        buffers.give(c)

    if lay.regex is not None:
        for chunk in chunks:
            first = lineno
            bare, logger = _regex_to_bare(bytes(chunk), first, lay, path, summary, policy)
            if compiled:
                finish(_scan_finish(_scan_start(bare, Layout("bare"), buffers, logger)))
            else:
                finish(_split_chunk(bare, first, Layout("bare"), path, logger))
    elif compiled:
        # the next _SCANS_AHEAD chunks are scanned in C threads of their own (both cores) while
        # chunk i's records are made: at most _IN_FLIGHT chunks are in use (read, scanned, recorded)
        pending: deque = deque()
        for chunk in chunks:
            pending.append(_scan_start(chunk, lay, buffers))
            if len(pending) > _SCANS_AHEAD:
                finish(_scan_finish(pending.popleft()))
        while pending:
            finish(_scan_finish(pending.popleft()))
    else:
        # the split of chunk i+1 runs in a worker thread while chunk i's records are made
        pool = _worker("split")
        pending = None
        counted = 1
        for chunk in chunks:
            first = counted
            counted += _count_lines(chunk)
            nxt = pool.submit(_split_chunk, chunk, first, lay, path)
            if pending is not None:
                finish(pending.result())
            pending = nxt
        if pending is not None:
            finish(pending.result())
    parts = sink.flush()
    _apply_phinf(parts, path, summary, policy)
    return _resolve(parts, settings, path, summary, policy), summary


def _frames(per_file: list[tuple[str, dict[str, list[dict]]]]) -> dict[str, pl.DataFrame]:
    """One DataFrame per telegram: the parts' numpy arrays are taken without copying (polars
    chunks), sorted by time only if they are not already. (Within one file, the records of a
    stream that is not keyed by transponder are in strictly increasing time already: the
    records that are not were rejected as time_backwards or duplicate_time.)"""
    out: dict[str, list[pl.DataFrame]] = {}
    for path, tables in per_file:
        file_col = pl.Series("file", [path], dtype=pl.Categorical)
        for name, plist in tables.items():
            for c in plist:
                n = len(c["time"])
                cols = [pl.Series("time", c.pop("time")), file_col.new_from_index(0, n),
                        pl.Series("lineno", c.pop("lineno"))]
                for k in list(c):
                    v = c.pop(k)
                    cols.append(pl.Series(k, v.astype(str) if v.dtype == object else v))
                out.setdefault(name, []).append(pl.DataFrame(cols))
    res = {}
    for k in list(out):
        parts = out.pop(k)
        df = pl.concat(parts, how="diagonal_relaxed", rechunk=False) if len(parts) > 1 else parts[0]
        del parts
        ok = len(per_file) == 1 and TELEGRAMS[k].kind not in _KEYED
        ok = ok or df.select((pl.col("time").diff().fill_null(0.0) >= 0).all()).item()
        res[k] = df if ok else df.sort("time", maintain_order=True)
    return res


def read_logs(paths: list[str | os.PathLike] | str | os.PathLike, settings: ReadSettings | None = None) -> LogData:
    """Read logger files (text telegram logs) into per-telegram tables, counting every bad line.

    Files are only read. Raises :class:`LogError` (policy ``"raise"``) on the first bad
    line, and whatever the policy for a missing file, a file given twice (by another name or
    as a copy) and a file that is not a text log (UTF-16, CR line endings, gzip; the message
    says how to convert it). A UTF-8 byte-order mark is skipped (a note says so).
    """
    settings = settings or ReadSettings()
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    summary = IngestSummary()
    per_file = []
    paths = [Path(p) for p in paths]
    for p in paths:
        if not p.is_file():
            raise LogError("file not found", path=str(p))
    check_distinct(paths)
    for p in paths:
        with open(p, "rb") as f:
            skip = check_text_log(f.read(HEAD_BYTES), str(p))
        tables, s = _read_one(_read_chunks(p, settings.chunk_bytes, skip), str(p), settings)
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
