"""Opening and validating the project's tables (survey, ping table, sound-velocity profile).

One path is one file: it is opened as given, never expanded as a glob pattern (``[1]`` and
``*`` are ordinary characters of a file name), and a directory is refused as such. A CSV
keeps every line unless the caller names a comment prefix. Numbers are converted and
checked column by column by polars' streaming engine, so a large table is never held as
Python objects and a corrupt one does not blow up memory; only the rows that are reported
are looked at again. Every problem found is counted by column and reason, and a message
shows at most :data:`MAX_EXAMPLES` rows of each of at most :data:`MAX_PROBLEMS` kinds, with
file text escaped and cut (:func:`usblcal._text.printable`).
"""

from __future__ import annotations

import csv
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from .._text import printable, quoted, shown_list

__all__ = ["SurveyError", "Problem", "Number", "Time", "Label", "Table", "Columns", "open_table", "frame_table",
           "read_columns", "row_problem", "check_rows", "scan_csv_structure", "labels_array", "num",
           "PARQUET_SUFFIXES", "MAX_EXAMPLES", "MAX_PROBLEMS", "MAX_LABEL_CHARS", "ISO_TIME_RANGE_S",
           "SECONDS_RANGE_S"]

PARQUET_SUFFIXES = (".parquet", ".pq")
#: Rows shown for one problem in a message.
MAX_EXAMPLES = 5
#: Kinds of problem (column and reason) listed in one message.
MAX_PROBLEMS = 8
#: Longest line label or transponder id accepted (characters).
MAX_LABEL_CHARS = 64
#: Times given as seconds: any epoch, within +-1e10 s of it (a time in milliseconds is refused).
SECONDS_RANGE_S = (-1e10, 1e10)
#: Times given as ISO-8601 date-times: 1980-01-01 to 2100-01-01 UTC (epoch seconds).
ISO_TIME_RANGE_S = (315532800.0, 4102444800.0)
_HEAD_BYTES = 1 << 16
_DELIMITERS = {";": "semicolon", "\t": "tab", "|": "vertical-bar"}


