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

The fixes come in one of four forms (``fixes=``, :data:`FIXES_FORMS`; docs/survey-table.md),
each turned into raw transceiver-frame fixes here, so estimators always see raw fixes:

- ``raw`` (default): x, y, z, the fix in the transceiver frame t;
- ``levelled`` (head-up, motion-compensated; ``levelled=True`` is another name for it): x,
  y, z with pitch and roll removed, undone with the row's pitch and roll
  (:func:`usblcal.frames.levelled2raw`);
- ``north-up``: fix_east, fix_north, fix_up, the levelled fix turned by the row's heading
  (grid east, north, up), undone with the row's attitude (:func:`usblcal.frames.northup2raw`);
- ``position``: fix_easting, fix_northing, fix_height, the transponder position navigation
  software computed (grid, U up), turned back with the row's antenna position and attitude,
  the lever arm and the alignment the software used (:func:`usblcal.frames.predict_fix`).

A ``fix_form`` column (as ``usblcal simulate`` writes) must name the declared form in every row.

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

from .. import _check
from .._io import atomic_path, csv_safe
from .._lazy import lazy_module
from .._text import comma_fields, printable, quoted, stripped
from .._types import Vector
from ..frames import attitude2C_nb, levelled2raw, misalignment2C_bt, northup2raw, predict_fix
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
    "FIXES_FORMS",
    "FIX_FORM_COLUMNS",
    "FIX_FORM_SPECS",
    "fixes_form",
    "describe_fixes",
    "position_alignment",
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
                **{c: _spec(c) for c in SURVEY_COLUMNS if c not in ("time", "line")},
                #: how a fix's range was formed (a simulated table): 1 from the reception pose, 2 the
                #: mean of the transmit and receive legs; read into ``meta["ship_motion"]``
                "fix_range_legs": Number(1.0, 2.0, "legs", what="fix_range_legs",
                                         hint="1 (one pose) or 2 (transmit and receive legs)")}

#: The forms the fixes of a survey table come in (module docstring, docs/survey-table.md).
FIXES_FORMS = ("raw", "levelled", "north-up", "position")
#: The three columns that hold the fixes in each form (as ``usblcal simulate --fixes`` writes them).
FIX_FORM_COLUMNS = {"raw": ("x", "y", "z"), "levelled": ("x", "y", "z"),
                    "north-up": ("fix_east", "fix_north", "fix_up"),
                    "position": ("fix_easting", "fix_northing", "fix_height")}
_FIX_LIMITS = {"fix_east": (-2e4, 2e4, "m"), "fix_north": (-2e4, 2e4, "m"), "fix_up": (-2e4, 2e4, "m"),
               "fix_easting": (-1e8, 1e8, "m"), "fix_northing": (-1e8, 1e8, "m"), "fix_height": (-2e4, 1e4, "m")}
#: The columns of the forms other than raw, and ``fix_form`` (the form's name in each row).
FIX_FORM_SPECS = {**{c: Number(lo, hi, unit, what=c, hint=_GRID if c in ("fix_easting", "fix_northing") else
                               "a fix component beyond 20 km") for c, (lo, hi, unit) in _FIX_LIMITS.items()},
                  "fix_form": Label("fixes form")}
_FORM_NAMES = {"raw": "raw", "levelled": "levelled", "level": "levelled", "head-up": "levelled",
               "headup": "levelled", "head_up": "levelled", "north-up": "north-up", "northup": "north-up",
               "north_up": "north-up", "position": "position"}
_FORM_SAYS = {"raw": "raw transceiver-frame x, y, z", "levelled": "levelled (head-up) x, y, z",
              "north-up": "north-up fix_east, fix_north, fix_up",
              "position": "transponder positions fix_easting, fix_northing, fix_height"}


def fixes_form(form: str) -> str:
    """The canonical name (one of :data:`FIXES_FORMS`) of a fixes form: its name whatever the
    case, or ``head-up`` for levelled; ValueError naming the forms for anything else."""
    key = str(form).strip().lower() if isinstance(form, str) else None
    if key not in _FORM_NAMES:
        raise ValueError(f"fixes must be one of {', '.join(FIXES_FORMS)} (the form of the table's fixes), "
                         f"got {form!r}")
    return _FORM_NAMES[key]


