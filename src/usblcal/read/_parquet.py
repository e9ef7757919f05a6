"""A Parquet file's footer checked against limits before polars reads it.

polars (Rust) trusts a Parquet footer: a row count of 3e8 in a 5 MB file makes it allocate
gigabytes, and a byte flipped in a size can make it ask for 2**61 bytes, which aborts the
process (no Python exception can catch that). So the footer is decoded here first, in
pure Python, with every length bounded by the bytes that hold it: the Thrift compact
FileMetaData (magic bytes, footer length, schema, row groups, column chunks). The rows,
the columns, the row groups, the values and the decompressed size are checked against
:class:`TableLimits`, and every offset and size against the file's own size. Then the
header of every page (a few bytes each) is read and checked against its column chunk.
A file that passes is handed to polars; what polars still refuses is caught by the caller.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

__all__ = ["TableLimits", "DEFAULT_LIMITS", "ParquetProblem", "check_parquet"]


@dataclass(frozen=True)
class TableLimits:
    """Bounds on a table file, checked before its data are read (docs/limits.md, "Tables").

    ``max_rows``: data rows of a table (CSV or Parquet). Default 50,000,000: reading a survey
    table peaks at about 285 bytes a row, a least-squares run at about 180 bytes a fix
    (docs/least-squares.md), so 5e7 rows take some 14 GB, within a 24 GiB machine.
    ``max_columns``: columns (Parquet leaf columns, CSV header fields). Default 10,000: the
    survey table has 12 known columns, the ping table 17, a system's export some hundreds;
    only the known columns are read (10,000 columns of 1,608 rows: a peak of 62 MB).
    ``max_uncompressed_bytes``: the decompressed size of a Parquet file's data, all its
    column chunks. Default 16 GiB.
    ``max_line_bytes``: the longest line of a CSV table, bytes. Default 1 MiB: a row of 500
    columns of 100 characters is 50 kB.
    ``max_footer_bytes``: a Parquet file's metadata (footer). Default 8 MiB: some 100,000
    column chunks (polars writes 70 to 170 bytes of metadata a chunk), decoded here in about
    3 s of CPU at most (0.35 us a byte).
    ``max_row_groups``: row groups of a Parquet file. Default 100,000.
    ``max_pages``: pages of a Parquet file, whose headers are read and checked. Default
    1,000,000 (polars writes pages of about 1 MiB).
    """

    max_rows: int = 50_000_000
    max_columns: int = 10_000
    max_uncompressed_bytes: int = 16 << 30
    max_line_bytes: int = 1 << 20
    max_footer_bytes: int = 8 << 20
    max_row_groups: int = 100_000
    max_pages: int = 1_000_000

    def __post_init__(self):
        for name in ("max_rows", "max_columns", "max_uncompressed_bytes", "max_line_bytes", "max_footer_bytes",
                     "max_row_groups", "max_pages"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"TableLimits.{name} must be a whole number of at least 1, got {v!r}")


#: The limits a table is read with unless others are given.
DEFAULT_LIMITS = TableLimits()


class ParquetProblem(ValueError):
    """What is wrong with a Parquet file's footer (the message says it without the path)."""


class _Short(ParquetProblem):
    """The bytes being decoded ended inside a value."""


# Thrift compact protocol type codes
_STOP, _TRUE, _FALSE, _BYTE, _I16, _I32, _I64, _DOUBLE, _BINARY, _LIST, _SET, _MAP, _STRUCT = range(13)
_MAX_DEPTH = 32
_TYPES = ("BOOLEAN", "INT32", "INT64", "INT96", "FLOAT", "DOUBLE", "BYTE_ARRAY", "FIXED_LEN_BYTE_ARRAY")
_CODECS = 8             # UNCOMPRESSED, SNAPPY, GZIP, LZO, BROTLI, LZ4, ZSTD, LZ4_RAW
_MAX_FIXED_LEN = 1 << 20


