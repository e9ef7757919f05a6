"""The columns of a table with polars: found by name (or through the column mapping),
converted into polars expressions (units, decimal commas, times as seconds, ISO-8601
date-times or a given format, angles in radians), collected by polars' streaming engine,
and checked column by column, every problem counted by column and reason; only the rows
that are reported are looked at again.

A small plain CSV table is read without polars (:mod:`._tableplain`); :mod:`._table` is
the interface (:func:`._table.read_columns` chooses the path).
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .._lazy import lazy_module
from .._text import BLANKS, printable, quoted, shown_list, stripped
from ._tableopen import Table, scan_csv_structure
from ._tablespec import (
    DEFAULT_DATE_TIME_FORMAT,
    DELIMITERS,
    ISO_TIME_RANGE_S,
    MAX_EXAMPLES,
    MAX_LABEL_CHARS,
    SECONDS_RANGE_S,
    Date,
    Label,
    Number,
    Problem,
    TableError,
    TableFormat,
    Time,
    _polars_errors,
    num,
)

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = ["Columns", "ColumnWarning", "near_misses", "resolve_columns", "polars_columns", "reading_info",
           "row_problem", "check_rows", "labels_array"]

_TIME_OF_DAY = re.compile(r"^\d{1,2}:\d{2}(:\d{2}([.,]\d*)?)?$")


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
    """Raise one error of the table (its ``error_type``) for all the problems that are not None."""
    found = [p for p in problems if p is not None]
    if found:
        raise t.problems_error(found)


def _norm(name) -> str:
    return stripped(str(name)).casefold()


def resolve_columns(t: Table, specs: dict, required, *, what: str, note: str) -> tuple[dict[str, str], tuple[str, ...]]:
    """Which column of ``t`` is each canonical column of ``specs``, and the table's other columns.

    A name of ``t.format.columns`` (the mapping) is looked up first, exactly, else without
    regard to case and surrounding spaces; every other canonical name by itself, the same
    way. A table column serves one canonical name at most. Returns (canonical -> table
    column, the columns not used, in the table's order); raises the table's error (its
    ``error_type``) for a mapping that names no column or is ambiguous, and for a missing
    required column."""
    cols = t.column_names()
    if t.kind == "csv" and len(set(t.header)) != len(t.header):
        dup = next(c for c in t.header if t.header.count(c) > 1)
        raise t.error_type(f"column {quoted(dup)} appears {t.header.count(dup)} times in the header",
                           path=t.source, column=dup)
    bare = [stripped(str(c)) for c in cols]     # names that differ only by blanks or zero-width characters
    if len(set(bare)) != len(bare):
        dup = next(c for c in bare if bare.count(c) > 1)
        same = [c for c, b in zip(cols, bare) if b == dup]
        raise t.error_type(f"columns {shown_list(same)} are one name, {quoted(dup)}, once white space and zero-width "
                           f"characters are stripped: rename or drop all but one", path=t.source, column=same[0])
    known = list(specs)
    mapping = t.format.columns
    bad = [k for k in mapping if k not in specs]
    if bad:
        near = difflib.get_close_matches(bad[0], known, n=1)
        raise t.error_type(f"the column mapping names {shown_list(bad)}, which {'is' if len(bad) == 1 else 'are'} not "
                           f"a column of {what} (its columns: {', '.join(known)})"
                           + (f"; {quoted(bad[0])} may be {quoted(near[0])}" if near else ""), path=t.source)
    sel: dict[str, str] = {}
    owner: dict[str, str] = {}          # table column -> canonical name

    def matches(name: str) -> list[str]:
        free = [c for c in cols if c not in owner]
        if name in free:
            return [name]
        return [c for c in free if _norm(c) == _norm(name)]

    def take(k: str, hits: list[str], given: str) -> None:
        if len(hits) > 1:
            raise t.error_type(f"columns {shown_list(hits)} all match {quoted(given)} (names are matched whatever "
                               f"their case): name the one that is {k} exactly in the column mapping", path=t.source,
                               column=hits[0])
        if hits:
            sel[k] = hits[0]
            owner[hits[0]] = k

    for k, v in mapping.items():
        if not stripped(v):
            continue                    # the table has no such column
        hits = matches(v)
        if not hits:
            other = [c for c in cols if _norm(c) == _norm(v)]
            why = (f"column {quoted(other[0])} is mapped to {owner[other[0]]} already" if other else
                   f"the table has no such column (its columns: {shown_list(cols)})")
            raise t.error_type(f"the column mapping {k}={quoted(v)}: {why}", path=t.source, column=v)
        take(k, hits, v)
    for k in known:
        if k not in mapping:
            take(k, matches(k), k)
    missing = [k for k in required if k not in sel]
    if missing:
        _missing_error(t, cols, owner, missing, required, what, note)
    return sel, tuple(c for c in cols if c not in owner)


class ColumnWarning(UserWarning):
    """A column of the table that is not used but looks like a misspelt optional column."""


def near_misses(extra, absent) -> dict[str, str]:
    """{table column: canonical name} of the unused columns ``extra`` that look like a
    misspelling of one of the canonical names ``absent`` (not found in the table)."""
    out = {}
    for c in extra:
        got = difflib.get_close_matches(_norm(c), list(absent), n=1, cutoff=0.75)
        if got:
            out[c] = got[0]
    return out


def _missing_error(t: Table, cols, owner, missing, required, what: str, note: str) -> None:
    numeric = sum(_is_number(c) for c in cols)
    if t.kind == "csv" and numeric >= max(1, len(cols) // 2):
        raise t.error_type(f"the first line {quoted(t.delimiter.join(cols), 60)} looks like data, not a header: a CSV "
                           f"table starts with a line of column names ({', '.join(required)})", path=t.source)
    hints = []
    if t.kind == "csv" and t.comment_prefix is None and cols and cols[0].lstrip().startswith("#"):
        hints.append("the first line starts with '#': if it is a comment, read the table with "
                     "comment_prefix='#' (usblcal keeps every line unless told)")
    if any(not stripped(c) for c in cols):
        hints.append("the header has an empty column name (a delimiter at the end of the header line?)")
    if t.kind == "csv" and len(cols) == 1 and t.format.delimiter is None:
        hints.append(f"the header did not split at any of {', '.join(repr(d) for d in DELIMITERS)}: give the "
                     f"delimiter")
    free = [c for c in cols if c not in owner]
    by_norm: dict[str, str] = {}
    for c in free:
        by_norm.setdefault(_norm(c), c)
    near: dict[str, str] = {}
    for m in missing:
        got = difflib.get_close_matches(m, list(by_norm), n=1, cutoff=0.6)
        if got and by_norm[got[0]] not in near.values():
            near[m] = by_norm[got[0]]
    if near:
        pairs = list(near.items())[:5]
        hints.append("perhaps " + ", ".join(f"{quoted(c)} is {m}" for m, c in pairs) + ": map "
                     + ("it" if len(pairs) == 1 else "them") + " (--columns "
                     + ",".join(f"{m}={printable(c)}" for m, c in pairs) + ")")
    if free:
        hints.append(f"the table's other columns: {shown_list(free)}")
    hint = f"; {'; '.join(hints)}" if hints else ""
    raise t.error_type(f"missing column(s) {missing}; {what} needs {', '.join(required)} ({note}; names are matched "
                       f"whatever their case, other names are mapped with the column mapping){hint}",
                       path=t.source, column=missing[0])


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _is_int(dtype) -> bool:
    return dtype in (pl.Int8, pl.Int16, pl.Int32, pl.Int64, pl.UInt8, pl.UInt16, pl.UInt32, pl.UInt64)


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
    if dtype == pl.Time:
        return "time"
    if dtype in (pl.Categorical,) or isinstance(dtype, (pl.Categorical, pl.Enum)):
        return "category"
    return "other"


def _type_error(t: Table, c: str, dtype, need: str) -> TableError:
    what = " (every value is empty)" if dtype == pl.Null else ""
    return t.error_type(f"has type {printable(dtype, 60)}{what}; this column must hold {need}", path=t.source,
                        column=c)


def _text(src: str, fmt: TableFormat, *, numbers: bool) -> pl.Expr:
    """A text column's cells, stripped; with decimal commas, ',' read as the decimal point."""
    raw = pl.col(src).cast(pl.String).str.strip_chars(BLANKS)
    return raw.str.replace(",", ".", literal=True) if numbers and fmt.decimal_comma else raw


def _empty(src: str) -> pl.Expr:
    raw = pl.col(src).cast(pl.String).str.strip_chars(BLANKS)
    return raw.is_null() | (raw.str.len_bytes() == 0)


def _time_mode(t: Table, c: str, src: str, dtype, date_src: str | None) -> str:
    """How the time column ``c`` is read: 'date' (with the date column), 'format', or 'auto'
    (seconds or ISO-8601 date-times)."""
    kind = _kind_of(dtype)
    if date_src is not None:
        dkind = _kind_of(t.schema[date_src])
        if kind == "time" and dkind in ("date", "datetime"):
            return "date"
        if kind in ("text", "category") and dkind in ("text", "category", "date"):
            return "date"
        raise t.error_type(f"with the date column {quoted(date_src)} ({printable(t.schema[date_src], 40)}), this "
                           f"column must hold times of day (text, or a Parquet time with a Parquet date), not "
                           f"{printable(dtype, 40)}", path=t.source, column=src)
    if t.format.time_format is not None and kind in ("text", "category"):
        return "format"
    if t.format.time_format is not None and kind == "number":
        raise t.error_type(f"holds numbers, but a time format ({t.format.time_format!r}) was given: a time format is "
                           f"for times written as text; numbers are read as seconds without it", path=t.source,
                           column=src)
    return "auto"


def _parse_datetime(text: pl.Expr, fmt: str) -> pl.Expr:
    """Epoch seconds of ``text`` in the chrono format ``fmt`` (UTC unless it holds %z); null
    where a row does not match."""
    if "%z" in fmt or "%:z" in fmt or "%#z" in fmt:
        dt = text.str.to_datetime(fmt, strict=False, time_unit="us", time_zone="UTC").dt.replace_time_zone(None)
    else:
        dt = text.str.to_datetime(fmt, strict=False, time_unit="us")
    return dt.dt.epoch("us").cast(pl.Float64) / 1e6


def _exprs(t: Table, c: str, src: str, spec, dtype, date_src: str | None) -> list[pl.Expr]:
    """Pass-1 expressions of canonical column ``c`` read from the table's column ``src``:
    values (converted to the canonical unit) and the flags the checks need."""
    col = pl.col(src)
    kind = _kind_of(dtype)
    fmt = t.format
    if isinstance(spec, Number):
        factor = fmt.angle_factor if spec.unit == "degrees" else 1.0
        if kind == "text":
            return [(_text(src, fmt, numbers=True).cast(pl.Float64, strict=False) * factor).alias(f"v:{c}"),
                    _empty(src).alias(f"n:{c}")]
        if kind == "number":
            return [(col.cast(pl.Float64) * factor).alias(f"v:{c}")]
        raise _type_error(t, src, dtype, f"numbers ({'rad' if factor != 1.0 else spec.unit})")
    if isinstance(spec, Date):
        if kind in ("text", "category", "date", "datetime"):
            return [_empty(src).alias(f"n:{c}")]
        raise _type_error(t, src, dtype, "dates (text, or a Parquet date)")
    if isinstance(spec, Time):
        mode = _time_mode(t, c, src, dtype, date_src)
        if mode == "date" and kind == "time":
            assert date_src is not None  # _time_mode gives "date" only with a date column
            day = pl.col(date_src).cast(pl.Datetime("us")).dt.epoch("us").cast(pl.Float64) / 1e6
            return [(day + col.to_physical().cast(pl.Float64) / 1e9).alias(f"i:{c}"), col.is_null().alias(f"n:{c}")]
        if mode in ("date", "format"):
            text = _text(src, fmt, numbers=fmt.decimal_comma and "," not in (fmt.time_format or ""))
            if mode == "date":
                assert date_src is not None  # _time_mode gives "date" only with a date column
                text = pl.col(date_src).cast(pl.String).str.strip_chars(BLANKS) + pl.lit(" ") + text
            return [_parse_datetime(text, fmt.time_format or DEFAULT_DATE_TIME_FORMAT).alias(f"i:{c}"),
                    _empty(src).alias(f"n:{c}")]
        if kind in ("text", "category"):   # seconds; ISO-8601 date-times are parsed in a second pass if need be
            return [_text(src, fmt, numbers=True).cast(pl.Float64, strict=False).alias(f"v:{c}"),
                    _empty(src).alias(f"n:{c}")]
        if kind == "number":
            return [col.cast(pl.Float64).alias(f"v:{c}")]
        if kind in ("datetime", "date"):
            dt = col.cast(pl.Datetime("us")) if kind == "date" else col
            if kind == "datetime" and getattr(dtype, "time_zone", None):
                dt = dt.dt.convert_time_zone("UTC").dt.replace_time_zone(None)
            return [(dt.cast(pl.Datetime("us")).dt.epoch("us").cast(pl.Float64) / 1e6).alias(f"i:{c}")]
        if kind == "time":
            raise t.error_type("holds times of day without a date: give the date column as well (named 'date', or "
                               "mapped to it); a time of day alone is ambiguous at midnight", path=t.source, column=src)
        raise _type_error(t, src, dtype, "times: seconds (a number) or ISO-8601 date-times (text or a datetime)")
    if isinstance(spec, Label):
        if kind in ("text", "category") or _is_int(dtype):
            return [col.cast(pl.String).str.strip_chars(BLANKS).cast(pl.Categorical).alias(f"v:{c}")]
        raise _type_error(t, src, dtype, f"text ({spec.what}s) or whole numbers")
    raise TypeError(f"unknown column spec {spec!r}")


def _iso_exprs(src: str, c: str, fmt: TableFormat) -> list[pl.Expr]:
    """Epoch seconds of ISO-8601 date-times with a date (Z or an offset: converted to UTC;
    none: UTC), null where a row is not one; and whether a row starts with a date."""
    raw = _text(src, fmt, numbers=fmt.decimal_comma)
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
    except _polars_errors() as exc:
        raise t._unreadable(exc) from None


def _raw_text(t: Table, rows, cols) -> dict:
    """{(row, column): cell text} of a few rows of the table's columns (read again, streaming)."""
    rows, cols = sorted(set(rows)), sorted(set(cols))
    if not rows or not cols:
        return {}
    try:
        df = (t.lf.with_row_index("_r").filter(pl.col("_r").is_in(rows))
              .select("_r", *[pl.col(c).cast(pl.String) for c in cols]).collect(engine="streaming"))
    except _polars_errors() as exc:
        raise t._unreadable(exc) from None
    out = {}
    for rec in df.iter_rows(named=True):
        for c in cols:
            out[(rec["_r"], c)] = rec[c]
    return out


@dataclass
class Columns:
    """Validated columns: ``values`` canonical name -> array (floats in the canonical units,
    or str for labels); ``utc`` name -> True where a time column held date-times (converted
    to UTC epoch seconds); ``height`` rows; ``sources`` canonical name -> the table's column
    it was read from; ``extra`` the table's columns not used (in its order); ``extra_frame``
    their values, as read, when ``TableFormat.keep_columns`` (else None); ``time_kinds`` how
    each time column was written ('seconds', 'ISO-8601', 'datetime', 'date and time of day',
    'format'); ``near_misses`` unused columns that look like a missing optional one
    (:func:`near_misses`; each also warned as a :class:`ColumnWarning`)."""

    values: dict
    utc: dict
    height: int
    sources: dict = field(default_factory=dict)
    extra: tuple[str, ...] = ()
    extra_frame: pl.DataFrame | None = None
    time_kinds: dict = field(default_factory=dict)
    near_misses: dict = field(default_factory=dict)


def polars_columns(t: Table, specs: dict, sel: dict[str, str], extra: tuple[str, ...], present: list[str],
                   near: dict[str, str]) -> Columns:
    """The columns ``present`` of ``t`` (``sel``: canonical name -> table column, from
    :func:`resolve_columns`) read and checked by polars, as :func:`._table.read_columns`
    returns them; raises one error counting every problem."""
    fmt = t.format
    schema = t.schema
    date_src = next((sel[c] for c in present if isinstance(specs[c], Date)), None)
    exprs = [e for c in present for e in _exprs(t, c, sel[c], specs[c], schema[sel[c]], date_src)]
    if fmt.keep_columns:
        exprs += [pl.col(c).alias(f"x:{c}") for c in extra]
    out = _collect(t, exprs) if exprs else t.lf.select(pl.len()).collect()
    n = out.height if exprs else int(out.item())
    if n == 0:
        raise t.error_type("the table has no rows", path=t.source)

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

    # (table column, reason, mask, detail(row, cell), table columns the detail shows)
    pending: list[tuple] = []
    values: dict = {}
    utc: dict = {}
    kinds: dict = {}
    for c in present:
        spec, src, nm = specs[c], sel[c], empty[c]
        if isinstance(spec, Number):
            s = out.get_column(f"v:{c}")
            v = s.to_numpy().astype(float, copy=False)
            cn = s.is_null().to_numpy()
            fin = np.isfinite(v)
            factor = fmt.angle_factor if spec.unit == "degrees" else 1.0

            def shown(r, cell, v=v, sp=spec, src=src, factor=factor):
                if factor == 1.0:
                    return f"{num(v[r])} {sp.unit}"
                given = cell(src)
                given = printable(given) if isinstance(given, str) else num(v[r] / factor)
                return f"{given} rad ({num(round(float(v[r]), 9))} {sp.unit})"
            pending += [(src, "empty value", nm, lambda r, cell: "empty value", ()),
                        (src, "not a number", cn & ~nm, lambda r, cell, src=src: _not_a_number(cell(src), fmt), (src,)),
                        (src, "NaN or infinite", ~cn & ~fin,
                         lambda r, cell, v=v, src=src: f"value "
                         f"{printable(cell(src)) if cell(src) is not None else num(v[r])} is NaN or infinite",
                         (src,))]
            if spec.lo_open:
                low = fin & (v <= spec.lo)
                pending.append((src, "not positive" if spec.lo == 0 else f"not above {num(spec.lo)}", low,
                                lambda r, cell, sp=spec, shown=shown: f"{sp.what} {shown(r, cell)} is not "
                                + ("positive" if sp.lo == 0 else f"above {num(sp.lo)} {sp.unit}"), (src,)))
                out_r = fin & (v > spec.hi)
            else:
                out_r = fin & ((v < spec.lo) | (v > spec.hi))
            pending.append((src, "outside the plausible range", out_r,
                            lambda r, cell, sp=spec, shown=shown: f"{sp.what} {shown(r, cell)} is outside the "
                            f"plausible range [{num(sp.lo)}, {num(sp.hi)}] {sp.unit}"
                            + (f"; {sp.hint}" if sp.hint else ""),
                            (src,)))
            values[c] = v
        elif isinstance(spec, Date):
            pending.append((src, "empty date", nm, lambda r, cell: "empty date", ()))
        elif isinstance(spec, Time):
            pending.append((src, "empty value", nm, lambda r, cell: "empty value", ()))
            mode = _time_mode(t, c, src, schema[src], date_src)
            if mode in ("date", "format"):
                iso_col = out.get_column(f"i:{c}")
                ok = ~iso_col.is_null().to_numpy()
                iso_dt = iso_col.to_numpy().astype(float, copy=False)
                f = fmt.time_format or DEFAULT_DATE_TIME_FORMAT
                dn = empty.get(next((k for k in present if isinstance(specs[k], Date)), ""), np.zeros(n, bool))
                needs: tuple[str, ...]
                if mode == "date":
                    assert date_src is not None  # _time_mode gives "date" only with a date column
                    def detail(r, cell, src=src, f=f):
                        return (f"date and time {quoted(f'{cell(date_src)} {cell(src)}')} do not match the format "
                                f"{f!r} (the date column {quoted(date_src)}, then the time of day)"
                                + ("" if fmt.time_format else "; give the time format of other dates"))
                    needs = (date_src, src)
                else:
                    def detail(r, cell, src=src, f=f):
                        return f"time {quoted(cell(src))} does not match the time format {f!r}"
                    needs = (src,)
                pending.append((src, "does not match the time format", ~ok & ~nm & ~dn, detail, needs))
                lo, hi = ISO_TIME_RANGE_S
                pending.append((src, "outside the plausible range", ok & ((iso_dt < lo) | (iso_dt >= hi)),
                                lambda r, cell, src=src: f"time {quoted(cell(src))} is outside the plausible years "
                                                         f"1980 to 2099", needs))
                values[c], utc[c] = iso_dt, True
                kinds[c] = "date and time of day" if mode == "date" else "format"
                continue
            v = flag(f"v:{c}")
            got = out
            if v is not None:
                v = v.astype(float, copy=False)
                cn = out.get_column(f"v:{c}").is_null().to_numpy()
                if _kind_of(schema[src]) in ("text", "category") and (cn & ~nm).any():
                    got = _collect(t, _iso_exprs(src, c, fmt))
            iso = got.get_column(f"i:{c}").to_numpy().astype(float, copy=False) if f"i:{c}" in got.columns else None
            if iso is not None:
                iso_ok = ~got.get_column(f"i:{c}").is_null().to_numpy()
            date_like = got.get_column(f"d:{c}").to_numpy() if f"d:{c}" in got.columns else None
            use_iso = v is None or (date_like is not None and bool(date_like.any()))
            if not use_iso:
                fin = np.isfinite(v)
                pending += [(src, "neither seconds nor an ISO-8601 date-time", cn & ~nm,
                             lambda r, cell, src=src: _not_a_time(cell(src), "(the other rows are seconds)"), (src,)),
                            (src, "NaN or infinite", ~cn & ~fin,
                             lambda r, cell, v=v, src=src: f"time "
                             f"{printable(cell(src)) if cell(src) is not None else num(v[r])} is NaN or infinite",
                             (src,))]
                lo, hi = SECONDS_RANGE_S
                pending.append((src, "outside the plausible range", fin & ((v < lo) | (v > hi)),
                                lambda r, cell, v=v: f"time {num(v[r])} s is outside the plausible range [-1e10, 1e10] "
                                                     f"s of seconds since an epoch (milliseconds or microseconds? give "
                                                     f"seconds)", ()))
                values[c], utc[c], kinds[c] = v, False, "seconds"
            else:
                assert iso is not None  # an ISO column is collected whenever it is used
                bad = ~iso_ok & ~nm
                if v is not None:
                    pending += [(src, "seconds among ISO-8601 date-times", bad & ~cn,
                                 lambda r, cell, src=src: f"time {quoted(cell(src))} is seconds, but other rows are "
                                                          f"ISO-8601 date-times: use one kind of time in a table",
                                 (src,)),
                                (src, "neither seconds nor an ISO-8601 date-time", bad & cn,
                                 lambda r, cell, src=src: _not_a_time(cell(src), "(e.g. 2010-04-20T03:15:02.5Z)"),
                                 (src,))]
                lo, hi = ISO_TIME_RANGE_S
                pending.append((src, "outside the plausible range", iso_ok & ((iso < lo) | (iso >= hi)),
                                lambda r, cell, iso=iso, src=src: f"time "
                                f"{quoted(cell(src)) if cell(src) is not None else num(iso[r])} is outside the "
                                f"plausible years 1980 to 2099", (src,)))
                values[c], utc[c] = iso, True
                kinds[c] = "ISO-8601" if v is not None else "datetime"
        else:
            s = out.get_column(f"v:{c}")
            long_ = (s.cast(pl.String).str.len_chars() > MAX_LABEL_CHARS).fill_null(False).to_numpy()
            pending += [(src, f"empty {spec.what}", nm, lambda r, cell, sp=spec: f"empty {sp.what}", ()),
                        (src, f"{spec.what} too long", long_,
                         lambda r, cell, sp=spec, src=src: f"{sp.what} {quoted(cell(src), 40)} is {len(cell(src))} "
                                                           f"characters long; at most {MAX_LABEL_CHARS} are accepted",
                         (src,))]
            values[c] = s
    found = [p for p in pending if p[2].any()]
    if found:
        rows = [int(r) for _, _, m, _, _ in found for r in np.flatnonzero(m)[:MAX_EXAMPLES]]
        texts = {sel[c] for c in present if isinstance(specs[c], (Label, Date))
                 or _kind_of(schema[sel[c]]) in ("text", "category")}
        cells = _raw_text(t, rows, {c for *_, needs in found for c in needs if c in texts})
        problems = [p for p in (row_problem(mask, reason, src,
                                            lambda r, fn=fn: fn(r, lambda col, r=r: _strip(cells.get((r, col)))))
                                for src, reason, mask, fn, _ in found) if p is not None]    # each mask has a row
        raise t.problems_error(problems)
    for c in present:
        if isinstance(specs[c], Label):
            values[c] = labels_array(values[c])
    extra_frame = None
    if fmt.keep_columns:
        extra_frame = out.select([pl.col(f"x:{c}").alias(c) for c in extra]) if extra else pl.DataFrame()
    return Columns(values=values, utc=utc, height=n, sources=sel, extra=extra, extra_frame=extra_frame,
                   time_kinds=kinds, near_misses=near)


def reading_info(t: Table, cols: Columns) -> dict:
    """How a table was read, as plain JSON-able values: its kind, the delimiter (CSV), the
    column each canonical name came from, the columns not used, how times were written
    and the settings of ``t.format`` that converted it."""
    fmt = t.format
    info: dict[str, object] = {"kind": t.kind}
    if t.kind == "csv":
        info["delimiter"] = t.delimiter
        info["decimal_comma"] = fmt.decimal_comma
    info["columns"] = dict(cols.sources)
    info["ignored_columns"] = list(cols.extra)
    if cols.near_misses:
        info["near_misses"] = dict(cols.near_misses)
    if cols.time_kinds:
        info["time"] = dict(cols.time_kinds)
    if fmt.time_format is not None:
        info["time_format"] = fmt.time_format
    info["angle_units"] = fmt.angle_units
    return info


def _strip(v):
    return stripped(v) if isinstance(v, str) else v


def _not_a_time(txt, note: str) -> str:
    if isinstance(txt, str) and _TIME_OF_DAY.match(txt):
        return (f"time {quoted(txt)} is a time of day without a date: give the date column as well (named 'date', or "
                f"mapped to it), or a time format holding the date; a time of day alone is ambiguous at midnight")
    if isinstance(txt, str) and txt.count(",") == 1 and _is_number(txt.replace(",", ".")):
        note += "; a decimal comma? the table is read with '.' as the decimal point unless decimal commas are asked for"
    return f"time {quoted(txt)} is neither seconds nor an ISO-8601 date-time {note}"


def _not_a_number(txt, fmt: TableFormat | None = None) -> str:
    if txt is None:
        return "empty value"
    msg = f"{quoted(txt)} is not a number"
    if isinstance(txt, str) and txt.count(",") == 1 and _is_number(txt.replace(",", ".")) \
            and not (fmt and fmt.decimal_comma):
        msg += " (a decimal comma? the table is read with '.' as the decimal point unless decimal commas are asked for)"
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
