"""Mean sentence length (words per sentence) of the prose a user reads.

The pages are README.md, CONTRIBUTING.md and docs/*.md. CHANGELOG.md is history and is left
out; docs/changelog.md and docs/contributing.md only include other files.

Prose is what stays after removing fenced and indented code blocks, tables, headings, HTML comments and
display math. Each paragraph and each list item is split into sentences at ``.``, ``!`` or
``?`` followed by a space and a capital, a digit or markup. The end of a paragraph or list
item ends a sentence too. A link counts as the words of its text. An inline code span or
inline math counts as one word. A list item made only of code spans and links is not prose
and is skipped.

Run ``python tests/docs_prose.py`` for the figure per page and overall, longest first.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Pages that only include another file.
INCLUDES = {"changelog.md", "contributing.md"}

#: Abbreviations whose full stop does not end a sentence.
ABBREVIATIONS = ("e.g.", "i.e.", "etc.", "vs.", "cf.", "approx.", "Fig.", "Eq.", "No.", "al.", "Ch.")

_FENCE = re.compile(r"^\s*(```|~~~)")
_ITEM = re.compile(r"^\s*(?:[-*+]|\d+[.)])\s+")
_CODE = re.compile(r"``[^`]+``|`[^`]+`")
_MATH = re.compile(r"\$[^$\n]+\$")
_LINK = re.compile(r"!?\[([^\]]*)\]\([^)]*\)")
_REF = re.compile(r"\[([^\]]*)\]\[[^\]]*\]")
_SPLIT = re.compile(r"(?<=[.!?])[)\"'*_]*\s+(?=[A-Z0-9`\"'(\[*_$])")
_WORD = re.compile(r"[A-Za-z0-9\u00c0-\u024f]")


@dataclass(frozen=True)
class PageProse:
    """The sentence count and word count of one page's prose."""

    page: str
    sentences: int
    words: int

    @property
    def mean(self) -> float:
        """Words per sentence (0 for a page without prose)."""
        return self.words / self.sentences if self.sentences else 0.0


def pages() -> list[Path]:
    """The Markdown pages a user reads, README first."""
    docs = sorted(p for p in (ROOT / "docs").glob("*.md") if p.name not in INCLUDES)
    return [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *docs]


def units(text: str) -> list[str]:
    """The paragraphs and list items of a Markdown text, as one line each, without code
    blocks, tables, headings, comments or display math."""
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    out: list[str] = []
    current: list[str] = []
    fence: str | None = None
    math = False
    indented = False
    in_list = False

    def flush() -> None:
        if current:
            out.append(" ".join(current))
            current.clear()

    for line in text.splitlines():
        stripped = line.strip()
        if fence is not None:
            if stripped.startswith(fence):
                fence = None
            continue
        if math:
            math = not stripped.endswith("$$")
            continue
        if indented:
            indented = bool(stripped)
            continue
        if not current and not in_list and line.startswith("    ") and not _ITEM.match(line):
            indented = True
            continue
        if stripped:
            in_list = bool(_ITEM.match(line)) or (in_list and line[:1] == " ")
        m = _FENCE.match(line)
        if m:
            flush()
            fence = m.group(1)
            continue
        if stripped.startswith("$$"):
            flush()
            math = not (len(stripped) > 2 and stripped.endswith("$$"))
            continue
        if not stripped or stripped.startswith(("#", "|", "<", ":::")) or re.fullmatch(r"[-=*_ ]{3,}", stripped):
            flush()
            continue
        if _ITEM.match(line):
            flush()
            stripped = _ITEM.sub("", line).strip()
        stripped = re.sub(r"^(>\s*)+", "", stripped)
        current.append(stripped)
    flush()
    return out


def _plain(unit: str) -> str | None:
    """The unit's text with markup reduced to words; None if it is only code and links."""
    bare = _LINK.sub("", _REF.sub("", _CODE.sub("", unit)))
    if not _WORD.search(_MATH.sub("", bare)):
        return None
    unit = _CODE.sub("CODE", unit)
    unit = _MATH.sub("MATH", unit)
    unit = _LINK.sub(r"\1", _REF.sub(r"\1", unit))
    return unit


def sentences(text: str) -> list[list[str]]:
    """The sentences of a Markdown text's prose, each as its list of words."""
    out = []
    for unit in units(text):
        plain = _plain(unit)
        if plain is None:
            continue
        for abbr in ABBREVIATIONS:
            plain = plain.replace(abbr, abbr.replace(".", "\u2024"))
        for sentence in _SPLIT.split(plain):
            words = [w for w in sentence.split() if _WORD.search(w)]
            if words:
                out.append(words)
    return out


def measure(path: Path) -> PageProse:
    """The prose figures of one page."""
    found = sentences(path.read_text(encoding="utf-8"))
    name = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
    return PageProse(name, len(found), sum(len(s) for s in found))


def overall(results: list[PageProse]) -> float:
    """Words per sentence over all pages together."""
    n = sum(r.sentences for r in results)
    return sum(r.words for r in results) / n if n else 0.0


def main(argv: list[str]) -> int:
    """Print words per sentence per page (longest first) and overall."""
    results = [measure(p) for p in pages()]
    if "--long" in argv:
        limit = int(argv[argv.index("--long") + 1])
        for p in pages():
            for s in sentences(p.read_text(encoding="utf-8")):
                if len(s) > limit:
                    print(f"{p.relative_to(ROOT)}: {len(s)}: {' '.join(s)}")
        return 0
    for r in sorted(results, key=lambda r: -r.mean):
        print(f"{r.mean:6.1f}  {r.sentences:5d} sentences  {r.words:6d} words  {r.page}")
    print(f"{overall(results):6.1f}  overall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
