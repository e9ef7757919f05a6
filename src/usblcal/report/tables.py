"""Plain-text tables of results, laid out like Chen's (2013) Tables 2-4 (angles in degrees)."""

from __future__ import annotations

from .._text import number
from ..estimate.line import LineMethodResult, LineResult
from ..geometry import PositioningStats

__all__ = ["iteration_table", "lines_table", "positioning_table"]


def iteration_table(line: LineResult) -> str:
    """The iteration history of one line (Chen's (2013) Table 2)."""
    rows = [f"Iteration history, line {line.line} (roll from {line.roll_from.upper()})",
            f"{'k':>3} {'d_alpha':>9} {'d_beta':>9} {'d_gamma':>9} {'alpha':>9} {'beta':>9} {'gamma':>9}"]
    for h in line.history:
        rows.append(f"{h['k']:>3} {number(h['d_alpha']):>9} {number(h['d_beta']):>9} {number(h['d_gamma']):>9} "
                    f"{h['alpha']:>9.4f} {h['beta']:>9.4f} {h['gamma']:>9.4f}")
    return "\n".join(rows)


def lines_table(result: LineMethodResult, title: str | None = None) -> str:
    """Per-line estimates with their mean and sample standard deviation (Tables 3 and 4)."""
    eq = {"x": "eq 12 (X)", "z": "eq 13 (Z)", "both": "X and Z"}[result.roll_from]
    rows = [title or f"Per-line estimates, roll from {eq}",
            f"{'line':<6} {'d (m)':>8} {'course':>7} {'alpha':>9} {'beta':>9} {'gamma':>9} {'iter':>5} "
            f"{'conv':>5} {'fixes':>6}"]
    for ln in result.lines:
        rows.append(f"{ln.line:<6} {ln.d_m:>8.2f} {ln.course_deg:>7.1f} {ln.alpha_deg:>9.4f} {ln.beta_deg:>9.4f} "
                    f"{ln.gamma_deg:>9.4f} {ln.iterations:>5d} {('yes' if ln.converged else 'NO'):>5} {ln.n_fixes:>6d}")
    rows.append(f"{'mean':<6} {'':>8} {'':>7} {result.alpha_deg:>9.4f} {result.beta_deg:>9.4f} "
                f"{result.gamma_deg:>9.4f}")
    rows.append(f"{'std':<6} {'':>8} {'':>7} {number(result.alpha_std_deg):>9} {number(result.beta_std_deg):>9} "
                f"{number(result.gamma_std_deg):>9}")
    if len(result.lines_used) < len(result.lines):
        rows.append(f"(mean and std over {', '.join(result.lines_used)})")
    return "\n".join(rows)


def positioning_table(before: PositioningStats, after: dict[str, PositioningStats] | PositioningStats) -> str:
    """Scatter of the georeferenced transponder before and after calibration (m)."""
    cols = {"before": before}
    cols.update(after if isinstance(after, dict) else {"after": after})
    width = max(12, *(len(k) + 2 for k in cols))
    head = f"{'':<22}" + "".join(f"{k:>{width}}" for k in cols)
    rows = ["Transponder positioning about the known position (m)", head]

    def row(name, get, decimals=2):
        rows.append(f"{name:<22}" + "".join(f"{number(get(s), decimals):>{width}}" for s in cols.values()))

    for i, ax in enumerate("ENU"):
        row(f"SD {ax}", lambda s, i=i: s.sd_enu_m[i])
    for i, ax in enumerate("ENU"):
        row(f"bias {ax}", lambda s, i=i: s.bias_enu_m[i])
    row("DRMS", lambda s: s.drms_m)
    row("2DRMS", lambda s: s.two_drms_m)
    row("DRMS % slant range", lambda s: s.drms_pct_of_range, 3)
    row("mean slant range", lambda s: s.mean_slant_range_m, 1)
    row("fixes", lambda s: s.n_fixes, 0)
    return "\n".join(rows)
