"""Opening a table file: one path is one file (never a glob), refused with a clear
message when it is a directory, empty, compressed, UTF-16 or binary; a Parquet file's
footer checked against :class:`TableLimits` before polars reads it (:mod:`._parquet`); a
CSV file's line end, header line and delimiter sniffed from its head, its line count and
longest line bounded in one pass, and its structure (field counts, blank lines, bytes that
are not UTF-8, quotes) scanned when a problem must be named with its file line.

What the table's columns hold is read by :mod:`._tableplain` and :mod:`._tablecolumns`;
:mod:`._table` is the interface.
"""

from __future__ import annotations

import contextlib
import csv
import os
import re
import stat
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._lazy import lazy_module
from .._text import printable, quoted
from ._parquet import DEFAULT_LIMITS, ParquetProblem, TableLimits, check_parquet
from ._tablespec import (
    DELIMITERS,
    MAX_EXAMPLES,
    MAX_PROBLEMS,
    PARQUET_SUFFIXES,
    STDIN_SOURCE,
    Problem,
    TableError,
    TableFormat,
    _polars_errors,
)

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = ["Table", "frame_table", "opened_table", "open_table", "scan_csv_structure"]

_HEAD_BYTES = 1 << 16
_BARE_CR = re.compile(rb"\r(?![\r\n])")         # the last CR of a run not followed by a LF


@dataclass
class Table:
    """A table opened for reading: a lazy frame (made on first use: a plain CSV table is read
    without one) and where its rows came from."""

    make_lf: Callable[[], pl.LazyFrame]
    source: str
    kind: str                       # "csv", "parquet" or "frame"
    path: Path | None = None
    eol: bytes = b"\n"
    comment_prefix: str | None = None
    header_line: int = 1
    header: tuple[str, ...] = ()
    delimiter: str = ","
    format: TableFormat = field(default_factory=TableFormat)
    _schema: dict | None = field(default=None, repr=False)
    _lines: dict = field(default_factory=dict, repr=False)     # data row -> file line (None: not found)
    _lf: Any = field(default=None, repr=False)
    _names: tuple[str, ...] | None = field(default=None, repr=False)   # column names known without polars
    #: The class of the errors raised for this table (the reader's: SurveyError for a survey table, ...).
    error_type: type[TableError] = TableError

    @property
    def lf(self) -> pl.LazyFrame:
        """The table as a polars LazyFrame."""
        if self._lf is None:
            self._lf = self.make_lf()
        return self._lf

    def column_names(self) -> list[str]:
        """The table's column names, in its order."""
        return list(self._names) if self._names is not None else [str(c) for c in self.schema]

    @property
    def schema(self) -> dict:
        """Column name -> polars type (read from the header or the Parquet metadata)."""
        if self._schema is None:
            try:
                self._schema = dict(self.lf.collect_schema())
            except _polars_errors() as exc:
                raise self._unreadable(exc) from None
        return self._schema

    def _unreadable(self, exc: BaseException) -> TableError:
        if self.kind == "csv":
            scan = scan_csv_structure(self, want=(), full=True)
            if scan.problems:
                return self.problems_error(scan.problems, lead="is not a well-formed CSV table")
        text = str(exc).strip().split("\n")[0]
        fmt = {"csv": "CSV", "parquet": "Parquet"}.get(self.kind, "a table")
        return self.error_type(f"cannot be read as {fmt}: {printable(text, 200)}", path=self.source)

    def file_lines(self, rows) -> dict[int, int]:
        """1-based file line where each of ``rows`` (0-based data rows) starts (CSV only)."""
        rows = [int(r) for r in rows]
        if self.kind != "csv":
            return {}
        need = [r for r in rows if r not in self._lines]
        if need:
            found = scan_csv_structure(self, want=need, full=False).row_lines
            self._lines.update({r: found.get(r) for r in need})
            self._lines.update(found)
        return {r: self._lines[r] for r in rows if self._lines.get(r) is not None}

    def error(self, message: str, *, row: int | None = None, column: str | None = None,
              line: str | None = None) -> TableError:
        fl = self.file_lines([row]).get(row) if row is not None else None
        return self.error_type(message, path=self.source, row=row, column=column, line=line, file_line=fl)

    def where(self, row: int) -> str:
        fl = self.file_lines([row]).get(row)
        return f"file line {fl}" if fl is not None else f"row {row + 1}"

    def problems_error(self, problems: list[Problem], lead: str | None = None) -> TableError:
        """One error for every problem found: the first in full, then all counted by reason."""
        problems = list(problems)
        self.file_lines([r for p in problems[:MAX_PROBLEMS] for r in p.rows])
        first = problems[0]
        row = first.rows[0] if first.rows else None
        total = sum(p.count for p in problems)
        head = first.details[0] if first.details else first.reason
        if lead:
            head = f"{lead}: {head}"
        if total == 1:
            msg = head
        elif len(problems) == 1:
            msg = f"{head} ({_rows_text(self, first)})"
        else:
            parts = [f"{'column ' + quoted(p.column) + ': ' if p.column else ''}{p.reason}: {_rows_text(self, p)}"
                     for p in problems[:MAX_PROBLEMS]]
            if len(problems) > MAX_PROBLEMS:
                parts.append(f"and {len(problems) - MAX_PROBLEMS} more kinds of problem")
            msg = f"{head}; {total:,} problems in all: " + "; ".join(parts)
        fl = self.file_lines([row]).get(row) if row is not None else None
        return self.error_type(msg, path=self.source, row=row, column=first.column, file_line=fl,
                               problems=tuple(problems))


