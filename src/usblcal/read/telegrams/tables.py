"""Declarative telegram tables: one :class:`Telegram` per sentence, with its fields and conversion.

A telegram is matched by its address (``$--GGA`` for any talker, ``$PSIMSSB`` for a
proprietary sentence, ``USBLLONG`` for an EvoLogics notification, a leading ``:`` for
TSS1), split on commas (or by a regular expression with one group per field for
fixed-width telegrams), each field parsed by its kind and range-checked, and the
converter turns the parsed fields into the *canonical* columns of its kind, with every
sign and axis in the conventions.md frames:

========  ==================================================================
kind      canonical columns
========  ==================================================================
position  lat, lon (degrees, + north/east), alt (m above the geoid), sep (geoid
          separation, m), quality; GGA also hdop and satellites (NaN when empty)
date      (only tod and day: a date reference)
heading   heading (degrees clockwise from true north)
attitude  heading (NaN if absent), pitch (bow up +), roll (starboard down +,
          Tate-Bryant), heave (m, up +)
usbl      tp (transponder), a, b, c, frame (see FRAME_*), travel_time (s, NaN)
usbl_att  tp, heading, pitch, roll (the attitude the USBL system applied)
status    word (Octans $PHINF status bits)
quality   sigma_lat, sigma_lon, sigma_alt (m)
angles    tp, bearing, elevation (radians, as logged; not turned into fixes)
========  ==================================================================

Every converter also returns ``tod`` (seconds of day, NaN when the telegram has no
time), ``day`` (days since 1970-01-01 when it carries a date, else NaN) and ``delay``
(seconds between measurement and output, subtracted from the logger time: an array, or a
scalar such as 0.0).

Proprietary telegrams are added with :func:`register_telegram` through the same table.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl

from . import rules
from .errors import printable
from .rules import KINDS, MASK_FIELDS, SCANNER_CONVERTS, field_masks, scanner_choices
from .spec import DEFAULT_CONVENTIONS, Convention, Converter, Field, ReaderOptions, Telegram  # noqa: F401 (old path)

__all__ = [
    "Field", "Telegram", "ReaderOptions", "Convention", "register_telegram", "TELEGRAMS", "telegram", "n_fields",
    "parse_fields", "parse_pattern", "CastColumns", "ScannedFields", "tss2tate_bryant", "tate_bryant2tss",
    "FRAME_RAW", "FRAME_LEVELLED", "FRAME_NORTH_UP", "FRAME_GRID", "FRAME_GEODETIC",
]

#: usbl ``frame`` codes: what a, b, c are.
FRAME_RAW = 0        # transceiver frame x starboard, y forward, z up (conventions.md t)
FRAME_LEVELLED = 1   # head-up levelled: x starboard-horizontal, y forward-horizontal, z up
FRAME_NORTH_UP = 2   # levelled and rotated by heading: x east, y north, z up (relative)
FRAME_GRID = 3       # absolute: easting, northing in ReaderOptions.psimssb_utm_epsg, height (= -depth)
FRAME_GEODETIC = 4   # absolute: latitude, longitude (degrees), height (= -depth)

#: The registry, name -> Telegram.
TELEGRAMS: dict[str, Telegram] = {}


def register_telegram(t: Telegram, *, replace: bool = False) -> Telegram:
    """Add a telegram table to the registry (``replace=True`` to override a built-in)."""
    if t.name in TELEGRAMS and not replace:
        raise ValueError(f"telegram {t.name!r} is already registered (pass replace=True)")
    if t.match == "lead" and (not t.lead or not t.pattern):
        raise ValueError(f"telegram {t.name!r}: match='lead' needs lead and pattern")
    if t.match not in ("talker", "address", "literal", "lead"):
        raise ValueError(f"telegram {t.name!r}: match {t.match!r} unknown")
    TELEGRAMS[t.name] = t
    return t


def telegram(name: str) -> Telegram:
    """The registered telegram ``name`` (KeyError listing the known ones otherwise)."""
    try:
        return TELEGRAMS[name]
    except KeyError:
        raise KeyError(f"unknown telegram {name!r}; known: {sorted(TELEGRAMS)}") from None


def n_fields() -> int:
    """Data fields the readers keep per line: the longest registered telegram's, plus two
    (the registry may have grown since import: asked at each read)."""
    return max(len(t.fields) for t in TELEGRAMS.values()) + 2


# ----------------------------------------------------------------------------- field parsing

def _days(y: np.ndarray, m: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Days since 1970-01-01 of (year, month, day) arrays, and a validity mask."""
    ok = np.isfinite(y) & np.isfinite(m) & np.isfinite(d)
    ok &= (m >= 1) & (m <= 12) & (d >= 1) & (d <= 31) & (y >= 1970) & (y <= 2200)
    yy = np.where(ok, y, 1970).astype(np.int64)
    mm = np.where(ok, m, 1).astype(np.int64)
    dd = np.where(ok, d, 1).astype(np.int64)
    month = (yy - 1970) * 12 + (mm - 1)
    first = month.astype("datetime64[M]").astype("datetime64[D]").astype(np.int64)
    nxt = (month + 1).astype("datetime64[M]").astype("datetime64[D]").astype(np.int64)
    ok &= dd <= (nxt - first)
    return np.where(ok, first + dd - 1, np.nan), ok