class _Reader:
    """The Thrift compact protocol over a bytes buffer, every length bounded by the buffer
    (the hot paths inlined)."""

    def __init__(self, buf: bytes):
        self.buf, self.pos = buf, 0

    def _end(self) -> ParquetProblem:
        return _Short("its metadata end in the middle of a value")

    def varint(self) -> int:
        buf, pos = self.buf, self.pos
        out = shift = 0
        try:
            for _ in range(10):
                b = buf[pos]
                pos += 1
                out |= (b & 0x7F) << shift
                if b < 0x80:
                    self.pos = pos
                    return out
                shift += 7
        except IndexError:
            raise self._end() from None
        raise ParquetProblem("its metadata hold a number longer than 10 bytes")

    def byte(self) -> int:
        try:
            b = self.buf[self.pos]
        except IndexError:
            raise self._end() from None
        self.pos += 1
        return b

    def count(self, n: int) -> int:
        if n > len(self.buf) - self.pos:
            raise _Short(f"its metadata announce {n:,} items or bytes where only "
                                 f"{len(self.buf) - self.pos:,} bytes are left")
        return n

    def value(self, t: int, depth: int):
        if t == _I32 or t == _I64 or t == _I16:
            n = self.varint()
            return (n >> 1) ^ -(n & 1)
        if t == _BINARY:
            n = self.count(self.varint())
            self.pos += n
            return self.buf[self.pos - n:self.pos]
        if t == _STRUCT:
            return self.struct(depth + 1)
        if depth > _MAX_DEPTH:
            raise ParquetProblem(f"its metadata nest deeper than {_MAX_DEPTH} levels")
        if t == _TRUE or t == _FALSE:
            return t == _TRUE
        if t == _BYTE:
            return self.byte()
        if t == _DOUBLE:
            self.count(8)
            self.pos += 8
            return struct.unpack_from("<d", self.buf, self.pos - 8)[0]
        if t == _LIST or t == _SET:
            h = self.byte()
            n, et = h >> 4, h & 0x0F
            if n == 15:
                n = self.varint()
            self.count(n)
            if et == _TRUE or et == _FALSE:      # booleans of a list: one byte each
                return [self.byte() == 1 for _ in range(n)]
            return [self.value(et, depth + 1) for _ in range(n)]
        if t == _MAP:
            n = self.count(self.varint())
            if n == 0:
                return []
            kv = self.byte()
            return [(self.value(kv >> 4, depth + 1), self.value(kv & 0x0F, depth + 1)) for _ in range(n)]
        raise ParquetProblem(f"its metadata hold an unknown type code {t}")

    def struct(self, depth: int = 0) -> dict:
        if depth > _MAX_DEPTH:
            raise ParquetProblem(f"its metadata nest deeper than {_MAX_DEPTH} levels")
        out: dict = {}
        last = 0
        buf = self.buf
        value = self.value
        while True:
            try:
                h = buf[self.pos]
            except IndexError:
                raise self._end() from None
            self.pos += 1
            if h == _STOP:
                return out
            delta = h >> 4
            if delta:
                fid = last + delta
            else:
                n = self.varint()
                fid = (n >> 1) ^ -(n & 1)
            out[fid] = value(h & 0x0F, depth)
            last = fid


def _int(d: dict, fid: int, what: str, *, lo: int = 0, hi: int | None = None, required: bool = True) -> int | None:
    v = d.get(fid)
    if v is None:
        if required:
            raise ParquetProblem(f"its metadata lack {what}")
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        raise ParquetProblem(f"its metadata hold {what} that is not a number")
    if v < lo or (hi is not None and v > hi):
        bound = f"below {lo:,}" if v < lo else f"above {hi:,}"
        raise ParquetProblem(f"its metadata give {what} of {v:,}, {bound} (corrupt?)")
    return v


def _struct(v, what: str) -> dict:
    if not isinstance(v, dict):
        raise ParquetProblem(f"its metadata hold {what} that is not a record")
    return v


def _list(v, what: str) -> list:
    if not isinstance(v, list):
        raise ParquetProblem(f"its metadata hold {what} that is not a list")
    return v


