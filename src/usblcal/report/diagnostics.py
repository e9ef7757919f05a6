"""Diagnostic figures of a calibration: positioning residuals against heading, time, slant
range and horizontal offset over depth, and the before/after scatter of the georeferenced
transponder.

A residual is the georeferenced transponder position of a fix minus the known transponder,
in frame n (E, N, U), T_i - T = p_i + C_nb,i (l_b + C_bt r_t,i) - T. A misalignment left
in the calibration shows as a pattern: roll or pitch as a sinusoid against heading, heading
as a trend with horizontal offset, a range scale or sound-speed error against slant range,
a drifting clock or transponder against time, refraction (ray bending left out of the
fit) as a trend against the horizontal offset over the depth: the farther the fix, the more
its ray bends, so the residuals grow with it. Each function returns a fresh
:class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..geometry import circular_stats_deg, transceiver_track
from ..read.survey import Survey
from .figures import LEGEND_FONTSIZE, MIN_SPAN_M, ReportFigure, axis_limits, plan_limits

__all__ = ["RESIDUAL_AGAINST", "RESIDUAL_HINT", "residuals_figure", "before_after_figure", "spin_figure",
           "offset_over_depth"]

#: What residuals can be plotted against, with the axis label.
RESIDUAL_AGAINST = {"heading": "heading (deg)", "time": "time since the first fix (s)",
                    "slant_range": "slant range (m)",
                    "offset_depth": "horizontal offset / depth, transceiver to transponder (m/m)"}
#: What a pattern against each means (figure captions).
RESIDUAL_HINT = {
    "heading": "a sinusoid here is a roll or pitch misalignment left in the data",
    "time": "a drift here is a clock, a latency or a transponder that moved",
    "slant_range": "a trend here is a range scale (sound-speed) error",
    "offset_depth": "refraction shows as a trend here: the farther the fix, the more its ray bends (with the "
                    "calibration's sound-velocity profile applied the trend should be gone; without one it is what "
                    "the fit left out)",
}


def offset_over_depth(survey: Survey, transponder_n, lever_arm_b=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Per fix, the horizontal distance transceiver -> transponder over the transponder's depth
    below the transceiver (n frame; the transceiver at p + C_nb l_b), (N,); inf where the
    transponder is not below the transceiver."""
    d = np.asarray(transponder_n, dtype=float) - transceiver_track(survey, lever_arm_b)
    depth = -d[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(depth > 0, np.hypot(d[:, 0], d[:, 1]) / depth, np.inf)


def _x(survey: Survey, against: str, transponder_n=None, lever_arm_b=(0.0, 0.0, 0.0)) -> np.ndarray:
    if against == "offset_depth":
        if transponder_n is None:
            raise ValueError("residuals against offset / depth need the transponder")
        return offset_over_depth(survey, transponder_n, lever_arm_b)
    if against == "heading":
        return np.mod(survey.heading, 360.0)
    if against == "time":
        return survey.time - survey.time.min()
    if against == "slant_range":
        return np.linalg.norm(survey.r_t, axis=1)
    raise ValueError(f"against must be one of {list(RESIDUAL_AGAINST)}, got {against!r}")


def residuals_figure(survey: Survey, residuals_n: np.ndarray, against: str, title: str | None = None, *,
                     transponder_n=None, lever_arm_b=(0.0, 0.0, 0.0)) -> Figure:
    """E, N and U residuals (rows) of every fix against heading, time, slant range or horizontal
    offset over depth (:data:`RESIDUAL_AGAINST`; the last needs ``transponder_n`` and
    ``lever_arm_b``), by line.

    residuals_n (N, 3): each fix's georeferenced transponder minus the known one, in n
    (:meth:`usblcal.calibration.Calibration.georeference` minus ``transponder_n``)."""
    x = _x(survey, against, transponder_n, lever_arm_b)
    R = np.asarray(residuals_n, dtype=float)
    fig = Figure(figsize=(10, 6.2))
    axes = [fig.add_subplot(3, 1, i + 1) for i in range(3)]
    for lab, idx in survey.iter_line_indices():
        for k, ax in enumerate(axes):
            ax.plot(x[idx], R[idx, k], ".", ms=2, alpha=0.6, label=lab)
    for k, (ax, comp) in enumerate(zip(axes, ("East", "North", "Up"))):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylim(*axis_limits(R[:, k], 0.0, min_span=MIN_SPAN_M))
        ax.set_ylabel(f"{comp} residual (m)")
        ax.grid(alpha=0.3)
        ax.set_xlabel(RESIDUAL_AGAINST[against])
    if against == "heading":
        for ax in axes:
            ax.set_xlim(0, 360)
            ax.set_xticks(range(0, 361, 45))
    axes[0].legend(fontsize=LEGEND_FONTSIZE, ncol=8, markerscale=3, loc="upper right")
    fig.suptitle(title or f"Residuals after calibration against {RESIDUAL_AGAINST[against].split(' (')[0]}")
    fig.tight_layout()
    return fig


def _plan_view(ax) -> None:
    """The known transponder at the origin of an equal-aspect E-N plot, labelled and gridded."""
    ax.plot(0, 0, "k*", ms=10, label="known transponder")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East of transponder (m)")
    ax.set_ylabel("North of transponder (m)")
    ax.grid(alpha=0.3)


def _drms_m(R: np.ndarray) -> float:
    """DRMS of horizontal residuals (N, 2+) about the known transponder, m."""
    return float(np.sqrt((R[:, 0] ** 2 + R[:, 1] ** 2).mean()))


def _legend(ax, dot_ms: float = 5.0, **kw):
    """A legend whose markers are the plot's own size, except that a scatter's dots are drawn
    at ``dot_ms`` (a 2 pt dot would be invisible there): no marker larger than in the plot
    save those dots."""
    leg = ax.legend(fontsize=LEGEND_FONTSIZE, markerscale=1, **kw)
    for h in leg.legend_handles:
        if getattr(h, "get_marker", lambda: None)() == ".":
            h.set_markersize(dot_ms)
            h.set_alpha(1.0)
    return leg


def before_after_figure(before_n: np.ndarray, after_n: np.ndarray) -> Figure:
    """Horizontal scatter of the georeferenced transponder, E-N about the known transponder
    (frame n, m): (a) before (no calibration) and after on the same axes with each DRMS
    circle; (b) after alone at its own scale, with its DRMS circle and the mean, so a scatter
    a few decimetres wide stays readable beside one of metres. before_n, after_n (N, 3):
    residuals in n (positions minus the known transponder). Limits hold every point and
    circle (:func:`~usblcal.report.figures.plan_limits`)."""
    before, after = np.asarray(before_n, dtype=float), np.asarray(after_n, dtype=float)
    fig = Figure(figsize=(10, 5.2))
    a, b = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    t = np.linspace(0, 2 * np.pi, 200)
    unit = np.column_stack([np.cos(t), np.sin(t)])
    circles = {}
    for R, colour, name in ((before, "tab:red", "before"), (after, "tab:blue", "after")):
        drms = _drms_m(R)
        circles[name] = drms * unit
        a.plot(R[:, 0], R[:, 1], ".", ms=2, alpha=0.4, color=colour, label=f"{name}: DRMS {drms:.2f} m")
        a.plot(*circles[name].T, "-", lw=1, color=colour)
    _plan_view(a)
    plan_limits(a, before, after, circles["before"], circles["after"], np.zeros((1, 2)))
    _legend(a, loc="upper right")
    a.set_title("(a) before and after, same scale", fontsize=LEGEND_FONTSIZE + 1)
    drms = _drms_m(after)
    mean = after[:, :2].mean(axis=0) if len(after) else np.zeros(2)
    b.plot(after[:, 0], after[:, 1], ".", ms=3, alpha=0.5, color="tab:blue", label="after")
    b.plot(*circles["after"].T, "-", lw=1.2, color="tab:blue", label=f"DRMS {drms:.2f} m")
    b.plot(mean[0], mean[1], "+", ms=10, mew=1.5, color="k", label=f"mean ({mean[0]:+.2f}, {mean[1]:+.2f}) m")
    _plan_view(b)
    plan_limits(b, after, circles["after"], np.zeros((1, 2)), min_span=MIN_SPAN_M)
    _legend(b, loc="upper right")
    b.set_title("(b) after, at its own scale", fontsize=LEGEND_FONTSIZE + 1)
    fig.suptitle("Transponder positions before and after calibration")
    fig.tight_layout()
    return fig


def spin_figure(survey: Survey, label: str, residuals_n: np.ndarray, radius_pct: float = 0.3,
                gap_deg: float = 10.0, *, surface_error_m: float = 0.0, reference: str = "mean",
                limit_note: str | None = None) -> ReportFigure:
    """A spin station: calibrated horizontal fixes coloured by heading, each heading's mean,
    and the limit circle of the spin check in force (docs/verify.md): ``radius_pct`` % of
    the mean slant range plus ``surface_error_m`` about the spin's centre (``reference``
    'mean': the mean of the heading means; 'known': the known transponder), headings
    grouped at gaps over ``gap_deg``. ``limit_note``: where the limit comes from, in the
    legend (e.g. "set by the job file"). The figure's ``data`` holds what the circle is:
    ``radius_pct``, ``surface_error_m``, ``mean_slant_range_m``, ``radius_m``, ``centre_e_n``."""
    from ..verify import heading_groups
    idx = survey.line_indices()[label]
    P = np.asarray(residuals_n, dtype=float)[idx, :2]
    groups = heading_groups(survey.heading[idx], gap_deg)
    means = {g: P[groups == g].mean(axis=0) for g in np.unique(groups)}
    centre = np.mean(list(means.values()), axis=0) if reference == "mean" else np.zeros(2)
    rho = float(np.linalg.norm(survey.r_t[idx], axis=1).mean())
    fig = ReportFigure(figsize=(6.5, 6.8))
    ax = fig.add_subplot()
    for g, mu in means.items():
        m = groups == g
        hdg = circular_stats_deg(survey.heading[idx][m])[0]
        (ln,) = ax.plot(P[m, 0], P[m, 1], ".", ms=3, alpha=0.5, label=f"{hdg:.0f} deg")
        ax.plot(mu[0], mu[1], "o", ms=9, mec="k", color=ln.get_color())
    t = np.linspace(0, 2 * np.pi, 200)
    r = radius_pct / 100.0 * rho + surface_error_m
    what = f"{radius_pct:g} % of slant range" + (f" + {surface_error_m:g} m" if surface_error_m else "")
    ax.plot(centre[0] + r * np.cos(t), centre[1] + r * np.sin(t), "k--", lw=1,
            label=f"limit: {what} ({r:.2f} m)" + (f", {limit_note}" if limit_note else ""))
    _plan_view(ax)
    plan_limits(ax, P, centre + r * np.column_stack([np.cos(t), np.sin(t)]), np.zeros((1, 2)))
    _legend(ax, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.09))    # below: the circle stays clear
    ax.set_title(f"Spin {label}: fixes by heading (dots), heading means (circles)")
    fig.tight_layout()
    fig.data = {"radius_pct": float(radius_pct), "surface_error_m": float(surface_error_m),
                "mean_slant_range_m": rho, "radius_m": float(r), "centre_e_n": [float(c) for c in centre],
                "reference": reference}
    return fig
