"""Figures of a line-survey calibration, after Chen's (2013) Figures 5-12 (PNG).

Each function draws on a fresh :class:`matplotlib.figure.Figure` (no pyplot global
state) and returns it; :func:`write_line_figures` saves a standard set into a folder.
Horizontal plots are in frame n (E, N relative to the transponder); transceiver-frame
plots are in frame c after the corrections (X starboard of the course, Y along it, Z up).

Sized for print: every figure is at most :data:`MAX_WIDTH_IN` wide and its smallest text
(:data:`LEGEND_FONTSIZE`) is legible when the figure is scaled to the page's width
(:data:`PRINT_WIDTH_IN`). Axis limits come from the data (:func:`axis_limits`): every point
is inside, and a near-constant series keeps a minimum span (:data:`MIN_SPAN_M` for
positions) instead of being auto-scaled to its noise.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .. import _lazy
from .._io import atomic_path, png_metadata
from .._text import printable
from ..correct.course import LineGeometry, corrected_fixes, line_geometry
from ..frames import misalignment2C_bt
from ..read.survey import Survey

__all__ = ["ReportFigure", "LineFigureData", "tracks_figure", "fixes_figure", "corrections_figure", "line_figure",
           "iterations_figure", "profile_figure",
           "write_line_figures", "png_bytes", "save_png", "axis_limits", "plan_limits",
           "MIN_SPAN_M", "MIN_SPAN_DEG",
           "LEGEND_FONTSIZE", "MAX_WIDTH_IN", "PRINT_WIDTH_IN"]

#: Smallest span of an axis of positions or position errors, m: a near-constant series (a
#: straight track's East, a 2 cm cross-track error) is shown in at least this span.
MIN_SPAN_M = 1.0
#: Smallest span of an axis of angles (heading deviation), deg.
MIN_SPAN_DEG = 2.0
#: Font size of legends and panel titles, pt (the smallest text in a figure).
LEGEND_FONTSIZE = 9
#: Widest figure, in.
MAX_WIDTH_IN = 10.0
#: Width of the printed page's text column (A4 less 15 mm margins), in: a figure wider than
#: this is scaled down to it in print, so its text shrinks by PRINT_WIDTH_IN / width.
PRINT_WIDTH_IN = 180.0 / 25.4


class ReportFigure(Figure):
    """A figure with the numbers it draws that a reader must be able to trust, in ``data``
    (e.g. the spin figure's limit circle: its radius, the limit in force), so that a test or
    a caller reads them from the figure, not from its pixels."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.data: dict = {}


def axis_limits(*values, min_span: float, pad: float = 0.05) -> tuple[float, float]:
    """(lo, hi) of an axis showing every finite value of ``values`` (arrays, in the axis's
    unit): their range padded by ``pad`` of the span each side, and at least ``min_span``
    wide (centred on the data), so a near-constant series does not fill the axis with its
    noise. (-min_span/2, min_span/2) when there is no finite value."""
    v = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in values]) if values else np.empty(0)
    v = v[np.isfinite(v)]
    if not len(v):
        return -min_span / 2, min_span / 2
    lo, hi = float(v.min()), float(v.max())
    half = max((hi - lo) * (1 + 2 * pad), min_span) / 2
    mid = (lo + hi) / 2
    return mid - half, mid + half


def plan_limits(ax, *points, min_span: float = MIN_SPAN_M, pad: float = 0.05) -> None:
    """Equal-aspect square limits of a plan view (E, N in m) holding every point of
    ``points`` ((N, 2+) arrays: fixes, circles, the transponder)."""
    P = np.concatenate([np.asarray(p, dtype=float).reshape(-1, np.shape(p)[-1])[:, :2] for p in points])
    (x0, x1), (y0, y1) = axis_limits(P[:, 0], min_span=min_span, pad=pad), axis_limits(P[:, 1], min_span=min_span,
                                                                                        pad=pad)
    half = max(x1 - x0, y1 - y0) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal", adjustable="box")


@dataclass(frozen=True)
class LineFigureData:
    """What the line figures draw: each line's reference geometry (steps 1-6 of docs/method.md,
    :class:`~usblcal.correct.course.LineGeometry`), its per-line result where the line
    method made one (the result JSON's line object: angles, ``history``, ``iterations``),
    the transponder (n, U up) and the lever arm (b)."""

    transponder_n: np.ndarray
    lever_arm_b: np.ndarray
    geometry: dict[str, LineGeometry]
    lines: dict[str, dict]

    @classmethod
    def of(cls, survey: Survey, transponder_n, lever_arm_b, labels=None, line_results=()) -> LineFigureData:
        """Geometries of the legs ``labels`` of ``survey`` (default all) and the per-line
        results ``line_results`` (dicts with a ``line`` key, e.g. a result JSON's ``lines``)."""
        T, lever = np.asarray(transponder_n, dtype=float), np.asarray(lever_arm_b, dtype=float)
        ind = survey.line_indices()
        geoms = {lab: line_geometry(survey.p_n[idx], survey.heading[idx], survey.pitch[idx], survey.roll[idx], T, lever,
                                    time=survey.time[idx])
                 for lab, idx in ind.items() if labels is None or lab in labels}
        lines = {str(ln["line"]): ln for ln in line_results if isinstance(ln, dict) and "line" in ln}
        return cls(transponder_n=T, lever_arm_b=lever, geometry=geoms, lines=lines)