def _form_specs(form: str) -> tuple[dict, tuple[str, ...]]:
    """The column specs and the required columns of the survey table with fixes in ``form``."""
    base = {k: v for k, v in SURVEY_SPECS.items() if k not in ("x", "y", "z")}
    cols = FIX_FORM_COLUMNS[form]
    specs = {**base, **{c: SURVEY_SPECS.get(c) or FIX_FORM_SPECS[c] for c in cols},
             "fix_form": FIX_FORM_SPECS["fix_form"]}
    required = tuple(c for c in REQUIRED_COLUMNS if c not in ("x", "y", "z")) + cols
    return specs, required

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
        """The survey as a polars DataFrame with the documented columns (raw fixes), and
        ``fix_range_legs`` (1 or 2) when ``meta["ship_motion"]`` says how the fixes were formed."""
        cols = {
            "time": self.time, "line": self.line.astype(str),
            "easting": self.p_n[:, 0], "northing": self.p_n[:, 1], "height": self.p_n[:, 2],
            "heading": self.heading, "pitch": self.pitch, "roll": self.roll,
            "x": self.r_t[:, 0], "y": self.r_t[:, 1], "z": self.r_t[:, 2],
        }
        legs = self.meta.get("ship_motion")
        if isinstance(legs, bool):
            cols["fix_range_legs"] = np.full(len(self.time), 2 if legs else 1, dtype=np.int64)
        return pl.DataFrame(cols)


def survey_from_frame(df: pl.DataFrame, *, source: str = "<memory>", levelled: bool = False,
                      min_fixes: int = 10,
                      columns: Mapping[str, str] | None = None, time_format: str | None = None,
                      angle_units: str = "deg", fix_axes: str | Sequence[str] | None = None,
                      keep_columns: bool = False, fixes: str | None = None,
                      position_lever_arm_b: Vector | None = None,
                      position_alignment_deg: Vector | str | Mapping[str, float] | None = None) -> Survey:
    """Validate a DataFrame with the documented columns and build a :class:`Survey`.

    Raises :class:`SurveyError` naming the source, row and column for: missing columns,
    non-numeric, empty, NaN, infinite or implausible values (SURVEY_LIMITS,
    SLANT_RANGE_LIMITS_M; every such row counted by column and reason), times not
    increasing within a line and a line with fewer than ``min_fixes`` fixes. The pattern's
    geometry is not the table's business: each estimator checks what it needs (the line
    method straight-ish lines, least squares nothing). Other columns are not used (named in
    ``meta["reading"]["ignored_columns"]``). ``columns``, ``time_format``, ``angle_units``,
    ``fix_axes``, ``keep_columns``, ``fixes``, ``position_lever_arm_b``,
    ``position_alignment_deg``: as :func:`read_survey`.
    """
    fmt = _table_format(columns, None, False, time_format, angle_units, keep_columns)
    form = _declared_form(fixes, levelled)
    return _survey(frame_table(df, source, fmt, error=SurveyError), form=form, min_fixes=min_fixes,
                   fix_axes=fix_axes, position=_position_setting(form, position_lever_arm_b, position_alignment_deg))


def _declared_form(fixes: str | None, levelled: bool) -> str:
    """The form of ``fixes`` (None: raw), with ``levelled=True`` as another name for levelled."""
    form = "raw" if fixes is None else fixes_form(fixes)
    if levelled and fixes is not None and form != "levelled":
        raise ValueError(f"levelled=True and fixes={fixes!r} contradict each other: give one (levelled=True is "
                         f"fixes='levelled')")
    return "levelled" if levelled else form


def _position_setting(form: str, lever_arm_b: Vector | None,
                      alignment_deg: Vector | str | Mapping[str, float] | None
                      ) -> tuple[np.ndarray, np.ndarray, bool] | None:
    """(lever arm, alignment alpha/beta/gamma, alignment given) of the position form; None for
    the other forms (a position setting given with them is refused: it would not be used)."""
    if form != "position":
        given = [n for n, v in (("position_lever_arm_b", lever_arm_b), ("position_alignment_deg", alignment_deg))
                 if v is not None]
        if given:
            raise ValueError(f"{' and '.join(given)} turn transponder positions back into fixes: they go with "
                             f"fixes='position' (these fixes are {form})")
        return None
    if lever_arm_b is None:
        raise ValueError("fixes='position' needs the lever arm the navigation software used to compute the "
                         "transponder positions (position_lever_arm_b: antenna -> transceiver in the body frame, m; "
                         "(0, 0, 0) when it used none)")
    lever = np.array(_check.vector("position lever arm", lever_arm_b, _check.LEVER_ARM_M))
    align = np.array(position_alignment(alignment_deg))
    return lever, align, alignment_deg is not None


