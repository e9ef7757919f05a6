"""The declarative vocabulary of a telegram: the field kinds (:data:`KINDS`, how each is read),
a :class:`Field`, a :class:`Telegram` table, and the reader's per-telegram settings
(:class:`ReaderOptions`, :class:`Convention`).

:mod:`.rules` (what is converted and checked) and :mod:`.tables` (the registry and the
parsing) both build on it; each re-exports the names it used to hold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from .checks import check_number

__all__ = ["Kind", "KINDS", "Field", "Convention", "DEFAULT_CONVENTIONS", "ReaderOptions", "Converter", "Telegram"]


@dataclass(frozen=True)
class Kind:
    """How one field kind (``Field.kind``) is read.

    conversion: what its text becomes: ``number`` (a float), ``whole`` (a whole number, else
    bad_field), ``hms`` (hhmmss.sss -> seconds of day), ``ddmm`` ([d]ddmm.mmmm -> degrees, at
    most ``degrees_max``), ``ddmmyy`` (-> days since 1970-01-01), ``hex`` (a hexadecimal
    integer), ``signed`` (a number whose sign may be a space), ``text`` (as is; one of the
    field's choices if it has them). scanner: what the compiled scanner does with such a field
    among the first :data:`.rules.MASK_FIELDS` (one of :data:`.rules.SCANNER_OPS`): ``text`` keeps the
    text (and checks short choice lists), ``raw`` parses the number and leaves its conversion to
    Python, the others convert and check it as ``conversion`` says.
    """

    conversion: str
    scanner: str
    degrees_max: float | None = None


#: Every field kind, by the name a :class:`Field` gives.
KINDS: dict[str, Kind] = {
    "f": Kind("number", "number"),
    "i": Kind("whole", "whole"),
    "s": Kind("text", "text"),
    "hms": Kind("hms", "hms"),
    "lat": Kind("ddmm", "ddmm", 90.0),
    "lon": Kind("ddmm", "ddmm", 180.0),
    "hex": Kind("hex", "text"),
    "date6": Kind("ddmmyy", "raw"),
    "signed": Kind("signed", "text"),
}


@dataclass(frozen=True)
class Field:
    """One field of a telegram.

    kind: ``f`` float, ``i`` integer, ``s`` text (``choices`` restricts it), ``hms``
    hhmmss.sss time of day (-> seconds), ``lat``/``lon`` ddmm.mmmm / dddmm.mmmm (->
    degrees), ``hex`` hexadecimal integer, ``date6`` ddmmyy (-> days since 1970),
    ``signed`` a number whose sign is a leading space, + or - (fixed-width telegrams).
    ``lo``/``hi``: valid range after parsing (out_of_range otherwise).
    """

    name: str
    kind: str = "f"
    required: bool = False
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"field {self.name!r}: kind {self.kind!r} is not one of {tuple(KINDS)}")


@dataclass(frozen=True)
class Convention:
    """Sign and roll-definition settings of one attitude telegram (converted at the reader).

    roll_sign / pitch_sign / heave_sign multiply the logged values *after* the
    telegram's documented conversion into conventions.md (so the defaults are +1);
    roll_definition is ``"tss"`` (roll measured from the horizontal,
    roll_TSS = asin(sin(roll_TB) cos(pitch))) or ``"tate-bryant"`` (about the pitched
    forward axis, the convention of C_nb).
    """

    roll_definition: str = "tate-bryant"
    roll_sign: float = 1.0
    pitch_sign: float = 1.0
    heave_sign: float = 1.0

    def __post_init__(self) -> None:
        if self.roll_definition not in ("tss", "tate-bryant"):
            raise ValueError(f"roll_definition must be 'tss' or 'tate-bryant', not {self.roll_definition!r}")
        for name in ("roll_sign", "pitch_sign", "heave_sign"):
            v = getattr(self, name)
            if isinstance(v, bool) or v not in (1, -1):
                raise ValueError(f"{name} must be 1 or -1, not {v!r}")


#: Defaults per telegram: TSS1 is documented with TSS roll; the others Tate-Bryant.
DEFAULT_CONVENTIONS = {"TSS1": Convention("tss")}


@dataclass
class ReaderOptions:
    """Per-telegram settings of the readers, including every unconfirmed choice.

    Unconfirmed items (docs/field-reference.md) default to ``None``: records that need them are
    counted under ``needs_option`` until the option is set.

    conventions: telegram name -> :class:`Convention` (overrides DEFAULT_CONVENTIONS).
    psimssb_north_up_axes: ``"x-east"`` or ``"x-north"`` for $PSIMSSB orientation N.
    psimssb_utm_epsg: EPSG code of $PSIMSSB coordinate system U (absolute UTM) fixes.
    ptsax_frame: ``"raw"`` or ``"levelled"``: whether $PTSAX X/Y/depth are motion-compensated.
    ptsax_transceiver_depth: depth of the GAPS array (m, down +): z = -(depth - this).
    evologics_axes: ``"rfu"`` (x right/starboard, y forward, z up) or ``"frd"`` (x
    forward, y right, z down) for the USBLLONG device frame X, Y, Z.
    tss_accept_settling: accept TSS1 records whose status letter is lower case (settling).
    usbl_accept_filtered / usbl_accept_predicted: accept USBL fixes the system marks as
    filtered (smoothed, lagging the measurement) / predicted (no measurement at all); by
    default they are refused (``filtered`` / ``predicted``), see docs/ingest.md.
    """

    conventions: dict[str, Convention] = field(default_factory=dict)
    psimssb_north_up_axes: str | None = None
    psimssb_utm_epsg: int | None = None
    ptsax_frame: str | None = None
    ptsax_transceiver_depth: float | None = None
    evologics_axes: str | None = None
    tss_accept_settling: bool = False
    usbl_accept_filtered: bool = False
    usbl_accept_predicted: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (("psimssb_north_up_axes", ("x-east", "x-north")), ("ptsax_frame", ("raw", "levelled")),
                              ("evologics_axes", ("rfu", "frd"))):
            v = getattr(self, name)
            if v is not None and v not in allowed:
                raise ValueError(f"{name} must be one of {allowed} (or None), not {v!r}")
        if self.psimssb_utm_epsg is not None:
            self.psimssb_utm_epsg = int(check_number("psimssb_utm_epsg", self.psimssb_utm_epsg, "epsg"))
        if self.ptsax_transceiver_depth is not None:
            self.ptsax_transceiver_depth = check_number("ptsax_transceiver_depth", self.ptsax_transceiver_depth)
        for name in ("tss_accept_settling", "usbl_accept_filtered", "usbl_accept_predicted"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, not {getattr(self, name)!r}")
        for k, cv in self.conventions.items():
            if not isinstance(cv, Convention):
                raise ValueError(f"conventions[{k!r}] must be a Convention, not {cv!r}")

    def convention(self, name: str) -> Convention:
        """The sign and roll convention of telegram ``name``: the given one, else its default."""
        return self.conventions.get(name, DEFAULT_CONVENTIONS.get(name, Convention()))


#: A telegram's converter: (its fields, the reader's options, the telegram) -> (the record, its flags).
Converter = Callable[[dict, ReaderOptions, "Telegram"], tuple[dict, dict]]


@dataclass(frozen=True)
class Telegram:
    """A telegram's declarative table.

    name: registry key (``"GGA"``, ``"PSIMSSB"``, ...). kind: see the module docstring.
    fields: the data fields after the address, in order. min_fields: how many must be
    present (default all). match: ``"talker"`` (``$`` + any 2-letter talker + name),
    ``"address"`` (``$`` + name), ``"literal"`` (name without ``$``, e.g. USBLLONG) or
    ``"lead"`` (the line starts with ``lead``; ``pattern`` splits it). checksum: whether
    ``*hh`` is required. time: ``"tod"`` (a time-of-day field), ``"none"`` (logger time).
    """

    name: str
    kind: str
    fields: tuple[Field, ...]
    convert: Converter
    min_fields: int | None = None
    match: str = "talker"
    checksum: bool = True
    pattern: str | None = None
    lead: str | None = None
    time: str = "tod"
    doc: str = ""

    @property
    def n_min(self) -> int:
        return len(self.fields) if self.min_fields is None else self.min_fields