@dataclass(frozen=True)
class CastColumns:
    """Every column of a split chunk cast once, for :func:`parse_fields` to take rows from.

    values[j]: column j (a numpy array) cast to float (NaN where empty or not a number); empty[j]: the
    field is empty (null); position: column name -> j. Telegrams share the split columns, so
    one cast of the whole chunk replaces a filter and cast per telegram."""

    values: list[np.ndarray]
    empty: list[np.ndarray]
    position: dict[str, int]

    @classmethod
    def of(cls, frame: pl.DataFrame, columns: list[str], null: Sequence[np.ndarray] | np.ndarray | None = None
           ) -> CastColumns:
        """Cast ``columns`` of ``frame``; ``null``: their is_null masks (columns x rows) if
        already at hand. Empty fields must be null (as polars' CSV reader gives them)."""
        values = [s.to_numpy() for s in
                  frame.select([pl.col(c).cast(pl.Float64, strict=False) for c in columns]).get_columns()]
        empty = list(null) if null is not None else \
            [s.to_numpy() for s in frame.select([pl.col(c).is_null() for c in columns]).get_columns()]
        return cls(values, empty, {c: j for j, c in enumerate(columns)})


def gather_text(data: np.ndarray, start: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Texts data[start:start+length] (byte offsets into a chunk) as a numpy unicode array.

    Vectorised (one gather at the widest text's width). Control bytes (below 0x20: NUL, CR,
    ESC, ...) and bytes >= 128 become ``?``, as no field of any telegram is valid with them
    (and no text of a record carries a control character)."""
    n = len(start)
    w = int(length.max(initial=0))
    if n == 0 or w == 0:
        return np.full(n, "", dtype="U1")
    cols = np.arange(w)
    pos = start.astype(np.int64)[:, None] + cols
    inside = cols < length[:, None]
    b = data[np.minimum(pos, len(data) - 1)]
    b[(b < 32) | (b > 127)] = 63
    b[~inside] = 0
    return np.ascontiguousarray(b).view(f"S{w}").ravel().astype(f"U{w}")


@dataclass(frozen=True)
class ScannedFields:
    """Fields of a chunk as split by the compiled scanner (``_scan.c``), for :func:`parse_fields`.

    The scanner puts each telegram's lines side by side, in line order (so a telegram's
    fields are a contiguous slice, not a gather). Column-major, one row per data field (0 =
    the first after the address), one column per line of a known telegram: values[j, p]:
    the field as a number (NaN where empty or not a number); packed[j, p]: its first 8
    bytes (zero-padded, control and non-ASCII bytes read as ``?``); offset / length: where its
    text is in ``data`` (the chunk's bytes; length 0: empty). Fields past the end of a
    sentence are empty. empty_bits / bad_bits / range_bits[p]: bit j set where field j (j <
    32) is empty / is not valid (not a number, not whole, not one of the choices) / is out
    of range; numeric fields (f, i, hms, lat, lon) below 32 are converted and checked by the
    scanner already, as :func:`_by_kind` and the field's lo/hi say. ``rows`` below is a slice or an
    index array of columns. The arrays are reused for the next chunk: what is kept must be
    copied (``number`` gives views)."""

    data: np.ndarray
    values: np.ndarray
    packed: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    empty_bits: np.ndarray
    bad_bits: np.ndarray
    range_bits: np.ndarray

    # offset and length are kept for text fields and the fields the scanner does not convert
    # (date6, and every field from the 33rd on); the others have their empty bit only

    def number(self, j: int, rows) -> np.ndarray:
        """Field j's numbers: a view where rows is a slice (the caller copies what it keeps:
        the arrays are reused for the next chunk), else a copy."""
        return self.values[j][rows]

    def empty(self, j: int, rows) -> np.ndarray:
        return self.length[j][rows] == 0

    def text(self, j: int, rows) -> np.ndarray:
        length = self.length[j][rows]
        w = int(length.max(initial=0))
        if w <= 8:       # bytes -> UCS-4 code points -> a unicode array, without a string cast
            b = self.packed[j][rows].view(np.uint8).reshape(-1, 8)[:, : max(w, 1)]
            return b.astype(np.uint32).view(f"U{max(w, 1)}").ravel()
        return gather_text(self.data, np.asarray(self.offset[j][rows]), length)


class _Fields(dict):
    """A telegram's parsed fields, by name, for its converter: some are made only when asked
    for (the text fields the scanner checked already; most converters use few of them)."""

    def __init__(self) -> None:
        super().__init__()
        self._later: dict[str, tuple] = {}

    def later(self, name: str, make, *args) -> None:
        self._later[name] = (make, args)

    def __missing__(self, name: str):
        if name not in self._later:
            raise KeyError(name)
        make, args = self._later.pop(name)
        v = self[name] = make(*args)
        return v

    def __contains__(self, name) -> bool:
        return dict.__contains__(self, name) or name in self._later


def _parse_scanned(scanned: ScannedFields, t: Telegram, rows) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """:func:`parse_fields` on the compiled scanner's fields (rows: a slice or index array).
    The first MASK_FIELDS fields come converted and checked as :data:`rules.KINDS` says (bit
    masks for bad_field, missing_field, out_of_range), but for the kinds the scanner leaves
    to Python (date6, hex, signed) and long choice lists, which are finished here as in the
    numpy path."""
    n = scanned.length[0][rows].shape[0]
    fm = t.fields[:MASK_FIELDS]
    allbits = (1 << len(fm)) - 1
    required = sum(1 << k for k, f in enumerate(fm) if f.required)
    bad = field_masks(n)
    bad["bad_field"] = (scanned.bad_bits[rows] & allbits) != 0
    if required:
        bad["missing_field"] = (scanned.empty_bits[rows] & required) != 0
    bad["out_of_range"] = (scanned.range_bits[rows] & allbits) != 0
    vals = _Fields()
    for k, f in enumerate(t.fields):
        in_masks = k < MASK_FIELDS
        op = KINDS[f.kind].scanner
        if op in SCANNER_CONVERTS:
            v = scanned.number(k, rows)
            if in_masks:
                vals[f.name] = v
                continue
        elif f.kind == "s":
            if in_masks and (f.choices is None or scanner_choices(f)):
                vals.later(f.name, scanned.text, k, rows)      # checked already: made if a converter asks
                continue
            v = scanned.text(k, rows)
        elif f.kind == "hex":
            v = (pl.Series(scanned.text(k, rows)).str.to_integer(base=16, strict=False).cast(pl.Float64)
                 .fill_null(np.nan).to_numpy())
        elif f.kind == "signed":
            v = (pl.Series(scanned.text(k, rows)).str.replace_all(" ", "", literal=True)
                 .cast(pl.Float64, strict=False).fill_null(np.nan).to_numpy())
        else:                                     # raw (date6): the number is in, the rest here
            v = scanned.number(k, rows)
        number_checked = in_masks and op == "raw"
        empty = None if number_checked else scanned.empty(k, rows)
        vals[f.name] = _checked(f, v, empty, bad, number_checked=number_checked, required_checked=in_masks)
    return vals, bad


def _checked(f: Field, v: np.ndarray, empty: np.ndarray | None, bad: dict[str, np.ndarray],
             number_checked: bool = False, required_checked: bool = False) -> np.ndarray:
    """One field's values checked (choices, number, range, required; ``bad`` is updated) and
    interpreted by kind. ``number_checked`` / ``required_checked``: bad_field (not a number)
    / missing_field were already flagged for this field (``empty`` is then not needed)."""
    if f.kind == "s":
        if f.choices is not None:
            assert empty is not None  # a text field's emptiness is always scanned
            if len(f.choices) <= 4:
                ok = v == f.choices[0]
                for ch in f.choices[1:]:
                    ok |= v == ch
            else:
                ok = np.isin(v, list(f.choices))
            bad["bad_field"] |= ~empty & ~ok
    else:
        if not number_checked:
            assert empty is not None  # needed unless the number was checked already
            bad["bad_field"] |= ~empty & ~np.isfinite(v)
        v = _by_kind(f, v, bad)
        if f.lo is not None:
            bad["out_of_range"] |= v < f.lo
        if f.hi is not None:
            bad["out_of_range"] |= v > f.hi
    if f.required and not required_checked:
        bad["missing_field"] |= empty
    return v


def parse_fields(frame: pl.DataFrame | None, t: Telegram, columns: list[str] | None = None,
                 rows: np.ndarray | slice | None = None,
                 n_fields: np.ndarray | None = None, cast: CastColumns | None = None,
                 scanned: ScannedFields | None = None,
                 ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Parse the string columns of ``frame`` (one per field of ``t``, in order) by kind.

    ``columns``: the frame's columns holding the fields (default the first ones); ``rows``:
    a boolean mask of the rows to parse (default all); ``n_fields``: per parsed row, how
    many fields the sentence has (later columns are taken as empty). Returns (values,
    bad) where values[name] is a numpy array (float with NaN for empty, or object for
    text) and bad[reason] a boolean row mask for bad_field, missing_field and
    out_of_range. One polars query filters and casts every field; numpy does the rest.
    ``cast``: the frame's columns already cast (:class:`CastColumns`): number fields are
    then taken from it by row, and only the text fields are filtered and read.
    ``scanned``: the chunk as split by the compiled scanner (:class:`ScannedFields`; then
    ``frame`` and ``columns`` are unused, ``rows`` is a slice or index array of its columns,
    and text values are numpy unicode arrays).
    """
    if scanned is not None:
        return _parse_scanned(scanned, t, slice(None) if rows is None else rows)
    assert frame is not None and not isinstance(rows, slice), "a frame and a row mask, unless scanned"
    columns = columns or frame.columns[: len(t.fields)]
    q = frame.lazy()
    if rows is not None:
        q = q.filter(pl.Series(rows))
    n = int(rows.sum()) if rows is not None else frame.height
    short = set()
    if n_fields is not None:
        short = {j for j in range(len(t.fields)) if (n_fields <= j).any()}
        if short:
            q = q.with_columns(pl.Series("__nf", n_fields))
    bad = field_masks(n)
    vals: dict[str, np.ndarray] = {}
    if cast is not None and any(f.kind in ("hex", "signed") for f in t.fields):
        cast = None      # those kinds need their own parse: the per-telegram query
    num, text, empt = [], [], []
    for k, f in enumerate(t.fields):
        col = pl.col(columns[k])
        if k in short:   # past the end of a shorter sentence (the checksum sits there): empty
            col = pl.when(pl.col("__nf") > k).then(col).otherwise(None)
        if f.kind == "signed":
            col = col.str.replace_all(" ", "", literal=True)
        if f.kind == "s":
            text.append(col.fill_null("").alias(f.name))
        elif cast is not None:
            continue
        elif f.kind == "hex":
            num.append(col.str.to_integer(base=16, strict=False).cast(pl.Float64).fill_null(np.nan).alias(f.name))
        else:
            num.append(col.cast(pl.Float64, strict=False).fill_null(np.nan).alias(f.name))
        empt.append((col.is_null() | (col == "")).alias(f"__e{k}"))
    if cast is not None:
        out = q.select(text + empt).collect() if text else pl.DataFrame()
        ii = np.flatnonzero(rows) if rows is not None else np.arange(n)
        E: list[np.ndarray] = []       # per field / per number field: rows of the telegram
        N: list[np.ndarray] = []
        for k, f in enumerate(t.fields):
            if f.kind == "s":
                E.append(out.get_column(f"__e{k}").to_numpy())
                continue
            c = cast.position[columns[k]]
            N.append(cast.values[c].take(ii))
            E.append(cast.empty[c].take(ii))
            if k in short:
                assert n_fields is not None  # short fields come from n_fields
                past = n_fields <= k
                N[-1][past] = np.nan
                E[-1][past] = True
    else:
        out = q.select(num + empt + text).collect()
        fnum = [f for f in t.fields if f.kind != "s"]
        N = list(out.select([f.name for f in fnum]).to_numpy().astype(float, copy=False).T) if fnum else []
        E = list(out.select([f"__e{k}" for k in range(len(t.fields))]).to_numpy().astype(bool, copy=False).T)
    j = 0
    for k, f in enumerate(t.fields):
        if f.kind == "s":
            v = out.get_column(f.name).to_numpy().astype(object)
        else:
            v = N[j]
            j += 1
        vals[f.name] = _checked(f, v, E[k], bad)
    return vals, bad