#: The names of an alignment given as text: usblcal's alpha, beta, gamma, or heading, pitch, roll for them.
_ALIGNMENT_NAMES = ("alpha", "beta", "gamma")
_ALIGNMENT_ALIASES = {"heading": "alpha", "pitch": "beta", "roll": "gamma"}


def position_alignment(value: Vector | str | Mapping[str, float] | None) -> tuple[float, float, float]:
    """The alignment (alpha, beta, gamma, deg; usblcal's convention, docs/conventions.md) that
    navigation software applied to the fixes of its transponder positions: three numbers,
    ``"heading=H,pitch=P,roll=R"`` (heading, pitch and roll stand for alpha, beta, gamma; a
    name left out is 0) or a mapping of those names; None: zero. ValueError naming what is
    wrong."""
    if value is None:
        return 0.0, 0.0, 0.0
    if isinstance(value, Mapping):
        value = ",".join(f"{k}={v}" for k, v in value.items())
    if isinstance(value, str):
        vals = _check.named_values("position alignment", value, _ALIGNMENT_NAMES, _check.ANGLE_DEG,
                                   _ALIGNMENT_ALIASES)
        return vals.get("alpha", 0.0), vals.get("beta", 0.0), vals.get("gamma", 0.0)
    return _check.vector("position alignment", value, _check.ANGLE_DEG)


def describe_fixes(info: Mapping) -> str:
    """In words, how the fixes of ``meta["reading"]["fixes"]`` were turned into raw fixes."""
    form = info.get("form", "raw")
    if form == "raw":
        return "raw transceiver-frame fixes, as read"
    if form == "levelled":
        return "levelled (head-up) fixes, levelling undone with each row's pitch and roll"
    if form == "north-up":
        return "north-up fixes, turned back with each row's heading, pitch and roll"
    a = info.get("alignment_deg") or {}
    return ("transponder positions turned back into fixes with the lever arm "
            + ",".join(f"{v:g}" for v in info.get("lever_arm_b", ())) + " m and the alignment "
            + ",".join(f"{k}={v:g}" for k, v in a.items()) + " deg"
            + (" (given)" if info.get("alignment") == "given" else
               " (not given, so zero: the fixes are the system's output, and the calibration is relative to the "
               "alignment entered in it)"))


def _other_form(t: Table, form: str) -> str | None:
    """A form whose fix columns the table has all of, when it lacks those of ``form``."""
    have = {str(c).strip().casefold() for c in t.column_names()}
    mapped = set(t.format.columns)
    if any(c in mapped for c in FIX_FORM_COLUMNS[form]) or all(c in have for c in FIX_FORM_COLUMNS[form]):
        return None
    return next((f for f, cols in FIX_FORM_COLUMNS.items() if all(c in have for c in cols)), None)


def _xyz_for_north_up(t: Table) -> bool:
    """North-up fixes in x, y, z (east, north, up): the table has x, y, z and none of fix_east,
    fix_north, fix_up (by name or mapping)."""
    have = {str(c).strip().casefold() for c in t.column_names()}
    mapped = set(t.format.columns)
    nu = FIX_FORM_COLUMNS["north-up"]
    return (not any(c in have or c in mapped for c in nu)
            and all(c in have or c in mapped for c in FIX_FORM_COLUMNS["raw"]))


def _check_form_column(t: Table, form: str, v: dict) -> None:
    """Every row's ``fix_form`` (when the table has it) names the declared form."""
    if "fix_form" not in v:
        return
    said = np.array([_FORM_NAMES.get(str(x).strip().lower(), "?") for x in np.unique(v["fix_form"])])
    if np.all(said == form):
        return
    labels = v["fix_form"]
    canon = np.array([_FORM_NAMES.get(str(x).strip().lower(), "?") for x in labels])
    bad = np.flatnonzero(canon != form)
    r = int(bad[0])
    what = (f"says {quoted(str(labels[r]))}" if canon[r] != "?" else
            f"holds {quoted(str(labels[r]))}, which is no fixes form ({', '.join(FIXES_FORMS)})")
    hint = (f": declare the form it says (fixes='{canon[r]}', --fixes {canon[r]})" if canon[r] != "?" else "")
    raise t.error(f"the table's fix_form column {what} but the fixes were declared {form} "
                  f"({bad.size:,} of {len(labels):,} rows disagree){hint}", row=r, column="fix_form")


