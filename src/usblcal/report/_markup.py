"""HTML pieces of the report: escaped text, numbers and tables (shared by its sections)."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence

import numpy as np

__all__ = ["block", "e", "num", "table"]


def e(v) -> str:
    """``str(v)`` escaped for HTML text and attribute values."""
    return html.escape(str(v), quote=True)


def num(v, fmt="{:.4f}") -> str:
    """``v`` formatted by ``fmt``; empty for None, NaN or infinity."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return fmt.format(float(v))
    return e(v)


def table(head: list[str], rows: list[list], left: int = 1, cls: Sequence[str | None] | None = None,
          text: tuple[int, ...] = ()) -> str:
    """An HTML table; the first ``left`` columns, and the columns numbered in ``text``, are
    left-aligned text (wrapped in print; the others are figures, never wrapped); cells
    already HTML when given as ``('html', text)``."""
    def cell(tag, v, i, c=None):
        klass = " ".join(x for x in ("l" if i < left or i in text else None, c) if x)
        txt = v[1] if isinstance(v, tuple) and v and v[0] == "html" else (num(v) if not isinstance(v, str) else e(v))
        return f"<{tag}{f' class={chr(34)}{klass}{chr(34)}' if klass else ''}>{txt}</{tag}>"
    out = ["<table><thead><tr>" + "".join(cell("th", h, i) for i, h in enumerate(head)) + "</tr></thead><tbody>"]
    for r, row in enumerate(rows):
        c = cls[r] if cls else None
        out.append("<tr>" + "".join(cell("td", v, i, c if i == len(row) - 1 else None) for i, v in enumerate(row))
                   + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def block(d: dict, key: str) -> dict:
    """``d[key]`` when it is a dict (a block of a result JSON), else an empty dict."""
    v = d.get(key)
    return v if isinstance(v, dict) else {}
