"""Checks on a log file as a whole, before its lines are read: what it is, if it is not a
text telegram log (UTF-16, CR line endings, gzip), and the same file given twice.

Each of these used to end in a misleading message far from its cause ("no USBL fixes in
these logs", "time does not increase"); now the error names the file and what was found,
and how to convert it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from .errors import LogError, printable

__all__ = ["HEAD_BYTES", "check_text_log", "check_distinct"]

#: How much of a file's start is looked at.
HEAD_BYTES = 1 << 16

_UTF8_BOM = b"\xef\xbb\xbf"


def check_text_log(head: bytes, name: str) -> int:
    """Raise :class:`LogError` (naming ``name``) if ``head``, a file's first bytes, is not the
    start of a text telegram log; else return how many bytes to skip (3 for a UTF-8
    byte-order mark, else 0)."""
    if not head:
        return 0
    q = printable(Path(name).name)
    if head.startswith((b"\xff\xfe", b"\xfe\xff")) or _utf16_pattern(head):
        raise LogError(f"the file looks like UTF-16 text (a byte-order mark or every other byte NUL), not "
                       f"the ASCII of a telegram log: convert it first, e.g. iconv -f UTF-16 -t ASCII//TRANSLIT "
                       f"'{q}' > '{q}.txt'", path=name)
    if head.startswith(b"\x1f\x8b"):
        raise LogError(f"the file is gzip-compressed: decompress it first, e.g. gunzip -c '{q}' > '{q}.txt'",
                       path=name)
    body = head[len(_UTF8_BOM):] if head.startswith(_UTF8_BOM) else head
    if b"\n" not in body and b"\r" in body:
        n_cr = body.count(b"\r")
        raise LogError(f"the file uses CR line endings (no LF in its first {len(body)} bytes, {n_cr} CR): "
                       f"convert it first, e.g. tr '\\r' '\\n' < '{q}' > '{q}.lf'", path=name)
    return len(_UTF8_BOM) if head.startswith(_UTF8_BOM) else 0


def _utf16_pattern(head: bytes) -> bool:
    """Every other byte NUL (ASCII text in UTF-16 without a byte-order mark)."""
    s = head[:4096]
    if len(s) < 16:
        return False
    even, odd = s[0::2], s[1::2]
    z_even, z_odd = even.count(0) / len(even), odd.count(0) / len(odd)
    return max(z_even, z_odd) > 0.4 and min(z_even, z_odd) < 0.05


def check_distinct(paths: list[Path]) -> None:
    """Raise :class:`LogError` if a file is given twice: the same file by another name (a link,
    ``./a.log`` and ``a.log``) or a copy (the same size and the same bytes)."""
    seen: dict[tuple[int, int], Path] = {}
    by_size: dict[int, list[Path]] = {}
    for p in paths:
        st = os.stat(p)
        key = (st.st_dev, st.st_ino)
        if key in seen:
            same = "given twice" if str(seen[key]) == str(p) else f"the same file as {printable(seen[key])}"
            raise LogError(f"this log is {same}: give each log once (its records would all be read twice)",
                           path=str(p))
        seen[key] = p
        by_size.setdefault(st.st_size, []).append(p)
    for size, group in by_size.items():
        if len(group) < 2 or size == 0:
            continue
        digests: dict[bytes, Path] = {}
        for p in group:
            h = _digest(p)
            if h in digests:
                raise LogError(f"this log has the same bytes as {printable(digests[h])} (a copy?): give each log "
                               f"once (its records would all be read twice)", path=str(p))
            digests[h] = p


def _digest(p: Path) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    with open(p, "rb") as f:
        while chunk := f.read(1 << 22):
            h.update(chunk)
    return h.digest()