def _survey(t: Table, *, form: str, min_fixes: int, fix_axes: str | Sequence[str] | None = None,
            position: tuple[np.ndarray, np.ndarray, bool] | None = None) -> Survey:
    axes = parse_fix_axes(fix_axes)
    if form in ("north-up", "position") and tuple(axes) != FIX_AXES:
        raise ValueError(f"fix_axes says what x, y, z measure along in the transceiver frame; {form} fixes are "
                         f"grid east, north and up ({', '.join(FIX_FORM_COLUMNS[form])}): leave fix_axes out")
    cols_of = FIX_FORM_COLUMNS[form]
    if form == "north-up" and _xyz_for_north_up(t):
        cols_of = FIX_FORM_COLUMNS["raw"]             # x, y, z are east, north, up
    other = [k for k in t.format.columns if k in FIX_FORM_SPECS and k not in cols_of and k != "fix_form"]
    if other:
        owner = next(f for f, c in FIX_FORM_COLUMNS.items() if other[0] in c)
        raise SurveyError(f"the column mapping names {other[0]}, a column of {owner} fixes, but the fixes were "
                          f"declared {form}: declare fixes='{owner}' (--fixes {owner}) or map "
                          f"{', '.join(cols_of)}", path=t.source)
    seen = _other_form(t, form) if cols_of == FIX_FORM_COLUMNS[form] else None
    if seen is not None and seen != form:
        raise SurveyError(f"the fixes were declared {form} ({', '.join(cols_of)}) but the table has "
                          f"{', '.join(FIX_FORM_COLUMNS[seen])}: {_FORM_SAYS[seen]}? declare fixes='{seen}' "
                          f"(--fixes {seen})", path=t.source, column=cols_of[0])
    specs, required = _form_specs("raw" if cols_of == FIX_FORM_COLUMNS["raw"] else form)
    cols = read_columns(t, specs, required=required, what="the survey table",
                        note="line, height and date optional")
    v, n = cols.values, cols.height
    _check_form_column(t, form, v)
    raw_cols = np.column_stack([v[c] for c in cols_of])
    info: dict = {"form": form, "columns": list(cols_of)}
    if form == "position":
        assert position is not None      # _position_setting gives it for the position form
        lever, align, given = position
        height = v.get("height", np.zeros(n))
        p_n = np.column_stack([v["easting"], v["northing"], height])
        C_nb = attitude2C_nb(v["heading"], v["pitch"], v["roll"])
        r_t = predict_fix(raw_cols, p_n, C_nb, lever, misalignment2C_bt(*align))
        info.update(lever_arm_b=lever.tolist(), alignment_deg=dict(zip(("alpha", "beta", "gamma"), align.tolist())),
                    alignment=("given" if given else "zero (not given): the fixes are the system's output, and a "
                               "calibration of them is relative to the alignment entered in it"))
        check_col = cols_of[0]
    else:
        r_t = raw_cols
        check_col = cols_of[0]
    rng = np.sqrt(np.einsum("ij,ij->i", r_t, r_t))
    lo, hi = SLANT_RANGE_LIMITS_M
    what = "the fix" if form != "position" else "the transponder position (turned back into a fix)"
    check_rows(t, [
        row_problem(rng < lo, "fix of zero length" if not rng.any() else "fix shorter than 1 cm", check_col,
                    lambda r: f"{what} ({', '.join(cols_of)}) = ({num(raw_cols[r, 0])}, {num(raw_cols[r, 1])}, "
                              f"{num(raw_cols[r, 2])}) m is {num(rng[r])} m from the transceiver; a USBL fix is at "
                              f"least {num(lo)} m away (a zero fix is a missing fix: remove the row)"),
        row_problem(rng > hi, "fix longer than 20 km", check_col,
                    lambda r: f"{what} ({', '.join(cols_of)}) is {num(round(float(rng[r]), 3))} m from the "
                              f"transceiver, beyond the plausible {num(hi)} m"),
    ])
    if form in ("raw", "levelled"):
        r_t = _fixes_in_t(r_t, axes)
    if form == "levelled":
        r_t = levelled2raw(r_t, v["pitch"], v["roll"])
    elif form == "north-up":
        r_t = northup2raw(r_t, v["heading"], v["pitch"], v["roll"])
    height = v.get("height", np.zeros(n))
    line = v["line"] if "line" in v else np.full(n, "L1")
    meta = {"levelled_input": form == "levelled",
            "reading": {**reading_info(t, cols), "fix_axes": list(axes), "fixes": info}}
    if "fix_range_legs" in v:
        meta["ship_motion"] = _range_legs(t, np.asarray(v["fix_range_legs"], dtype=float))
    if cols.extra_frame is not None:
        meta["_extra_columns"] = cols.extra_frame        # row-aligned: not carried into a subset
    survey = Survey(time=v["time"], line=line, p_n=np.column_stack([v["easting"], v["northing"], height]),
                    heading=v["heading"], pitch=v["pitch"], roll=v["roll"], r_t=r_t, source=t.source,
                    time_is_utc=cols.utc["time"], meta=meta)
    _validate_lines(survey, t, min_fixes=min_fixes)
    return survey


