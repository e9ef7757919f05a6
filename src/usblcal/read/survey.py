"""The survey table: one row per USBL fix, read from CSV or Parquet and validated.

Columns (names and units are part of the public contract, see docs/survey-table.md):

=========  ==============================  =============================================
column     unit                            meaning
=========  ==============================  =============================================
time       s (float) or ISO-8601 UTC       epoch of the fix (with ``date``: time of day)
date       date, optional                  the fix's date, when ``time`` is a time of day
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

A table as a system exported it (other column names, extra columns, another delimiter,
decimal commas, a date and a time of day, angles in radians, fixes with z down or in
other axes) is read through the reader's settings (``columns``, ``delimiter``,
``decimal_comma``, ``time_format``, ``angle_units``, ``fix_axes``): each is converted here,
once, into the columns above (docs/survey-table.md, "Tables as systems export them").
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from .._io import atomic_path, csv_safe
from .._lazy import lazy_module
from .._text import comma_fields, printable, stripped
from ..frames import attitude2C_nb, levelled2raw
from ._table import (
    Date,
    Label,
    Number,
    SurveyError,
    Table,
    TableFormat,
    TableLimits,
    Time,
    check_rows,
    frame_table,
    num,
    opened_table,
    read_columns,
    reading_info,
    row_problem,
)

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = [
    "SURVEY_COLUMNS",
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "SURVEY_LIMITS",
    "SURVEY_SPECS",
    "SLANT_RANGE_LIMITS_M",
    "FIX_AXES",
    "FIX_AXIS_DIRECTIONS",
    "parse_fix_axes",
    "SurveyError",
    "Survey",
    "read_survey",
    "survey_from_frame",
    "write_survey",
]

REQUIRED_COLUMNS = ("time", "easting", "northing", "heading", "pitch", "roll", "x", "y", "z")
OPTIONAL_COLUMNS = ("line", "height", "date")
SURVEY_COLUMNS = ("time", "line", "easting", "northing", "height", "heading", "pitch", "roll", "x", "y", "z")

_GRID = "a grid coordinate this large is no position on Earth (a unit or column mix-up?)"
#: Plausible values of the survey's numeric columns: name -> (low, high, unit); docs/survey-table.md.
SURVEY_LIMITS = {
    "easting": (-1e8, 1e8, "m"), "northing": (-1e8, 1e8, "m"), "height": (-1e4, 1e4, "m"),
    "heading": (-360.0, 720.0, "degrees"), "pitch": (-90.0, 90.0, "degrees"), "roll": (-180.0, 180.0, "degrees"),
    "x": (-2e4, 2e4, "m"), "y": (-2e4, 2e4, "m"), "z": (-2e4, 2e4, "m"),
}
#: Plausible length of a raw fix (slant range from the transceiver to the transponder), m.
SLANT_RANGE_LIMITS_M = (0.01, 2e4)
_HINTS = {"easting": _GRID, "northing": _GRID, "height": "an antenna height this far from the sea surface",
          "x": "a USBL fix component beyond 20 km", "y": "a USBL fix component beyond 20 km",
          "z": "a USBL fix component beyond 20 km"}


def _spec(name: str, limits: dict = SURVEY_LIMITS, what: str | None = None) -> Number:
    lo, hi, unit = limits[name]
    return Number(lo, hi, unit, what=what or name, hint=_HINTS.get(name, ""))


SURVEY_SPECS = {"time": Time(), "date": Date(), "line": Label("line label"),
                **{c: _spec(c) for c in SURVEY_COLUMNS if c not in ("time", "line")}}

#: The canonical fix axes: the x, y, z columns measure along starboard, forward and up of
#: the transceiver frame t (docs/conventions.md).
FIX_AXES = ("starboard", "forward", "up")
#: The directions a fix column may measure along: name -> (axis of t, sign). ``depth`` is
#: ``down``: a fix whose z is the depth of the transponder below the transceiver.
FIX_AXIS_DIRECTIONS = {"starboard": (0, 1.0), "port": (0, -1.0), "forward": (1, 1.0), "aft": (1, -1.0),
                       "up": (2, 1.0), "down": (2, -1.0), "depth": (2, -1.0)}
_AXIS_LETTERS = {"S": "starboard", "P": "port", "F": "forward", "A": "aft", "U": "up", "D": "down"}


def parse_fix_axes(axes: str | Sequence[str] | None) -> tuple[str, str, str]:
    """The directions the x, y, z columns of a table measure along, in the transceiver
    frame t: three of FIX_AXIS_DIRECTIONS, one along each axis, given as a sequence of
    names, a comma-separated text (``"starboard,forward,down"``) or three letters S/P,
    F/A, U/D (``"SFD"``, ``"FSD"``). None: FIX_AXES (x starboard, y forward, z up).

    Returns the three names (``depth`` kept as given); ValueError for anything else."""
    if axes is None:
        return FIX_AXES
    if isinstance(axes, str):
        text = stripped(axes)
        if "," not in text and len(text) == 3 and all(ch.upper() in _AXIS_LETTERS for ch in text):
            names = [_AXIS_LETTERS[ch.upper()] for ch in text]
        else:
            names = [w.lower() for w in comma_fields(text)]
    else:
        try:
            names = [stripped(str(w)).lower() for w in axes]
        except TypeError:
            raise ValueError(f"fix_axes must be three directions, got {axes!r}") from None
    if len(names) != 3 or any(w not in FIX_AXIS_DIRECTIONS for w in names):
        raise ValueError(f"fix_axes must be three directions of {', '.join(FIX_AXIS_DIRECTIONS)} (the direction "
                         f"each of the x, y, z columns measures along, e.g. 'starboard,forward,down'), or three "
                         f"letters of S/P F/A U/D such as 'SFD'; got {axes!r}")
    idx = [FIX_AXIS_DIRECTIONS[w][0] for w in names]
    if sorted(idx) != [0, 1, 2]:
        raise ValueError(f"fix_axes {','.join(names)}: each of the x, y, z columns must measure along a different "
                         f"axis (one of starboard/port, one of forward/aft, one of up/down)")
    return names[0], names[1], names[2]


def _fixes_in_t(xyz: np.ndarray, axes: tuple[str, str, str]) -> np.ndarray:
    """The fixes of the x, y, z columns (N, 3) in the transceiver frame t (x starboard, y
    forward, z up), the columns measuring along ``axes``."""
    if tuple(axes) == FIX_AXES:
        return xyz
    out = np.empty_like(xyz)
    for k, name in enumerate(axes):
        axis, sign = FIX_AXIS_DIRECTIONS[name]
        out[:, axis] = sign * xyz[:, k]
    return out


def _table_format(columns: Mapping[str, str] | None, delimiter: str | None, decimal_comma: bool,
                  time_format: str | None, angle_units: str, keep_columns: bool) -> TableFormat:
    return TableFormat(columns=columns or {}, delimiter=delimiter, decimal_comma=decimal_comma,
                       time_format=time_format, angle_units=angle_units, keep_columns=keep_columns)


def _run_starts(lab: np.ndarray) -> np.ndarray:
    """The rows where a run of equal labels begins (the first row always). Fixed-width text
    (numpy's "U" arrays, NUL-padded to the width) is compared as its raw code points, eight
    bytes at a time: the same verdict as comparing the strings, a few times faster than
    numpy's string comparison (tests/test_reliability_tables.py)."""
    n, size = len(lab), lab.dtype.itemsize
    if n > 1 and lab.dtype.kind == "U" and lab.flags.c_contiguous and size > 0:
        word = np.uint64 if size % 8 == 0 else np.uint32
        raw = lab.view(word).reshape(n, -1)
        diff = raw[1:, 0] != raw[:-1, 0]
        for j in range(1, raw.shape[1]):
            diff |= raw[1:, j] != raw[:-1, j]
    else:
        diff = lab[1:] != lab[:-1]
    return np.flatnonzero(np.r_[True, diff])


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
    # (the line array it was computed from, its run starts, their labels, the groups): see line_selectors
    _groups: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        span = float(self.time[-1] - self.time[0]) if len(self.time) else 0.0
        return (f"Survey({len(self)} fixes on {len(self.line_labels)} lines over {span:.0f} s, "
                f"from {printable(self.source, 60)})")

    @property
    def C_nb(self) -> np.ndarray:
        """Body -> navigation rotation of every fix, (N, 3, 3)."""
        return attitude2C_nb(self.heading, self.pitch, self.roll)

    @property
    def line_labels(self) -> list[str]:
        """Line labels in order of first appearance."""
        return list(self.line_selectors())

    def line_indices(self) -> dict[str, np.ndarray]:
        """Row indices of each line, in order of first appearance."""
        return dict(self.iter_line_indices())

    def iter_line_indices(self) -> Iterator[tuple[str, np.ndarray]]:
        """(label, row indices) of each line, in order of first appearance, one line's index
        array at a time (a pass over a large survey holds one line's, not every line's)."""
        for k, v in self.line_selectors().items():
            yield k, (np.arange(v.start, v.stop) if isinstance(v, slice) else v)

    def line_selectors(self) -> dict[str, slice | np.ndarray]:
        """Rows of each line as a slice where they are contiguous (the usual case, no
        copy when indexing), else an index array; in order of first appearance.

        Kept between calls only while ``line`` is the same array holding the same labels
        (a new array from ``dataclasses.replace`` or an edit in place is grouped anew): the
        runs of equal labels and the label of each run are checked each call (they fix every
        label), so no copy of the labels is kept."""
        lab = self.line
        if len(lab) == 0:
            return {}
        starts = _run_starts(lab)
        heads = [str(v) for v in lab[starts]]
        cached = self._groups
        if cached is not None and cached[0] is lab and np.array_equal(cached[1], starts) and cached[2] == heads:
            return cached[3]
        ends = np.r_[starts[1:], len(lab)]
        runs: dict[str, list[tuple[int, int]]] = {}
        for a, b, k in zip(starts.tolist(), ends.tolist(), heads):
            runs.setdefault(k, []).append((a, b))
        groups = {k: (slice(*v[0]) if len(v) == 1 else np.concatenate([np.arange(a, b) for a, b in v]))
                  for k, v in runs.items()}
        self._groups = (lab, starts, heads, groups)
        return groups

    def subset(self, idx: np.ndarray) -> Survey:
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


def survey_from_frame(df: pl.DataFrame, *, source: str = "<memory>", levelled: bool = False,
                      min_fixes: int = 10,
                      columns: Mapping[str, str] | None = None, time_format: str | None = None,
                      angle_units: str = "deg", fix_axes: str | Sequence[str] | None = None,
                      keep_columns: bool = False) -> Survey:
    """Validate a DataFrame with the documented columns and build a :class:`Survey`.

    Raises :class:`SurveyError` naming the source, row and column for: missing columns,
    non-numeric, empty, NaN, infinite or implausible values (SURVEY_LIMITS,
    SLANT_RANGE_LIMITS_M; every such row counted by column and reason), times not
    increasing within a line and a line with fewer than ``min_fixes`` fixes. The pattern's
    geometry is not the table's business: each estimator checks what it needs (the seed's
    method straight-ish lines, least squares nothing). Other columns are not used (named in
    ``meta["reading"]["ignored_columns"]``). ``columns``, ``time_format``, ``angle_units``,
    ``fix_axes``, ``keep_columns``: as :func:`read_survey`.
    """
    fmt = _table_format(columns, None, False, time_format, angle_units, keep_columns)
    return _survey(frame_table(df, source, fmt), levelled=levelled, min_fixes=min_fixes, fix_axes=fix_axes)


def _survey(t: Table, *, levelled: bool, min_fixes: int, fix_axes: str | Sequence[str] | None = None) -> Survey:
    axes = parse_fix_axes(fix_axes)
    cols = read_columns(t, SURVEY_SPECS, required=REQUIRED_COLUMNS, what="the survey table",
                        note="line, height and date optional")
    v, n = cols.values, cols.height
    r_t = np.column_stack([v["x"], v["y"], v["z"]])
    rng = np.sqrt(np.einsum("ij,ij->i", r_t, r_t))
    lo, hi = SLANT_RANGE_LIMITS_M
    check_rows(t, [
        row_problem(rng < lo, "fix of zero length" if not rng.any() else "fix shorter than 1 cm", "x",
                    lambda r: f"the fix (x, y, z) = ({num(r_t[r, 0])}, {num(r_t[r, 1])}, {num(r_t[r, 2])}) m is "
                              f"{num(rng[r])} m from the transceiver; a USBL fix is at least {num(lo)} m away "
                              f"(a zero fix is a missing fix: remove the row)"),
        row_problem(rng > hi, "fix longer than 20 km", "x",
                    lambda r: f"the fix (x, y, z) is {num(round(float(rng[r]), 3))} m from the transceiver, beyond "
                              f"the plausible {num(hi)} m"),
    ])
    r_t = _fixes_in_t(r_t, axes)
    if levelled:
        r_t = levelled2raw(r_t, v["pitch"], v["roll"])
    height = v.get("height", np.zeros(n))
    line = v["line"] if "line" in v else np.full(n, "L1")
    meta = {"levelled_input": levelled, "reading": {**reading_info(t, cols), "fix_axes": list(axes)}}
    if cols.extra_frame is not None:
        meta["_extra_columns"] = cols.extra_frame        # row-aligned: not carried into a subset
    survey = Survey(time=v["time"], line=line, p_n=np.column_stack([v["easting"], v["northing"], height]),
                    heading=v["heading"], pitch=v["pitch"], roll=v["roll"], r_t=r_t, source=t.source,
                    time_is_utc=cols.utc["time"], meta=meta)
    _validate_lines(survey, t, min_fixes=min_fixes)
    return survey


def _validate_lines(s: Survey, t: Table, *, min_fixes: int) -> None:
    lab = s.line
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])           # runs of one label (few, as a rule)
    labels, first_run, inv = np.unique(lab[starts], return_index=True, return_inverse=True)
    counts = np.bincount(inv, weights=np.diff(np.r_[starts, len(lab)])).astype(np.int64)
    first = starts[first_run]
    few = np.flatnonzero(counts < min_fixes)
    if few.size:                       # before grouping: a table of a million one-fix lines is told at once
        k = few[np.argmin(first[few])]
        more = f" ({few.size:,} of the {labels.size:,} lines have fewer)" if few.size > 1 else ""
        raise t.error(f"only {counts[k]} fixes; a line needs at least {min_fixes} to fit{more}", line=str(labels[k]))
    for label, idx in s.iter_line_indices():
        rows = idx
        tt = s.time[idx]
        dt = np.diff(tt)
        if np.any(dt <= 0):
            bad = np.flatnonzero(dt <= 0)
            k = int(bad[0])
            more = f"; {bad.size} such fixes in this line" if bad.size > 1 else ""
            raise t.error(f"time {num(tt[k + 1])} does not increase (previous fix of this line at {num(tt[k])}"
                          f"{', ' + t.where(int(rows[k])) if t.kind == 'csv' else ''}){more}",
                          row=int(rows[k + 1]), column="time", line=label)