class SurveyError(ValueError):
    """A table that cannot be used, with where: file, row, column, line label.

    ``row`` is the 0-based data row; ``file_line`` the 1-based line of the file where that
    row starts (CSV only, when known); ``problems`` every :class:`Problem` found, when the
    table was checked as a whole. Text from the file is escaped in the message
    (:func:`usblcal._text.printable`); the attributes keep it as it was.
    """

    def __init__(self, message: str, *, path: str | None = None, row: int | None = None,
                 column: str | None = None, line: str | None = None, file_line: int | None = None,
                 problems: tuple["Problem", ...] = ()):
        self.path, self.row, self.column, self.line = path, row, column, line
        self.file_line, self.problems = file_line, tuple(problems)
        where = []
        if path is not None:
            where.append(printable(path, max_chars=300))
        if row is not None:
            where.append(f"row {row + 1} (file line {file_line})" if file_line is not None else f"row {row + 1}")
        if column is not None:
            where.append(f"column {quoted(column)}")
        if line is not None:
            where.append(f"line {quoted(line)}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


@dataclass(frozen=True)
class Problem:
    """One kind of problem in a table: ``reason`` in ``column`` (None: the whole row) on
    ``count`` rows, the first of them ``rows`` (0-based data rows, at most MAX_EXAMPLES)
    with ``details`` (one headline per shown row)."""

    reason: str
    column: str | None
    count: int
    rows: tuple[int, ...]
    details: tuple[str, ...]


def num(v) -> str:
    """A number as plain Python text (never ``np.float64(...)``)."""
    v = float(v)
    return repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


# --------------------------------------------------------------------------- column specs

@dataclass(frozen=True)
class Number:
    """A numeric column, plausible within [lo, hi] (``lo_open``: lo itself refused)."""

    lo: float
    hi: float
    unit: str
    what: str = "value"
    lo_open: bool = False
    hint: str = ""


@dataclass(frozen=True)
class Time:
    """An epoch column: all seconds, or all ISO-8601 date-times with a date."""


@dataclass(frozen=True)
class Label:
    """A text column (line label, transponder id): not empty, at most MAX_LABEL_CHARS."""

    what: str


# --------------------------------------------------------------------------- opening

@dataclass
class Table:
    """A table opened for reading: a lazy frame and where its rows came from."""

    lf: pl.LazyFrame
    source: str
    kind: str                       # "csv", "parquet" or "frame"
    path: Path | None = None
    eol: bytes = b"\n"
    comment_prefix: str | None = None
    header_line: int = 1
    header: tuple[str, ...] = ()
    _schema: dict | None = field(default=None, repr=False)
    _lines: dict = field(default_factory=dict, repr=False)     # data row -> file line (None: not found)

    @property
    def schema(self) -> dict:
        """Column name -> polars type (read from the header or the Parquet metadata)."""
        if self._schema is None:
            try:
                self._schema = dict(self.lf.collect_schema())
            except (pl.exceptions.PolarsError, OSError) as exc:
                raise self._unreadable(exc) from None
        return self._schema

    def _unreadable(self, exc: Exception) -> SurveyError:
        if self.kind == "csv":
            scan = scan_csv_structure(self, want=(), full=True)
            if scan.problems:
                return self.problems_error(scan.problems, lead="is not a well-formed CSV table")
        text = str(exc).strip().split("\n")[0]
        fmt = {"csv": "CSV", "parquet": "Parquet"}.get(self.kind, "a table")
        return SurveyError(f"cannot be read as {fmt}: {printable(text, 200)}", path=self.source)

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
              line: str | None = None) -> SurveyError:
        fl = self.file_lines([row]).get(row) if row is not None else None
        return SurveyError(message, path=self.source, row=row, column=column, line=line, file_line=fl)

    def where(self, row: int) -> str:
        fl = self.file_lines([row]).get(row)
        return f"file line {fl}" if fl is not None else f"row {row + 1}"

    def problems_error(self, problems: list[Problem], lead: str | None = None) -> SurveyError:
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
        return SurveyError(msg, path=self.source, row=row, column=first.column, file_line=fl,
                           problems=tuple(problems))


def _rows_text(t: Table, p: Problem) -> str:
    lines = t.file_lines(p.rows)
    if lines and len(lines) == len(p.rows):
        shown = f"file line{'s' if len(p.rows) > 1 else ''} " + ", ".join(str(lines[r]) for r in p.rows)
    else:
        shown = f"row{'s' if len(p.rows) > 1 else ''} " + ", ".join(str(r + 1) for r in p.rows)
    more = ", ..." if p.count > len(p.rows) else ""
    return f"{p.count:,} {'row' if p.count == 1 else 'rows'}: {shown}{more}"


def frame_table(df: pl.DataFrame | pl.LazyFrame, source: str = "<memory>") -> Table:
    """A DataFrame given in memory, validated like a file."""
    return Table(lf=df.lazy(), source=str(source), kind="frame")


