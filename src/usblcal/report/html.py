"""The calibration report: one self-contained HTML file a party chief attaches to the job.

:func:`build_report` turns a result dict (usblcal's JSON contract: the line method's
``LineMethodResult.to_dict()`` with per-line history, or a least-squares result with ``sigma``
and ``correlation``) and, optionally, the survey it came from into HTML; figures are PNGs
embedded as base64 data URIs, the style sheet is inline and there is no script, font or
link to fetch, so the file opens anywhere without network access.

Sections: document control (number, revision, issue date, vessel and job; the print style
sheet repeats them on every page with "page k of n"), job and equipment (:mod:`.sections`,
the metadata of :class:`~.job.JobInfo`),
summary (angles with 1-sigma, the headline: verification of a separate survey and
calibration QC, method, convention, fixes used and rejected by reason), values to enter
per target system, checks (calibration QC, verification: the words and colours of the
headline, from one function), the calibration record, positioning before/after, data
quality, sensor statistics, per-line table (Chen's (2013) Table 3), iteration history (Table
2), least-squares parameters, sigmas and correlations (when present), warnings, figures,
numbered in reading order (before/after, calibrated fixes, spins, residuals, then
Chen's (2013) Figures 5-10), the appendix "How to read this report" and the sign-off. The style
sheet has a print part (A4, figures and table rows kept whole, table heads repeated, two
figures to a page, words never broken) for the PDF of :mod:`usblcal.report.pdf`. Limits are
shown as :mod:`.limits` says; text from elsewhere goes through :func:`._markup.prose`.
See docs/report.md.
"""

from __future__ import annotations

import base64
import datetime as _dt
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._io import current_run_id, write_text_atomic
from .._text import number
from ..calibration import Calibration
from ..geometry import circular_stats_deg
from ..read.survey import Survey
from ..verify.checks import VerifyThresholds
from ..verify.thresholds import CalibrationThresholds, from_mapping
from . import sections
from ._markup import block, method_words, prose, words
from ._markup import e as _e
from ._markup import num as _num
from ._markup import table as _table
from .content import ReportContent, report_content
from .diagnostics import RESIDUAL_AGAINST, RESIDUAL_HINT, before_after_figure, residuals_figure, spin_figure
from .export import (
    AFTER_ENTERING,
    DOUBLE_CORRECTION_WARNING,
    NOT_DETERMINED,
    REQUIRE_DEG,
    RESIDUAL_NOTE,
    export_table,
    shown_systems,
    vendor,
)
from .figures import (
    LineFigureData,
    corrections_figure,
    fixes_figure,
    iterations_figure,
    line_figure,
    png_bytes,
    profile_figure,
    save_png,
    tracks_figure,
)
from .job import JobInfo
from .limits import Limits, limit_text
from .summary import ANGLES, fix_accounting

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["build_report", "render_report", "write_report", "report_figures", "figure_name", "data_quality"]

_DPI = 100      # the embedded figures' resolution: 10 in wide = 1000 px

#: Tallest printed figure, mm: two figures with their captions share an A4 page (267 mm of
#: text height within 15 mm margins).
PRINT_FIGURE_MAX_MM = 118

_CSS = """
body{font-family:Helvetica,Arial,sans-serif;margin:2em auto;max-width:1150px;color:#1a1a1a;line-height:1.4}
h1{border-bottom:3px solid #1f4e79;padding-bottom:.2em}h2{color:#1f4e79;border-bottom:1px solid #ccc;margin-top:2em}
table{border-collapse:collapse;margin:.6em 0 1em 0;font-size:.88em}
th,td{border:1px solid #bbb;padding:3px 7px;text-align:right;vertical-align:top}
th{background:#e8eef5}td.l,th.l{text-align:left}
.pass{background:#d9f2d9;font-weight:bold}.fail{background:#f8d0d0;font-weight:bold}
.unconf{background:#fff1c6}.none{background:#ececec}
.warn{background:#fff1c6;border-left:5px solid #e0a800;padding:.6em 1em;margin:1em 0}
.big{font-size:1.25em}figure{margin:1.2em 0;page-break-inside:avoid;break-inside:avoid}
figure img{display:block;max-width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:.88em;color:#444}code{background:#f2f2f2;padding:0 3px}.small{font-size:.85em;color:#555}
thead{display:table-header-group}tr{page-break-inside:avoid;break-inside:avoid}
th,td{overflow-wrap:normal;word-break:normal;hyphens:manual}td code{overflow-wrap:anywhere}
#document table{font-size:.95em}#document td{min-width:9em}
@media print{body{margin:0;max-width:none;font-size:10pt}
h1,h2,h3{page-break-after:avoid;break-after:avoid}table{font-size:7.5pt;max-width:100%}
th,td{padding:2px 3px}td:not(.l),td b,td .big{white-space:nowrap}
figure{margin:0 0 3mm 0}figure img{max-height:%(fig_mm)smm;width:auto;border:0}
#appendix{page-break-before:always;break-before:page}}
""".replace("%(fig_mm)s", f"{PRINT_FIGURE_MAX_MM:g}")


