"""The survey table: one row per USBL fix, read from CSV or Parquet and validated.

Columns (names and units are part of the public contract, see docs/survey-table.md):

=========  ==============================  =============================================
column     unit                            meaning
=========  ==============================  =============================================
time       s (float) or ISO-8601 UTC       epoch of the fix
line       text, optional                  line label; without it the file is one line
easting    m                               GNSS antenna easting (grid, frame n)
northing   m                               GNSS antenna northing (grid, frame n)
height     m, optional (default 0)         antenna height, up positive (frame n)
heading    degrees                         clockwise from grid north
pitch      degrees                         bow up positive
roll       degrees                         starboard down positive
x, y, z    m                               raw fix in the transceiver frame t
                                           (x starboard, y forward, z up)
=========  ==============================  =============================================

``levelled=True`` says x, y, z are motion-compensated (levelled, head-up) fixes; they are
turned back into raw transceiver-frame fixes with the row's pitch and roll
(:func:`usblcal.frames.levelled2raw`), so estimators always see raw fixes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from .._io import atomic_path
from ..frames import attitude2C_nb, levelled2raw

__all__ = [
    "SURVEY_COLUMNS",
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "SurveyError",
    "Survey",
    "read_survey",
    "survey_from_frame",
    "write_survey",
]

REQUIRED_COLUMNS = ("time", "easting", "northing", "heading", "pitch", "roll", "x", "y", "z")
OPTIONAL_COLUMNS = ("line", "height")
SURVEY_COLUMNS = ("time", "line", "easting", "northing", "height", "heading", "pitch", "roll", "x", "y", "z")
_NUMERIC = ("easting", "northing", "height", "heading", "pitch", "roll", "x", "y", "z")
_LIMITS = {"heading": (-360.0, 720.0), "pitch": (-90.0, 90.0), "roll": (-180.0, 180.0)}


class SurveyError(ValueError):
    """A survey table that cannot be used, with where: file, row, column, line label.

    ``row`` is the 0-based data row (the file line is ``row + 2`` for a CSV with header).
    """

    def __init__(self, message: str, *, path: str | None = None, row: int | None = None,
                 column: str | None = None, line: str | None = None):
        self.path, self.row, self.column, self.line = path, row, column, line
        where = []
        if path is not None:
            where.append(str(path))
        if row is not None:
            where.append(f"row {row + 1} (file line {row + 2})" if _is_csv(path) else f"row {row + 1}")
        if column is not None:
            where.append(f"column '{column}'")
        if line is not None:
            where.append(f"line '{line}'")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


def _is_csv(path: str | None) -> bool:
    return path is not None and not str(path).lower().endswith((".parquet", ".pq"))


@dataclass
class Survey:
    """A validated survey: arrays of one row per fix, grouped by line label.

    time: seconds (UTC epoch seconds when the file gave ISO-8601 times); p_n: antenna
    position in n (N, 3); heading/pitch/roll: degrees (conventions.md signs); r_t: raw
    fix in the transceiver frame t (N, 3); line: label per fix (N,).
    """

    time: np.ndarray
    line: np.ndarray
    p_n: np.ndarray
    heading: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    r_t: np.ndarray
    source: str = "<memory>"
    time_is_utc: bool = False
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.time)

    @property
    def C_nb(self) -> np.ndarray:
        """Body -> navigation rotation of every fix, (N, 3, 3)."""
        return attitude2C_nb(self.heading, self.pitch, self.roll)

    @property
    def line_labels(self) -> list[str]:
        """Line labels in order of first appearance."""
        return list(self.line_indices())

    def line_indices(self) -> dict[str, np.ndarray]:
        """Row indices of each line, in order of first appearance."""
        return {k: (np.arange(v.start, v.stop) if isinstance(v, slice) else v) for k, v in self.line_selectors().items()}

    def line_selectors(self) -> dict[str, slice | np.ndarray]:
        """Rows of each line as a slice where they are contiguous (the usual case, no
        copy when indexing), else an index array; in order of first appearance. Computed once."""
        cached = self.meta.get("_line_groups")
        if cached is not None and cached[0] == len(self.line):
            return cached[1]
        lab = self.line
        if len(lab) == 0:
            return {}
        starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
        ends = np.r_[starts[1:], len(lab)]
        runs: dict[str, list[tuple[int, int]]] = {}
        for a, b in zip(starts.tolist(), ends.tolist()):
            runs.setdefault(str(lab[a]), []).append((a, b))
        groups = {k: (slice(*v[0]) if len(v) == 1 else np.concatenate([np.arange(a, b) for a, b in v]))
                  for k, v in runs.items()}
        self.meta["_line_groups"] = (len(self.line), groups)
        return groups

    def subset(self, idx: np.ndarray) -> "Survey":
        """The rows ``idx`` as a new Survey (same source and metadata)."""
        meta = {k: v for k, v in self.meta.items() if not k.startswith("_")}
        return Survey(self.time[idx], self.line[idx], self.p_n[idx], self.heading[idx], self.pitch[idx],
                      self.roll[idx], self.r_t[idx], self.source, self.time_is_utc, meta)

    def to_frame(self) -> pl.DataFrame:
        """The survey as a polars DataFrame with the documented columns (raw fixes)."""
        return pl.DataFrame({
            "time": self.time, "line": self.line.astype(str),
            "easting": self.p_n[:, 0], "northing": self.p_n[:, 1], "height": self.p_n[:, 2],
            "heading": self.heading, "pitch": self.pitch, "roll": self.roll,
            "x": self.r_t[:, 0], "y": self.r_t[:, 1], "z": self.r_t[:, 2],
        })


def _read_frame(path: Path) -> pl.DataFrame:
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            return pl.read_parquet(path)
        # Read everything as text first: number parsing errors are then ours to report by row.
        return pl.read_csv(path, infer_schema=False, comment_prefix="#")
    except FileNotFoundError:
        raise SurveyError("file not found", path=str(path)) from None
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise SurveyError(f"cannot be read as {'Parquet' if suffix in ('.parquet', '.pq') else 'CSV'}: {exc}",
                          path=str(path)) from None


def _parse_time(col: pl.Series, path: str) -> tuple[np.ndarray, bool]:
    if col.dtype.is_numeric():
        return col.cast(pl.Float64).to_numpy(), False
    if col.dtype == pl.Datetime or col.dtype == pl.Date:
        dt = col.cast(pl.Datetime("us"))
        if getattr(col.dtype, "time_zone", None):
            dt = col.dt.convert_time_zone("UTC").dt.replace_time_zone(None).cast(pl.Datetime("us"))
        return dt.dt.epoch("us").cast(pl.Float64).to_numpy() / 1e6, True
    s = col.cast(pl.String).str.strip_chars()
    as_float = s.cast(pl.Float64, strict=False)
    if as_float.null_count() == 0:
        return as_float.to_numpy(), False
    if as_float.null_count() < len(s) and not s.str.contains(r"^\d{4}-\d\d-\d\d").any():
        r = int(np.flatnonzero(as_float.is_null().to_numpy())[0])
        raise SurveyError(f"time {s[r]!r} is neither seconds nor an ISO-8601 date-time "
                          f"(the other rows are seconds); {as_float.null_count()} such rows",
                          path=path, row=r, column="time")
    # ISO-8601 with date; a trailing Z or an offset is converted to UTC; naive means UTC.
    iso = s.str.replace(r"Z$", "+00:00")
    has_tz = iso.str.contains(r"[+-]\d\d:?\d\d$")
    parsed_tz = iso.str.to_datetime("%Y-%m-%dT%H:%M:%S%.f%z", strict=False, time_unit="us")
    naive = iso.str.replace(" ", "T").str.to_datetime("%Y-%m-%dT%H:%M:%S%.f", strict=False, time_unit="us")
    if parsed_tz.dtype != pl.Datetime("us"):
        parsed_tz = parsed_tz.dt.convert_time_zone("UTC").dt.replace_time_zone(None)
    dt = pl.select(pl.when(has_tz).then(parsed_tz).otherwise(naive)).to_series()
    bad = dt.is_null().to_numpy()
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise SurveyError(f"time {s[r]!r} is neither seconds nor an ISO-8601 date-time "
                          f"(e.g. 2010-04-20T03:15:02.5Z); {int(bad.sum())} such rows",
                          path=path, row=r, column="time")
    return dt.dt.epoch("us").cast(pl.Float64).to_numpy() / 1e6, True


def _numeric(df: pl.DataFrame, name: str, path: str, limits: str | None = None) -> np.ndarray:
    """Column ``name`` as finite floats; angle limits of ``_LIMITS[limits or name]`` when there are any."""
    col = df.get_column(name)
    if col.dtype.is_numeric():
        vals = col.cast(pl.Float64)
        null = vals.is_null().to_numpy()
        if null.any():
            r = int(np.flatnonzero(null)[0])
            raise SurveyError(f"empty value ({int(null.sum())} empty in this column)", path=path, row=r, column=name)
    else:
        txt = col.cast(pl.String).str.strip_chars()
        vals = txt.cast(pl.Float64, strict=False)
        bad = vals.is_null().to_numpy()
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise SurveyError(f"{txt[r]!r} is not a number ({int(bad.sum())} non-numeric in this column)",
                              path=path, row=r, column=name)
    arr = vals.to_numpy().astype(float, copy=False)
    nonfinite = ~np.isfinite(arr)
    if nonfinite.any():
        r = int(np.flatnonzero(nonfinite)[0])
        raise SurveyError(f"value {arr[r]} is NaN or infinite ({int(nonfinite.sum())} in this column)",
                          path=path, row=r, column=name)
    if (limits or name) in _LIMITS:
        lo, hi = _LIMITS[limits or name]
        out = (arr < lo) | (arr > hi)
        if out.any():
            r = int(np.flatnonzero(out)[0])
            raise SurveyError(f"{arr[r]} degrees is outside [{lo}, {hi}]", path=path, row=r, column=name)
    return arr


def _check_columns(df: pl.DataFrame, known, required, source: str, what: str, note: str) -> None:
    """Refuse unknown and missing columns, and an empty table (errors name the column)."""
    cols = list(df.columns)
    unknown = [c for c in cols if c not in known]
    if unknown:
        raise SurveyError(f"unknown column(s) {unknown}; {what} has exactly {list(known)} ({note})",
                          path=source, column=unknown[0])
    missing = [c for c in required if c not in cols]
    if missing:
        raise SurveyError(f"missing column(s) {missing}", path=source, column=missing[0])
    if df.height == 0:
        raise SurveyError("the table has no rows", path=source)


def survey_from_frame(df: pl.DataFrame, *, source: str = "<memory>", levelled: bool = False,
                      min_fixes: int = 10, min_aspect: float = 3.0) -> Survey:
    """Validate a DataFrame with the documented columns and build a :class:`Survey`.

    Raises :class:`SurveyError` naming the source, row and column for: missing or unknown
    columns, non-numeric, empty, NaN or out-of-range values, times not increasing within
    a line, a line with fewer than ``min_fixes`` fixes, and a line whose along-track
    extent is less than ``min_aspect`` times its cross-track spread (degenerate geometry).
    """
    cols = list(df.columns)
    _check_columns(df, SURVEY_COLUMNS, REQUIRED_COLUMNS, source, "the survey table", "line and height optional")
    time, is_utc = _parse_time(df.get_column("time"), source)
    if not np.all(np.isfinite(time)):
        r = int(np.flatnonzero(~np.isfinite(time))[0])
        raise SurveyError("time is NaN or infinite", path=source, row=r, column="time")
    vals = {c: _numeric(df, c, source) for c in _NUMERIC if c in cols}
    if "height" not in vals:
        vals["height"] = np.zeros(df.height)
    if "line" in cols:
        lab = df.get_column("line").cast(pl.String).str.strip_chars()
        null = (lab.is_null() | (lab == "")).to_numpy()
        if null.any():
            r = int(np.flatnonzero(null)[0])
            raise SurveyError("empty line label", path=source, row=r, column="line")
        line = lab.to_numpy().astype(str)
    else:
        line = np.full(df.height, "L1")
    r_t = np.column_stack([vals["x"], vals["y"], vals["z"]])
    if levelled:
        r_t = levelled2raw(r_t, vals["pitch"], vals["roll"])
    survey = Survey(time=time, line=line,
                    p_n=np.column_stack([vals["easting"], vals["northing"], vals["height"]]),
                    heading=vals["heading"], pitch=vals["pitch"], roll=vals["roll"], r_t=r_t,
                    source=source, time_is_utc=is_utc, meta={"levelled_input": levelled})
    _validate_lines(survey, min_fixes=min_fixes, min_aspect=min_aspect)
    return survey


def _validate_lines(s: Survey, *, min_fixes: int, min_aspect: float) -> None:
    for lab, idx in s.line_indices().items():
        rows = idx
        t = s.time[idx]
        dt = np.diff(t)
        if np.any(dt <= 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise SurveyError(f"time {t[k + 1]!r} does not increase (previous fix of this line at {t[k]!r})",
                              path=s.source, row=int(rows[k + 1]), column="time", line=lab)
        if len(t) < min_fixes:
            raise SurveyError(f"only {len(t)} fixes; a line needs at least {min_fixes} to fit",
                              path=s.source, line=lab)
        h = s.p_n[idx, :2] - s.p_n[idx, :2].mean(axis=0)
        w, v = np.linalg.eigh(h.T @ h)
        along = h @ v[:, 1]
        across = h @ v[:, 0]
        extent = float(np.ptp(along))
        spread = float(np.ptp(across))
        if extent < min_aspect * spread or extent == 0.0:
            raise SurveyError(
                f"degenerate geometry: along-track extent {extent:.2f} m is less than {min_aspect:g} times the "
                f"cross-track spread {spread:.2f} m; a line survey must run straight-ish over the transponder",
                path=s.source, line=lab)


def read_survey(path: str | os.PathLike, *, levelled: bool = False, min_fixes: int = 10,
                min_aspect: float = 3.0) -> Survey:
    """Read and validate a survey table from CSV or Parquet (see module docstring).

    The file is only read, never modified. ``levelled=True``: x, y, z are levelled
    head-up fixes and are turned back into raw transceiver-frame fixes.
    """
    p = Path(path)
    df = _read_frame(p)
    return survey_from_frame(df, source=str(p), levelled=levelled, min_fixes=min_fixes, min_aspect=min_aspect)


def write_survey(survey: Survey, path: str | os.PathLike) -> Path:
    """Write a survey table (raw fixes) to CSV or Parquet by suffix, whole or not at all."""
    p = Path(path)
    df = survey.to_frame()
    with atomic_path(p) as tmp:
        if p.suffix.lower() in (".parquet", ".pq"):
            df.write_parquet(tmp)
        else:
            df.write_csv(tmp)
    return p
