"""Figures of the diagnostics read after a calibration (:mod:`usblcal.verify.diagnostics`),
drawn from their ``figures`` block (the result JSON's ``diagnostics.figures``): the residual
spread per heading sector and per line, the GNSS antenna height over the survey (with the
tide), and the misalignment refitted per block. Each returns a fresh
:class:`matplotlib.figure.Figure`, or None when the block has nothing to draw.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .figures import LEGEND_FONTSIZE

__all__ = ["DIAGNOSTIC_FIGURES", "spread_figure", "gnss_height_figure", "blocks_figure", "diagnostic_figures"]

#: Each figure's kind (its file name's part) and caption.
DIAGNOSTIC_FIGURES = {
    "noise-by-sector": "Residual noise per heading sector and per line: the robust SD of the horizontal residuals "
                       "(% of slant range), with the equal-spread test's p-value. One sector or line far above "
                       "the others is noise of its own (aeration under astern propulsion, a noisy leg).",
    "gnss-height": "GNSS antenna height over the survey (less the tide when a table was given), with its drift. "
                   "A drift without a tide table may be the tide; with one it is a height error.",
    "misalignment-blocks": "The misalignment refitted per block (every other parameter held), each with its "
                           "1-sigma, and the weighted mean. A step is a pole that moved or a transceiver that "
                           "slipped.",
}


def _bars(ax, block: dict, title: str) -> None:
    groups = block.get("groups") or []
    names = [str(g["group"]) for g in groups]
    sd = [float(g["sd_pct"]) for g in groups]
    ax.bar(range(len(sd)), sd, color="tab:blue")
    ax.set_xticks(range(len(sd)))
    ax.set_xticklabels(names, rotation=45 if len(names) > 8 else 0, fontsize=8)
    p = block.get("p_value")
    ax.set_title(f"{title}: p = {p:.3g}" if isinstance(p, (int, float)) and np.isfinite(p) else title)
    ax.set_ylabel("robust SD (% of slant range)")
    ax.grid(alpha=0.3, axis="y")


def spread_figure(sectors: dict, lines: dict) -> Figure | None:
    """Bars of the robust SD per heading sector (a) and per line or station (b)."""
    if not (sectors.get("groups") or lines.get("groups")):
        return None
    fig = Figure(figsize=(10, 4.2))
    _bars(fig.add_subplot(1, 2, 1), sectors, "(a) per heading sector")
    _bars(fig.add_subplot(1, 2, 2), lines, "(b) per line or station")
    fig.tight_layout()
    return fig


def gnss_height_figure(block: dict) -> Figure | None:
    """The GNSS height (and the tide, and the height less the tide) against time, with the drift."""
    hours, h = block.get("hours"), block.get("height_m")
    if not hours or not h:
        return None
    tide = block.get("tide_m")
    if len(h) != len(hours) or (tide and len(tide) != len(hours)):
        return None                         # not one series: nothing consistent to draw
    t, h = np.asarray(hours, dtype=float), np.asarray(h, dtype=float)
    fig = Figure(figsize=(10, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, h, ".", ms=2, color="tab:blue", label="GNSS antenna height")
    y = h
    if tide:
        tide_a = np.asarray(tide, dtype=float)
        ax.plot(t, tide_a, "-", color="tab:green", label=f"tide ({block.get('tide')})")
        y = h - tide_a
        ax.plot(t, y, ".", ms=2, color="tab:orange", label="height less the tide")
    slope = float(block.get("drift_m_per_h", 0.0))
    mid = float(np.mean(t))
    ax.plot(t, float(np.mean(y)) + slope * (t - mid), "k--", lw=1, label=f"drift {slope:+.3f} m/h")
    ax.set_xlabel("hours since the first fix")
    ax.set_ylabel("height (m, up)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=LEGEND_FONTSIZE, loc="best", markerscale=4)
    fig.tight_layout()
    return fig


def blocks_figure(block: dict) -> Figure | None:
    """alpha, beta, gamma (rows) per block with 1-sigma bars and the weighted mean."""
    per = block.get("blocks") or []
    if len(per) < 2:
        return None
    fig = Figure(figsize=(10, 6.2))
    x = np.arange(len(per))
    mean = block.get("mean_deg")
    for k, name in enumerate(("alpha_deg", "beta_deg", "gamma_deg")):
        ax = fig.add_subplot(3, 1, k + 1)
        ax.errorbar(x, [float(b[name]) for b in per], yerr=[float(b["sigma_deg"][k]) for b in per], fmt="o",
                    capsize=3, color="tab:blue")
        if mean:
            ax.axhline(float(mean[k]), color="k", lw=0.8, ls="--")
        ax.set_ylabel(f"{name.split('_')[0]} (deg)")
        ax.set_xticks(x)
        ax.set_xticklabels([str(b["block"]) for b in per] if k == 2 else [])
        ax.grid(alpha=0.3)
    p = block.get("p_value")
    fig.suptitle(f"Misalignment per {'leg' if block.get('by') == 'line' else 'hour'}"
                 + (f": chi-square p = {p:.3g}" if isinstance(p, (int, float)) else ""))
    fig.tight_layout()
    return fig


def diagnostic_figures(figures: dict) -> list[tuple[str, str, Figure]]:
    """[(kind, caption, Figure)] of a diagnostics ``figures`` block, in reading order (those
    with something to draw)."""
    def sub(key: str) -> dict:
        v = figures.get(key)
        return v if isinstance(v, dict) else {}
    drawn = [("noise-by-sector", DIAGNOSTIC_FIGURES["noise-by-sector"],
              spread_figure(sub("heading_sectors"), sub("lines"))),
             ("gnss-height", DIAGNOSTIC_FIGURES["gnss-height"], gnss_height_figure(sub("gnss_height"))),
             ("misalignment-blocks", DIAGNOSTIC_FIGURES["misalignment-blocks"],
              blocks_figure(sub("misalignment_blocks")))]
    return [(kind, cap, fig) for kind, cap, fig in drawn if fig is not None]
