"""Checks of a command's input and output paths, run by ``main`` before the command reads
anything.

Every argument typed :class:`~usblcal.cli._args.InputPath` is an input; every
:class:`~usblcal.cli._args.OutputPath` or :class:`~usblcal.cli._args.OutputDir` an output;
a command module adds the paths its options do not type through ``paths(args)`` (returning
``(inputs, outputs)`` as lists of ``(label, path)``). Refused, with a message naming the
options and files:

- an output that is an input: the same path, the same file through a symbolic or hard
  link (compared by resolved path and by device and inode);
- two outputs of one run naming the same file (a CSV table's run-stamp side file counts
  as an output too), or two outputs going to standard output;
- an output that is not a regular file (a directory, device, FIFO), lies under a file, or
  whose directory cannot be written; an output folder that is a file.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._io import OutputError, check_output_target, sidecar_path
from ._args import InputPath, OutputDir, OutputPath
from ._errors import UsageError

__all__ = ["declared_paths", "check_paths", "side_files"]


def _label(action) -> str:
    if action.option_strings:
        return max(action.option_strings, key=len)
    return str(action.metavar) if isinstance(action.metavar, str) else action.dest.upper()


def _flatten(v):
    if isinstance(v, (list, tuple, set)):
        for x in v:
            yield from _flatten(x)
    elif isinstance(v, dict):
        for x in v.values():
            yield from _flatten(x)
    else:
        yield v


def declared_paths(parser, args) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """(inputs, outputs) as (label, path) from the typed arguments and the command's ``paths``."""
    inputs: list[tuple[str, str]] = []
    outputs: list[tuple[str, str]] = []
    for action in parser._actions:
        for v in _flatten(getattr(args, action.dest, None)):
            if isinstance(v, InputPath):
                inputs.append((_label(action), v))
            elif isinstance(v, (OutputPath, OutputDir)):
                outputs.append((_label(action), v))
    hook = getattr(getattr(args, "_cmd", None), "paths", None)
    if hook is not None:
        extra_in, extra_out = hook(args)
        inputs += list(extra_in)
        outputs += list(extra_out)
    return inputs, outputs


def side_files(label: str, path: str) -> list[tuple[str, str]]:
    """The files an output of ``label`` writes besides itself: a CSV table's run-stamp side file."""
    if getattr(path, "table", False) and Path(path).suffix.lower() not in (".parquet", ".pq"):
        return [(f"{label} (its run-stamp file)", str(sidecar_path(path)))]
    return []


def _stat(path: str):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _input_files(path: str) -> list[str]:
    """The files an input names: exactly that path (readers never expand patterns)."""
    return [path]


def _check_dir(label: str, d: str) -> None:
    p = Path(d)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{label} {d}: it exists and is not a directory")
    a = p
    while not a.exists() and a != a.parent:
        a = a.parent
    if not a.is_dir():
        raise OutputError(f"{label} {d}: {a} is not a directory")
    if not os.access(a, os.W_OK | os.X_OK):
        raise OutputError(f"{label} {d}: the directory {a} is not writable")


def check_paths(parser, args) -> None:
    """Raise OutputError (or UsageError) for the first path problem (module docstring)."""
    inputs, outputs = declared_paths(parser, args)
    files: list[tuple[str, str, str, tuple | None]] = []     # label, given path, resolved target, (dev, ino)
    to_stdout = []
    for label, p in outputs:
        if isinstance(p, OutputDir):
            _check_dir(label, p)
            continue
        if getattr(p, "is_stdout", False):
            to_stdout.append(label)
            continue
        try:
            target = check_output_target(p)
        except OutputError as exc:
            raise OutputError(f"{label}: {exc}") from None
        files.append((label, p, str(target), _stat(str(target))))
        for side_label, side in side_files(label, p):       # (written beside the path given, as the writer does)
            real = os.path.realpath(side)
            files.append((side_label, real, real, _stat(real)))
    if len(to_stdout) > 1:
        raise UsageError(f"{' and '.join(to_stdout)} both go to standard output ('-'): give one of them a file name")
    for i, (l1, p1, t1, s1) in enumerate(files):
        for l2, p2, t2, s2 in files[i + 1:]:
            if t1 == t2 or (s1 is not None and s1 == s2):
                raise UsageError(f"{l1} {p1} and {l2} {p2} are the same file: one run cannot write both there")
    from_stdin = [label for label, p in inputs if getattr(p, "is_stdin", False)]
    if len(from_stdin) > 1:
        raise UsageError(f"{' and '.join(from_stdin)} both read standard input ('-'): give one of them a file name")
    for li, pi in inputs:
        if getattr(pi, "is_stdin", False):
            continue
        for f in _input_files(pi):
            real, ident = os.path.realpath(f), _stat(f)
            for lo, po, to, so in files:
                if to == real or (ident is not None and ident == so):
                    how = "" if os.path.abspath(po) == os.path.abspath(f) else " (the same file through a link)"
                    raise UsageError(f"refusing to write {lo} {po}: it is the input {li} {f}{how}; "
                                     "input files are only read, give the output another name")
