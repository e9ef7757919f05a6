"""The numpy reader engine: numpy and polars only (used where the compiled scanner was not built,
or asked for with ``engine="numpy"``).

numpy finds a chunk's lines, the logger prefix, the ``*hh`` checksum (an XOR prefix scan:
the XOR of any byte range is two look-ups) and the field counts; polars' CSV reader splits
all fields at once and every number column is cast once (:func:`split_chunk`, run in a
worker thread for the next chunk while this one's records are made). Each telegram's rows
then go through its field table (:func:`tables.parse_fields`), the rejections of
:mod:`rules` and the converter (:func:`records.convert_rows`), as in the compiled engine.
"""

from __future__ import annotations

from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl
from polars.expr.whenthen import ChainedThen, Then

from .errors import ErrorPolicy, IngestSummary, LogError
from .framing import Chunk, finish_stamps, worker
from .layouts import Layout, fast_stamps
from .records import Sink, convert_rows, count_chunk, report_bad
from .rules import framing_rejections, sentence_rejections, too_long
from .tables import TELEGRAMS, CastColumns, ReaderOptions, n_fields, parse_fields, parse_pattern

__all__ = ["SplitChunk", "NumpyEngine", "split_chunk", "chunk_records"]

_HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i


@dataclass(eq=False, kw_only=True)
class SplitChunk(Chunk):
    """A chunk split by numpy and polars: per line has_ck / ck_ok (a ``*hh`` checksum, matching)
    and n_data (data fields); frame: every line's fields as text columns f0, f1, ...
    (``f{pk}`` the address; pk = 1 with a logger prefix, its stamp in f0, not read), cast:
    the columns after the address cast to numbers once."""

    has_ck: np.ndarray
    ck_ok: np.ndarray
    n_data: np.ndarray
    frame: pl.DataFrame
    cast: CastColumns
    pk: int

    @property
    def addr(self) -> str:
        return f"f{self.pk}"


def _name_expr(addr: pl.Expr) -> pl.Expr:
    """Telegram code from the address column: index into list(TELEGRAMS), -1 when unknown."""
    by_addr = [t.name for t in TELEGRAMS.values() if t.match == "address"]
    talker = [t.name for t in TELEGRAMS.values() if t.match == "talker"]
    literal = [t.name for t in TELEGRAMS.values() if t.match == "literal"]
    body = addr.str.slice(1)
    dollar = addr.str.starts_with("$") | addr.str.starts_with("!")
    e: Then | ChainedThen = pl.when(dollar & body.is_in(by_addr)).then(body)
    e = e.when(dollar & (body.str.len_bytes() == 5) & body.str.slice(2).is_in(talker)).then(body.str.slice(2))
    e = e.when(addr.is_in(literal)).then(addr)
    for t in TELEGRAMS.values():
        if t.match == "lead" and t.lead is not None:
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
        if t.match == "lead" and t.lead is not None and addr.startswith(t.lead):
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