def open_table(path: str | os.PathLike, *, comment_prefix: str | None = None) -> Table:
    """Open exactly the file ``path`` (CSV, or Parquet by the suffix .parquet / .pq).

    Never a glob pattern; a directory, an empty file, a compressed or UTF-16 file, a header
    delimited by another character than the comma and other unreadable files are refused
    with a message that says what was found. ``comment_prefix``: lines starting with it are
    comments (CSV only; default None: every line is data).
    """
    if comment_prefix is not None and not (isinstance(comment_prefix, str) and 1 <= len(comment_prefix) <= 5):
        raise ValueError(f"comment_prefix must be None or a string of 1 to 5 characters, got {comment_prefix!r}")
    p = Path(path)
    source = str(p)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise SurveyError("file not found", path=source) from None
    except NotADirectoryError:
        raise SurveyError("file not found (a part of the path is not a directory)", path=source) from None
    except PermissionError:
        raise SurveyError("cannot be opened: permission denied", path=source) from None
    except OSError as exc:
        raise SurveyError(f"cannot be opened: {printable(exc.strerror or exc, 200)}", path=source) from None
    if stat.S_ISDIR(st.st_mode):
        raise SurveyError("is a directory, not a table file: give the path of one CSV or Parquet file", path=source)
    try:
        with open(p, "rb") as f:
            head = f.read(_HEAD_BYTES)
            if p.suffix.lower() in PARQUET_SUFFIXES and st.st_size >= 8:
                f.seek(-4, os.SEEK_END)
                tail = f.read(4)
            else:
                tail = b""
    except PermissionError:
        raise SurveyError("cannot be opened: permission denied", path=source) from None
    except OSError as exc:
        raise SurveyError(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None
    # Hand polars an absolute path with globbing off: no pattern, no '~' or URL reading.
    target = str(p.absolute())
    if p.suffix.lower() in PARQUET_SUFFIXES:
        if not (head[:4] == b"PAR1" and tail == b"PAR1"):
            found = _what_is(head) or f"it starts with {printable(repr(head[:16]))}"
            raise SurveyError(f"is not a Parquet file ({found}); a name ending in .parquet or .pq is read as Parquet",
                              path=source)
        lf = pl.scan_parquet(target, glob=False, hive_partitioning=False)
        return Table(lf=lf, source=source, kind="parquet", path=p)
    eol, header_line, header = _sniff_csv(head, source, comment_prefix, complete=st.st_size <= len(head))
    lf = pl.scan_csv(target, infer_schema=False, glob=False, comment_prefix=comment_prefix,
                     eol_char=eol.decode(), raise_if_empty=False)
    return Table(lf=lf, source=source, kind="csv", path=p, eol=eol, comment_prefix=comment_prefix,
                 header_line=header_line, header=tuple(header))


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


def _sniff_csv(head: bytes, source: str, comment_prefix: str | None, *, complete: bool):
    """Line end, header line number and header names, or a clear refusal."""
    if not head:
        raise SurveyError("the file is empty (a CSV table starts with a header line of column names)", path=source)
    found = _what_is(head)
    if found and not found.startswith("it is a Parquet"):
        raise SurveyError(f"cannot be read as a CSV table: {found}; usblcal reads UTF-8 comma-separated tables",
                          path=source)
    if found:
        raise SurveyError(f"cannot be read as a CSV table: {found}", path=source)
    if head.startswith(b"\xef\xbb\xbf"):
        head = head[3:]
    n, r = head.find(b"\n"), head.find(b"\r")
    eol = b"\r" if r >= 0 and (n < 0 or r < n) and head[r + 1:r + 2] != b"\n" else b"\n"
    lines = head.split(eol)
    if len(lines) == 1 and not complete:
        raise SurveyError(f"no line end in the first {len(head):,} bytes: this is not a CSV table with a header line",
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
            raise SurveyError(f"file line {k} (the header) is not UTF-8 text (byte {exc.start + 1} is "
                              f"0x{raw[exc.start]:02X}); usblcal reads UTF-8 tables: save the file as UTF-8",
                              path=source) from None
        names = next(csv.reader([text]))
        if "," not in text:
            for d, name in _DELIMITERS.items():
                if text.count(d) >= 1:
                    raise SurveyError(
                        f"the header {quoted(text, 60)} looks {name}-delimited; usblcal reads comma-separated "
                        f"tables: export it with ',' between fields and '.' as the decimal point", path=source)
        return eol, k, names
    raise SurveyError("the file has no header line (only blank or comment lines)", path=source)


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
    strip_cr = t.eol == b"\n"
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
    rec = None
    start = 0
    try:
        f = open(t.path, "rb")
    except OSError:
        return _Scan({}, [])
    with f:
        for line in _physical_lines(f, t.eol):
            lineno += 1
            if strip_cr and line.endswith(b"\r"):
                line = line[:-1]
            if rec is None:
                if lineno <= t.header_line:
                    continue
                if cp and line.startswith(cp):
                    continue
                rec, start = line, lineno
            else:
                rec = rec + b"\n" + line
            if rec.count(b'"') % 2:
                continue                      # inside a quoted field: the record goes on
            row += 1
            if row in want:
                row_lines[row] = start
                if not full and len(row_lines) >= len(want):
                    break
            if full:
                _check_record(rec, row, start, ncols, add, cp is None)
            rec = None
    if full and rec is not None:
        add("unterminated quote", row + 1, start, f"a quoted field opened on file line {start} is never closed")
    probs = [Problem(reason=k, column=None, count=v[0], rows=tuple(v[1]), details=tuple(v[2]))
             for k, v in kinds.items()]
    return _Scan(row_lines, probs)


def _check_record(rec: bytes, row: int, line: int, ncols: int, add, comments_off: bool) -> None:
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
    n = text.count(",") + 1 if '"' not in text else len(next(csv.reader([text]), []))
    if n != ncols:
        hint = ""
        if comments_off and text.lstrip().startswith("#"):
            hint = ("; it starts with '#': if it is a comment, read the table with comment_prefix='#' (usblcal "
                    "keeps every line unless told)")
        add("wrong number of fields", row, line, f"the row has {n} fields, the header has {ncols}{hint}")


# --------------------------------------------------------------------------- column checks

def row_problem(mask: np.ndarray, reason: str, column: str | None, detail) -> Problem | None:
    """A :class:`Problem` of the rows where ``mask`` is true (None when there are none);
    ``detail(row)`` is the headline of one shown row."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    rows = tuple(int(r) for r in idx[:MAX_EXAMPLES])
    return Problem(reason=reason, column=column, count=int(idx.size), rows=rows,
                   details=tuple(detail(r) for r in rows))


def check_rows(t: Table, problems) -> None:
    """Raise one :class:`SurveyError` for all the problems that are not None."""
    found = [p for p in problems if p is not None]
    if found:
        raise t.problems_error(found)


def _columns_error(t: Table, cols, known, required, what: str, note: str) -> None:
    if t.kind == "csv" and len(set(t.header)) != len(t.header):
        dup = next(c for c in t.header if t.header.count(c) > 1)
        raise SurveyError(f"column {quoted(dup)} appears {t.header.count(dup)} times in the header",
                          path=t.source, column=dup)
    unknown = [c for c in cols if c not in known]
    missing = [c for c in required if c not in cols]
    if unknown:
        hints = []
        if t.kind == "csv" and t.comment_prefix is None and str(cols[0]).lstrip().startswith("#"):
            hints.append("the first line starts with '#': if it is a comment, read the table with "
                         "comment_prefix='#' (usblcal keeps every line unless told)")
        numeric = sum(_is_number(c) for c in cols)
        if t.kind == "csv" and numeric >= max(1, len(cols) // 2):
            raise SurveyError(f"the first line {quoted(','.join(cols), 60)} looks like data, not a header: a CSV "
                              f"table starts with a line of column names ({','.join(known)})", path=t.source)
        if any(not str(c).strip() for c in unknown):
            hints.append("the header has an empty column name (a comma at the end of the header line?)")
        near = {c: c.strip().lower() for c in unknown if c.strip().lower() in known and c.strip().lower() != c}
        if near:
            hints.append("names are matched exactly (lower case, no spaces): "
                         + ", ".join(f"{quoted(c)} should be {quoted(k)}" for c, k in list(near.items())[:5]))
        hint = f"; {'; '.join(hints)}" if hints else ""
        raise SurveyError(f"unknown column(s) {shown_list(unknown)}; {what} has exactly {list(known)} ({note}){hint}",
                          path=t.source, column=unknown[0])
    if missing:
        raise SurveyError(f"missing column(s) {missing}", path=t.source, column=missing[0])


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


_INTS = (pl.Int8, pl.Int16, pl.Int32, pl.Int64, pl.UInt8, pl.UInt16, pl.UInt32, pl.UInt64)


def _kind_of(dtype) -> str:
    if dtype == pl.String:
        return "text"
    if dtype == pl.Boolean:
        return "boolean"
    if dtype.is_numeric():
        return "number"
    if isinstance(dtype, pl.Datetime) or dtype == pl.Datetime:
        return "datetime"
    if dtype == pl.Date:
        return "date"
    if dtype in (pl.Categorical,) or isinstance(dtype, (pl.Categorical, pl.Enum)):
        return "category"
    return "other"


def _type_error(t: Table, c: str, dtype, need: str) -> SurveyError:
    what = " (every value is empty)" if dtype == pl.Null else ""
    return SurveyError(f"has type {printable(dtype, 60)}{what}; this column must hold {need}", path=t.source,
                       column=c)


def _exprs(t: Table, c: str, spec, dtype) -> list[pl.Expr]:
    """Pass-1 expressions of one column: values and the flags the checks need."""
    col = pl.col(c)
    kind = _kind_of(dtype)
    if isinstance(spec, Number):
        if kind == "text":
            raw = col.str.strip_chars()
            return [raw.cast(pl.Float64, strict=False).alias(f"v:{c}"),
                    (raw.is_null() | (raw.str.len_bytes() == 0)).alias(f"n:{c}")]
        if kind == "number":
            return [col.cast(pl.Float64).alias(f"v:{c}")]
        raise _type_error(t, c, dtype, f"numbers ({spec.unit})")
    if isinstance(spec, Time):
        if kind == "text":          # seconds; ISO-8601 date-times are parsed in a second pass if need be
            raw = col.str.strip_chars()
            return [raw.cast(pl.Float64, strict=False).alias(f"v:{c}"),
                    (raw.is_null() | (raw.str.len_bytes() == 0)).alias(f"n:{c}")]
        if kind == "number":
            return [col.cast(pl.Float64).alias(f"v:{c}")]
        if kind in ("datetime", "date"):
            dt = col.cast(pl.Datetime("us")) if kind == "date" else col
            if kind == "datetime" and getattr(dtype, "time_zone", None):
                dt = dt.dt.convert_time_zone("UTC").dt.replace_time_zone(None)
            return [(dt.cast(pl.Datetime("us")).dt.epoch("us").cast(pl.Float64) / 1e6).alias(f"i:{c}")]
        raise _type_error(t, c, dtype, "times: seconds (a number) or ISO-8601 date-times (text or a datetime)")
    if isinstance(spec, Label):
        if kind in ("text", "category") or dtype in _INTS:
            return [col.cast(pl.String).str.strip_chars().cast(pl.Categorical).alias(f"v:{c}")]
        raise _type_error(t, c, dtype, f"text ({spec.what}s) or whole numbers")
    raise TypeError(f"unknown column spec {spec!r}")


def _iso_exprs(c: str) -> list[pl.Expr]:
    """Epoch seconds of ISO-8601 date-times with a date (Z or an offset: converted to UTC;
    none: UTC), null where a row is not one; and whether a row starts with a date."""
    raw = pl.col(c).str.strip_chars()
    iso = raw.str.replace(r"Z$", "+00:00")
    tz = iso.str.to_datetime("%Y-%m-%dT%H:%M:%S%.f%z", strict=False, time_unit="us",
                             time_zone="UTC").dt.replace_time_zone(None)
    naive = iso.str.replace(" ", "T").str.to_datetime("%Y-%m-%dT%H:%M:%S%.f", strict=False, time_unit="us")
    dt = pl.when(iso.str.contains(r"[+-]\d\d:?\d\d$")).then(tz).otherwise(naive)
    return [(dt.dt.epoch("us").cast(pl.Float64) / 1e6).alias(f"i:{c}"),
            raw.str.contains(r"^\d{4}-\d\d-\d\d").alias(f"d:{c}")]


def _collect(t: Table, exprs: list[pl.Expr]) -> pl.DataFrame:
    try:
        return t.lf.select(exprs).collect(engine="streaming")
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise t._unreadable(exc) from None


def _raw_text(t: Table, rows, cols) -> dict:
    """{(row, column): cell text} of a few rows of text columns (read again, streaming)."""
    rows, cols = sorted(set(rows)), sorted(set(cols))
    if not rows or not cols:
        return {}
    try:
        df = t.lf.with_row_index("_r").filter(pl.col("_r").is_in(rows)).select("_r", *cols).collect(engine="streaming")
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise t._unreadable(exc) from None
    out = {}
    for rec in df.iter_rows(named=True):
        for c in cols:
            out[(rec["_r"], c)] = rec[c]
    return out


@dataclass
class Columns:
    """Validated columns: ``values`` name -> array (floats, or str for labels);
    ``utc`` name -> True where a time column held ISO-8601 date-times; ``height`` rows."""

    values: dict
    utc: dict
    height: int


def read_columns(t: Table, specs: dict, *, required, what: str, note: str) -> Columns:
    """Check the columns of ``t`` against ``specs`` (name -> Number, Time or Label; the
    known columns) and return them as arrays, or raise one error counting every problem."""
    schema = t.schema
    cols = list(schema)
    _columns_error(t, cols, list(specs), required, what, note)
    present = [c for c in specs if c in cols]
    exprs = [e for c in present for e in _exprs(t, c, specs[c], schema[c])]
    out = _collect(t, exprs)
    n = out.height
    if n == 0:
        raise SurveyError("the table has no rows", path=t.source)

    def flag(name):
        return out.get_column(name).to_numpy() if name in out.columns else None

    empty = {}
    for c in present:
        e = flag(f"n:{c}")
        if e is None:
            s = out.get_column(f"v:{c}") if f"v:{c}" in out.columns else out.get_column(f"i:{c}")
            e = s.is_null().to_numpy()
            if isinstance(specs[c], Label):
                e = e | (s.cast(pl.String).str.len_bytes() == 0).fill_null(True).to_numpy()
        empty[c] = e
    if t.kind == "csv" and any(e.any() for e in empty.values()):
        scan = scan_csv_structure(t, want=(), full=True)
        t._lines.update(scan.row_lines)
        if scan.problems:
            raise t.problems_error(scan.problems, lead="is not a well-formed CSV table")

    problems: list[Problem] = []
    pending: list[tuple] = []          # (column, reason, mask, detail(row, cell text))
    values: dict = {}
    utc: dict = {}
    for c in present:
        spec = specs[c]
        nm = empty[c]
        if isinstance(spec, Number):
            s = out.get_column(f"v:{c}")
            v = s.to_numpy().astype(float, copy=False)
            cn = s.is_null().to_numpy()
            fin = np.isfinite(v)
            pending += [(c, "empty value", nm, lambda r, txt: "empty value"),
                        (c, "not a number", cn & ~nm, lambda r, txt: _not_a_number(txt)),
                        (c, "NaN or infinite", ~cn & ~fin,
                         lambda r, txt, v=v: f"value {printable(txt) if txt is not None else num(v[r])} is NaN or "
                                             f"infinite")]
            if spec.lo_open:
                low = fin & (v <= spec.lo)
                pending.append((c, "not positive" if spec.lo == 0 else f"not above {num(spec.lo)}", low,
                                lambda r, txt, v=v, sp=spec: f"{sp.what} {num(v[r])} {sp.unit} is not "
                                + ("positive" if sp.lo == 0 else f"above {num(sp.lo)} {sp.unit}")))
                out_r = fin & (v > spec.hi)
            else:
                out_r = fin & ((v < spec.lo) | (v > spec.hi))
            pending.append((c, "outside the plausible range", out_r,
                            lambda r, txt, v=v, sp=spec: f"{sp.what} {num(v[r])} {sp.unit} is outside the plausible "
                            f"range [{num(sp.lo)}, {num(sp.hi)}] {sp.unit}" + (f"; {sp.hint}" if sp.hint else "")))
            values[c] = v
        elif isinstance(spec, Time):
            v = flag(f"v:{c}")
            got = out
            if v is not None:
                v = v.astype(float, copy=False)
                cn = out.get_column(f"v:{c}").is_null().to_numpy()
                if _kind_of(schema[c]) == "text" and (cn & ~nm).any():
                    got = _collect(t, _iso_exprs(c))
            iso = got.get_column(f"i:{c}").to_numpy().astype(float, copy=False) if f"i:{c}" in got.columns else None
            if iso is not None:
                iso_ok = ~got.get_column(f"i:{c}").is_null().to_numpy()
            date_like = got.get_column(f"d:{c}").to_numpy() if f"d:{c}" in got.columns else None
            use_iso = v is None or (date_like is not None and bool(date_like.any()))
            pending.append((c, "empty value", nm, lambda r, txt: "empty value"))
            if not use_iso:
                fin = np.isfinite(v)
                pending += [(c, "neither seconds nor an ISO-8601 date-time", cn & ~nm,
                             lambda r, txt: f"time {quoted(txt)} is neither seconds nor an ISO-8601 date-time "
                                            f"(the other rows are seconds)"),
                            (c, "NaN or infinite", ~cn & ~fin,
                             lambda r, txt, v=v: f"time {printable(txt) if txt is not None else num(v[r])} is NaN "
                                                 f"or infinite")]
                lo, hi = SECONDS_RANGE_S
                pending.append((c, "outside the plausible range", fin & ((v < lo) | (v > hi)),
                                lambda r, txt, v=v: f"time {num(v[r])} s is outside the plausible range [-1e10, 1e10] "
                                                    f"s of seconds since an epoch (milliseconds or microseconds? give "
                                                    f"seconds)"))
                values[c], utc[c] = v, False
            else:
                bad = ~iso_ok & ~nm
                if v is not None:
                    pending += [(c, "seconds among ISO-8601 date-times", bad & ~cn,
                                 lambda r, txt: f"time {quoted(txt)} is seconds, but other rows are ISO-8601 "
                                                f"date-times: use one kind of time in a table"),
                                (c, "neither seconds nor an ISO-8601 date-time", bad & cn,
                                 lambda r, txt: f"time {quoted(txt)} is neither seconds nor an ISO-8601 date-time "
                                                f"(e.g. 2010-04-20T03:15:02.5Z)")]
                lo, hi = ISO_TIME_RANGE_S
                pending.append((c, "outside the plausible range", iso_ok & ((iso < lo) | (iso >= hi)),
                                lambda r, txt, iso=iso: f"time {quoted(txt) if txt is not None else num(iso[r])} is "
                                                        f"outside the plausible years 1980 to 2099"))
                values[c], utc[c] = iso, True
        else:
            s = out.get_column(f"v:{c}")
            long_ = (s.cast(pl.String).str.len_chars() > MAX_LABEL_CHARS).fill_null(False).to_numpy()
            pending += [(c, f"empty {spec.what}", nm, lambda r, txt, sp=spec: f"empty {sp.what}"),
                        (c, f"{spec.what} too long", long_,
                         lambda r, txt, sp=spec: f"{sp.what} {quoted(txt, 40)} is {len(txt)} characters long; at "
                                                 f"most {MAX_LABEL_CHARS} are accepted")]
            values[c] = s
    found = [(c, reason, mask, fn) for c, reason, mask, fn in pending if mask.any()]
    if found:
        text_cols = [c for c, *_ in found if schema[c] == pl.String or isinstance(specs[c], Label)]
        rows = [int(r) for _, _, m, _ in found for r in np.flatnonzero(m)[:MAX_EXAMPLES]]
        cells = _raw_text(t, rows, text_cols) if text_cols else {}
        for c, reason, mask, fn in found:
            problems.append(row_problem(mask, reason, c, lambda r, c=c, fn=fn: fn(r, _strip(cells.get((r, c))))))
        raise t.problems_error(problems)
    for c in present:
        if isinstance(specs[c], Label):
            values[c] = labels_array(values[c])
    return Columns(values=values, utc=utc, height=n)


def _strip(v):
    return v.strip() if isinstance(v, str) else v


def _not_a_number(txt) -> str:
    if txt is None:
        return "empty value"
    msg = f"{quoted(txt)} is not a number"
    if isinstance(txt, str) and txt.count(",") == 1 and _is_number(txt.replace(",", ".")):
        msg += " (a decimal comma? usblcal reads '.' as the decimal point)"
    return msg


def labels_array(s: pl.Series) -> np.ndarray:
    """A text Series as a numpy str array, built from its distinct values (no Python
    object per row)."""
    if s.len() == 0:
        return np.array([], dtype=str)
    s = s.cast(pl.String)
    uniq = s.unique(maintain_order=True)
    codes = s.cast(pl.Enum(uniq)).to_physical().to_numpy()
    return np.array(uniq.to_list(), dtype=str)[codes]
