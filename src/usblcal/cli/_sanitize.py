"""What the command line echoes from data, made safe for a terminal.

Labels, file names, transponder codes and error messages come from the user's files: an
ANSI escape sequence or a carriage return in one would otherwise reach the terminal and
recolour, move the cursor, hide or overwrite text. :func:`printable` writes every
control or format character (C0 and C1 controls including ESC, DEL, bidirectional
overrides, zero-width characters, line and paragraph separators) as a visible
``\\xNN`` / ``\\uNNNN`` escape. ``main`` routes everything the CLI prints through
:class:`SanitizedStream`, so no printing path can forget it.
"""

from __future__ import annotations

import io
import logging
import os
import sys

from .. import _text

__all__ = ["printable", "write_encodable", "SanitizedStream", "SanitizedStderrHandler"]


def printable(text, newlines: bool = True) -> str:
    """``text`` (any object, through ``str``) with every non-printable character escaped
    (:func:`usblcal._text.printable`, unbounded).

    Tabs and spaces stay; newlines stay when ``newlines`` (the default, for whole lines of
    output; use False for a single field such as a label, so it cannot start a fake line)."""
    s = str(text)
    if s.isprintable():
        return s
    if not newlines:
        return "\t".join(_text.printable(part, max_chars=None) for part in s.split("\t"))
    return _text.printable_lines(s)


def write_encodable(stream, text: str) -> None:
    """Write ``text`` to ``stream``; a character that the stream's encoding cannot hold
    (a label ``測線1`` on a cp1252 console) is written as a backslash escape (``\\u6e2c``),
    never a codec error that would stop the run and lose its file outputs."""
    try:
        stream.write(text)
    except UnicodeEncodeError:
        enc = getattr(stream, "encoding", None) or "ascii"
        stream.write(text.encode(enc, "backslashreplace").decode(enc, "replace"))


class SanitizedStream(io.TextIOBase):
    """A text stream writing :func:`printable` text to ``raw``."""

    def __init__(self, raw):
        self.raw = raw
        self.closed_by_reader = False

    def _reader_gone(self) -> None:
        """The reader of a pipe went away (``usblcal ... | head``): the messages stop, the
        run goes on and still writes its files. The stream is pointed at /dev/null so the
        interpreter's final flush does not complain."""
        self.closed_by_reader = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self.raw.fileno())
            os.close(devnull)
        except (OSError, AttributeError, ValueError, io.UnsupportedOperation):
            pass

    def write(self, s: str) -> int:
        if not self.closed_by_reader:
            try:
                write_encodable(self.raw, printable(s))
            except BrokenPipeError:
                self._reader_gone()
        return len(s)

    def flush(self) -> None:
        if not self.closed_by_reader:
            try:
                self.raw.flush()
            except BrokenPipeError:
                self._reader_gone()

    def writable(self) -> bool:
        return True

    def isatty(self) -> bool:
        return bool(getattr(self.raw, "isatty", lambda: False)())

    def fileno(self) -> int:
        return self.raw.fileno()

    @property
    def encoding(self):  # type: ignore[override]  # typeshed: a plain attribute; io's own classes make it a property
        return getattr(self.raw, "encoding", "utf-8")


class SanitizedStderrHandler(logging.Handler):
    """A logging handler writing :func:`printable` records to the current ``sys.stderr``."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            write_encodable(sys.stderr, printable(self.format(record)) + "\n")
        except Exception:
            self.handleError(record)
