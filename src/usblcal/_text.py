"""Text from input files made safe to echo in messages: control characters escaped, length bounded.

A line label, a column name, a cell or a file name comes from the user's file and may hold
anything: an ANSI escape sequence (``\\x1b[2J`` clears the terminal), a carriage return that
overwrites the start of the message, a right-to-left override that reorders it, or a
megabyte of text. Every message that echoes such text passes it through :func:`printable`
(library and CLI alike), so what the user sees is what the file holds, escaped.

>>> printable("L1\\x1b[31m")
'L1\\\\x1b[31m'
>>> printable("x" * 100, max_chars=10)
'xxxxxxxxxx... (90 more characters)'
>>> shown_list(["a", "b", "c"], max_items=2)
"['a', 'b', ... (1 more)]"

A number in a report or a table is written by :func:`number`, one placeholder
(:data:`MISSING`) for a value that is missing or not finite.

A text cell of a CSV table usblcal writes may hold text from the user's files (an error
message, a name); :func:`formula_safe` keeps a spreadsheet from running it as a formula.

>>> formula_safe("=SUM(A1:A9)"), formula_safe("-1.5"), formula_safe("-x")
("'=SUM(A1:A9)", '-1.5', "'-x")
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable
from typing import TypeGuard

__all__ = ["MAX_ECHO_CHARS", "ZERO_WIDTH", "BLANKS", "stripped", "comma_fields", "printable", "printable_lines",
           "quoted", "shown_list", "formula_safe", "FORMULA_LEADS", "MISSING", "number", "is_finite_number"]

#: Default bound on the characters of one echoed value.
MAX_ECHO_CHARS = 80
#: Characters that show nothing and are not white space: zero-width space, non-joiner and
#: joiner, word joiner, byte-order mark (zero-width no-break space), Mongolian vowel separator.
ZERO_WIDTH = "\u200b\u200c\u200d\u2060\ufeff\u180e"
#: What is stripped from both ends of a field of a table or of a comma list: Unicode white
#: space (what ``str.strip()`` strips) and :data:`ZERO_WIDTH`. A field of only these is empty.
#: The one set both for Python and for polars' ``str.strip_chars``, so the two agree.
BLANKS = ("\t\n\x0b\x0c\r\x1c\x1d\x1e\x1f \x85\xa0\u1680\u2000\u2001\u2002\u2003\u2004\u2005\u2006\u2007"
          "\u2008\u2009\u200a\u2028\u2029\u202f\u205f\u3000" + ZERO_WIDTH)


def stripped(text: str) -> str:
    """``text`` without :data:`BLANKS` at either end (empty when it holds nothing visible).

    >>> stripped(" \u200b L1\ufeff ")
    'L1'
    """
    return text.strip(BLANKS)


def comma_fields(text: str, sep: str = ",") -> list[str]:
    """The fields of a comma list (a command-line option), each :func:`stripped`: a field of
    only spaces or zero-width characters is empty (``""``), as a blank one is.

    >>> comma_fields("1, \u200b2,\u2060")
    ['1', '2', '']
    """
    return [stripped(p) for p in text.split(sep)]


def _escape(ch: str) -> str:
    o = ord(ch)
    if ch == "\n":
        return "\\n"
    if ch == "\r":
        return "\\r"
    if ch == "\t":
        return "\\t"
    if o < 0x100:
        return f"\\x{o:02x}"
    if o < 0x10000:
        return f"\\u{o:04x}"
    return f"\\U{o:08x}"


def printable(value: object, max_chars: int | None = MAX_ECHO_CHARS) -> str:
    """``str(value)`` with every character that is not printable escaped, cut to ``max_chars``.

    Escaped: C0 and C1 control characters (ESC, CR, LF, TAB, NUL, ...), DEL, and the other
    characters Python does not call printable (format characters such as the bidirectional
    overrides and zero-width spaces, separators other than the space, unassigned and
    surrogate code points), written as ``\\n``, ``\\r``, ``\\t``, ``\\xNN``, ``\\uNNNN`` or
    ``\\UNNNNNNNN``. Printable text, including non-ASCII letters, is kept as it is. When the
    result would be longer than ``max_chars`` characters (``None``: no bound) it is cut
    there and ``... (N more characters)`` says how many characters of the value were left out.
    """
    s = value if isinstance(value, str) else str(value)
    if max_chars is not None and len(s) > max_chars:
        head, rest = s[:max_chars], len(s) - max_chars
    else:
        head, rest = s, 0
    out = head if head.isprintable() else "".join(c if c.isprintable() else _escape(c) for c in head)
    if max_chars is not None and len(out) > max_chars:    # escapes lengthen the text
        keep = 0
        used = 0
        for c in head:
            piece = c if c.isprintable() else _escape(c)
            if used + len(piece) > max_chars:
                break
            used += len(piece)
            keep += 1
        out = "".join(c if c.isprintable() else _escape(c) for c in head[:keep])
        rest += len(head) - keep
    return f"{out}... ({rest} more characters)" if rest else out


def printable_lines(value: object) -> str:
    """``str(value)`` with every non-printable character escaped (:func:`printable`,
    unbounded) except the newlines and tabs that lay out text: for whole lines of output
    and multi-line text (a report's notes) alike. A NUL, ESC or bidirectional override
    never reaches a terminal, an HTML page or a figure's text."""
    s = value if isinstance(value, str) else str(value)
    if s.isprintable():
        return s
    return "\n".join("\t".join(printable(part, max_chars=None) for part in line.split("\t"))
                     for line in s.split("\n"))


def quoted(value: object, max_chars: int | None = MAX_ECHO_CHARS) -> str:
    """:func:`printable` in single quotes: ``'L1'``; ``None`` is shown as ``an empty value``."""
    if value is None:
        return "an empty value"
    return f"'{printable(value, max_chars)}'"


def shown_list(values: Iterable[object], max_items: int = 10, max_chars: int | None = MAX_ECHO_CHARS) -> str:
    """A list of values for a message: each :func:`quoted`, at most ``max_items`` of them,
    then ``... (N more)``."""
    vals = list(values)
    shown = [quoted(v, max_chars) for v in vals[:max_items]]
    if len(vals) > max_items:
        shown.append(f"... ({len(vals) - max_items} more)")
    return "[" + ", ".join(shown) + "]"


#: What a cell may not start with, or a spreadsheet takes it as a formula (OWASP's rule for CSV injection).
FORMULA_LEADS = ("=", "+", "-", "@", "\t", "\r")
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")


def formula_safe(text: str) -> str:
    """``text`` with a single quote in front when it starts with one of FORMULA_LEADS
    (``=``, ``+``, ``-``, ``@``, tab, carriage return), so a spreadsheet shows it as text
    instead of running it; a plain decimal number (``-1.5``, ``+2e3``) is left as it is."""
    if text.startswith(FORMULA_LEADS) and not _NUMBER.fullmatch(text):
        return "'" + text
    return text


#: What a report, a console table or a study table shows for a value that is missing, not a
#: number or not finite (None, NaN, an infinity, a boolean): an en dash, the same everywhere.
MISSING = "\u2013"


def is_finite_number(value: object) -> TypeGuard[float]:
    """Whether ``value`` is a finite real number: an int or a float (numpy's too), not a
    boolean, not NaN or an infinity.

    >>> is_finite_number(1.5), is_finite_number(3), is_finite_number(True), is_finite_number(float("inf"))
    (True, True, False, False)
    """
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value)


def number(value: object, decimals: int = 4, *, spec: str | None = None) -> str:
    """A number as a table or a report shows it: fixed-point with ``decimals`` decimals, or in
    the format ``spec`` when given (e.g. ``"+.4f"``, ``".3g"``); :data:`MISSING` for a value
    that is missing or not a finite number (None, NaN, an infinity, a boolean, text).

    >>> number(1.23456), number(2, 1), number(-0.5, spec="+.2f"), number(float("nan")), number(None)
    ('1.2346', '2.0', '-0.50', '–', '–')
    """
    if not is_finite_number(value):
        return MISSING
    return format(float(value), spec if spec is not None else f".{int(decimals)}f")
