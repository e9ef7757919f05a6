"""HTML pieces of the report: escaped text, numbers and tables (shared by its sections).

The report is read by a client's representative who has neither usblcal's documentation
nor its code: :func:`words` turns a code name used as a column head (``n_fixes``,
``rms_m.x``, ``gamma_sensitivity_deg_per_m``) into words with its unit, and :func:`prose`
takes pointers into the project's documents and the project's own words out of text that
comes from elsewhere (a result's warnings, a vendor entry's source), so that what a
reader needs is in the report itself.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence

import numpy as np

from .._text import number, printable_lines

__all__ = ["block", "e", "num", "table", "words", "prose", "METHOD_WORDS", "method_words"]

#: Column and parameter names in words (their unit added by :func:`words`).
_NAMES = {
    "line": "line", "n_fixes": "fixes", "n_used": "fixes used", "n_rejected": "fixes rejected",
    "d": "offset d of the course", "course": "course", "alpha": "heading misalignment alpha",
    "beta": "pitch misalignment beta", "gamma": "roll misalignment gamma", "iterations": "iterations",
    "converged": "converged", "p_tz": "transponder height above the transceiver",
    "gamma_sensitivity": "roll change per metre of offset", "mean_slant_range": "mean slant range",
    "rms": "residual RMS", "transponder_e": "transponder East", "transponder_n": "transponder North",
    "transponder_u": "transponder Up", "lever_x": "lever arm starboard", "lever_y": "lever arm forward",
    "lever_z": "lever arm up", "range_scale": "range scale", "latency": "latency",
    "sound_speed_scale": "sound-speed scale", "array_sound_speed": "sound speed at the transceiver face",
    "travel_time_bias": "travel-time bias", "k": "iteration", "drms": "DRMS", "sd": "SD",
}
#: Unit suffixes of code names, longest first, and how the report writes them.
_UNITS = (("_deg_per_m", "deg/m"), ("_mps", "m/s"), ("_deg", "deg"), ("_pct", "%"), ("_kn", "kn"), ("_m", "m"),
          ("_s", "s"))
_CODE = re.compile(r"^[A-Za-z][\w]*(?:\.[\w]+)*$")


def words(name: str) -> str:
    """A code name as words with its unit: ``n_fixes`` -> "fixes", ``d_m`` -> "offset d of
    the course (m)", ``rms_m.x`` -> "residual RMS x (m)"; text that is no code name (no
    underscore, no dotted part) is returned as it is."""
    text = str(name)
    if not _CODE.match(text) or ("_" not in text and "." not in text):
        return text
    head, _, sub = text.partition(".")
    unit = ""
    for suffix, shown in _UNITS:
        if head.lower().endswith(suffix):
            head, unit = head[: -len(suffix)], shown
            break
    base = _NAMES.get(head.lower(), head.replace("_", " "))
    out = base + (f" {sub.replace('_', ' ')}" if sub else "")
    return out + (f" ({unit})" if unit else "")


#: What the report calls each method (``result["method"]``; ``seed-iterative`` and ``seed``: the
#: line method's names in results of usblcal 0.1.0).
METHOD_WORDS = {"line-iterative": "the line method (Chen 2013)", "line": "the line method (Chen 2013)",
                "seed-iterative": "the line method (Chen 2013)", "seed": "the line method (Chen 2013)",
                "lsq": "least squares over all fixes jointly", "boxin": "box-in (least squares on travel times)",
                "given": "given (not estimated)"}


def method_words(method: str | None) -> str:
    """The method of a result in the report's words."""
    return METHOD_WORDS.get(str(method), prose(str(method)))


_DOC = r"(?:docs/)?[\w./-]*[\w-]\.md\b"
_PROSE = (
    (re.compile(r"\s*\bsee " + _DOC + r"\.?", re.I), ""),
    (re.compile(r"[;,]\s*(?:see\s+)?" + _DOC + r"(?=\))", re.I), ""),
    (re.compile(r"\((?:see\s+)?" + _DOC + r"[;,:]\s*", re.I), "("),
    (re.compile(r"\s*\((?:see\s+)?" + _DOC + r"\)", re.I), ""),
    (re.compile(r"(?:see\s+)?" + _DOC + r":\s*", re.I), ""),
    (re.compile(r"[;,]?\s*(?:see\s+)?" + _DOC, re.I), ""),
    (re.compile(r"\s*\(second-hand\)"), ""),
    (re.compile(r"\bas quoted second-hand\b"), "as quoted"),
    (re.compile(r",?\s*second-hand\b"), ""),
    (re.compile(r"\bthe seed's (?:iterative |line )?method\b", re.I), "the line method (Chen 2013)"),
    (re.compile(r"\bseed-iterative\b"), "line method (Chen 2013)"),
    (re.compile(r"\bseed (?:iterative )?method\b", re.I), "line method (Chen 2013)"),
    (re.compile(r"\bthe seed's\b", re.I), "Chen's (2013)"),
    (re.compile(r"\bthe seed\b", re.I), "Chen (2013)"),
)


def prose(text: str) -> str:
    """Text from elsewhere (warnings, sources, notes) as the report shows it: without
    pointers into usblcal's documents (``docs/*.md``), and with the reader's words where a
    result written by usblcal 0.1.0 has its old ones (its name of the line method becomes
    "the line method (Chen 2013)"; its word for "quoted by others" is dropped)."""
    out = str(text)
    for pattern, repl in _PROSE:
        out = pattern.sub(repl, out)
    out = re.sub(r"\(\s*\)", "", out).strip()
    if out.startswith("(") and out.endswith(")") and "(" not in out[1:-1] and ")" not in out[1:-1]:
        out = out[1:-1]         # all that was left of a note after its pointer
    return out


def e(v) -> str:
    """``v`` as HTML text: escaped, and every control or format character from the input
    (a NUL, ESC, bidirectional override in a label) shown as a visible escape
    (``usblcal._text.printable_lines``), never written raw into the page."""
    return html.escape(printable_lines(v), quote=True)


def num(v, decimals: int = 4) -> str:
    """``v`` as a table cell: a number with ``decimals`` decimals (:func:`usblcal._text.number`),
    a whole number as it is, a boolean as yes / NO, other values as escaped text, and
    :data:`usblcal._text.MISSING` for None, NaN or an infinity."""
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if v is None or isinstance(v, (float, np.floating)):
        return number(v, decimals)
    return e(v)


def table(head: list[str], rows: list[list], left: int = 1, cls: Sequence[str | None] | None = None,
          text: tuple[int, ...] = ()) -> str:
    """An HTML table; the first ``left`` columns, and the columns numbered in ``text``, are
    left-aligned text (wrapped in print at spaces; the others are figures, never wrapped);
    cells already HTML when given as ``('html', text)``. A head that is a code name is
    written in words with its unit (:func:`words`)."""
    def cell(tag, v, i, c=None):
        klass = " ".join(x for x in ("l" if i < left or i in text else None, c) if x)
        if tag == "th" and isinstance(v, str):
            v = words(v)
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
