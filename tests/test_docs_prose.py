"""The docs' sentences stay short (issue 22): words per sentence of the prose of README.md,
CONTRIBUTING.md and docs/*.md, measured by tests/docs_prose.py, at most 22 over all pages and
27 on any page."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import docs_prose  # noqa: E402  (tests/docs_prose.py: the measure, runnable as a script)

#: Bounds on the mean words per sentence; the docs aim at about 20 overall.
OVERALL_MAX = 22.0
PAGE_MAX = 27.0


def test_overall_mean_sentence_length():
    results = [docs_prose.measure(p) for p in docs_prose.pages()]
    assert docs_prose.overall(results) <= OVERALL_MAX, [(r.page, round(r.mean, 1)) for r in results]


@pytest.mark.parametrize("page", docs_prose.pages(), ids=lambda p: p.name)
def test_page_mean_sentence_length(page):
    r = docs_prose.measure(page)
    assert r.sentences > 0, f"{r.page}: no prose found"
    assert r.mean <= PAGE_MAX, f"{r.page}: {r.mean:.1f} words per sentence (at most {PAGE_MAX})"


def test_the_measure_counts_sentences_and_skips_code():
    text = """# A heading that is long and is not counted at all

One two three four. Five six seven eight nine ten? Eleven
twelve, e.g. thirteen, see `code span here` and [a link text](x.md).

    indented code is not prose either

```text
code block words are not counted here at all . . .
```

| a | table | row |
|---|---|---|
| not | counted | at all |

- A list item is a sentence
- `--only-code`
"""
    found = docs_prose.sentences(text)
    assert [len(s) for s in found] == [4, 6, 10, 6], found


def test_a_long_page_fails_the_bound(tmp_path):
    """The bound can fail: one 40-word sentence is a mean of 40."""
    page = tmp_path / "long.md"
    page.write_text(" ".join(["word"] * 40) + ".\n")
    assert docs_prose.measure(page).mean == 40 > PAGE_MAX
