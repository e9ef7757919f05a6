"""Output helpers shared by the sub-commands: files through ``usblcal._io`` (whole or not at
all, stamped with the run id), ``-`` to standard output for text outputs."""

from __future__ import annotations

import sys

from .._io import csv_safe, json_text, write_json_atomic, write_table_atomic, write_text_atomic

__all__ = ["print_warnings_and_write_json", "write_json", "write_text", "write_table", "shown", "shown_input",
           "truth_path", "set_data_stream"]

_DATA = None


def set_data_stream(stream) -> None:
    """Where ``-`` outputs go (the real standard output; ``main`` sets it)."""
    global _DATA
    _DATA = stream


def _stdout(path) -> bool:
    return bool(getattr(path, "is_stdout", False))


def _emit(text: str) -> None:
    from ._sanitize import write_encodable
    stream = _DATA if _DATA is not None else sys.stdout
    write_encodable(stream, text)
    stream.flush()


def shown(path) -> str:
    """How messages name an output: its path, or 'standard output' for '-'."""
    return "standard output" if _stdout(path) else str(path)


def shown_input(path) -> str:
    """How messages name an input: its path, or 'standard input' for '-'."""
    return "standard input" if getattr(path, "is_stdin", False) else str(path)


def write_json(path, obj, *, stamp: bool = True) -> None:
    """``obj`` as JSON (stamped with the run id) to the file ``path`` or to standard output."""
    if _stdout(path):
        _emit(json_text(obj, stamp=stamp, name="standard output"))
    else:
        write_json_atomic(path, obj, stamp=stamp)


def write_text(path, text: str) -> None:
    """Write ``text`` to the file ``path`` whole or not at all (``-``: to standard output)."""
    if _stdout(path):
        _emit(text)
    else:
        write_text_atomic(path, text)


def write_table(df, path) -> None:
    """A table to CSV/Parquet by suffix (stamped, ``usblcal._io.write_table_atomic``) or, for
    '-', CSV to standard output."""
    if _stdout(path):
        _emit(csv_safe(df).write_csv())
    else:
        write_table_atomic(df, path)


def print_warnings_and_write_json(args, warnings: list[str], result) -> None:
    """Print ``warnings`` and write ``result`` (a dict, or ``result.to_dict()``) to ``--json``
    (calibrate and boxin)."""
    for w in warnings:
        print(f"warning: {w}")
    if args.json:
        write_json(args.json, result if isinstance(result, dict) else result.to_dict())
        print(f"\nwrote {shown(args.json)}")


def truth_path(out) -> str:
    """The default truth JSON of a table OUT: OUT with .truth.json."""
    return str(out).rsplit(".", 1)[0] + ".truth.json"
