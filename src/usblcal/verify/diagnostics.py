"""The diagnostics a surveyor reads after a calibration: is the noise alike everywhere, do
the solved offsets agree with the measured ones, does the GNSS height follow the tide, does
the misalignment hold over the survey.

Each is a :class:`~usblcal.verify.checks.CheckResult` with its figure and a settable limit
(:class:`~usblcal.verify.thresholds.CalibrationThresholds`), shown with the calibration QC
(docs/verify.md, "Diagnostics"):

- *residual noise by heading sector and by line*: each fix's horizontal residual (its
  georeferenced transponder minus the calibration's, frame n, E and N) over its slant range;
  the fixes grouped into 8 heading sectors of 45 deg (centred on 0, 45, ... deg) or by leg;
  a Brown-Forsythe test of equal spread (the distances from each group's median, compared
  by a one-way analysis of variance), robust to outliers;
- *solved against given*: each solved lever-arm component, range scale and array-face sound
  speed against its given or measured value, in the solved value's sigmas;
- *GNSS antenna height*: the height (frame n, U) less the tide table's height at each fix,
  or the height itself without a table; its drift (slope, m per hour) and spread (SD about
  that slope);
- *misalignment per block*: the three angles refitted on each leg (or each hour), every other
  parameter held at the calibration; a chi-square test that they are one misalignment.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..read.survey import Survey
from .checks import CheckResult
from .thresholds import CalibrationThresholds, sources

if TYPE_CHECKING:
    from ..calibration import Calibration
    from ..read.tide import TideTable

__all__ = ["SECTOR_DEG", "GIVEN_PARAMETERS", "Diagnostics", "diagnostics", "heading_sectors", "equal_spread",
           "block_misalignment", "time_blocks", "solved_against_given", "given_values", "gnss_height"]

#: The width of a heading sector (deg): 8 sectors centred on 0, 45, ..., 315 deg.
SECTOR_DEG = 45.0
#: A rejected fix: its whitened residual over this many robust SDs (an outlier, counted).
OUTLIER_SDS = 5.0
#: The GNSS height series kept for its figure: at most this many fixes, evenly spread (hours to
#: 5 decimals, heights to the millimetre), so the result JSON stays small.
SERIES_POINTS = 60
#: The resolution of the tests, relative to slant range (0.03 mm at 300 m, 1e-7 rad): residuals
#: below it are numerical noise (noise-free data), and no spread is compared there.
RESOLUTION = 1e-7
#: The median of the distance of a 2-D standard normal point from its centre (sqrt(2 ln 2)).
_RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))
#: The parameters a fit may solve that have a given or measured value: name, unit, words.
GIVEN_PARAMETERS = {"lever_x_m": ("m", "lever arm x (starboard)"), "lever_y_m": ("m", "lever arm y (forward)"),
                    "lever_z_m": ("m", "lever arm z (up)"), "range_scale": ("", "range scale"),
                    "array_sound_speed_mps": ("m/s", "array-face sound speed")}
#: What a solved value away from its given one asks for. The lever arm's rows fail; the range
#: scale's and face speed's are advisories (a sound speed to check, the calibration may hold).
_GIVEN_HINTS = {"lever": "the measured lever arm or the solution is wrong; check the measurement or the survey's "
                         "geometry",
                "range_scale": "the ranges are scaled: check the sound speed the USBL system uses",
                "array_sound_speed_mps": "the face speed differs from the one given or read from the profile: check "
                                         "the probe at the transceiver"}


@dataclass
class Diagnostics:
    """The diagnostics of one calibration on its survey: the checks (rows of the calibration
    QC) and the figures they were read from (``figures``: plain values, the result JSON's
    ``diagnostics`` block, docs/json-result.md)."""

    checks: list[CheckResult]
    figures: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        bad = sum(not c.passed for c in self.checks)
        return f"Diagnostics({len(self.checks)} checks, {bad} not passed)"

    def to_dict(self) -> dict:
        """The checks and figures as plain JSON-able values."""
        return {"checks": [c.to_dict() for c in self.checks], "figures": self.figures}

    def table(self) -> str:
        """Plain-text table: each check's figure against its limit, and its words."""
        rows = ["Diagnostics (docs/verify.md): noise by heading sector and line, solved against given, GNSS height, "
                "misalignment per block",
                f"{'check':<34} {'measured':>10} {'limit':>10} {'unit':<8} result"]
        for c in self.checks:
            verdict = "PASS" if c.passed else ("look" if c.advisory else "FAIL")
            rows.append(f"{c.check:<34} {_fig(c.measured):>10} {_fig(c.threshold):>10} {c.unit:<8} {verdict}")
            rows.append(f"  {c.criterion}")
        if not self.checks:
            rows.append("(no diagnostic could be run)")
        return "\n".join(rows)