def _markers():
    return ["o", "s", "^", "v", "D", "<", ">", "P", "X", "*", "h", "p"]


def tracks_figure(data: LineFigureData) -> Figure:
    """Survey tracks (transceiver) around the transponder with each reference course (Fig 5)."""
    T = data.transponder_n
    fig = Figure(figsize=(6.5, 6))
    ax = fig.add_subplot()
    for lab, g in data.geometry.items():
        h = g.p_tr_n[:, :2] - T[:2]
        (ln,) = ax.plot(h[:, 0], h[:, 1], lw=1, label=printable(lab))
        s = (g.p_tr_n[:, :2] - g.B_n) @ g.y_c_n[:2]
        ends = g.B_n - T[:2] + np.outer([s.min(), s.max()], g.y_c_n[:2])
        ax.plot(ends[:, 0], ends[:, 1], "--", lw=0.8, color=ln.get_color())
        ax.annotate(printable(lab), h[-1], fontsize=LEGEND_FONTSIZE, color=ln.get_color())
    ax.plot(0, 0, "k*", ms=12, label="transponder")
    ax.set_aspect("equal")
    ax.set_xlabel("East of transponder (m)")
    ax.set_ylabel("North of transponder (m)")
    ax.set_title("Survey tracks and reference courses")
    ax.legend(fontsize=LEGEND_FONTSIZE, ncol=2)
    ax.grid(alpha=0.3)
    return fig


def fixes_figure(survey: Survey, residuals_n: np.ndarray, title: str) -> Figure:
    """Georeferenced transponder positions by line, E-N and E-U views, relative to the known
    transponder (Figs 6, 11, 12); residuals_n (N, 3): positions minus the transponder, in n."""
    P = np.asarray(residuals_n, dtype=float)
    fig = Figure(figsize=(MAX_WIDTH_IN, 4.8))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for k, (lab, idx) in enumerate(survey.iter_line_indices()):
        m = _markers()[k % 12]
        ax1.plot(P[idx, 0], P[idx, 1], m, ms=2.5, alpha=0.6, label=printable(lab))
        ax2.plot(P[idx, 0], P[idx, 2], m, ms=2.5, alpha=0.6, label=printable(lab))
    for ax, yl in ((ax1, "North (m)"), (ax2, "Up (m)")):
        ax.plot(0, 0, "k*", ms=14, mec="w")
        ax.set_xlabel("East (m)")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    plan_limits(ax1, P, np.zeros((1, 2)))
    ax2.set_xlim(*axis_limits(P[:, 0], 0.0, min_span=MIN_SPAN_M))
    ax2.set_ylim(*axis_limits(P[:, 2], 0.0, min_span=MIN_SPAN_M))
    ax1.legend(fontsize=LEGEND_FONTSIZE, ncol=2, markerscale=2)
    fig.suptitle(title)
    return fig