def _rows_text(t: Table, p: Problem) -> str:
    lines = t.file_lines(p.rows)
    if lines and len(lines) == len(p.rows):
        shown = f"file line{'s' if len(p.rows) > 1 else ''} " + ", ".join(str(lines[r]) for r in p.rows)
    else:
        shown = f"row{'s' if len(p.rows) > 1 else ''} " + ", ".join(str(r + 1) for r in p.rows)
    more = ", ..." if p.count > len(p.rows) else ""
    return f"{p.count:,} {'row' if p.count == 1 else 'rows'}: {shown}{more}"


def frame_table(df: pl.DataFrame | pl.LazyFrame, source: str = "<memory>",
                table_format: TableFormat | None = None, *, error: type[TableError] = TableError) -> Table:
    """A DataFrame given in memory, validated like a file (``table_format``: its column
    mapping, time format and angle units; the delimiter settings do not apply; ``error``: the
    class of the errors raised for it, as in :func:`open_table`)."""
    return Table(make_lf=df.lazy, source=str(source), kind="frame", format=table_format or TableFormat(),
                 error_type=error)


def _is_stream(source) -> bool:
    return hasattr(source, "read") and not isinstance(source, (str, bytes, os.PathLike))


@contextlib.contextmanager
def opened_table(source, *, comment_prefix: str | None = None, table_format: TableFormat | None = None,
                 limits: TableLimits | None = None, error: type[TableError] = TableError) -> Iterator[Table]:
    """:func:`open_table` of a path, or of a binary stream (``sys.stdin.buffer``): the stream
    is copied to a private temporary file, removed when the block ends, and named
    :data:`STDIN_SOURCE` (or the stream's ``name`` when it is text) in messages. Parquet
    is recognised in a stream by its ``PAR1`` mark."""
    if not _is_stream(source):
        yield open_table(source, comment_prefix=comment_prefix, table_format=table_format, limits=limits,
                         error=error)
        return
    from .._io import spooled
    name = getattr(source, "name", None)
    shown = name if isinstance(name, str) and name != "<stdin>" else STDIN_SOURCE
    with spooled(source) as tmp:
        with open(tmp, "rb") as fh:
            parquet = fh.read(4) == b"PAR1"
        yield open_table(tmp, comment_prefix=comment_prefix, table_format=table_format, limits=limits,
                         error=error, _source=shown, _parquet=parquet)