def parse_pattern(addresses: pl.Series, t: Telegram) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """:func:`parse_fields` for a telegram split by its ``pattern`` (fixed width, e.g. TSS1):
    ``addresses`` holds the sentences (up to the first comma); one that does not match is
    ``bad_field``."""
    assert t.pattern is not None  # a fixed-width telegram
    g = addresses.str.extract_groups(t.pattern).struct.unnest()
    vals, bad = parse_fields(g, t)
    bad["bad_field"] = bad["bad_field"] | g.get_column(g.columns[0]).is_null().to_numpy()
    return vals, bad


def _by_kind(f: Field, v: np.ndarray, bad: dict[str, np.ndarray]) -> np.ndarray:
    """Interpret a parsed number by its field kind's conversion (:data:`rules.KINDS`: time of
    day, ddmm, date), flagging ranges. The compiled scanner does the same (``_scan.c``
    put_field), operation for operation."""
    fin = np.isfinite(v)
    kind = rules.KINDS[f.kind]            # the table as it is now (the scanner is configured from it)
    if kind.conversion == "whole":
        bad["bad_field"] |= fin & (v != np.round(v))
    elif kind.conversion == "hms":
        h_max, mi_max, sec_end = rules.HMS_LIMITS
        h = np.floor(v / 10000.0)
        mi = np.floor(v / 100.0) - 100.0 * h
        sec = v - 10000.0 * h - 100.0 * mi
        bad["out_of_range"] |= fin & ((v < 0) | (h > h_max) | (mi > mi_max) | (sec >= sec_end))
        return 3600.0 * h + 60.0 * mi + sec
    elif kind.conversion == "ddmm":
        deg = np.floor(np.abs(v) / 100.0)
        minutes = np.abs(v) - 100.0 * deg
        bad["out_of_range"] |= fin & ((minutes >= rules.DDMM_MINUTES) | (v < 0) | (deg > kind.degrees_max))
        return deg + minutes / 60.0
    elif kind.conversion == "ddmmyy":
        dd = np.floor(v / 10000.0)
        mm = np.floor(v / 100.0) - 100.0 * dd
        yy = v - 10000.0 * dd - 100.0 * mm
        day, ok = _days(np.where(yy < 80, 2000 + yy, 1900 + yy), mm, dd)
        bad["out_of_range"] |= fin & ~ok
        return day
    return v


