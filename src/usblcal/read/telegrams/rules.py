"""What the log reader converts and checks, defined once for both engines.

Both engines read every field by :data:`KINDS` (its conversion, and what the compiled scanner
does with it) and reject a line for the reasons of :func:`framing_rejections`,
:func:`sentence_rejections` and :data:`FIELD_REASONS`, in that order (a line is counted under
the first it fails). The compiled scanner (``_scan.c``) gets this module's tables when
:mod:`engine_compiled` imports it (``_scan.configure``): the names of its field operations by
the codes Python gives them (:data:`SCANNER_OPS`), the limits of the hhmmss and ddmm
conversions, the bits of its per-line flags and how many fields have bits in its masks; the
telegram registry's field specs and addresses follow at each read (``engine_compiled``). The
scanner implements the same operations, in the same floating-point order, as
:func:`tables._by_kind` (``-ffp-contract=off``).
"""

from __future__ import annotations

import numpy as np

from .spec import KINDS, Field, Kind, Telegram

__all__ = ["Kind", "KINDS", "SCANNER_OPS", "SCANNER_CONVERTS", "MASK_FIELDS", "CHOICES_MAX", "CHOICE_BYTES",
           "HMS_LIMITS", "DDMM_MINUTES", "FLAG_BLANK", "FLAG_LAYOUT_BAD", "FLAG_HAS_CK", "FLAG_CK_OK", "FLAGS",
           "LINE_REASONS", "FIELD_REASONS", "scanner_op", "scanner_final", "scanner_choices", "field_masks",
           "framing_rejections", "sentence_rejections", "scanner_config", "MAX_LINE", "too_long"]


#: The compiled scanner's field operations; a field spec's code is the index here (the
#: scanner is told these names at import and maps them to what it implements).
SCANNER_OPS = ("none", "number", "text", "whole", "hms", "ddmm", "raw")
#: Operations whose result is final: the number converted and checked by the scanner.
SCANNER_CONVERTS = ("number", "whole", "hms", "ddmm")
#: Fields with a bit in the scanner's per-line masks (empty, bad, out of range): a uint32's.
MASK_FIELDS = 32
#: Choice lists the scanner checks: at most this many choices of at most this many ASCII bytes.
CHOICES_MAX = 4
CHOICE_BYTES = 8

#: hhmmss.sss: the largest hour, the largest minute, and the bound the seconds must stay below
#: (61: a leap second is read).
HMS_LIMITS = (23.0, 59.0, 61.0)
#: ddmm.mmmm: the bound the minutes must stay below.
DDMM_MINUTES = 60.0

#: Per-line flags of the compiled scanner (its ``flags`` and ``known_flags`` arrays).
FLAG_BLANK = 1        # an empty line (counted blank, not bad)
FLAG_LAYOUT_BAD = 2   # no logger prefix of the layout's k spaces: ``layout``
FLAG_HAS_CK = 4       # a $/! sentence ending in *hh
FLAG_CK_OK = 8        # ... whose checksum matches
FLAGS = {"blank": FLAG_BLANK, "layout_bad": FLAG_LAYOUT_BAD, "has_checksum": FLAG_HAS_CK,
         "checksum_ok": FLAG_CK_OK}

#: The longest line read (bytes, a trailing CR excluded); a longer one is ``line_too_long``,
#: not read at all (the framing keeps only its first MAX_LINE + 1 bytes).
MAX_LINE = 1 << 16

#: The reasons a line is rejected for before its fields are read, in the order they are
#: checked (:func:`framing_rejections`, then per telegram :func:`sentence_rejections`);
#: ``line_too_long`` excludes every other reason (such a line is not read).
LINE_REASONS = ("layout", "bad_timestamp", "unknown", "no_checksum", "checksum", "truncated", "line_too_long")
#: The reasons a field is rejected for (:func:`field_masks`; the scanner's bad, empty (of a
#: required field) and range bits), before the converter's own reasons.
FIELD_REASONS = ("bad_field", "missing_field", "out_of_range")

def scanner_op(f: Field | None, j: int) -> str:
    """What the compiled scanner does with field j of a telegram (None: no such field): past
    the masks' fields a number is only parsed (``raw``), its checks are Python's."""
    if f is None:
        return "none"
    op = KINDS[f.kind].scanner
    return "raw" if j >= MASK_FIELDS and op != "text" else op


def scanner_final(f: Field | None, j: int) -> bool:
    """Whether the scanner's result for field j is final: its number converted and checked (and
    its range, lo/hi, checked), or its text kept (and its choices checked, if short), as the
    kind's conversion says; else Python finishes it (hex, signed, date6, numbers past the
    masks' fields)."""
    return f is not None and scanner_op(f, j) == KINDS[f.kind].conversion


def scanner_choices(f: Field) -> bool:
    """Whether the scanner checks this text field's choices (short lists of short ASCII texts)."""
    return (f.kind == "s" and f.choices is not None and bool(f.choices) and len(f.choices) <= CHOICES_MAX
            and all(len(c) <= CHOICE_BYTES and c.isascii() for c in f.choices))


def field_masks(n: int) -> dict[str, np.ndarray]:
    """Empty row masks of :data:`FIELD_REASONS`, for the field checks to set."""
    return {r: np.zeros(n, bool) for r in FIELD_REASONS}


def too_long(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Lines longer than :data:`MAX_LINE` (``line_too_long``; neither engine reads them)."""
    return (ends - starts) > MAX_LINE


def framing_rejections(blank: np.ndarray, layout_bad: np.ndarray, stamp_bad: np.ndarray, tel: np.ndarray,
                       long: np.ndarray | None = None) -> tuple[list[tuple[str, np.ndarray]], np.ndarray]:
    """The lines of a chunk rejected by their framing, as (reason, line indices) pairs (no
    logger prefix, an unreadable logger stamp, an unknown telegram; ``long``: lines too long
    to read, which have none of the other marks), and the usable lines' mask (blank lines are
    neither)."""
    usable = ~blank & ~layout_bad & ~stamp_bad
    out = []
    if long is not None and long.any():
        usable &= ~long
        out.append(("line_too_long", np.flatnonzero(long)))
    return out + [("layout", np.flatnonzero(layout_bad)), ("bad_timestamp", np.flatnonzero(stamp_bad)),
                  ("unknown", np.flatnonzero(usable & (tel < 0)))], usable


def sentence_rejections(t: Telegram, ok: np.ndarray, has_ck: np.ndarray, ck_ok: np.ndarray,
                        n_data: np.ndarray) -> tuple[list[tuple[str, np.ndarray]], np.ndarray]:
    """Rows of telegram t rejected before their fields are read, as (reason, row mask) pairs:
    ``ok`` marks the candidate rows; has_ck / ck_ok / n_data: whether each row has a ``*hh``
    checksum, whether it matches, its data fields. Returns the pairs and the rows left."""
    out = []
    if t.checksum:
        out.append(("no_checksum", ok & ~has_ck))
        out.append(("checksum", ok & has_ck & ~ck_ok))
        ok = ok & ck_ok
    if t.pattern is None:
        trunc = ok & (n_data < t.n_min)
        out.append(("truncated", trunc))
        ok = ok & ~trunc
    return out, ok


def scanner_config() -> dict:
    """The tables the compiled scanner is configured with at import (``_scan.configure``)."""
    return {"ops": SCANNER_OPS, "hms_limits": HMS_LIMITS, "ddmm_minutes": DDMM_MINUTES, "flags": FLAGS,
            "mask_fields": MASK_FIELDS, "choices_max": CHOICES_MAX, "choice_bytes": CHOICE_BYTES,
            "max_line": MAX_LINE}