def open_table(path: str | os.PathLike, *, comment_prefix: str | None = None, table_format: TableFormat | None = None,
               limits: TableLimits | None = None, error: type[TableError] = TableError, _source: str | None = None,
               _parquet: bool | None = None) -> Table:
    """Open exactly the file ``path`` (CSV, or Parquet by the suffix .parquet / .pq).

    Never a glob pattern; a directory, an empty file, a compressed or UTF-16 file and other
    unreadable files are refused with a message that says what was found. ``comment_prefix``:
    lines starting with it are comments (CSV only; default None: every line is data).
    ``table_format``: how the table was exported (:class:`TableFormat`: the delimiter,
    sniffed from the header among ``, ; tab |`` unless given, the column mapping, ...).
    ``limits``: the bounds on the file (:class:`TableLimits`; default :data:`DEFAULT_LIMITS`),
    checked before its data are read: a Parquet file's footer (rows, columns, row groups,
    sizes, every offset), a CSV file's line count and longest line. ``error``: the class of
    every error raised for the table, now and when it is read (a subclass of
    :class:`TableError` named for the table: ``SurveyError`` for a survey table, ...).
    """
    lim = DEFAULT_LIMITS if limits is None else limits
    if not isinstance(lim, TableLimits):
        raise TypeError(f"limits must be a TableLimits, got {lim!r}")
    if comment_prefix is not None and not (isinstance(comment_prefix, str) and 1 <= len(comment_prefix) <= 5):
        raise ValueError(f"comment_prefix must be None or a string of 1 to 5 characters, got {comment_prefix!r}")
    fmt = table_format or TableFormat()
    if not isinstance(fmt, TableFormat):
        raise TypeError(f"table_format must be a TableFormat, got {fmt!r}")
    p = Path(path)
    source = str(p) if _source is None else _source
    is_parquet = p.suffix.lower() in PARQUET_SUFFIXES if _parquet is None else _parquet
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error("file not found", path=source) from None
    except NotADirectoryError:
        raise error("file not found (a part of the path is not a directory)", path=source) from None
    except PermissionError:
        raise error("cannot be opened: permission denied", path=source) from None
    except OSError as exc:
        raise error(f"cannot be opened: {printable(exc.strerror or exc, 200)}", path=source) from None
    if stat.S_ISDIR(st.st_mode):
        raise error("is a directory, not a table file: give the path of one CSV or Parquet file", path=source)
    try:
        with open(p, "rb") as f:
            head = f.read(_HEAD_BYTES)
    except PermissionError:
        raise error("cannot be opened: permission denied", path=source) from None
    except OSError as exc:
        raise error(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None
    # Hand polars an absolute path with globbing off: no pattern, no '~' or URL reading.
    target = str(p.absolute())
    if is_parquet:
        if head[:4] != b"PAR1":             # a Parquet mark at the start: check_parquet says what else is wrong
            found = _what_is(head) or f"it starts with {printable(repr(head[:16]))}"
            raise error(f"is not a Parquet file ({found}); a name ending in .parquet or .pq is read as Parquet",
                        path=source)
        try:
            check_parquet(p, st.st_size, lim)
        except ParquetProblem as exc:
            raise error(f"cannot be read as Parquet: {exc}", path=source) from None
        except OSError as exc:
            raise error(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None

        def scan_parquet():
            try:
                return pl.scan_parquet(target, glob=False, hive_partitioning=False)
            except _polars_errors() as exc:
                raise error(f"cannot be read as Parquet: {printable(str(exc).strip(), 200)}",
                            path=source) from None
        return Table(make_lf=scan_parquet, source=source, kind="parquet", path=p, format=fmt, error_type=error)
    eol, header_line, header, delim = _sniff_csv(head, source, comment_prefix, complete=st.st_size <= len(head),
                                                 delimiter=fmt.delimiter, error=error)
    if fmt.decimal_comma and delim == ",":
        raise error("decimal commas were asked for, but the table is comma-delimited: a ',' cannot be both the "
                    "delimiter and the decimal point", path=source)
    if len(header) > lim.max_columns:
        raise error(f"the header has {len(header):,} columns, more than the {lim.max_columns:,} accepted "
                    f"(TableLimits.max_columns)", path=source)
    _check_csv_bounds(p, st.st_size, eol, header_line, lim, source, error)

    double_cr = eol == b"\n" and b"\r\r\n" in head

    def scan():
        lf = pl.scan_csv(target, infer_schema=False, glob=False, comment_prefix=comment_prefix, separator=delim,
                         eol_char=eol.decode(), raise_if_empty=False)
        if double_cr:       # polars takes one '\r' off a line end: '\r\r\n' is read as '\r\n' by taking the other
            lf = lf.rename(lambda c: c.rstrip("\r"))
            last = header[-1].rstrip("\r") if header else None
            if last:
                lf = lf.with_columns(pl.col(last).str.strip_chars_end("\r"))
        return lf
    return Table(make_lf=scan, source=source, kind="csv", path=p, eol=eol, comment_prefix=comment_prefix,
                 header_line=header_line, header=tuple(header), delimiter=delim, format=fmt, error_type=error)


def _check_csv_bounds(path: Path, size: int, eol: bytes, header_line: int, lim: TableLimits, source: str,
                      error: type[TableError]) -> None:
    """Refuse a CSV file with a line longer than ``lim.max_line_bytes`` or more data lines
    than ``lim.max_rows``, in one pass of bounded memory over its bytes (a file too small
    to break either is not read)."""
    if size <= lim.max_line_bytes and size <= lim.max_rows:
        return
    end = eol[0]
    lines = 0           # line ends seen
    run = 0             # bytes of the current line so far
    try:
        with open(path, "rb") as f:
            while True:
                chunk = f.read(1 << 24)
                if not chunk:
                    break
                idx = np.flatnonzero(np.frombuffer(chunk, np.uint8) == end)
                if idx.size == 0:
                    run += len(chunk)
                else:
                    lengths = np.diff(idx, prepend=-1) - 1
                    lengths[0] += run
                    long_ = np.flatnonzero(lengths > lim.max_line_bytes)
                    if long_.size:
                        run = int(lengths[long_[0]])
                        lines += int(long_[0])
                        break
                    lines += int(idx.size)
                    run = len(chunk) - 1 - int(idx[-1])
                if run > lim.max_line_bytes:
                    break
                if lines - header_line > lim.max_rows:
                    break
    except OSError as exc:
        raise error(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None
    if run and run <= lim.max_line_bytes and lines - header_line <= lim.max_rows:
        lines += 1                      # the last line, without a line end
    if lines - header_line > lim.max_rows:
        raise error(f"it has more than {lim.max_rows:,} lines of data, the most accepted "
                    f"(TableLimits.max_rows)", path=source)
    if run > lim.max_line_bytes:
        raise error(f"file line {lines + 1:,} is longer than {lim.max_line_bytes:,} bytes, the most accepted "
                    f"(TableLimits.max_line_bytes): is this a CSV table?", path=source)


def _what_is(head: bytes) -> str | None:
    """What a file that is not a text table looks like, from its first bytes."""
    if head.startswith(b"\x1f\x8b"):
        return "it is gzip-compressed: decompress it first"
    if head.startswith(b"PK\x03\x04"):
        return "it is a zip archive (an Excel .xlsx workbook?): export the sheet as CSV"
    if head.startswith(b"\xd0\xcf\x11\xe0"):
        return "it is an old Excel/Office file: export the sheet as CSV"
    if head.startswith(b"PAR1"):
        return "it is a Parquet file: name it .parquet"
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                      (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if head.startswith(bom):
            return f"it is {name} text (byte-order mark {bom.hex(' ').upper()}): save it as UTF-8"
    first = head.split(b"\n", 1)[0]
    if b"\x00" in first:
        if first[1::2].count(0) > len(first) // 4 or first[0::2].count(0) > len(first) // 4:
            return "it looks like UTF-16 text (every other byte is zero): save it as UTF-8"
        return "its first line holds NUL bytes: it is a binary file, not a CSV table"
    return None


def _sniff_csv(head: bytes, source: str, comment_prefix: str | None, *, complete: bool, delimiter: str | None = None,
               error: type[TableError] = TableError):
    """Line end, header line number, header names and delimiter, or a clear refusal."""
    if not head:
        raise error("the file is empty (a CSV table starts with a header line of column names)", path=source)
    found = _what_is(head)
    if found and not found.startswith("it is a Parquet"):
        raise error(f"cannot be read as a CSV table: {found}; usblcal reads UTF-8 delimited text tables",
                    path=source)
    if found:
        raise error(f"cannot be read as a CSV table: {found}", path=source)
    if head.startswith(b"\xef\xbb\xbf"):
        head = head[3:]
    # CR alone ends the lines if bare CRs outnumber LFs: a run of CRs before a LF ('\r\n', and
    # '\r\r\n' of a file converted to CRLF twice) is part of a LF line end, and a stray CR
    # inside a line of a LF file does not make it a CR file
    bare_cr = len(_BARE_CR.findall(head))
    eol = b"\r" if bare_cr > head.count(b"\n") else b"\n"
    lines = head.split(eol)
    if len(lines) == 1 and not complete:
        raise error(f"no line end in the first {len(head):,} bytes: this is not a CSV table with a header line",
                    path=source)
    if not complete:
        lines = lines[:-1]                  # the last piece may be cut
    cp = comment_prefix.encode() if comment_prefix else None
    for k, raw in enumerate(lines, start=1):
        raw = raw.rstrip(b"\r")
        if not raw.strip() or (cp and raw.startswith(cp)):
            continue
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise error(f"file line {k} (the header) is not UTF-8 text (byte {exc.start + 1} is "
                        f"0x{raw[exc.start]:02X}); usblcal reads UTF-8 tables: save the file as UTF-8",
                        path=source) from None
        following = []
        for raw2 in lines[k:k + 20]:
            raw2 = raw2.rstrip(b"\r")
            if raw2.strip() and not (cp and raw2.startswith(cp)):
                following.append(raw2.decode("utf-8", errors="replace"))
        delim = delimiter if delimiter is not None else _sniff_delimiter(text, following, source, error)
        try:
            names = _split(text, delim)
        except csv.Error as exc:
            raise error(f"file line {k} (the header) is not a well-formed CSV line: it {_csv_reason(exc)}",
                        path=source) from None
        return eol, k, names, delim
    raise error("the file has no header line (only blank or comment lines)", path=source)


def _split(text: str, delim: str) -> list[str]:
    """The fields of one CSV record (csv.Error if the csv module cannot split it, or a
    quote is stray: ``strict``)."""
    return next(csv.reader([text], delimiter=delim, strict=True), [])


def _csv_reason(exc: csv.Error) -> str:
    """What the csv module's error says, in the words of a message ("it ...")."""
    text = str(exc)
    if "NUL" in text:
        return "holds a NUL byte (a binary file, or files joined with padding?)"
    if "new-line" in text:
        return ("holds a carriage return inside the line (a bare CR, or line ends of mixed kinds: save the file "
                "with one kind of line end)")
    if "field limit" in text:
        return f"holds a field longer than {csv.field_size_limit():,} characters"
    if "expected after" in text or "end of data" in text:
        return "holds a stray '\"': a quoted field's closing quote is not followed by the delimiter or the line end"
    return f"cannot be split into fields ({printable(text, 120)})"


def _fields(text: str, d: str) -> int:
    try:
        return len(_split(text, d))
    except csv.Error:
        return -1


def _sniff_delimiter(header: str, following: list[str], source: str, error: type[TableError]) -> str:
    """The delimiter among DELIMITERS that splits the header into the most fields, every
    one of the next data lines into as many; the comma when none splits the header."""
    fits = {}
    for d in DELIMITERS:
        n = _fields(header, d)
        if n >= 2 and all(_fields(x, d) == n for x in following):
            fits[d] = n
    if not fits:
        split = [d for d in DELIMITERS if _fields(header, d) >= 2]
        if len(split) == 1 or not split:
            return split[0] if split else ","
        raise error(f"cannot tell the delimiter: the header {quoted(header, 60)} splits at "
                    f"{' and at '.join(repr(d) for d in split)}, and the data lines below it agree with "
                    f"neither; give the delimiter (delimiter=, --delimiter)", path=source)
    best = max(fits.values())
    top = [d for d, n in fits.items() if n == best]
    if len(top) > 1:
        raise error(f"cannot tell the delimiter: the header {quoted(header, 60)} splits into {best} fields at "
                    f"{' and at '.join(repr(d) for d in top)}; give the delimiter (delimiter=, --delimiter)",
                    path=source)
    return top[0]


# --------------------------------------------------------------------------- structure scan

@dataclass
class _Scan:
    row_lines: dict
    problems: list


def _physical_lines(f, eol: bytes):
    pending: list[bytes] = []
    while True:
        chunk = f.read(1 << 20)
        if not chunk:
            break
        parts = chunk.split(eol)
        if len(parts) == 1:
            pending.append(chunk)
            continue
        pending.append(parts[0])
        yield b"".join(pending)
        yield from parts[1:-1]
        pending = [parts[-1]]
    last = b"".join(pending)
    if last:
        yield last


def scan_csv_structure(t: Table, *, want, full: bool) -> _Scan:
    """Walk the CSV once (bytes, no frame): the file line of each wanted data row and, with
    ``full``, every row whose field count differs from the header's, blank lines, bytes
    that are not UTF-8 and an unterminated quote, counted, the first rows kept."""
    want = set(int(r) for r in want)
    row_lines: dict[int, int] = {}
    ncols = len(t.header)
    cp = t.comment_prefix.encode() if t.comment_prefix else None
    strip_cr = t.eol == b"\n"          # every '\r' before the '\n': '\r\r\n' ends a line as '\r\n' does
    kinds: dict[str, list] = {}

    def add(reason, row, line, detail):
        k = kinds.setdefault(reason, [0, [], []])
        k[0] += 1
        if len(k[1]) < MAX_EXAMPLES:
            k[1].append(row)
            k[2].append(detail)
            row_lines[row] = line

    row = -1
    lineno = 0
    rec: bytes | None = None
    parts: list[bytes] = []
    odd = 0
    start = 0
    assert t.path is not None   # a CSV table is a file (a stream is spooled to one first)
    try:
        f = open(t.path, "rb")
    except OSError:
        return _Scan({}, [])
    with f:
        for line in _physical_lines(f, t.eol):
            lineno += 1
            if strip_cr and line.endswith(b"\r"):
                line = line.rstrip(b"\r")
            if rec is None:
                if lineno <= t.header_line:
                    continue
                if cp and line.startswith(cp):
                    continue
                rec, start, parts, odd = line, lineno, [line], line.count(b'"') % 2
            else:
                # the record goes on: its lines are kept and joined once it ends, and its quotes
                # counted line by line (not the whole record again: linear in its length)
                parts.append(line)
                odd ^= line.count(b'"') % 2
            if odd:
                continue                      # inside a quoted field: the record goes on
            if len(parts) > 1:
                rec = b"\n".join(parts)
            row += 1
            if row in want:
                row_lines[row] = start
                if not full and len(row_lines) >= len(want):
                    break
            if full:
                _check_record(rec, row, start, ncols, add, cp is None, t.delimiter)
            rec = None
    if full and rec is not None:
        add("unterminated quote", row + 1, start, f"a quoted field opened on file line {start} is never closed")
    probs = [Problem(reason=k, column=None, count=v[0], rows=tuple(v[1]), details=tuple(v[2]))
             for k, v in kinds.items()]
    return _Scan(row_lines, probs)


def _check_record(rec: bytes, row: int, line: int, ncols: int, add, comments_off: bool, delim: str = ",") -> None:
    try:
        text = rec.decode("utf-8")
    except UnicodeDecodeError as exc:
        add("not UTF-8 text", row, line, f"file line {line} holds bytes that are not UTF-8 text (byte "
            f"{exc.start + 1} of the row is 0x{rec[exc.start]:02X}); usblcal reads UTF-8 tables: save the file as "
            f"UTF-8")
        return
    if not text:
        add("blank line", row, line, "blank line (no fields): remove it")
        return
    try:
        n = text.count(delim) + 1 if '"' not in text and "\r" not in text else len(_split(text, delim))
    except csv.Error as exc:
        span = rec.count(b"\n")
        where = (f"the record of file lines {line} to {line + span} (joined by its quotes)" if span
                 else f"file line {line}")
        why = (_csv_reason(exc) if not (span and "new-line" in str(exc)) else
               "holds a '\"' inside a field that is not quoted, so a line end falls inside no quoted field: "
               "quote the whole field or remove the '\"'")
        add("malformed line", row, line, f"{where} {why}")
        return
    if n != ncols:
        hint = ""
        if comments_off and text.lstrip().startswith("#"):
            hint = ("; it starts with '#': if it is a comment, read the table with comment_prefix='#' (usblcal "
                    "keeps every line unless told)")
        add("wrong number of fields", row, line, f"the row has {n} fields, the header has {ncols}{hint}")