def read_survey(path: str | os.PathLike | BinaryIO, *, levelled: bool = False, min_fixes: int = 10,
                comment_prefix: str | None = None,
                columns: Mapping[str, str] | None = None, delimiter: str | None = None, decimal_comma: bool = False,
                time_format: str | None = None, angle_units: str = "deg",
                fix_axes: str | Sequence[str] | None = None, keep_columns: bool = False,
                limits: TableLimits | None = None) -> Survey:
    """Read and validate a survey table from CSV or Parquet (see module docstring).

    ``path`` is exactly one file (never a glob pattern), or a binary stream such as
    ``sys.stdin.buffer`` (copied to a private temporary file while it is read); it is only
    read, never modified. ``levelled=True``: x, y, z are levelled head-up fixes and are
    turned back into raw transceiver-frame fixes. ``comment_prefix``: CSV lines starting
    with it are comments (default None: every line is data, so a line label such as ``#3``
    is kept).

    How the table was exported (docs/survey-table.md; each converted here, once):
    ``columns`` canonical name -> the table's column (``{"heading": "Gyro"}``; names are
    matched case-insensitively; default: every column by its own name); ``delimiter`` (default
    None: sniffed among ``, ; tab |``); ``decimal_comma`` (default False); ``time_format``
    (strftime/chrono directives of text times, with a date; default None: seconds or
    ISO-8601, or an ISO date column and a time-of-day column); ``angle_units`` of heading,
    pitch and roll, ``deg`` (default) or ``rad``; ``fix_axes``, the directions of the x, y, z
    columns in the transceiver frame (:func:`parse_fix_axes`; default starboard, forward,
    up; e.g. ``"starboard,forward,down"`` for a z that is a depth). Columns the table has
    beyond the documented ones are not used; they are named in ``meta["reading"]`` and,
    with ``keep_columns=True``, kept as a DataFrame in ``meta["_extra_columns"]`` (row for
    row; a subset drops it). ``limits``: the bounds on the file (:class:`TableLimits`: rows,
    columns, a CSV line, a Parquet file's metadata and decompressed size; default
    ``DEFAULT_LIMITS``, docs/limits.md), checked before its data are read.
    """
    fmt = _table_format(columns, delimiter, decimal_comma, time_format, angle_units, keep_columns)
    axes = parse_fix_axes(fix_axes)
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits) as t:
        return _survey(t, levelled=levelled, min_fixes=min_fixes, fix_axes=axes)


def write_survey(survey: Survey, path: str | os.PathLike) -> Path:
    """Write a survey table (raw fixes) to CSV or Parquet by suffix, whole or not at all."""
    p = Path(path)
    df = survey.to_frame()
    with atomic_path(p) as tmp:
        if p.suffix.lower() in (".parquet", ".pq"):
            df.write_parquet(tmp)
        else:
            csv_safe(df).write_csv(tmp)
    return p