def _range_legs(t: Table, legs: np.ndarray) -> bool:
    """``meta["ship_motion"]`` from the column ``fix_range_legs``: every row 2 (True) or every
    row 1 (False); a row with another value, or a table of both, is refused naming the row."""
    check_rows(t, [
        row_problem((legs != 1.0) & (legs != 2.0), "fix_range_legs not 1 or 2", "fix_range_legs",
                    lambda r: f"fix_range_legs = {num(legs[r])}: 1 (one pose) or 2 (transmit and receive legs)"),
        row_problem(legs != legs[0], "fix_range_legs differs from the first row's", "fix_range_legs",
                    lambda r: f"fix_range_legs = {num(legs[r])}, the first row's {num(legs[0])}: one table, "
                              f"one way of forming its fixes"),
    ])
    return bool(legs[0] == 2.0)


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
                limits: TableLimits | None = None, fixes: str | None = None,
                position_lever_arm_b: Vector | None = None,
                position_alignment_deg: Vector | str | Mapping[str, float] | None = None) -> Survey:
    """Read and validate a survey table from CSV or Parquet (see module docstring).

    ``path`` is exactly one file (never a glob pattern), or a binary stream such as
    ``sys.stdin.buffer`` (copied to a private temporary file while it is read); it is only
    read, never modified. ``comment_prefix``: CSV lines starting
    with it are comments (default None: every line is data, so a line label such as ``#3``
    is kept).

    The form of the fixes (module docstring; docs/survey-table.md): ``fixes`` one of
    :data:`FIXES_FORMS` (default None: raw; ``head-up`` is levelled); ``levelled=True`` is
    another name for ``fixes="levelled"`` (a contradicting ``fixes`` is a ValueError). Every
    form is turned into raw transceiver-frame fixes; ``meta["reading"]["fixes"]`` says how.
    ``position``: ``position_lever_arm_b`` (required; antenna -> transceiver in the body frame,
    m) and ``position_alignment_deg`` (alpha, beta, gamma in usblcal's convention, deg, or
    ``"heading=H,pitch=P,roll=R"``, :func:`position_alignment`; default zero, said in
    ``meta["reading"]["fixes"]``) are those the navigation software
    used; the fixes are then C_e^T (C_nb^T (T - p) - l) with C_e the alignment's rotation.

    How the table was exported (docs/survey-table.md; each converted here, once):
    ``columns`` canonical name -> the table's column (``{"heading": "Gyro"}``; names are
    matched case-insensitively; default: every column by its own name); ``delimiter`` (default
    None: sniffed among ``, ; tab |``); ``decimal_comma`` (default False); ``time_format``
    (strftime/chrono directives of text times, with a date; default None: seconds or
    ISO-8601, or an ISO date column and a time-of-day column); ``angle_units`` of heading,
    pitch and roll, ``deg`` (default) or ``rad``; ``fix_axes``, the directions of the x, y, z
    columns in the transceiver frame (:func:`parse_fix_axes`; default starboard, forward,
    up; e.g. ``"starboard,forward,down"`` for a z that is a depth; raw and levelled fixes
    only). Columns the table has
    beyond the documented ones are not used; they are named in ``meta["reading"]`` and,
    with ``keep_columns=True``, kept as a DataFrame in ``meta["_extra_columns"]`` (row for
    row; a subset drops it). ``limits``: the bounds on the file (:class:`TableLimits`: rows,
    columns, a CSV line, a Parquet file's metadata and decompressed size; default
    ``DEFAULT_LIMITS``, docs/limits.md), checked before its data are read.
    """
    fmt = _table_format(columns, delimiter, decimal_comma, time_format, angle_units, keep_columns)
    axes = parse_fix_axes(fix_axes)
    form = _declared_form(fixes, levelled)
    position = _position_setting(form, position_lever_arm_b, position_alignment_deg)
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits,
                      error=SurveyError) as t:
        return _survey(t, form=form, min_fixes=min_fixes, fix_axes=axes, position=position)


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