def _fig(v: float) -> str:
    """A figure of the table: 4 significant digits (a p-value as small as it is)."""
    return f"{v:.4g}" if math.isfinite(v) else "n/a"


def given_values(lever_arm_b, face_speed_mps: float | None = None) -> dict[str, float]:
    """The given values the solved ones are checked against: the measured lever arm (b, m),
    a range scale of 1 (the ranges as the system measured them) and the array-face sound
    speed given or read from the profile (m/s; None: not checked)."""
    x, y, z = (float(v) for v in lever_arm_b)
    out = {"lever_x_m": x, "lever_y_m": y, "lever_z_m": z, "range_scale": 1.0}
    if face_speed_mps is not None:
        out["array_sound_speed_mps"] = float(face_speed_mps)
    return out


def heading_sectors(heading_deg: np.ndarray) -> np.ndarray:
    """The heading sector of each fix, 0-7: sector k holds headings within 22.5 deg of k x 45 deg."""
    h = np.mod(np.asarray(heading_deg, dtype=float) + SECTOR_DEG / 2.0, 360.0)
    return (h // SECTOR_DEG).astype(int) % int(round(360.0 / SECTOR_DEG))


def _f_sf(f: float, d1: int, d2: int) -> float:
    from scipy.stats import f as f_dist
    return float(f_dist.sf(f, d1, d2))


def equal_spread(points: np.ndarray, groups: np.ndarray, min_fixes: int) -> dict:
    """Brown-Forsythe test of equal spread of 2-D ``points`` (N, 2) between ``groups`` (N,).

    Each point's distance from its group's median (per axis) is taken; a one-way analysis of
    variance of those distances gives the p-value (small: the spreads differ). A group of fewer
    than ``min_fixes`` points is left out (counted). Returns the p-value (nan with fewer than
    two groups), each group's robust SD (median distance / sqrt(2 ln 2), the SD of one axis
    for round normal noise) and the largest over the smallest."""
    P = np.asarray(points, dtype=float)
    g = np.asarray(groups)
    dist, names, left_out = [], [], {}
    for k in np.unique(g):
        m = g == k
        if m.sum() < min_fixes:
            left_out[str(k)] = int(m.sum())
            continue
        d = np.linalg.norm(P[m] - np.median(P[m], axis=0), axis=1)
        dist.append(d)
        names.append(str(k))
    sd = {n: float(np.median(d)) / _RAYLEIGH_MEDIAN for n, d in zip(names, dist)}
    out = {"sd": sd, "left_out": left_out, "p_value": math.nan, "sd_ratio": math.nan, "f": math.nan}
    if len(dist) < 2:
        return out
    n_all = sum(len(d) for d in dist)
    grand = float(np.concatenate(dist).mean())
    between = sum(len(d) * (float(d.mean()) - grand) ** 2 for d in dist) / (len(dist) - 1)
    within = sum(float(((d - d.mean()) ** 2).sum()) for d in dist) / (n_all - len(dist))
    f = between / within if within > 0 else math.inf
    vals = list(sd.values())
    out.update(p_value=_f_sf(f, len(dist) - 1, n_all - len(dist)) if math.isfinite(f) else 0.0,
               f=float(f), sd_ratio=max(vals) / min(vals) if min(vals) > 0 else math.inf)
    return out


def _residuals(survey: Survey, cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Each fix's georeferenced transponder minus the calibration's (n, m), (N, 3), and the
    mask of the fixes that have one."""
    P, ok = cal.georeference(survey)
    assert cal.transponder_n is not None
    return P - np.asarray(cal.transponder_n, dtype=float), ok


def _inliers(rel: np.ndarray) -> np.ndarray:
    """The fixes whose relative residual (N, 2) or (N, 3) lies within OUTLIER_SDS robust SDs of
    the median: horizontally, the distance over the SD its median gives for round normal noise
    (median / sqrt(2 ln 2)); vertically, 1.4826 x the median absolute deviation."""
    d = np.linalg.norm(rel[:, :2] - np.median(rel[:, :2], axis=0), axis=1)
    keep = d <= OUTLIER_SDS * max(float(np.median(d)) / _RAYLEIGH_MEDIAN, 1e-12)
    if rel.shape[1] > 2:
        z = np.abs(rel[:, 2] - np.median(rel[:, 2]))
        keep &= z <= OUTLIER_SDS * max(1.4826 * float(np.median(z)), 1e-12)
    return keep


def _spread_check(name: str, what: str, groups: np.ndarray, rel_h: np.ndarray, rho: np.ndarray, t: np.ndarray,
                  th: CalibrationThresholds, src: str, hint: str, label_of) -> tuple[CheckResult | None, dict]:
    res = equal_spread(rel_h, groups, th.min_fixes_per_group)
    mean_rho = float(rho.mean())
    g = groups.astype(str)
    fig = {"groups": [{"group": label_of(k), "n_fixes": int((g == k).sum()), "sd_pct": 100.0 * v,
                       "sd_m_at_mean_range": v * mean_rho, "time_s": float(np.mean(t[g == k]) - t.min())}
                      for k, v in res["sd"].items()],
           "left_out": {label_of(k): n for k, n in res["left_out"].items()}, "p_value": res["p_value"],
           "sd_ratio": res["sd_ratio"], "mean_slant_range_m": mean_rho}
    if not math.isfinite(res["p_value"]) or max(res["sd"].values()) < RESOLUTION:
        fig["below_resolution"] = bool(res["sd"]) and max(res["sd"].values()) < RESOLUTION
        return None, fig
    p = float(res["p_value"])
    worst = max(fig["groups"], key=lambda d: d["sd_pct"])
    best = min(fig["groups"], key=lambda d: d["sd_pct"])
    ok = p >= th.residual_variance_p_min
    crit = (f"residual noise alike in every {what} (Brown-Forsythe p = {p:.3g}, limit {th.residual_variance_p_min:g}); "
            f"largest SD {worst['sd_pct']:.3f} % of slant range ({worst['group']}) is {res['sd_ratio']:.2f} x the "
            f"smallest ({best['group']})" + ("" if ok else f": {hint}"))
    return CheckResult(name, "all", p, th.residual_variance_p_min, "p-value", ok, crit,
                       {"sd_ratio": res["sd_ratio"], "largest": worst["group"], "smallest": best["group"],
                        "groups": len(fig["groups"])}, src, advisory=True), fig


def solved_against_given(cal: Calibration, given: Mapping[str, float], th: CalibrationThresholds
                         ) -> list[CheckResult]:
    """A row per solved parameter of :data:`GIVEN_PARAMETERS` that has a given value: its
    difference from it in sigmas of the solved value (limit ``solved_vs_given_sigmas``). The
    lever arm's rows fail; the range scale's and face speed's are advisories."""
    src = sources(th)["solved_vs_given_sigmas"]
    rows = []
    for name, (unit, words) in GIVEN_PARAMETERS.items():
        s = cal.sigma(name)
        if name not in given or s is None or not s > 0:
            continue
        v = _solved_value(cal, name)
        z = abs(v - float(given[name])) / s
        ok = z <= th.solved_vs_given_sigmas
        u = f" {unit}" if unit else ""
        rows.append(CheckResult(
            f"solved: {words}", "all", z, th.solved_vs_given_sigmas, "sigma", ok,
            f"solved {v:.4f}{u} against given {float(given[name]):.4f}{u}: {z:.2f} sigma ({s:.4f}{u}), "
            f"{'within' if ok else 'over'} {th.solved_vs_given_sigmas:g}"
            + ("" if ok else ": " + _GIVEN_HINTS["lever" if name.startswith("lever_") else name]),
            {"solved": v, "given": float(given[name]), "sigma": s, "unit": unit}, src,
            advisory=not name.startswith("lever_")))
    return rows


def _solved_value(cal: Calibration, name: str) -> float:
    if name.startswith("lever_"):
        return float(cal.lever_arm_b["xyz".index(name[6])])
    if name == "range_scale":
        return float(cal.range_scale)
    face = getattr(cal.fix_model, "array_sound_speed_mps", None)
    return math.nan if face is None else float(face)


def gnss_height(survey: Survey, th: CalibrationThresholds, tide: TideTable | None = None
                ) -> tuple[list[CheckResult], dict]:
    """The GNSS antenna height (n, U) less the tide at each fix (``tide``), or the height
    itself: its drift (least-squares slope, m per hour; limit ``gnss_height_drift_m_per_h``)
    and spread (SD about that slope; limit ``gnss_height_sd_m``). Both advisory."""
    t = np.asarray(survey.time, dtype=float)
    h = np.asarray(survey.p_n[:, 2], dtype=float)
    tide_h = None
    if tide is not None:
        tide_h = tide.height_at(t, what=f"the fixes of {survey.source}")
    y = h if tide_h is None else h - tide_h
    hours = (t - t.min()) / 3600.0
    fig: dict = {"tide": None if tide is None else tide.source, "n_fixes": int(len(t))}
    src = sources(th)
    if len(t) < 3 or float(np.ptp(hours)) <= 0:
        return [], fig
    A = np.column_stack([np.ones_like(hours), hours])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    slope = float(coef[1])
    sd = float(np.sqrt(resid @ resid / max(len(y) - 2, 1)))
    pick = np.unique(np.linspace(0, len(t) - 1, min(len(t), SERIES_POINTS)).round().astype(int))

    def series(v: np.ndarray, digits: int) -> list[float]:
        return [round(float(x), digits) for x in v[pick]]
    fig.update(drift_m_per_h=slope, sd_m=sd, duration_h=float(np.ptp(hours)), mean_m=float(y.mean()),
               hours=series(hours, 5), height_m=series(h, 3), tide_m=None if tide_h is None else series(tide_h, 3))
    what = "GNSS height less the tide" if tide is not None else "GNSS height (no tide table)"
    hint = ("the antenna height does not follow the tide table: check the GNSS height, its datum or the table"
            if tide is not None else "a tide or a GNSS height error: give a tide table (--tide FILE) to tell")
    ok_d = abs(slope) <= th.gnss_height_drift_m_per_h
    ok_s = sd <= th.gnss_height_sd_m
    return [CheckResult("GNSS height: drift", "all", abs(slope), th.gnss_height_drift_m_per_h, "m/h", ok_d,
                        f"{what} drifts {slope:+.3f} m/h over {np.ptp(hours):.2f} h: "
                        f"{'within' if ok_d else 'over'} {th.gnss_height_drift_m_per_h:g} m/h"
                        + ("" if ok_d else f" ({hint})"),
                        {"drift_m_per_h": slope, "tide": fig["tide"]}, src["gnss_height_drift_m_per_h"],
                        advisory=True),
            CheckResult("GNSS height: spread", "all", sd, th.gnss_height_sd_m, "m", ok_s,
                        f"{what}: SD {sd:.3f} m about its drift (heave included), "
                        f"{'within' if ok_s else 'over'} {th.gnss_height_sd_m:g} m"
                        + ("" if ok_s else " (GNSS height jumps or a poor vertical fix?)"),
                        {"sd_m": sd, "tide": fig["tide"]}, src["gnss_height_sd_m"], advisory=True)], fig


def _angle_jacobian(survey: Survey, cal: Calibration, P0: np.ndarray, step_deg: float = 1e-3) -> np.ndarray:
    """d(georeferenced transponder)/d(alpha, beta, gamma), (N, 3, 3), m per deg, by differences
    of :meth:`Calibration.georeference` (every other parameter held) from ``P0``, the
    georeferenced transponders at the calibration (a 1e-3 deg step: the error is under 1e-7 of
    the derivative)."""
    J = np.empty((len(survey), 3, 3))
    a0 = np.asarray(cal.misalignment_deg, dtype=float)
    for k in range(3):
        d = np.zeros(3)
        d[k] = step_deg
        hi, _ = replace(cal, misalignment_deg=tuple(a0 + d)).georeference(survey)
        J[:, :, k] = (hi - P0) / step_deg
    return J


def _whiteners(survey: Survey, cal: Calibration, R: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Per fix, W (3, 3) with W^T W the inverse of the fix's noise covariance in n, modelled as
    a USBL's: s_r^2 u u^T + (rho s_a)^2 (I - u u^T), u the line of sight transceiver ->
    transponder; s_r (m) and s_a (rad) from the residuals of the fixes kept."""
    from ..geometry import transceiver_track
    assert cal.transponder_n is not None
    los = np.asarray(cal.transponder_n, dtype=float) - transceiver_track(survey, cal.lever_arm_b)
    rho = np.linalg.norm(los, axis=1)
    u = los / rho[:, None]
    along = np.einsum("ni,ni->n", R, u)
    across = R - along[:, None] * u
    s_r = max(float(np.sqrt(np.mean(along[keep] ** 2))), 1e-6)
    s_a = max(float(np.sqrt(np.mean((np.einsum("ni,ni->n", across, across) / rho ** 2)[keep]) / 2.0)), 1e-9)
    uu = np.einsum("ni,nj->nij", u, u)
    return uu / s_r + (np.eye(3) - uu) / (rho * s_a)[:, None, None]


def time_blocks(survey: Survey, by: str = "line") -> np.ndarray:
    """A block label per fix: its leg (``by="line"``) or the hour since the first fix (``"hour"``)."""
    if by == "line":
        return np.asarray(survey.line).astype(str)
    if by == "hour":
        t = np.asarray(survey.time, dtype=float)
        return np.array([f"hour {int(v) + 1}" for v in (t - t.min()) // 3600.0])
    raise ValueError(f"blocks must be 'line' or 'hour', got {by!r}")


def block_misalignment(survey: Survey, cal: Calibration, th: CalibrationThresholds, by: str = "line",
                       *, _res: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[CheckResult | None, dict]:
    """Refit the three angles on each block (:func:`time_blocks`), every other parameter held at
    ``cal``, and test that the blocks share one misalignment.

    Each fix's residual over its slant range is whitened with the survey's pooled 3 x 3
    covariance; a block's angles are one Gauss-Newton step from the calibration's, their
    covariance the block's own variance factor times the inverse normal matrix. The test:
    chi2 = sum_k (a_k - a)^T N_k (a_k - a), a the information-weighted mean, on
    dof = (sum of the blocks' ranks) - 3 degrees of freedom. Each N_k is estimated from the
    block's own residuals, so chi2 / dof is referred to F(dof, nu), nu the fewest fixes of a
    block less its rank (as Hotelling's T^2 is), not to a chi-square: a chi-square's tail is
    too thin (clean surveys fell below p = 0.001 up to 8 times too often). p below
    ``misalignment_constancy_p_min`` fails (a pole that moved, a transceiver that slipped).
    Outliers (whitened residual over OUTLIER_SDS robust SDs) and blocks with fewer than
    ``min_fixes_per_group`` fixes are left out, counted."""
    R, ok = _res if _res is not None else _residuals(survey, cal)
    rho = np.linalg.norm(survey.r_t, axis=1)
    blocks = time_blocks(survey, by)
    keep = ok & np.isfinite(R).all(axis=1)
    keep[keep] = _inliers(R[keep] / rho[keep, None])
    W = _whiteners(survey, cal, R, keep)
    assert cal.transponder_n is not None
    J = _angle_jacobian(survey, cal, R + np.asarray(cal.transponder_n, dtype=float))
    a0 = np.asarray(cal.misalignment_deg, dtype=float)
    est: list[np.ndarray] = []
    info: list[np.ndarray] = []
    per: list[dict] = []
    ranks: list[int] = []
    spare: list[int] = []                                              # a block's fixes less its rank
    left_out: dict[str, int] = {}
    for b in dict.fromkeys(blocks):
        m = keep & (blocks == b)
        n = int(m.sum())
        if n < th.min_fixes_per_group:
            left_out[str(b)] = n
            continue
        Ai = np.einsum("nij,njk->nik", W[m], J[m])                     # whitened Jacobians (n, 3, 3)
        e = np.einsum("nij,nj->ni", W[m], R[m])                        # whitened residuals (n, 3)
        A = Ai.reshape(-1, 3)
        d, _, rank, _ = np.linalg.lstsq(A, -e.reshape(-1), rcond=None)
        r = e + Ai @ d
        # the sandwich covariance, fix by fix: right whatever each fix's own noise covariance
        bread = np.linalg.pinv(A.T @ A)
        g = np.einsum("nij,ni->nj", Ai, r)
        cov = bread @ (g.T @ g) * (n / max(n - rank, 1)) @ bread
        cov += math.degrees(RESOLUTION) ** 2 * np.eye(3)                 # angles within the resolution agree
        N = np.linalg.pinv(cov)
        est.append(a0 + d)
        info.append(N)
        ranks.append(int(rank))
        spare.append(n - int(rank))
        per.append({"block": str(b), "n_fixes": n, "alpha_deg": float(a0[0] + d[0]), "beta_deg": float(a0[1] + d[1]),
                    "gamma_deg": float(a0[2] + d[2]),
                    "sigma_deg": [float(math.sqrt(max(cov[i, i], 0.0))) for i in range(3)], "rank": int(rank),
                    "time_s": float(np.mean(survey.time[m]))})
    fig = {"by": by, "blocks": per, "left_out": left_out, "outliers": int((ok & ~keep).sum())}
    dof = sum(ranks) - 3
    if len(per) < 2 or dof < 1:
        return None, fig
    Ns = sum(info)
    mean = np.linalg.solve(Ns, sum(N @ a for N, a in zip(info, est)))
    chi2 = float(sum((a - mean) @ N @ (a - mean) for N, a in zip(info, est)))
    nu = max(min(spare), 1)
    p = _f_sf(chi2 / dof, dof, nu)
    spread = [float(np.ptp([x[k] for x in est])) for k in range(3)]
    fig.update(chi2=chi2, dof=dof, dof_covariance=nu, p_value=p, mean_deg=[float(v) for v in mean], range_deg=spread)
    ok_ = p >= th.misalignment_constancy_p_min
    unit = "leg" if by == "line" else "hour"
    crit = (f"one misalignment over the survey: the angles refitted per {unit} ({len(per)} blocks) agree within their "
            f"sigmas (chi-square {chi2:.1f} on {dof} degrees of freedom, F-test on {dof} and {nu}, p = {p:.3g}, limit "
            f"{th.misalignment_constancy_p_min:g}); "
            f"their range: alpha {spread[0]:.3f}, beta {spread[1]:.3f}, gamma {spread[2]:.3f} deg"
            + ("" if ok_ else ": the misalignment changed during the survey (a pole that moved, a transceiver that "
                              "slipped?)"))
    return CheckResult("misalignment: constant", "all", p, th.misalignment_constancy_p_min, "p-value", ok_, crit,
                       {"chi2": chi2, "dof": dof, "dof_covariance": nu, "blocks": len(per), "range_deg": spread},
                       sources(th)["misalignment_constancy_p_min"]), fig


def diagnostics(survey: Survey, calibration: Calibration, thresholds: CalibrationThresholds | None = None, *,
                given: Mapping[str, float] | None = None, tide: TideTable | None = None,
                blocks: str = "line") -> Diagnostics:
    """The diagnostics of ``calibration`` on the survey that made it (module docstring).

    given: the given or measured value of each parameter a fit may solve
    (:data:`GIVEN_PARAMETERS`: ``lever_x_m``, ..., ``range_scale``,
    ``array_sound_speed_mps``); a solved one is checked against it. tide: the tide table
    (:func:`usblcal.read.tide.read_tide`) the GNSS height is checked against. blocks: the
    misalignment is refitted per ``"line"`` (leg) or per ``"hour"``. Needs the calibration's
    transponder (ValueError without)."""
    if calibration.transponder_n is None:
        raise ValueError("the diagnostics need the transponder's position (the calibration has none)")
    th = thresholds or CalibrationThresholds()
    src = sources(th)
    R, ok = _residuals(survey, calibration)
    rho = np.linalg.norm(survey.r_t, axis=1)
    rel_h = R[:, :2] / rho[:, None]
    keep = ok & np.isfinite(rel_h).all(axis=1)
    keep[keep] = _inliers(rel_h[keep])
    checks: list[CheckResult] = []
    figures: dict = {"outliers_left_out": int((ok & ~keep).sum()), "no_position": int((~ok).sum())}
    sectors = heading_sectors(survey.heading)
    c, figures["heading_sectors"] = _spread_check(
        "residual noise: heading sectors", "heading sector", sectors[keep].astype(str), rel_h[keep], rho[keep],
        survey.time[keep], th,
        src["residual_variance_p_min"], "residual noise differs between heading sectors (astern: aeration?)",
        lambda k: f"{int(k) * SECTOR_DEG:03.0f} deg")
    checks += [c] if c else []
    c, figures["lines"] = _spread_check(
        "residual noise: lines", "line or station", np.asarray(survey.line)[keep].astype(str), rel_h[keep],
        rho[keep], survey.time[keep], th, src["residual_variance_p_min"],
        "residual noise differs between lines or stations (aeration, a noisy leg, a moving pole?)", str)
    checks += [c] if c else []
    checks += solved_against_given(calibration, given or {}, th)
    hc, figures["gnss_height"] = gnss_height(survey, th, tide)
    checks += hc
    c, figures["misalignment_blocks"] = block_misalignment(survey, calibration, th, blocks, _res=(R, ok))
    checks += [c] if c else []
    return Diagnostics(checks, figures)