def split_chunk(buf, lay: Layout, path: str, logger_times: np.ndarray | None = None) -> SplitChunk | None:
    """Framing, checksums, logger stamps, the field split and the casts of one chunk: numpy
    and polars only, no summary or policy (so the next chunk's split can run in a worker
    thread while this one's records are made). ``logger_times``: the lines' logger stamps
    where a regex layout gave them (:func:`framing.regex_to_bare`)."""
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
    blank = ends == starts
    long = too_long(starts, ends)          # line_too_long: not read (no prefix, stamp or telegram)

    # logger prefix: ends at the k-th space
    k = lay.prefix_spaces
    s0 = starts.copy()
    layout_bad = np.zeros(n, bool)
    if k > 0:
        s0, layout_bad = _prefix_ends(d, starts, ends, k)
        layout_bad &= ~blank & ~long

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
    pool = worker("checks")
    comp_f = pool.submit(_xor_between, d, s0, np.maximum(ends - 4, 0))
    stamps_f = pool.submit(fast_stamps, d, starts, s0 - 1, lay) if k > 0 else None

    # split all fields at once: checksum star and prefix separator become commas
    n_cols = 2 + n_fields()    # the registry may have grown since import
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
    pk = 1 if k > 0 else 0
    addr = f"f{pk}"
    csv: dict[str, Any] = dict(has_header=False, separator=",", quote_char=None, infer_schema=False,
                               truncate_ragged_lines=True, new_columns=names, encoding="utf8")
    bb = b.tobytes()
    del b
    # the logger stamp (f0 with a prefix) is read from the bytes: its column is not split out
    df = pl.read_csv(bb, columns=list(range(pk, len(names))), **csv).slice(1)
    del bb
    ck_ok = has_ck & ((h1 * 16 + h2) == comp_f.result())
    if df.height != n:  # pragma: no cover - would be a framing bug, not bad input
        raise LogError(f"internal framing error: {df.height} rows for the {n} lines of a chunk", path=path)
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
        for r in np.flatnonzero(trailing):
            n_data[r] = bytes(d[s0[r]:ends[r]]).rstrip(b",").count(b",")
    tel = _telegram_codes(df.get_column(addr))
    if long.any():
        tel = np.where(long, -1, tel)
    logger = np.full(n, np.nan) if logger_times is None else logger_times
    stamp_bad = np.zeros(n, bool)
    if k > 0:
        assert stamps_f is not None  # submitted when k > 0
        logger = stamps_f.result()
        stamp_bad = finish_stamps(d, starts, s0, logger, ~layout_bad & ~blank & ~long, lay)

    cast = CastColumns.of(df, df.columns[1:], null[1:])
    return SplitChunk(buf=buf, n=n, starts=starts, ends=ends, blank=blank, layout_bad=layout_bad,
                      stamp_bad=stamp_bad, tel=tel, logger=logger, too_long=long, has_ck=has_ck, ck_ok=ck_ok,
                      n_data=n_data, frame=df, cast=cast, pk=pk)


def chunk_records(c: SplitChunk | None, options: ReaderOptions, path: str, sink: Sink, summary: IngestSummary,
                  policy: ErrorPolicy) -> None:
    """Each telegram's rows of a split chunk: fields parsed, converted, rejections counted."""
    if c is None:
        return
    linenos = count_chunk(c, summary)
    bad, usable = framing_rejections(c.blank, c.layout_bad, c.stamp_bad, c.tel, c.too_long)
    known = usable & (c.tel >= 0)
    names = list(TELEGRAMS)
    for code in np.flatnonzero(np.bincount(c.tel[known], minlength=len(names))):
        t = TELEGRAMS[names[code]]
        reasons, rows_mask = sentence_rejections(t, known & (c.tel == code), c.has_ck, c.ck_ok, c.n_data)
        bad.extend((r, np.flatnonzero(m)) for r, m in reasons)
        idx = np.flatnonzero(rows_mask)
        if idx.size == 0:
            continue
        if t.pattern is None:
            vals, fbad = parse_fields(c.frame, t, [f"f{c.pk + 1 + j}" for j in range(len(t.fields))], rows_mask,
                                      c.n_data[idx], c.cast)
        else:
            vals, fbad = parse_pattern(c.frame.get_column(c.addr).filter(pl.Series(rows_mask)), t)
        bad.extend(convert_rows(t, vals, fbad, idx, c.first_lineno, c.logger, options, sink))
    report_bad(bad, c, linenos, path, summary, policy)


class NumpyEngine:
    """The numpy engine in the reader's pipeline (``parse._read_one``): :meth:`start` splits a
    chunk in a worker thread, :meth:`finish` waits for it; one chunk is split ahead."""

    ahead = 1
    records = staticmethod(chunk_records)

    def __init__(self, path: str) -> None:
        self.path = path
        self.pool = worker("split")

    def start(self, buf, lay: Layout, logger_times: np.ndarray | None = None) -> Future:
        return self.pool.submit(split_chunk, buf, lay, self.path, logger_times)

    def finish(self, job: Future) -> SplitChunk | None:
        return job.result()

    def release(self, chunk: SplitChunk | None) -> None:
        """Nothing to give back (a split's arrays are its own)."""