# ----------------------------------------------------------------------------- sign helpers

def tss2tate_bryant(roll_tss: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Tate-Bryant roll (degrees) from TSS roll: roll_TB = asin(sin(roll_TSS) / cos(pitch))."""
    s = np.sin(np.deg2rad(roll_tss)) / np.cos(np.deg2rad(pitch))
    return np.rad2deg(np.arcsin(np.clip(s, -1.0, 1.0)))


def tate_bryant2tss(roll_tb: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """TSS roll (degrees) from Tate-Bryant roll: roll_TSS = asin(sin(roll_TB) cos(pitch))."""
    return np.rad2deg(np.arcsin(np.sin(np.deg2rad(roll_tb)) * np.cos(np.deg2rad(pitch))))


def _nan(n: int) -> np.ndarray:
    return np.full(n, np.nan)


def _attitude(c: dict, opts: ReaderOptions, t: Telegram, pitch, roll, heave, heading) -> dict:
    """Apply the telegram's :class:`Convention` (signs, then TSS -> Tate-Bryant roll)."""
    cv = opts.convention(t.name)
    pitch = np.asarray(pitch, float)
    roll = np.asarray(roll, float)
    if cv.pitch_sign != 1.0:
        pitch = cv.pitch_sign * pitch
    if cv.roll_sign != 1.0:
        roll = cv.roll_sign * roll
    if cv.roll_definition == "tss":
        roll = tss2tate_bryant(roll, pitch)
    n = len(pitch)
    if heave is not None and cv.heave_sign != 1.0:
        heave = cv.heave_sign * heave
    return {"heading": heading if heading is not None else _nan(n), "pitch": pitch, "roll": roll,
            "heave": heave if heave is not None else _nan(n)}


def _time(c: dict, n: int, tod: str | None = "time", day: np.ndarray | None = None) -> dict:
    return {"tod": c[tod] if tod else _nan(n), "day": day if day is not None else _nan(n), "delay": 0.0}


def _hemi(v: np.ndarray, letter: np.ndarray, neg: str) -> np.ndarray:
    return np.where(letter == neg, -v, v)


# ----------------------------------------------------------------------------- converters

def _gga(c, opts, t):
    n = len(c["time"])
    out = _time(c, n)
    out.update(lat=_hemi(c["lat"], c["ns"], "S"), lon=_hemi(c["lon"], c["ew"], "W"), alt=c["alt"],
               sep=c["sep"], quality=c["quality"], hdop=c["hdop"], satellites=c["nsat"])
    # quality 0 invalid; 6 estimated (dead reckoning), 7 manual input, 8 simulator: not a measured position
    q = c["quality"]
    return out, {"invalid_status": (q == 0) | (q == 6) | (q == 7) | (q == 8)}


def _rmc(c, opts, t):
    n = len(c["time"])
    out = _time(c, n, day=c["date"])
    out.update(lat=_hemi(c["lat"], c["ns"], "S"), lon=_hemi(c["lon"], c["ew"], "W"), alt=_nan(n), sep=_nan(n),
               quality=np.where(c["status"] == "A", 1.0, 0.0))
    # NMEA 2.3 mode: E estimated (dead reckoning), M manual, S simulator, N not valid
    mode = c["mode"]
    est = (mode == "E") | (mode == "M") | (mode == "S") | (mode == "N")
    return out, {"invalid_status": (c["status"] != "A") | est}


def _zda(c, opts, t):
    n = len(c["time"])
    day, ok = _days(c["year"], c["month"], c["day"])
    return _time(c, n, day=day), {"out_of_range": ~ok}


def _gst(c, opts, t):
    out = _time(c, len(c["time"]))
    out.update(sigma_lat=c["sigma_lat"], sigma_lon=c["sigma_lon"], sigma_alt=c["sigma_alt"])
    return out, {}


def _hdt(c, opts, t):
    out = _time(c, len(c["heading"]), tod=None)
    out["heading"] = c["heading"]
    return out, {}


def _pashr(c, opts, t):
    # Applanix/Hemisphere: roll + port up (= starboard down), pitch + bow up, heave + up.
    out = _time(c, len(c["time"]))
    out.update(_attitude(c, opts, t, c["pitch"], c["roll"], c["heave"], c["heading"]))
    return out, {}


def _prdid(c, opts, t):
    # roll + heeling to starboard (= starboard down), pitch + bow up.
    out = _time(c, len(c["pitch"]), tod=None)
    out.update(_attitude(c, opts, t, c["pitch"], c["roll"], None, c["heading"]))
    return out, {}


def _tss1(c, opts, t):
    # :aabbbb shhhhxsrrrr spppp; roll 0.01 deg + port up (= starboard down); pitch 0.01 deg + bow up;
    # heave cm + up. Status letter lower case = settling.
    n = len(c["roll"])
    out = _time(c, n, tod=None)
    out.update(_attitude(c, opts, t, c["pitch"] / 100.0, c["roll"] / 100.0, c["heave"] / 100.0, None))
    status = c["status"].astype(str)
    settling = np.char.islower(status) if n else np.zeros(0, bool)
    return out, {"invalid_status": settling & (not opts.tss_accept_settling)}


def _phtro(c, opts, t):
    # Octans: pitch letter M = bow up, P = bow down; roll letter T = port up (starboard down), B = port down.
    out = _time(c, len(c["pitch"]), tod=None)
    pitch = np.where(c["pitch_dir"] == "P", -c["pitch"], c["pitch"])
    roll = np.where(c["roll_dir"] == "B", -c["roll"], c["roll"])
    out.update(_attitude(c, opts, t, pitch, roll, None, None))
    return out, {}


def _phinf(c, opts, t):
    out = _time(c, len(c["word"]), tod=None)
    out["word"] = c["word"]
    return out, {}


def _error_codes(codes: np.ndarray) -> dict[str, np.ndarray]:
    """``error_code:CODE`` masks of the records with a non-empty error code (one reason per
    code, in sorted order; the code shown escaped and at most 12 characters)."""
    codes = np.asarray(codes)
    has = codes != ""
    out: dict[str, np.ndarray] = {}
    if not has.any():
        return out
    for code in np.unique(codes[has].astype(str)):
        key = f"error_code:{printable(code, 12)}"
        m = codes == code
        out[key] = out[key] | m if key in out else m
    return out


def _filter_marks(marks: np.ndarray, opts: ReaderOptions) -> dict[str, np.ndarray]:
    """``filtered`` (F) / ``predicted`` (P) masks of a USBL software-filter field (M: measured),
    unless the options accept them."""
    out = {}
    if not opts.usbl_accept_filtered:
        out["filtered"] = marks == "F"
    if not opts.usbl_accept_predicted:
        out["predicted"] = marks == "P"
    return out


def _zero(*vals: np.ndarray) -> np.ndarray:
    """Records whose values are all exactly zero (a fix at the transceiver itself)."""
    m = vals[0] == 0
    for v in vals[1:]:
        m = m & (v == 0)
    return m


def _gaps_checks(c: dict) -> dict[str, np.ndarray]:
    """GAPS $PTSAX/$PTSAG: a depth validity 0 (no depth) is ``invalid_status``; ids -128 to -1
    are transponders GAPS does not know (``unknown_transponder``). The position validity (one
    bit per hydrophone) only has to be a hex digit: the manual says every position output is
    valid (three hydrophones are enough)."""
    ids = np.asarray(c["id"]).astype(str)
    return {"invalid_status": np.asarray(c["depth_validity"]) == "0",
            "unknown_transponder": np.char.startswith(ids, "-") if ids.size else np.zeros(0, bool)}


_HEX_DIGITS = tuple("0123456789ABCDEFabcdef")


def _usbl_out(n, tp, a, b, cc, frame, travel=None):
    return {"tp": tp, "a": a, "b": b, "c": cc, "frame": frame,
            "travel_time": travel if travel is not None else _nan(n)}


def _psimssb(c, opts, t):
    n = len(c["time"])
    out = _time(c, n)
    cs, orient = c["coord"], c["orient"]
    x, y, up = c["x"], c["y"], -c["depth"]
    frame = np.full(n, FRAME_LEVELLED, dtype=float)
    a, b = x.copy(), y.copy()
    needs = np.zeros(n, bool)
    unsupported = (cs == "P") | (cs == "R") | ((cs == "C") & (orient == "E"))
    north = (cs == "C") & (orient == "N")
    if north.any():
        if opts.psimssb_north_up_axes is None:
            needs |= north
        elif opts.psimssb_north_up_axes == "x-east":
            frame[north] = FRAME_NORTH_UP
        elif opts.psimssb_north_up_axes == "x-north":
            frame[north] = FRAME_NORTH_UP
            a[north], b[north] = y[north], x[north]
        else:
            raise ValueError(f"psimssb_north_up_axes must be 'x-east' or 'x-north', not {opts.psimssb_north_up_axes!r}")
    utm = cs == "U"
    if utm.any():
        if opts.psimssb_utm_epsg is None:
            needs |= utm
        frame[utm] = FRAME_GRID
    out.update(_usbl_out(n, c["tp"], a, b, up, frame))
    bad = _error_codes(c["error"])
    bad["invalid_status"] = c["status"] != "A"
    bad.update(_filter_marks(c["filter"], opts))
    bad["zero_fix"] = _zero(x, y, c["depth"])
    bad.update(unsupported=unsupported, needs_option=needs)
    return out, bad


def _psimsns(c, opts, t):
    n = len(c["time"])
    out = _time(c, n)
    att = _attitude(c, opts, t, c["pitch"], c["roll"], c["heave"], c["heading"])
    out.update(tp=c["tp"], heading=att["heading"], pitch=att["pitch"], roll=att["roll"])
    return out, {}


def _dated(c):
    day, ok = _days(c["year"], c["month"], c["day"])
    return day, ok


def _ptsax(c, opts, t):
    # GAPS: X + forward, Y + starboard -> conventions x = Y (starboard), y = X (forward).
    n = len(c["time"])
    day, ok = _dated(c)
    out = _time(c, n, day=day)
    needs = np.full(n, opts.ptsax_frame is None or opts.ptsax_transceiver_depth is None)
    frame = FRAME_LEVELLED if opts.ptsax_frame == "levelled" else FRAME_RAW
    if opts.ptsax_frame not in (None, "raw", "levelled"):
        raise ValueError(f"ptsax_frame must be 'raw' or 'levelled', not {opts.ptsax_frame!r}")
    z = -(c["depth"] - (opts.ptsax_transceiver_depth or 0.0))
    out.update(_usbl_out(n, c["id"], c["y"], c["x"], z, np.full(n, float(frame))))
    bad = {"out_of_range": ~ok, **_gaps_checks(c), "zero_fix": _zero(c["x"], c["y"], c["depth"])}
    bad["needs_option"] = needs
    return out, bad


def _ptsag(c, opts, t):
    n = len(c["time"])
    day, ok = _dated(c)
    out = _time(c, n, day=day)
    lat, lon = _hemi(c["lat"], c["ns"], "S"), _hemi(c["lon"], c["ew"], "W")
    out.update(_usbl_out(n, c["id"], lat, lon, -c["depth"], np.full(n, float(FRAME_GEODETIC))))
    return out, {"out_of_range": ~ok, "not_a_fix": c["id"] == "0", **_gaps_checks(c)}


def _psonlld(c, opts, t):
    n = len(c["time"])
    out = _time(c, n)
    out.update(_usbl_out(n, c["tp"], c["lat"], c["lon"], -c["depth"], np.full(n, float(FRAME_GEODETIC))))
    return out, {"invalid_status": c["status"] != "A", "zero_fix": _zero(c["lat"], c["lon"], c["depth"])}


def _usbllong(c, opts, t):
    n = len(c["x"])
    out = _time(c, n, tod=None)
    out["delay"] = c["current"] - c["measured"]
    if opts.evologics_axes == "rfu":
        a, b, cc = c["x"], c["y"], c["z"]
    elif opts.evologics_axes == "frd":
        a, b, cc = c["y"], c["x"], -c["z"]
    elif opts.evologics_axes is None:
        a, b, cc = c["x"], c["y"], c["z"]
    else:
        raise ValueError(f"evologics_axes must be 'rfu' or 'frd', not {opts.evologics_axes!r}")
    out.update(_usbl_out(n, c["address"], a, b, cc, np.full(n, float(FRAME_RAW)), c["propagation_us"] * 1e-6))
    # a propagation time of 0 is no range (the ping table needs travel times > 0)
    return out, {"out_of_range": (out["delay"] < 0) | (c["propagation_us"] <= 0),
                 "zero_fix": _zero(c["x"], c["y"], c["z"]),
                 "needs_option": np.full(n, opts.evologics_axes is None)}


def _usblangles(c, opts, t):
    n = len(c["lbearing"])
    out = _time(c, n, tod=None)
    out["delay"] = c["current"] - c["measured"]
    out.update(tp=c["address"], bearing=c["lbearing"], elevation=c["lelevation"])
    return out, {"out_of_range": out["delay"] < 0}


# ----------------------------------------------------------------------------- the built-in tables

F = Field
_TIME = F("time", "hms", required=True)
_LAT = (F("lat", "lat", required=True), F("ns", "s", required=True, choices=("N", "S")))
_LON = (F("lon", "lon", required=True), F("ew", "s", required=True, choices=("E", "W")))
_DMY = (F("day", "i", required=True, lo=1, hi=31), F("month", "i", required=True, lo=1, hi=12),
        F("year", "i", required=True, lo=1970, hi=2200))
_ANG: dict[str, Any] = dict(lo=-180.0, hi=180.0)
# GAPS: the frame number is written "#nnnnn"; the position validity is one hex digit (a bit per
# hydrophone), the depth validity 0 (none), 1 (calculated) or 2 (sensor)
_GAPS_FRAME = F("frame_no", "s")
_GAPS_VALIDITY = F("validity", "s", choices=_HEX_DIGITS)
_GAPS_DEPTH_VALIDITY = F("depth_validity", "s", choices=("0", "1", "2"))

_BUILTIN = [
    Telegram("GGA", "position", (
        _TIME, *_LAT, *_LON, F("quality", "i", required=True, lo=0, hi=9), F("nsat", "i", lo=0),
        F("hdop", "f", lo=0), F("alt", "f", required=True), F("alt_unit", "s", choices=("M",)), F("sep", "f"),
        F("sep_unit", "s", choices=("M",)), F("age", "f"), F("station", "s")), _gga, min_fields=10,
        doc="GNSS fix: UTC time, lat, lon, quality (0 invalid), satellites, HDOP, altitude above the geoid, geoid "
            "separation"),
    Telegram("RMC", "position", (
        _TIME, F("status", "s", required=True, choices=("A", "V")), *_LAT, *_LON, F("sog", "f", lo=0),
        F("cog", "f", lo=0, hi=360), F("date", "date6", required=True), F("magvar", "f"),
        F("magvar_ew", "s", choices=("E", "W")), F("mode", "s")), _rmc, min_fields=9,
        doc="GNSS position and date (ddmmyy); status V invalid"),
    Telegram("ZDA", "date", (_TIME, *_DMY, F("zone_h", "i"), F("zone_m", "i")), _zda, min_fields=4,
             doc="UTC date and time"),
    Telegram("GST", "quality", (
        _TIME, F("rms", "f", lo=0), F("smaj", "f", lo=0), F("smin", "f", lo=0), F("orient", "f"),
        F("sigma_lat", "f", lo=0), F("sigma_lon", "f", lo=0), F("sigma_alt", "f", lo=0)), _gst,
        doc="GNSS error statistics"),
    Telegram("HDT", "heading", (F("heading", "f", required=True, lo=0, hi=360), F("true", "s", choices=("T",))),
             _hdt, min_fields=1, time="none", doc="true heading"),
    Telegram("PASHR", "attitude", (
        _TIME, F("heading", "f", required=True, lo=0, hi=360), F("true", "s", choices=("T",)),
        F("roll", "f", required=True, **_ANG), F("pitch", "f", required=True, lo=-90, hi=90), F("heave", "f"),
        F("roll_acc", "f", lo=0), F("pitch_acc", "f", lo=0), F("heading_acc", "f", lo=0), F("gnss_flag", "i"),
        F("imu_flag", "i")), _pashr, min_fields=6, match="address",
        doc="attitude: roll + port up, pitch + bow up, heave + up, true heading"),
    Telegram("PRDID", "attitude", (
        F("pitch", "f", required=True, lo=-90, hi=90), F("roll", "f", required=True, **_ANG),
        F("heading", "f", required=True, lo=0, hi=360)), _prdid, match="address", time="none",
        doc="attitude: pitch + bow up, roll + heeling to starboard, heading"),
    Telegram("TSS1", "attitude", (
        F("sway_acc", "hex"), F("heave_acc", "hex"), F("heave", "signed", required=True),
        F("status", "s", required=True), F("roll", "signed", required=True, lo=-9000, hi=9000),
        F("pitch", "signed", required=True, lo=-9000, hi=9000)), _tss1, match="lead", lead=":",
        pattern=r"^:([0-9A-Fa-f]{2})([0-9A-Fa-f]{4}) ([ +-]\d{4})([A-Za-z?])([ +-]\d{4}) ([ +-]\d{4})$",
        checksum=False, time="none",
        doc="TSS1 fixed width: heave cm + up, roll 0.01 deg + port up (TSS roll), pitch 0.01 deg + bow up"),
    Telegram("PHTRO", "attitude", (
        F("pitch", "f", required=True, lo=0, hi=90), F("pitch_dir", "s", required=True, choices=("M", "P")),
        F("roll", "f", required=True, lo=0, hi=180), F("roll_dir", "s", required=True, choices=("B", "T"))),
        _phtro, match="address", time="none",
        doc="Octans roll/pitch: magnitudes with letters M bow up / P bow down, T port up / B port down"),
    Telegram("PHINF", "status", (F("word", "hex", required=True),), _phinf, match="address", time="none",
             doc="Octans status word: bit 0 heading, bit 1 roll, bit 2 pitch invalid"),
    Telegram("PSIMSSB", "usbl", (
        _TIME, F("tp", "s", required=True), F("status", "s", required=True, choices=("A", "V")), F("error", "s"),
        F("coord", "s", required=True, choices=("C", "P", "U", "R")),
        F("orient", "s", required=True, choices=("H", "N", "E")), F("filter", "s", choices=("M", "F", "P")),
        F("x", "f", required=True), F("y", "f", required=True), F("depth", "f", required=True),
        F("accuracy", "f", lo=0), F("info", "s"), F("add1", "s"), F("add2", "s")), _psimssb, min_fields=10,
        match="address", doc="Kongsberg HiPAP/APOS fix: C+H levelled head-up (X starboard, Y forward, depth down)"),
    Telegram("PSIMSNS", "usbl_att", (
        _TIME, F("tp", "s", required=True), F("transceiver", "s"), F("transducer", "s"),
        F("roll", "f", required=True, **_ANG), F("pitch", "f", required=True, lo=-90, hi=90), F("heave", "f"),
        F("heading", "f", required=True, lo=0, hi=360)), _psimsns, min_fields=8, match="address",
        doc="the roll, pitch and heading HiPAP used for a fix"),
    Telegram("PTSAX", "usbl", (
        _GAPS_FRAME, _TIME, *_DMY, F("id", "s", required=True), F("x", "f", required=True),
        F("y", "f", required=True), _GAPS_VALIDITY, F("depth", "f", required=True), _GAPS_DEPTH_VALIDITY,
        F("sensor_depth", "f")), _ptsax, min_fields=10, match="address",
        doc="Exail GAPS relative fix: X + forward, Y + starboard, depth down"),
    Telegram("PTSAG", "usbl", (
        _GAPS_FRAME, _TIME, *_DMY, F("id", "s", required=True), *_LAT, *_LON, _GAPS_VALIDITY,
        F("depth", "f", required=True), _GAPS_DEPTH_VALIDITY, F("sensor_depth", "f")), _ptsag, min_fields=13,
        match="address", doc="Exail GAPS absolute fix (id 0 is the ship)"),
    Telegram("PSONLLD", "usbl", (
        _TIME, F("tp", "s", required=True), F("status", "s", required=True, choices=("A", "V")),
        F("lat", "f", required=True, lo=-90, hi=90), F("lon", "f", required=True, lo=-180, hi=180),
        F("depth", "f", required=True), F("major", "f"), F("minor", "f"), F("direction", "f"),
        F("depth_error", "f"), F("opt1", "s"), F("opt2", "s"), F("opt3", "s"), F("opt4", "s")), _psonlld,
        min_fields=6, match="address", doc="Sonardyne absolute fix, signed decimal degrees"),
    Telegram("USBLLONG", "usbl", (
        F("current", "f", required=True), F("measured", "f", required=True), F("address", "s", required=True),
        F("x", "f", required=True), F("y", "f", required=True), F("z", "f", required=True), F("e", "f"),
        F("n", "f"), F("u", "f"), F("roll", "f"), F("pitch", "f"), F("yaw", "f"),
        F("propagation_us", "f", required=True, lo=0), F("rssi", "f"), F("integrity", "f"), F("accuracy", "f")),
        _usbllong, min_fields=13, match="literal", checksum=False, time="none",
        doc="EvoLogics fix in the device frame (X, Y, Z) and compensated (E, N, U); modem clock"),
    Telegram("USBLANGLES", "angles", (
        F("current", "f", required=True), F("measured", "f", required=True), F("address", "s", required=True),
        F("lbearing", "f", required=True), F("lelevation", "f", required=True), F("bearing", "f"),
        F("elevation", "f"), F("roll", "f"), F("pitch", "f"), F("yaw", "f"), F("rssi", "f"), F("integrity", "f"),
        F("accuracy", "f")), _usblangles, min_fields=5, match="literal", checksum=False, time="none",
        doc="EvoLogics bearing/elevation only (no range: kept, not turned into fixes)"),
]
for _t in _BUILTIN:
    register_telegram(_t)
del _t