def corrections_figure(survey: Survey, data: LineFigureData, lines: list[str] | None = None) -> Figure:
    """Transponder trajectories in the transceiver frame: raw, after heading deviation
    (eq 1, with levelling), after cross-track correction (eq 8) (Figs 8 and 9)."""
    idxs = survey.line_indices()
    lines = lines or list(data.geometry)
    fig = Figure(figsize=(MAX_WIDTH_IN, 4.2))
    axes = [fig.add_subplot(1, 3, i + 1) for i in range(3)]
    for lab in lines:
        g, r = data.geometry[lab], survey.r_t[idxs[lab]]
        stages = (r, corrected_fixes(g, r, cross_track=False), corrected_fixes(g, r))
        for ax, q in zip(axes, stages):
            ax.plot(q[:, 0], q[:, 1], ".", ms=2, label=printable(lab))
    for ax, t in zip(axes, ("(a) raw fixes, frame t", "(b) heading deviation corrected",
                            "(c) and cross-track corrected")):
        ax.set_title(t, fontsize=LEGEND_FONTSIZE + 1)
        ax.set_xlabel("X (m)")
        ax.set_ylabel("Y (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=LEGEND_FONTSIZE, markerscale=3)
    return fig


def line_figure(survey: Survey, data: LineFigureData, label: str) -> Figure:
    """One line (Fig 7): (a) the transceiver track and its fitted course, E-N about the
    transponder (frame n, m); (b) the heading's deviation from the line's course,
    heading - course wrapped to (-180, 180] deg (eq 1's delta theta: no jump where the
    heading crosses north); (c) the cross-track error (m, + starboard of the course).
    Every axis is scaled to its data with a minimum span (:func:`axis_limits`)."""
    g = data.geometry[label]
    idx = survey.line_indices()[label]
    t = survey.time[idx] - survey.time[idx][0]
    T = data.transponder_n
    fig = Figure(figsize=(MAX_WIDTH_IN, 3.8))
    a, b, c = (fig.add_subplot(1, 3, i + 1) for i in range(3))
    h = g.p_tr_n[:, :2] - T[:2]
    a.plot(h[:, 0], h[:, 1], ".", ms=2, label="transceiver track")
    s = (g.p_tr_n[:, :2] - g.B_n) @ g.y_c_n[:2]
    ends = g.B_n - T[:2] + np.outer([s.min(), s.max()], g.y_c_n[:2])
    course = f"{round(g.theta_deg, 1) % 360.0:.1f}°"
    a.plot(ends[:, 0], ends[:, 1], "r-", lw=1, label=f"fit, course {course}")
    a.set_xlim(*axis_limits(h[:, 0], ends[:, 0], min_span=MIN_SPAN_M))
    a.set_ylim(*axis_limits(h[:, 1], ends[:, 1], min_span=MIN_SPAN_M))
    a.set_xlabel("East of transponder (m)")
    a.set_ylabel("North of transponder (m)")
    a.set_title("(a) track and fitted course", fontsize=LEGEND_FONTSIZE + 1)
    a.legend(fontsize=LEGEND_FONTSIZE)
    dev = g.dtheta_deg
    b.plot(t, dev, lw=0.8)
    b.axhline(0.0, color="r", lw=1)
    b.set_ylim(*axis_limits(dev, 0.0, min_span=MIN_SPAN_DEG))
    b.set_xlabel("time in line (s)")
    b.set_ylabel(f"heading − course {course} (deg)")
    b.set_title("(b) heading deviation from the course", fontsize=LEGEND_FONTSIZE + 1)
    c.plot(t, g.cross_track_m, lw=0.8)
    c.axhline(0.0, color="r", lw=1)
    c.set_ylim(*axis_limits(g.cross_track_m, 0.0, min_span=MIN_SPAN_M))
    c.set_xlabel("time in line (s)")
    c.set_ylabel("cross-track error, + starboard (m)")
    c.set_title("(c) cross-track error", fontsize=LEGEND_FONTSIZE + 1)
    for ax in (a, b, c):
        ax.grid(alpha=0.3)
    fig.suptitle(f"Line {printable(label)}")
    fig.tight_layout()
    return fig


def profile_figure(depth_m: np.ndarray, speed_mps: np.ndarray, source: str, *,
                   transceiver_depth_m: float | None = None, transponder_depth_m: float | None = None) -> Figure:
    """The sound-velocity profile the calibration used: speed (m/s) against depth (m,
    positive down, drawn downwards), its samples marked, with the transceiver's and the
    transponder's depths (m, positive down) as horizontal lines when known."""
    depth_m, speed_mps = np.asarray(depth_m, dtype=float), np.asarray(speed_mps, dtype=float)
    fig = Figure(figsize=(MAX_WIDTH_IN * 0.5, 4.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(speed_mps, depth_m, "-", lw=1, color="C0")
    ax.plot(speed_mps, depth_m, ".", ms=3, color="C0", label=f"profile ({depth_m.size} samples)")
    marks = [(transceiver_depth_m, "transceiver", "C2"), (transponder_depth_m, "transponder", "C3")]
    for z, what, colour in marks:
        if z is not None and np.isfinite(z):
            ax.axhline(z, color=colour, lw=1, ls="--", label=f"{what} {z:.1f} m")
    depths = [depth_m] + [np.array([z]) for z, _, _ in marks if z is not None and np.isfinite(z)]
    lo, hi = axis_limits(*depths, min_span=1.0)
    ax.set_ylim(hi, lo)                                             # depth down
    ax.set_xlim(*axis_limits(speed_mps, min_span=1.0))
    ax.set_xlabel("sound speed (m/s)")
    ax.set_ylabel("depth (m, positive down)")
    ax.set_title(source if len(source) <= 60 else "…" + source[-59:], fontsize=LEGEND_FONTSIZE + 1)
    ax.legend(fontsize=LEGEND_FONTSIZE, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def iterations_figure(survey: Survey, data: LineFigureData, label: str) -> Figure:
    """The iterative fits on one line: X-Y and Y-Z planes at stages of iteration 1 and at
    the end (Fig 10); needs the line's result with its ``history``."""
    g = data.geometry[label]
    r = survey.r_t[survey.line_indices()[label]]
    ln = data.lines[label]
    hist = ln["history"]
    h1 = hist[1] if len(hist) > 1 else hist[0]
    stages = [("(a) start", (0, 0, 0)), (f"(b) alpha={h1['alpha']:.2f}", (h1["alpha"], 0, 0)),
              (f"(c) +beta={h1['beta']:.2f}, gamma={h1['gamma']:.2f}", (h1["alpha"], h1["beta"], h1["gamma"])),
              (f"(d) after {ln.get('iterations', len(hist) - 1)} iterations",
               (ln["alpha_deg"], ln["beta_deg"], ln["gamma_deg"]))]
    fig = Figure(figsize=(MAX_WIDTH_IN, 5.6))
    for k, (title, ang) in enumerate(stages):
        q = corrected_fixes(g, r, misalignment2C_bt(*ang))
        for row, (i, j) in enumerate(((0, 1), (1, 2))):
            ax = fig.add_subplot(2, 4, 1 + k + 4 * row)
            ax.plot(q[:, i], q[:, j], ".", ms=2)
            coef = np.polyfit(q[:, 1], q[:, 0 if row == 0 else 2], 1)
            ys = np.linspace(q[:, 1].min(), q[:, 1].max(), 2)
            fit = np.polyval(coef, ys)
            if row == 0:
                ax.plot(fit, ys, "r-", lw=1)
                ax.set_xlabel("X (m)")
                ax.set_ylabel("Y (m)")
                ax.set_title(title, fontsize=LEGEND_FONTSIZE)
            else:
                ax.plot(ys, fit, "r-", lw=1)
                ax.set_xlabel("Y (m)")
                ax.set_ylabel("Z (m)")
            ax.grid(alpha=0.3)
    fig.suptitle(f"Iterative estimation, line {printable(label)}")
    fig.tight_layout()
    return fig


def png_bytes(fig: Figure, dpi: float = 100) -> bytes:
    """``fig`` as PNG bytes (tight bounding box, stamped with the run id, ``usblcal._io.png_metadata``)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png", bbox_inches="tight", metadata=png_metadata())
    return buf.getvalue()


def save_png(fig: Figure | bytes, path: str | Path, dpi: float = 110) -> Path:
    """Write ``fig`` (a Figure, or PNG bytes from :func:`png_bytes`) to ``path`` whole or not at all."""
    data = fig if isinstance(fig, bytes) else png_bytes(fig, dpi)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


def write_line_figures(out_dir: str | Path, survey: Survey, runs: dict, line: str | None = None) -> list[Path]:
    """Write the standard figure set of a line-method calibration; ``runs`` maps a name ('x', 'z',
    'both') to a :class:`~usblcal.api.CalibrationRun`. Returns the paths written."""
    out = Path(out_dir)            # created by the first write if missing
    first = next(iter(runs.values()))
    grid_survey = survey
    cal, survey = first.calibration.in_plane(grid_survey)     # a map grid: drawn in true metres
    T = np.asarray(cal.transponder_n, dtype=float)
    data = LineFigureData.of(survey, T, cal.lever_arm_b, line_results=[ln.to_dict() for ln in first.result.lines])
    line = line or next(iter(data.geometry))
    raw = cal.georeference(survey, calibrated=False)[0] - T
    paths = [save_png(tracks_figure(data), out / "fig05_tracks.png"),
             save_png(fixes_figure(survey, raw, "Raw USBL positioning (no calibration)"), out / "fig06_raw_fixes.png"),
             save_png(line_figure(survey, data, line), out / f"fig07_line_{line}.png"),
             save_png(corrections_figure(survey, data, [line]), out / f"fig08_corrections_{line}.png"),
             save_png(corrections_figure(survey, data), out / "fig09_corrections_all.png"),
             save_png(iterations_figure(survey, data, line), out / f"fig10_iterations_{line}.png")]
    for k, (name, run) in enumerate(runs.items()):
        eq = {"x": "eq 12 (X)", "z": "eq 13 (Z)", "both": "X and Z"}[run.result.roll_from]
        c = run.calibration.in_plane(grid_survey)[0]
        paths.append(save_png(fixes_figure(survey, c.georeference(survey)[0] - T,
                                        f"Calibrated, roll from {eq}: alpha={c.alpha_deg:.3f}, beta={c.beta_deg:.3f}, "
                                        f"gamma={c.gamma_deg:.3f} deg"),
                           out / f"fig{11 + k}_calibrated_roll_{name}.png"))
    return paths


#: old name of the line method's figures, read with a DeprecationWarning
__getattr__ = _lazy.deprecated_names(__name__, {"write_seed_figures": "write_line_figures"})
