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
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["MAX_ECHO_CHARS", "printable", "printable_lines", "quoted", "shown_list"]

#: Default bound on the characters of one echoed value.
MAX_ECHO_CHARS = 80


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