def _png(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


# ------------------------------------------------------------------------------- figures


def report_figures(result: dict, survey: Survey, cal: Calibration | None = None,
                   limits: Limits | None = None, diagnostics: dict | None = None) -> list[tuple[str, str, Figure]]:
    """[(id, caption, Figure)] of the report in reading order, numbered from 1: the id is
    :func:`figure_name` (``fig01-before-after``), the caption starts ``Figure 1.``. Positions
    are georeferenced with the whole calibration (:meth:`Calibration.georeference`), as
    ``apply`` and ``verify`` do. ``limits``: the limits in force (default: the result's
    ``thresholds``), drawn in the spin figures and named in their captions. With a map
    grid (the result's ``grid``), everything is drawn in true metres in its local plane
    (true north at the survey centre: :meth:`Calibration.in_plane`). ``diagnostics``:
    the diagnostics' figures block (:mod:`usblcal.verify.diagnostics`; default: the result's
    stored ``diagnostics.figures``, else computed on ``survey``), drawn last (:mod:`.qcfigures`)."""
    from ..verify import classify_legs
    cal, survey = (cal or Calibration.from_dict(result)).in_plane(survey)
    if limits is None:
        stored = block(result, "thresholds")
        limits = Limits.of(from_mapping(CalibrationThresholds, stored.get("calibration")),
                           from_mapping(VerifyThresholds, stored.get("verify")), block(stored, "set_by"))
    th = limits.verify
    T = np.asarray(cal.transponder_n, dtype=float)
    kinds = classify_legs(survey, T, cal.lever_arm_b, th)
    data = LineFigureData.of(survey, T, cal.lever_arm_b, labels=[k for k, v in kinds.items() if v == "line"],
                             line_results=result.get("lines") or [])
    raw = cal.georeference(survey, calibrated=False)[0] - T
    P, ok = cal.georeference(survey)
    after = P - T
    shown = survey if ok.all() else survey.subset(np.flatnonzero(ok))
    after_shown = after[ok]
    with_history = [lab for lab, ln in data.lines.items() if len(ln.get("history") or []) > 1 and lab in data.geometry]
    line = with_history[0] if with_history else next(iter(data.geometry), None)
    a, b, g = cal.misalignment_deg
    figs = [("before-after", "Before and after: horizontal scatter of the transponder without and with the "
             "calibration, with each DRMS circle (a), and after alone at its own scale (b).",
             before_after_figure(raw, after_shown)),
            ("calibrated", "Fixes georeferenced with the calibration, E-N and E-U (as Chen 2013, Figure 11).",
             fixes_figure(shown, after_shown, f"Calibrated: alpha={a:.3f}, beta={b:.3f}, gamma={g:.3f} deg"))]
    stations = shown.line_indices()
    where = limits.where("verify", "spin_radius_pct") or limits.where("verify", "surface_error_m")
    circle = (f"{th.spin_radius_pct:g} % of slant range" + (f" plus {th.surface_error_m:g} m" if th.surface_error_m
                                                            else ""))
    centre = "the spin's centre (the mean of the heading means)" if th.reference == "mean" else \
        "the known transponder"
    for lab in [k for k, v in kinds.items() if v == "station" and k in stations]:
        figs.append(("spin-" + _slug(lab),
                     f"Spin {lab}: calibrated fixes by heading, each heading's mean and the spin check's limit "
                     f"circle, {circle} about {centre}: {limits.describe('verify', 'spin_radius_pct')}"
                     + (f"; surface error {limits.describe('verify', 'surface_error_m')}" if th.surface_error_m
                        else "") + ".",
                     spin_figure(shown, lab, after_shown, th.spin_radius_pct, th.heading_gap_deg,
                                 surface_error_m=th.surface_error_m, reference=th.reference,
                                 limit_note=f"set by {where}" if where else None)))
    for against in RESIDUAL_AGAINST:
        figs.append((f"residuals-{against.replace('_', '-')}", "Residuals (calibrated position minus known "
                     f"transponder) against {RESIDUAL_AGAINST[against].split(' (')[0]}: {RESIDUAL_HINT[against]}.",
                     residuals_figure(shown, after_shown, against, transponder_n=T, lever_arm_b=cal.lever_arm_b)))
    model = cal.fix_model
    if model is not None:           # the profile the fixes went through
        from ..geometry import transceiver_track
        z0 = model.surface_height
        z_tr = float(z0 - np.mean(transceiver_track(survey, cal.lever_arm_b)[:, 2]))
        casts = "" if model.casts is None else f", the first of {len(model.casts)} casts in time"
        figs.append(("sound-velocity-profile", "The sound-velocity profile the fixes went through "
                     f"({model.profile.source}{casts}): speed against depth, with the transceiver's mean depth and "
                     "the transponder's depth.",
                     profile_figure(model.profile.depth_m, model.profile.speed_mps, str(model.profile.source),
                                    transceiver_depth_m=z_tr, transponder_depth_m=float(z0 - T[2]))))
    if data.geometry:
        figs.append(("tracks", "Survey tracks of the transceiver around the transponder, with each line's "
                     "reference course (dashed) (as Chen 2013, Figure 5).", tracks_figure(data)))
    figs.append(("raw", "Raw fixes by line: transponder positions georeferenced with no calibration "
                 "(E-N and E-U, relative to the known transponder) (as Chen 2013, Figure 6).",
                 fixes_figure(survey, raw, "Raw USBL positioning (no calibration)")))
    if line is not None:
        figs += [(f"line-{_slug(line)}", f"Line {line}: track and fitted course, heading deviation from the "
                  "course, cross-track error (as Chen 2013, Figure 7).", line_figure(survey, data, line)),
                 (f"corrections-{_slug(line)}", f"Line {line}: the transponder in the transceiver frame, raw, "
                  "after the heading-deviation correction (eq 1) and after the cross-track correction (eq 8) "
                  "(as Chen 2013, Figure 8).", corrections_figure(survey, data, [line])),
                 ("corrections-all", "The same corrections for every line (as Chen 2013, Figure 9).",
                  corrections_figure(survey, data, list(data.geometry)))]
    if line is not None and line in with_history:
        figs.append((f"iterations-{_slug(line)}", f"The iterative fits of line {line} (X-Y plane: heading, eq 10; "
                     "Y-Z plane: pitch, eq 11) (as Chen 2013, Figure 10).", iterations_figure(survey, data, line)))
    from .qcfigures import diagnostic_figures
    if diagnostics is None:         # the result's, else computed here on the survey (as the report's QC rows)
        diagnostics = block(block(result, "diagnostics"), "figures")
        if not block(result, "diagnostics"):
            from ..verify.diagnostics import diagnostics as run_diagnostics
            diagnostics = run_diagnostics(survey, cal, limits.calibration).figures
    figs += diagnostic_figures(diagnostics)
    figs = [f for f in figs if f[2] is not None]
    return [(figure_name(n, kind), f"Figure {n}. {cap}", fig) for n, (kind, cap, fig) in enumerate(figs, 1)]


def _slug(label: str) -> str:
    """A line or leg label as a file-name and id part (letters, digits, '_')."""
    return "".join(c if c.isalnum() else "_" for c in str(label))


def figure_name(number: int, kind: str) -> str:
    """The id of the report's Figure ``number`` (its ``<figure id>`` and the stem of its
    file, :func:`write_report_figures`): ``fig01-before-after``; numbered in reading order."""
    return f"fig{number:02d}-{kind}"


# --------------------------------------------------------------------------- data quality


def _mmm(a) -> tuple[float, float, float]:
    a = np.asarray(a, dtype=float)
    return float(a.min()), float(a.mean()), float(a.max())


def data_quality(survey: Survey, gap_factor: float = 3.0) -> dict:
    """Per leg: fixes, duration, median fix interval, gaps (intervals over ``gap_factor``
    times the median), heading circular mean and SD, pitch, roll, slant range and antenna
    height min/mean/max; whole survey: the same."""
    rho = np.linalg.norm(survey.r_t, axis=1)
    legs = {}
    for lab, idx in survey.iter_line_indices():
        t = survey.time[idx]
        dt = np.diff(t)
        med = float(np.median(dt)) if len(dt) else float("nan")
        gaps = dt[dt > gap_factor * med] if len(dt) else dt
        legs[lab] = {"n_fixes": int(len(idx)), "duration_s": float(t[-1] - t[0]), "median_interval_s": med,
                     "n_gaps": int(len(gaps)), "max_gap_s": float(gaps.max()) if len(gaps) else 0.0,
                     "pitch_deg": _mmm(survey.pitch[idx]), "roll_deg": _mmm(survey.roll[idx]),
                     "heading_deg": circular_stats_deg(survey.heading[idx]), "slant_range_m": _mmm(rho[idx]),
                     "antenna_height_m": _mmm(survey.p_n[idx, 2])}
    return {"legs": legs, "n_fixes": int(len(survey)), "pitch_deg": _mmm(survey.pitch),
            "roll_deg": _mmm(survey.roll), "slant_range_m": _mmm(rho), "antenna_height_m": _mmm(survey.p_n[:, 2]),
            "gap_factor": gap_factor, "gnss_quality": survey.meta.get("gnss_quality")}


# ------------------------------------------------------------------------------ sections


def _checks_rows(checks: list[dict], limits: Limits) -> tuple[list[list], list[str]]:
    rows, cls = [], []
    for c in checks:
        ok, adv = bool(c["passed"]), bool(c.get("advisory"))
        unit = str(c.get("unit") or "")
        measured = f"{c['measured']:.1f}" if unit == "% of fixes" else f"{c['measured']:.3f}"
        source = c.get("source_shown") or limits.source(c) or prose(c.get("source") or "not recorded")
        rows.append([prose(c["check"]), c["subject"], prose(c["criterion"]),
                     measured + (f" {unit}" if unit else ""), limit_text(c),
                     ("html", f"<span class=small>{_e(source)}</span>"),
                     "PASS" if ok else ("CHECK (advisory)" if adv else "FAIL")])
        cls.append("pass" if ok else ("unconf" if adv else "fail"))
    return rows, cls


def _verdict(result: dict) -> str:
    """A banner above everything when the result's sanity checks say it is not a calibration."""
    s = result.get("sanity")
    if not isinstance(s, dict):
        s = {}
    bad = [f for f in s.get("findings", []) if isinstance(f, dict) and f.get("severity") == "error"]
    if s.get("verdict") != "not a calibration":
        return ""
    items = "".join(f"<li><b>{_e(f.get('code'))}</b>: {_e(prose(f.get('message') or ''))}</li>" for f in bad)
    return ("<div class=fail id=verdict><h2>NOT A CALIBRATION</h2><p>Do not enter these values: the result's own "
            "checks say it cannot be right.</p><ul>" + items + "</ul></div>")


def _verdict_span(v: tuple[str, str], id_: str) -> tuple[str, str]:
    return ("html", f"<span class={v[1]} id={id_}>{_e(v[0])}</span>")


_ROLL_FROM = {"x": "the mean X of each line (eq 12)", "z": "the mean Z of each line (eq 13)",
              "both": "the mean X and Z of each line (eqs 12 and 13)"}


def _summary(result: dict, cal: Calibration, verdicts: dict, source: str | None) -> str:
    sig = {k: cal.sigma(k) for k in ANGLES}
    how = cal.covariance_source
    acc = fix_accounting(result)
    labels = {"alpha_deg": "alpha (heading, about up)", "beta_deg": "beta (pitch, about starboard)",
              "gamma_deg": "gamma (roll, about forward)"}
    rows = [[labels[k], ("html", f"<span class=big>{float(result[k]):+.4f}</span>"),
             "" if sig[k] is None else f"± {sig[k]:.4f}"] for k in ANGLES]
    head = ["misalignment", "estimate (deg)", "1-sigma (deg)"]
    al = block(result, "alignment")
    if al.get("current") and isinstance(al.get("new_deg"), dict):       # old, residual and new side by side
        cur, new, nsig = al["current"]["usblcal_deg"], al["new_deg"], al.get("new_sigma_deg") or {}
        det = al.get("determined") or {}
        head = ["misalignment", "current (deg)", "residual (deg)", "1-sigma (deg)", "new (deg)", "new 1-sigma (deg)",
                "this survey"]
        rows = [[r[0], f"{cur[k[:-4]]:+.4f}", r[1], r[2],
                 ("html", f"<span class=big>{float(new[k[:-4]]):+.4f}</span>"),
                 "" if nsig.get(k[:-4]) is None else f"± {nsig[k[:-4]]:.4f}",
                 "determined" if (det.get(k[:-4]) or {}).get("determined") else NOT_DETERMINED]
                for r, k in zip(rows, ANGLES)]
    elif al and not al.get("current_given"):
        rows.append(["", ("html", f"<b>{_e(RESIDUAL_NOTE)}</b>"), ""])
    rej = acc["rejected"]
    rej_txt = "none" if not rej else "; ".join(f"{n} {_e(r)}" for r, n in rej.items())
    info: list[list] = [["verification", _verdict_span(verdicts["verification"], "summary-verification")],
            ["calibration QC", _verdict_span(verdicts["qc"], "summary-qc")],
            ["method", method_words(result.get("method"))
             + (", roll from " + _ROLL_FROM.get(str(result["roll_from"]), str(result["roll_from"]))
                if result.get("roll_from") else "")],
            ["convention", ("html", f"<code>{_e(result.get('convention', '?'))}</code>")],
            ["1-sigma", prose(how)],
            ["fixes", f"{acc['used']} used of {acc['total']}"],
            ["rejected (by reason)", ("html", rej_txt)],
            ["transponder (E, N, U)", ", ".join(f"{v:.2f}" for v in result.get("transponder_n", []))],
            ["lever arm (x stbd, y fwd, z up)", ", ".join(f"{v:.3f}" for v in result.get("lever_arm_b", []))]]
    if source:
        info.append(["result file", source])
    return ("<h2 id=summary>Summary</h2>" + _table(head, rows, text=(6,) if len(head) == 7 else ())
            + _table(["", ""], info, left=2))


def _angle_cell(r, n: str) -> tuple[str, str]:
    """One angle of an export row: the new value (or the residual) with its 1-sigma, the
    current value and the residual beside it, or "not determined" with the reason."""
    sig = r.sigma_deg.get(n)
    txt = f"{_e(n)}<br><b>{r.values_deg[n]:+.4f}</b>" + ("" if sig is None else
                                                       f"<br><span class=small>± {sig:.4f}</span>")
    if r.kind == "new":
        txt += (f"<br><span class=small>current {r.current_deg[n]:+.4f}, residual {r.residual_deg[n]:+.4f}</span>"
                if r.current_deg is not None and r.residual_deg is not None else "")
        if r.enter(n) is None:
            txt += f"<br><b>{_e(NOT_DETERMINED)}</b><br><span class=small>{_e(r.reasons.get(n, ''))}</span>"
    return ("html", txt)


def _values_to_enter(result: dict, systems: list[str] | None = None) -> str:
    rows, cls = [], []
    table = export_table(result, keys=shown_systems(result, systems))
    for r in table:
        cells = [_angle_cell(r, n) for n in r.values_deg]
        status = ("<b>confirmed on this system</b>" if r.confirmed_on else
                  "confirmed" if r.confirmed else "<b>UNCONFIRMED</b>") + f"<br><span class=small>{_e(prose(r.source))}"
        status += (f"<br>assumption: {_e(prose(r.assumption))}" if r.assumption else "")
        status += "".join(f"<br>note: {_e(prose(n))}" for n in r.notes) + "</span>"
        rows.append([r.system, r.enter_where, *cells, ("html", f"{_e(r.axes)}<br>{_e(r.convention)}"),
                     ("html", status)])
        cls.append(None if r.confirmed else "unconf")
    residual = bool(table) and table[0].kind == "residual"
    al = result.get("alignment") if isinstance(result.get("alignment"), dict) else None
    head = ("<h2 id=export>Residuals (not values to enter)</h2>"
            f"<div class=warn><b>Current alignment not given.</b> {_e(RESIDUAL_NOTE)}</div>"
            f"<div class=warn><b>Warning.</b> {_e(DOUBLE_CORRECTION_WARNING)}</div>" if residual else
            "<h2 id=export>Values to enter</h2>"
            + ("" if al is None or al.get("current") is None else
               f"<p>New value = the current alignment of {_e(vendor(al['current']['system']).system)} "
               f"({_e(', '.join(f'{k} {v:+g}' for k, v in al['current']['as_given_deg'].items()))} deg) composed "
               "with the residual this survey measured, as rotations (not the sum of the angles). A value whose "
               f"1-sigma exceeds the required {al.get('require_deg', REQUIRE_DEG):g} deg is not offered. "
               f"<b>Check</b>: {_e(AFTER_ENTERING)}.</p>")
            + f"<div class=warn><b>Warning.</b> {_e(DOUBLE_CORRECTION_WARNING)}</div>")
    return (head + _table(["target system", "where to enter", "about the vertical", "about the athwartships axis",
                           "about the fore-aft axis", "convention assumed", "status"], rows, left=7, cls=cls)
            + "<p class=small>Each row is the same calibration, converted exactly (as a whole rotation) to that "
              "system's convention; values in degrees, 1-sigma propagated to first order. Where a vendor's "
              "convention is not confirmed the value is given under the stated assumption: check it on one known "
              "case before entering it.</p>")


def _check_table(checks: list[dict], limits: Limits) -> str:
    rows, cls = _checks_rows(checks, limits)
    return _table(["check", "leg(s)", "criterion", "measured", "limit", "source of the limit", "result"], rows,
                  left=3, cls=cls, text=(5,))


def _checks_section(qc: list[dict], ver: list[dict] | None, verdicts: dict, auto: bool, same_survey: str | None,
                    warnings: list[str], limits: Limits | None = None, ver_limits: Limits | None = None) -> str:
    limits = limits or Limits()
    ver_limits = ver_limits or limits
    out = ["<h2 id=checks>Checks</h2>", "<h3>Calibration QC</h3>",
           f"<p class=big>{_verdict_span(verdicts['qc'], 'checks-qc')[1]}</p>",
           "<p>Checks on the calibration survey itself: the acceptance criteria on the calibration (residual SD, "
           "scale factor), the installation advisory (misalignment) and the diagnostics (noise by heading sector "
           "and line, solved values against measured ones, GNSS height, misalignment per block)"
           + (", and the spin and transit checks where the calibration survey has spin stations or reciprocal "
              "lines" if auto else "")
           + (f", and the checks of the survey given as the verification, which is the calibration survey "
              f"({_e(same_survey)})" if same_survey else "")
           + ". The same data made the calibration, so this is quality control, not an independent "
             "verification.</p>"]
    out.append(_check_table(qc, limits) if qc else "<p>No check could be run.</p>")
    out += ["<h3>Verification</h3>", f"<p class=big>{_verdict_span(verdicts['verification'], 'checks-verification')[1]}"
            "</p>"]
    if ver is not None:
        out.append("<p>Checks of a separate verification survey by <code>usblcal verify</code> (spin: fixes at "
                   "several headings over the transponder; transit: reciprocal lines).</p>")
        if ver:
            out.append(_check_table(ver, ver_limits))
    else:
        out.append("<p>No separate verification survey was checked: run <code>usblcal verify</code> on one for "
                   "sign-off (<code>usblcal report --verification checks.json</code> puts it here).</p>")
    if warnings:
        out.append("<div class=warn><ul>" + "".join(f"<li>{_e(prose(w))}</li>" for w in warnings) + "</ul></div>")
    out.append("<p class=small>Each limit is settable for the job; its row says whether it is the default (and "
               "where the default comes from) or was set for this job, and where. Amber rows are advisory: they ask "
               "for a look, they do not fail the calibration. The appendix explains each check.</p>")
    return "\n".join(out)


def _grid_note(result: dict, what: str) -> str:
    """A sentence saying that ``what`` is in true metres in the local plane of the result's
    map grid (its ``grid`` block), or "" without one."""
    g = result.get("grid")
    if not isinstance(g, dict):
        return ""
    k, c = g.get("scale_factor"), g.get("convergence_deg")
    at = (f" (point scale factor {k:.6f}, convergence {c:+.4f} deg there)"
          if isinstance(k, (int, float)) and isinstance(c, (int, float)) else "")
    return (f" {what} true metres, in the local tangent plane about the survey centre, north the true north "
            f"there; the survey's grid is {g.get('crs')}{at}.")


def _positioning(before: dict, after: dict, note: str, grid_note: str = "") -> str:
    rows = []
    for i, ax in enumerate("ENU"):
        rows.append([f"SD {ax} (m)", before["sd_enu_m"][i], after["sd_enu_m"][i]])
    for i, ax in enumerate("ENU"):
        rows.append([f"SD {ax} (% of slant range)", before["sd_pct_of_range"][i], after["sd_pct_of_range"][i]])
    for i, ax in enumerate("ENU"):
        rows.append([f"bias {ax} (m)", before["bias_enu_m"][i], after["bias_enu_m"][i]])
    rows += [["DRMS (m)", before["drms_m"], after["drms_m"]], ["2DRMS (m)", before["two_drms_m"], after["two_drms_m"]],
             ["DRMS (% of slant range)", before["drms_pct_of_range"], after["drms_pct_of_range"]],
             ["mean slant range (m)", before["mean_slant_range_m"], after["mean_slant_range_m"]],
             ["fixes", before["n_fixes"], after["n_fixes"]]]
    rows = [[r[0]] + [_num(v, 3) if not isinstance(v, int) else v for v in r[1:]] for r in rows]
    return ("<h2 id=positioning>Positioning before and after</h2><p>Transponder positions of every fix, "
            "georeferenced without and with the calibration, about the known transponder (frame n: E, N, U). "
            "SD about the mean; DRMS and 2DRMS about the known position (bias included). "
            f"After: {_e(note)}.{_e(grid_note)}</p>"
            + _table(["", "before", "after"], rows))


def _quality(q: dict, source: str) -> str:
    def m3(t):
        return f"{t[0]:.2f} / {t[1]:.2f} / {t[2]:.2f}"
    rows = [[lab, d["n_fixes"], f"{d['duration_s']:.0f}", f"{d['median_interval_s']:.2f}", d["n_gaps"],
             f"{d['max_gap_s']:.1f}", f"{d['heading_deg'][0]:.1f} / {d['heading_deg'][1]:.1f}", m3(d["pitch_deg"]),
             m3(d["roll_deg"]),
             m3(d["slant_range_m"])] for lab, d in q["legs"].items()]
    rows.append(["all", q["n_fixes"], "", "", sum(d["n_gaps"] for d in q["legs"].values()), "", "",
                 m3(q["pitch_deg"]), m3(q["roll_deg"]), m3(q["slant_range_m"])])
    g = q.get("gnss_quality")
    gnss = (f"GNSS quality: {_e(g)}. " if g else "") + "GNSS HDOP, satellites and the antenna height: under Sensor " \
        "statistics."
    return (f"<h2 id=quality>Data quality</h2><p>Survey <code>{_e(source)}</code>.</p>"
            + _table(["leg", "fixes", "duration (s)", "median interval (s)", f"gaps (> {q['gap_factor']:g}× median)",
                      "longest gap (s)", "heading mean / SD (deg)", "pitch min/mean/max (deg)",
                      "roll min/mean/max (deg)", "slant range min/mean/max (m)"], rows)
            + f"<p>{gnss}</p>")


_LINE_KEYS = ("line", "n_fixes", "d_m", "course_deg", "alpha_deg", "beta_deg", "gamma_deg", "iterations", "converged",
              "P_Tz_m", "gamma_sensitivity_deg_per_m")


def _flat(ln: dict) -> dict:
    """A line's scalar keys, with one level of nested scalars as 'key.sub' (e.g. rms_m.x)."""
    out = {}
    for k, v in ln.items():
        if isinstance(v, dict):
            out.update({f"{k}.{a}": b for a, b in v.items() if isinstance(b, (int, float, str, bool))})
        elif isinstance(v, (int, float, str, bool)) and k != "roll_from":
            out[k] = v
    return out


def _lines(result: dict) -> str:
    lines = [_flat(ln) for ln in result.get("lines", []) if isinstance(ln, dict)]
    if not lines:
        return ""
    keys = [k for k in _LINE_KEYS if any(k in ln for ln in lines)]
    keys += sorted({k for ln in lines for k in ln if k not in keys})
    used = set(result.get("lines_used") or [ln.get("line") for ln in lines])
    rows = [[ln.get(k) if k != "line" else str(ln.get(k)) + ("" if ln.get("line") in used else " (not used)")
             for k in keys] for ln in lines]
    per_line_angles = any(k in keys for k in ANGLES)
    if per_line_angles:
        rows.append(["mean"] + [result.get(k) if k in ANGLES else None for k in keys[1:]])
        std = result.get("std_deg") or {}
        if std:
            rows.append(["std"] + [std.get(k[:-4]) if k in ANGLES else None for k in keys[1:]])
        intro = ("<h2 id=lines>Per-line estimates</h2><p>As Chen (2013), Table 3 (degrees; d: the course's offset "
                 "from the transponder, positive with the transponder to port)."
                 + _e(_grid_note(result, "Each course and offset d is in")) + "</p>")
    else:
        intro = ("<h2 id=lines>Per-leg summary</h2><p>What the result reports for each line or leg."
                 + _e(_grid_note(result, "Each course and offset is in")) + "</p>")
    return intro + _table(keys, rows)


def _history(result: dict) -> str:
    lines = [ln for ln in result.get("lines", []) if isinstance(ln, dict) and ln.get("history")]
    if not lines:
        return ""
    out = ["<h2 id=history>Iteration history</h2><p>As Chen (2013), Table 2, per line: increments of eqs 10-13 and the "
           "running estimates (degrees).</p>"]
    for i, ln in enumerate(lines):
        rows = [[h.get("k"), h.get("d_alpha"), h.get("d_beta"), h.get("d_gamma"), h.get("alpha"), h.get("beta"),
                 h.get("gamma")] for h in ln["history"]]
        out.append(f"<details{' open' if i == 0 else ''}><summary>line {_e(ln['line'])}: {len(rows) - 1} iterations, "
                   f"{'converged' if ln.get('converged') else 'NOT converged'}</summary>"
                   + _table(["k", "Δalpha", "Δbeta", "Δgamma", "alpha", "beta", "gamma"], rows) + "</details>")
    return "\n".join(out)


def _variance_test_text(vt: dict) -> str:
    """The chi-square test of the variance factor in words (docs/least-squares.md)."""
    words = {"consistent": "consistent with the stated noise", "no_redundancy": "no redundancy",
             "too_large": "INCONSISTENT: residuals larger than the stated noise allows (see the warnings)",
             "too_small": "INCONSISTENT: residuals smaller than the stated noise (sigmas pessimistic)"}
    def g(k, spec):     # plain text: the table escapes the cell
        v = vt.get(k)
        return v if isinstance(v, str) else number(v, spec=spec)
    return (f"chi-square {g('chi2', '.6g')} on {g('dof', '.6g')} degrees of freedom, P(larger) "
            f"{g('p_upper', '.3g')}, P(smaller) {g('p_lower', '.3g')}: "
            f"{words.get(str(vt.get('verdict')), str(vt.get('verdict')))}")


def _least_squares(result: dict, cal: Calibration, flag: float = 0.9) -> str:
    if cal.method != "lsq":
        return ""
    params, sig = result.get("parameters") or {}, result.get("sigma") or {}
    names = list(params) or list(sig)
    rows = [[words(n), params.get(n), sig.get(n)] for n in names]      # names in words, with units
    out = ["<h2 id=lsq>Least-squares parameters</h2>", _table(["parameter", "estimate", "1-sigma"], rows)]
    fit = [[k.replace("_", " "), result[k]] for k in ("variance_factor", "iterations", "converged") if k in result]
    if isinstance(result.get("variance_test"), dict):
        fit.append(["variance test", _variance_test_text(result["variance_test"])])
    if fit:
        out.append(_table(["fit", ""], fit))
    corr = result.get("correlation") or {}
    if corr.get("names") and corr.get("matrix"):
        cn = corr["names"]
        M = np.asarray(corr["matrix"], dtype=float)
        crow = [[words(n)] + [("html", f"<span{' class=fail' if i != j and abs(M[i, j]) > flag else ''}>"
                                       f"{M[i, j]:+.3f}</span>") for j in range(len(cn))] for i, n in enumerate(cn)]
        out += [f"<h3>Correlations</h3><p class=small>|r| above {flag:g} (marked) means the two parameters are poorly "
                "separated by this survey's geometry.</p>", _table([""] + cn, crow)]
    res = result.get("residuals") or {}
    if res:
        rr = [[f"RMS {k}", (res.get("rms_m") or {}).get(k), (res.get("rms_pct_slant_range") or {}).get(k)]
              for k in (res.get("rms_m") or {})]
        out += ["<h3>Residuals</h3>", _table(["", "m", "% of slant range"], rr),
                f"<p>fixes used: {_e(res.get('n_used', ''))}</p>"]
    return "\n".join(out)


# -------------------------------------------------------------------------------- report


def build_report(result: dict, survey: Survey | None = None, *, verification: dict | None = None,
                 source: str | None = None, title: str | None = None, run_checks: bool = True,
                 figures: bool = True, run_id: str | None = None, job: JobInfo | dict | None = None,
                 thresholds: CalibrationThresholds | None = None,
                 verify_thresholds: VerifyThresholds | None = None, command: str | None = None,
                 figure_files: dict | None = None, systems: list[str] | None = None) -> str:
    """The report as one HTML string (see module docstring): :func:`.content.report_content`
    decides what it shows, :func:`render_report` draws it.

    result: a usblcal result dict; survey: the survey it was computed from (figures, data
    quality, positioning; without it the result's own ``positioning`` is used if present);
    verification: a ``VerifyResult.to_dict()`` to include (a separate survey: the headline's
    verification; one that is the calibration survey, ``same_survey_as_calibration``, counts
    as calibration QC); otherwise, with ``run_checks`` and a survey, the spin and transit
    checks are run on the survey itself, as calibration QC. ``figures=False``
    leaves the figures out (faster; the tables are unchanged). ``run_id``: the run writing
    the report (default: the current ``usblcal._io.run_scope``'s), in a meta tag
    ``usblcal-run-id`` and on the page with the result's own ``run_id`` (the run that made
    the result shown; also in the meta tag ``usblcal-result-run-id``). ``job``: the job's
    metadata (default: the result's ``job``); ``thresholds``, ``verify_thresholds``: the
    limits of the calibration QC and of the spin and transit checks run here (default: the
    result's ``thresholds``, else the defaults). ``command``: the command writing the report
    (shown beside the one that made the result).
    ``figure_files``: a dict that receives each figure's PNG bytes under its file name
    (``fig01-before-after.png``). ``systems``: the target systems whose values to enter are
    shown (names or aliases; default: the result's ``export_systems``, else all).
    """
    content = report_content(result, survey, verification=verification, run_checks=run_checks, job=job,
                             thresholds=thresholds, verify_thresholds=verify_thresholds)
    return render_report(content, source=source, title=title, figures=figures, run_id=run_id, command=command,
                         figure_files=figure_files, systems=systems)


def render_report(content: ReportContent, *, source: str | None = None, title: str | None = None,
                  figures: bool = True, run_id: str | None = None, command: str | None = None,
                  figure_files: dict | None = None, systems: list[str] | None = None) -> str:
    """Draw the decided ``content`` as one HTML string (the keywords as :func:`build_report`'s)."""
    from .. import __version__
    c = content
    result, cal, survey, job, verdicts = c.result, c.cal, c.survey, c.job, c.verdicts
    before, after = c.before, c.after
    limits = c.limits or Limits.of(c.thresholds, c.verify_thresholds, {})
    ver_limits = c.verification_limits or limits
    run_id = run_id or current_run_id()
    written = _dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')
    result_run = result.get("run_id") if isinstance(result.get("run_id"), str) else None
    doc = sections.Document(job, result_run or run_id, written[:10])
    parts = [f"<h1>{_e(title or 'USBL calibration report')}</h1>",
             f"<p class=small>usblcal {_e(__version__)} — written {_e(written)}"
             + (f" — survey {_e(survey.source)}, {len(survey)} fixes" if survey is not None else " — no survey given: "
                "no figures or data quality") + "</p>",
             f"<p class=small id=run>Run id of this report: <code>{_e(run_id or 'not recorded')}</code> — it shows the "
             f"result of run <code>{_e(result_run or 'not recorded')}</code>"
             + (" (written by the same run)" if result_run and result_run == run_id else "") + "</p>",
             sections.document_section(doc),
             _verdict(result),
             f"<p class=big id=headline>{_verdict_span(verdicts['verification'], 'headline-verification')[1]} "
             f"{_verdict_span(verdicts['qc'], 'headline-qc')[1]}</p>",
             sections.job_section(result, cal, job, written=written, version=__version__, command=command),
             _summary(result, cal, verdicts, source), _values_to_enter(result, systems),
             _checks_section(c.qc, c.verification, verdicts, c.checks_run_here, c.same_survey,
                             c.verification_warnings, limits, ver_limits),
             sections.record_section(result, cal, job, survey, before, after)]
    if before and after:
        parts.append(_positioning(before, after, c.pos_note,
                                  _grid_note(result, "The positions and their spread are in")))
    if survey is not None:
        parts.append(_quality(data_quality(survey, c.thresholds.gap_factor), survey.source))
        parts.append(sections.sensors_section(survey))
    parts += [_lines(result), _history(result), _least_squares(result, cal, c.thresholds.correlation_flag)]
    warns = list(result.get("warnings") or [])
    if warns:
        parts.append("<h2 id=warnings>Warnings</h2><div class=warn><ul>"
                     + "".join(f"<li>{_e(prose(w))}</li>" for w in warns) + "</ul></div>")
    if survey is not None and figures:
        parts.append(_figures_section(result, survey, cal, figure_files, limits, c.diagnostics))
    parts.append(sections.appendix_section(limits))
    parts.append(sections.signoff_section(job))
    meta = "".join(f'<meta name="{k}" content="{_e(v)}">' for k, v in (("usblcal-run-id", run_id),
                                                                       ("usblcal-result-run-id", result_run)) if v)
    css = _CSS + sections.page_rules(doc)
    return ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>" + meta +
            f"<title>{_e(title or 'USBL calibration report')}</title><style>{css}</style></head><body>\n"
            + "\n".join(p for p in parts if p) + "\n</body></html>\n")