def _leaves(schema: list) -> list[tuple[int | None, bool]]:
    """(physical type, repeated on its path) of each leaf column of a flattened schema tree."""
    if not schema:
        raise ParquetProblem("its metadata hold no schema")
    out: list[tuple[int | None, bool]] = []
    pos = 0

    def walk(depth: int, repeated: bool) -> None:
        nonlocal pos
        if pos >= len(schema):
            raise ParquetProblem("its schema announces more columns than it holds")
        if depth > _MAX_DEPTH:
            raise ParquetProblem(f"its schema nests deeper than {_MAX_DEPTH} levels")
        el = _struct(schema[pos], "a schema element")
        pos += 1
        if not isinstance(el.get(4), bytes):
            raise ParquetProblem("its schema holds a column without a name")
        rep = repeated or (depth > 0 and el.get(3) == 2)
        kids = _int(el, 5, "a number of children", hi=len(schema), required=False)
        if kids is None or (kids == 0 and depth > 0):
            if depth == 0:
                raise ParquetProblem("its schema root is not a group")
            t = _int(el, 1, "a column's type", hi=len(_TYPES) - 1)
            if t == 7:
                _int(el, 2, "a fixed-length column's length", lo=1, hi=_MAX_FIXED_LEN)
            out.append((t, rep))
            return
        for _ in range(kids):
            walk(depth + 1, rep)

    walk(0, False)
    if pos != len(schema):
        raise ParquetProblem(f"its schema holds {len(schema) - pos:,} elements outside its tree")
    return out


def check_parquet(path: str | os.PathLike, size: int, limits: TableLimits = DEFAULT_LIMITS) -> int:
    """Check the Parquet file ``path`` (of ``size`` bytes) before it is read: its magic
    bytes, its footer decoded and every count, offset and size in it bounded by the file
    and by ``limits``. Returns its number of rows; raises :class:`ParquetProblem` saying
    what is wrong, or OSError."""
    if size < 12:
        raise ParquetProblem(f"it is {size} bytes long, too short for a Parquet file")
    with open(path, "rb") as f:
        head = f.read(4)
        f.seek(size - 8)
        tail = f.read(8)
        if len(tail) != 8:
            raise ParquetProblem("it ended while being read")
        n = struct.unpack("<I", tail[:4])[0]
        if tail[4:] == b"PARE":
            raise ParquetProblem("it is an encrypted Parquet file, which usblcal does not read")
        if head != b"PAR1" or tail[4:] != b"PAR1":
            raise ParquetProblem("it does not start and end with the Parquet mark PAR1 (cut short, or not Parquet)")
        if n < 2 or n > size - 12:
            raise ParquetProblem(f"its footer length {n:,} does not fit in the file of {size:,} bytes (cut short?)")
        if n > limits.max_footer_bytes:
            raise ParquetProblem(f"its footer is {n:,} bytes, more than the {limits.max_footer_bytes:,} accepted "
                                 f"(TableLimits.max_footer_bytes)")
        f.seek(size - 8 - n)
        buf = f.read(n)
    if len(buf) != n:
        raise ParquetProblem("it ended while its footer was read")
    try:
        meta = _Reader(buf).struct()
    except ParquetProblem as exc:
        raise ParquetProblem(f"its footer is corrupt: {exc}") from None
    data_end = size - 8 - n
    leaves = _leaves(_list(meta.get(2), "the schema"))
    if len(leaves) > limits.max_columns:
        raise ParquetProblem(f"it has {len(leaves):,} columns, more than the {limits.max_columns:,} accepted "
                             f"(TableLimits.max_columns)")
    rows = _int(meta, 3, "the number of rows")
    assert rows is not None
    if rows > limits.max_rows:
        raise ParquetProblem(f"it has {rows:,} rows, more than the {limits.max_rows:,} accepted "
                             f"(TableLimits.max_rows)")
    groups = _list(meta.get(4, []), "the row groups")
    if len(groups) > limits.max_row_groups:
        raise ParquetProblem(f"it has {len(groups):,} row groups, more than the {limits.max_row_groups:,} accepted "
                             f"(TableLimits.max_row_groups)")
    total_rows = 0
    unpacked = 0
    spans: list[tuple[int, int, int, int, int]] = []     # (row group, start, bytes, values, uncompressed)
    for g, rg in enumerate(groups, start=1):
        rg = _struct(rg, "a row group")
        g_rows = _int(rg, 3, f"row group {g}'s number of rows", hi=rows)
        assert g_rows is not None
        total_rows += g_rows
        chunks = _list(rg.get(1), f"row group {g}'s columns")
        if len(chunks) != len(leaves):
            raise ParquetProblem(f"its row group {g} has {len(chunks):,} columns, its schema {len(leaves):,}")
        for (ptype, repeated), cc in zip(leaves, chunks):
            cc = _struct(cc, "a column chunk")
            if cc.get(1) is not None:
                raise ParquetProblem("its data are in another file (a column chunk names a file path), which usblcal "
                                     "does not read")
            md = _struct(cc.get(3), f"row group {g}'s column metadata")
            if _int(md, 1, "a column chunk's type", hi=len(_TYPES) - 1) != ptype:
                raise ParquetProblem(f"its row group {g} has a column whose type differs from the schema's")
            _int(md, 4, "a column chunk's compression codec", hi=_CODECS - 1)
            values = _int(md, 5, "a column chunk's number of values", hi=4 * limits.max_rows)
            if not repeated and values != g_rows:
                raise ParquetProblem(f"its row group {g} has {g_rows:,} rows, but a column chunk in it {values:,} "
                                     f"values")
            big = _int(md, 6, "a column chunk's uncompressed size", hi=limits.max_uncompressed_bytes)
            small = _int(md, 7, "a column chunk's compressed size", hi=data_end)
            start = _int(md, 9, "a column chunk's data page offset", lo=4, hi=data_end)
            dic = _int(md, 11, "a column chunk's dictionary page offset", lo=0, hi=data_end, required=False)
            assert big is not None and small is not None and start is not None and values is not None
            if dic:
                if dic < 4:
                    raise ParquetProblem(f"its row group {g} has a dictionary page offset {dic:,} inside the mark")
                start = min(start, dic)
            if start + small > data_end:
                raise ParquetProblem(f"its row group {g} has a column chunk of {small:,} bytes at byte {start:,}, past "
                                     f"the data's end at byte {data_end:,} (cut short, or corrupt)")
            spans.append((g, start, small, values, big))
            unpacked += big
            if unpacked > limits.max_uncompressed_bytes:
                raise ParquetProblem(f"its data decompress to more than {limits.max_uncompressed_bytes:,} bytes "
                                     f"(TableLimits.max_uncompressed_bytes)")
    if total_rows != rows:
        raise ParquetProblem(f"its row groups hold {total_rows:,} rows, its metadata say {rows:,}")
    pages = 0
    with open(path, "rb") as f:
        for g, start, small, values, big in spans:
            pages += _check_pages(f, g, start, small, values, big, limits.max_pages - pages)
    return rows


