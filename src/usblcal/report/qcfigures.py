"""Figures of the diagnostics read after a calibration (:mod:`usblcal.verify.diagnostics`),
drawn from their ``figures`` block (the result JSON's ``diagnostics.figures``): the residual
spread per heading sector and per line, the GNSS antenna height over the survey (with the
tide), and the misalignment refitted per block. Each returns a fresh
:class:`matplotlib.figure.Figure`, or None when the block has nothing to draw.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .figures import LEGEND_FONTSIZE, MIN_SPAN_M, axis_limits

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


_SD_LABEL = "robust SD, share of slant range (%)"
_TIME_LABEL = "time since the first fix (s)"


def _p_title(title: str, p) -> str:
    return f"{title}: p = {p:.3g}" if isinstance(p, (int, float)) and np.isfinite(p) else title


def _labelled_points(ax, x, y, names, yerr=None) -> None:
    """Points at (x, y), each named by its label; the axes hold every point."""
    if yerr is None:
        ax.plot(x, y, "o", color="tab:blue")
    else:
        ax.errorbar(x, y, yerr=yerr, fmt="o", capsize=3, color="tab:blue")
    for xi, yi, n in zip(x, y, names):
        ax.annotate(str(n), (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=9)
    pad = max(float(np.ptp(x)) * 0.08, 1.0)
    ax.set_xlim(float(np.min(x)) - pad, float(np.max(x)) + pad)
    ax.grid(alpha=0.3)


def spread_figure(sectors: dict, lines: dict) -> Figure | None:
    """(a) the robust SD per heading sector, bars at the sectors' centres (deg); (b) per line
    or station, at the time of its mean fix, each named."""
    sg, lg = sectors.get("groups") or [], lines.get("groups") or []
    if not (sg or lg):
        return None
    fig = Figure(figsize=(10, 4.2))
    ax = fig.add_subplot(1, 2, 1)
    centre = [float(str(g["group"]).split()[0]) for g in sg]
    sd = [float(g["sd_pct"]) for g in sg]
    ax.bar(centre, sd, width=36.0, color="tab:blue")
    ax.set_xlim(-25.0, 340.0)
    ax.set_xticks(range(0, 360, 45))
    top = max(sd, default=0.0)
    ax.set_ylim(0.0, 1.15 * top if top > 0 else 1.0)       # noise-free: all zero
    ax.set_xlabel("heading sector centre (deg)")
    ax.set_ylabel(_SD_LABEL)
    ax.set_title(_p_title("(a) per heading sector", sectors.get("p_value")))
    ax.grid(alpha=0.3, axis="y")
    ax = fig.add_subplot(1, 2, 2)
    if lg:
        y = np.array([float(g["sd_pct"]) for g in lg])
        _labelled_points(ax, np.array([float(g.get("time_s", k)) for k, g in enumerate(lg)]), y,
                         [g["group"] for g in lg])
        ax.set_ylim(0.0, 1.2 * float(y.max()) if y.max() > 0 else 1.0)
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel(_SD_LABEL)
    ax.set_title(_p_title("(b) per line or station", lines.get("p_value")))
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
    t, h = 3600.0 * np.asarray(hours, dtype=float), np.asarray(h, dtype=float)
    fig = Figure(figsize=(10, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, h, ".", ms=4, color="tab:blue", label="GNSS antenna height")
    y, shown = h, [h]
    if tide:
        tide_a = np.asarray(tide, dtype=float)
        ax.plot(t, tide_a, "-", color="tab:green", label=f"tide ({block.get('tide')})")
        y = h - tide_a
        ax.plot(t, y, ".", ms=4, color="tab:orange", label="height less the tide")
        shown += [tide_a, y]
    slope = float(block.get("drift_m_per_h") or 0.0)
    trend = float(np.mean(y)) + slope * (t - float(np.mean(t))) / 3600.0
    ax.plot(t, trend, "k--", lw=1, label=f"drift {slope:+.3f} m/h")
    ax.set_ylim(*axis_limits(*shown, trend, min_span=MIN_SPAN_M))
    ax.set_xlabel(_TIME_LABEL)
    ax.set_ylabel("height, up (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=LEGEND_FONTSIZE, loc="best", markerscale=1)
    fig.tight_layout()
    return fig


def blocks_figure(block: dict) -> Figure | None:
    """alpha, beta, gamma (rows) per block, at the time of its mean fix, with 1-sigma bars and
    the weighted mean."""
    per = block.get("blocks") or []
    if len(per) < 2:
        return None
    fig = Figure(figsize=(10, 6.2))
    x = np.array([float(b.get("time_s", k)) for k, b in enumerate(per)])
    x = x - x.min()
    mean = block.get("mean_deg")
    for k, name in enumerate(("alpha_deg", "beta_deg", "gamma_deg")):
        ax = fig.add_subplot(3, 1, k + 1)
        y = np.array([float(b[name]) for b in per])
        err = np.array([float(b["sigma_deg"][k]) for b in per])
        _labelled_points(ax, x, y, [b["block"] for b in per], yerr=err)
        if mean:
            ax.axhline(float(mean[k]), color="k", lw=0.8, ls="--")
        ax.set_ylim(*axis_limits(y - err, y + err, min_span=0.01))
        ax.set_ylabel(f"{name.split('_')[0]} (deg)")
        ax.set_xlabel("time of the block's mean fix since the first block's (s)")
    p = block.get("p_value")
    fig.suptitle(_p_title(f"Misalignment per {'leg' if block.get('by') == 'line' else 'hour'}, chi-square", p))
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