def _figures_section(result: dict, survey: Survey, cal: Calibration, files: dict | None,
                     limits: Limits | None = None, diagnostics: dict | None = None) -> str:
    """The figures, numbered in reading order; each ``<figure id>`` is its file's stem."""
    out = ["<h2 id=figures>Figures</h2>"]
    for fid, cap, fig in report_figures(result, survey, cal, limits, diagnostics or {}):
        data = png_bytes(fig, dpi=_DPI)
        if files is not None:
            files[f"{fid}.png"] = data
        out.append(f"<figure id=\"{_e(fid)}\"><img alt=\"{_e(cap)}\" src=\"{_png(data)}\">"
                   f"<figcaption>{_e(cap)}</figcaption></figure>")
    return "\n".join(out)


def write_report(path: str | os.PathLike | None, result: dict, survey: Survey | None = None, *,
                 figures_dir: str | os.PathLike | None = None, pdf: str | os.PathLike | None = None,
                 **kw) -> Path:
    """Write :func:`build_report` to ``path`` whole or not at all; with ``figures_dir`` also
    each figure as ``figures_dir/figNN-KIND.png`` (its caption's number), with ``pdf`` the
    report printed to that PDF (:func:`usblcal.report.pdf.html2pdf`; ``path`` may then be
    None for the PDF alone). Returns ``path``, or the PDF's path when ``path`` is None."""
    if path is None and pdf is None:
        raise ValueError("write_report needs the HTML path, the PDF path or both")
    files: dict[str, bytes] | None = {} if figures_dir is not None else None
    text = build_report(result, survey, figure_files=files, **kw)
    if pdf is not None:
        from .pdf import html2pdf
        html2pdf(text, pdf)
    if files is not None and figures_dir is not None:
        for name, data in files.items():
            save_png(data, Path(figures_dir) / name)
    if path is None:
        assert pdf is not None      # one of the two, checked above
        return Path(pdf)
    return write_text_atomic(path, text)