_PAGE_WINDOWS = (4096, 1 << 16, 1 << 20)


def _check_pages(f, g: int, start: int, length: int, values: int, unpacked: int, budget: int) -> int:
    """Check the page headers of one column chunk (``length`` bytes at ``start``, ``values``
    values, ``unpacked`` bytes decompressed, of row group ``g``): each page's sizes inside
    the chunk, its values at most the chunk's, the data pages' values adding up to the
    chunk's. Returns the number of pages; at most ``budget`` are read."""
    end = start + length
    pos = start
    seen = pages = 0
    while pos < end:
        pages += 1
        if pages > budget:
            raise ParquetProblem("it has more pages than the accepted (TableLimits.max_pages)")
        for window in _PAGE_WINDOWS:
            f.seek(pos)
            buf = f.read(min(window, end - pos))
            r = _Reader(buf)
            try:
                h = r.struct()
                break
            except _Short:
                if len(buf) < window:
                    raise ParquetProblem(f"its row group {g} has a page header cut off by its column chunk's "
                                         f"end at byte {end:,}") from None
            except ParquetProblem as exc:
                raise ParquetProblem(f"its row group {g} has a corrupt page header at byte {pos:,}: {exc}") from None
        else:
            raise ParquetProblem(f"its row group {g} has a page header longer than 1 MiB at byte {pos:,}")
        try:
            _int(h, 1, "a page's type", hi=3)
            _int(h, 2, "a page's uncompressed size", hi=unpacked)
            packed = _int(h, 3, "a page's compressed size", hi=end - pos - r.pos)
            assert packed is not None
            for fid in (5, 7, 8):          # data page, dictionary page, data page v2: values first
                if h.get(fid) is not None:
                    n = _int(_struct(h[fid], "a page header"), 1, "a page's number of values", hi=values)
                    assert n is not None
                    seen += n if fid != 7 else 0
        except ParquetProblem as exc:
            raise ParquetProblem(f"its row group {g} has a corrupt page header at byte {pos:,}: "
                                 f"{str(exc).removeprefix('its metadata ')}") from None
        pos += r.pos + packed
    if seen != values:
        raise ParquetProblem(f"its row group {g} has a column chunk whose pages hold {seen:,} values, its metadata "
                             f"{values:,}")
    return pages
