"""Monte Carlo study: the line-method estimator against the joint least squares.

Each trial ``trial(i)`` simulates one survey of a scenario (default: the Chen 2013 sea trial)
with its own seed, the child ``SeedSequence(seed, spawn_key=(i,))`` (the i-th child of
``SeedSequence(seed).spawn``), runs the line-method estimator (roll from X, from Z, from both)
and one or more least-squares configurations on it, and returns the angle estimates
(and the least squares' reported 1-sigma). The trials are independent of the order and
the process they run in, so a run on several processes or on a Dask cluster
(``run_study(..., scheduler=ADDRESS)``) gives exactly the serial result.

:func:`summarize` tabulates, per method and angle, the bias, standard deviation and RMSE
against the truth, the Cramer-Rao bound of the method's parameter set, and the coverage
of the reported 1-sigma (fraction of trials with |error| <= sigma; 68.3 % when sigma is
right). For the line method the "reported sigma" is the standard error of its mean over
lines, std / sqrt(n_lines) (none with a single line).

Scenario variations (:data:`VARIATIONS`) scale the Chen 2013 trial's geometry with depth
(offsets d, line half-length 300 m, track wander and the fix interval all times
depth / 297.09 m, so every line keeps its 201 fixes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .. import _check
from .._parallel import run_tasks, task_chunks
from .._text import MISSING, number, printable
from .._types import Progress
from ..correct.course import line_geometry
from ..estimate.line import ROLL_FROM, LineMethodEstimator, combine_lines, line_moments
from ..estimate.lsq import LsqCalibrator
from ..simulate.survey import CHEN2013_D_M, Noise, Scenario, chen2013_trial, simulate_survey
from .plan import CHEN2013_DEPTH_M, cramer_rao

__all__ = ["StudyConfig", "VARIATIONS", "study_scenario", "trial", "run_study", "StudyResult", "summarize",
           "markdown_table", "other_table", "ANGLES"]

ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")
LINE_METHODS = tuple(f"line (roll from {r.upper() if r != 'both' else 'X,Z'})" for r in ROLL_FROM)


@dataclass(frozen=True, kw_only=True)
class StudyConfig:
    """One Monte Carlo scenario: the Chen 2013 trial with changes, and the estimators to run.

    depth_m: transponder depth (geometry scaled, see module docstring); d_ratio: line offsets
    ``|d|`` = d_ratio x depth with the signs of the Chen 2013 trial (None: Chen's (2013) Table 4 offsets, scaled);
    n_lines: the first n of the eight lines of the Chen 2013 trial; sigma_*: the USBL noise (the estimators'
    noise model is the same); outlier_fraction: gross outliers of 20-100 m; range_error:
    measured ranges are (1 + range_error) x true (a sound-speed error); latency_s: of the
    fixes against the navigation; transponder_error_m: horizontal error (random direction)
    of the transponder position given to the estimators; lsq: (label, LsqCalibrator options);
    model_nav_noise: the least squares' noise model (and the Cramer-Rao bound) includes the
    simulated heading, pitch, roll and GNSS noise, not only the USBL's.
    """

    name: str = "Chen 2013 sea trial"
    depth_m: float = CHEN2013_DEPTH_M
    d_ratio: float | None = None
    n_lines: int = 8
    sigma_range_m: float = 0.20
    sigma_angle_deg: float = 0.25
    outlier_fraction: float = 0.0
    range_error: float = 0.0
    latency_s: float = 0.0
    transponder_error_m: float = 0.0
    lsq: tuple = (("lsq", ()),)
    seed: int = 20130607
    model_nav_noise: bool = True

    def __post_init__(self):
        c = _check
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a string, got {self.name!r}")
        c.number("depth_m", self.depth_m, c.DEPTH_M)
        c.optional_number("d_ratio", self.d_ratio, c.Range(0.0, 10.0))
        c.integer("n_lines", self.n_lines, c.Range(1, len(CHEN2013_D_M)))
        c.number("sigma_range_m", self.sigma_range_m, c.SIGMA_M)
        c.number("sigma_angle_deg", self.sigma_angle_deg, c.SIGMA_ANGLE_DEG)
        c.number("outlier_fraction", self.outlier_fraction, c.FRACTION)
        c.number("range_error", self.range_error, c.Range(-0.5, 0.5))
        c.number("latency_s", self.latency_s, c.Range(-60.0, 60.0, unit="s"))
        c.number("transponder_error_m", self.transponder_error_m, c.Range(0.0, 1e4, unit="m"))
        c.integer("seed", self.seed, c.SEED)
        c.flag("model_nav_noise", self.model_nav_noise)
        try:
            labels = [(str(label), dict(opts)) for label, opts in self.lsq]
        except (TypeError, ValueError):
            raise ValueError(f"lsq must be (label, options) pairs, got {self.lsq!r}") from None
        for label, opts in labels:     # every least-squares configuration must be a valid LsqCalibrator
            try:
                LsqCalibrator(**{**self.noise_model(), **opts})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"lsq configuration {label!r}: {exc}") from None

    def noise_model(self) -> dict:
        """The least squares' noise model: the simulated USBL noise and, with
        ``model_nav_noise``, the simulated heading, pitch, roll and GNSS noise too."""
        d: dict = dict(sigma_range_m=self.sigma_range_m, sigma_angle_deg=self.sigma_angle_deg)
        return d | ({"navigation_noise": Noise().navigation} if self.model_nav_noise else {})

    def lsq_options(self) -> list[tuple[str, dict]]:
        """(label, LsqCalibrator settings) of each least-squares fit of a trial, in order."""
        return [(label, dict(opts)) for label, opts in self.lsq]


def study_scenario(cfg: StudyConfig) -> Scenario:
    """The simulated scenario of ``cfg`` (the Chen 2013 trial itself at the defaults)."""
    base = chen2013_trial(noise=Noise(sigma_range_m=cfg.sigma_range_m, sigma_angle_deg=cfg.sigma_angle_deg,
                                  outlier_fraction=cfg.outlier_fraction))
    s = cfg.depth_m / CHEN2013_DEPTH_M
    lines = []
    for ln, d in zip(base.lines[:cfg.n_lines], CHEN2013_D_M):
        off = d * s if cfg.d_ratio is None else math.copysign(cfg.d_ratio * cfg.depth_m, d)
        lines.append(ln if (s == 1.0 and cfg.d_ratio is None) else
                     replace(ln, offset_m=off, half_length_m=ln.half_length_m * s, wander_m=ln.wander_m * s))
    T = base.transponder_n
    return replace(base, lines=lines, transponder_n=(T[0], T[1], -cfg.depth_m), latency_s=cfg.latency_s,
                   fix_interval_s=base.fix_interval_s * s)


def _line_estimates(survey, T, lever) -> dict:
    """The line-method estimator with roll from X, Z and both (line geometry computed once)."""
    per_line = []
    for label, idx in survey.iter_line_indices():
        geom = line_geometry(survey.p_n[idx], survey.heading[idx], survey.pitch[idx], survey.roll[idx], T, lever,
                             time=survey.time[idx])
        per_line.append((label, geom, line_moments(geom, survey.r_t[idx])))
    out: dict[str, tuple] = {}
    for rf, name in zip(ROLL_FROM, LINE_METHODS):
        est = LineMethodEstimator(roll_from=rf)
        res = combine_lines([est.fit_line(lab, g, m) for lab, g, m in per_line], est, tuple(T), tuple(lever))
        n = len(res.lines_used)
        se = [np.nan if v is None else v / math.sqrt(n)
              for v in (res.alpha_std_deg, res.beta_std_deg, res.gamma_std_deg)]
        out[name] = (np.array([res.alpha_deg, res.beta_deg, res.gamma_deg]), np.array(se, dtype=float), 0, 0, {})
    return out


def trial(i: int, cfg: StudyConfig, scenario: Scenario | None = None) -> dict:
    """Trial ``i`` of ``cfg``: {method: (angles (3,), reported sigma (3,), n_rejected, n_outliers_missed)}."""
    sc = scenario if scenario is not None else study_scenario(cfg)
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(int(i),)))
    sim = simulate_survey(sc, rng)
    survey = sim.survey
    if cfg.range_error:
        survey = replace(survey, r_t=survey.r_t * (1.0 + cfg.range_error))
    T = np.asarray(sc.transponder_n, dtype=float)
    if cfg.transponder_error_m:
        az = rng.uniform(0.0, 2 * math.pi)
        T = T + cfg.transponder_error_m * np.array([math.cos(az), math.sin(az), 0.0])
    lever = np.asarray(sc.lever_arm_b, dtype=float)
    nan3 = np.full(3, np.nan)
    try:
        out = _line_estimates(survey, T, lever)
    except (ValueError, np.linalg.LinAlgError):
        out = {name: (nan3, nan3, 0, 0, {}) for name in LINE_METHODS}
    for label, opts in cfg.lsq_options():
        try:
            est = LsqCalibrator(**cfg.noise_model(), **opts)
            est.fit(survey, T, lever)
            r = est.result_
            missed = int((r.used_mask & sim.outlier_mask).sum())
            out[label] = (np.array(est.misalignment_), np.array([est.sigma_[a] for a in ANGLES]),
                          r.rejected["total"], missed, _other_parameters(est, sc))
        except (ValueError, np.linalg.LinAlgError):
            out[label] = (nan3, nan3, 0, 0, {})
    return out


def _other_parameters(est: LsqCalibrator, sc: Scenario) -> dict:
    """Errors of the non-angle parameters a trial estimated (value - truth): horizontal and
    vertical transponder error (m), range scale - 1 (the truth is 1 + range_error, so the
    caller subtracts), latency (s)."""
    p = est.parameters_
    out = {}
    if "transponder_e_m" in p:
        d = np.array(est.result_.transponder_n) - np.asarray(sc.transponder_n)
        out["transponder_h_err_m"] = float(np.hypot(d[0], d[1]))
        out["transponder_u_err_m"] = float(d[2])
    if "range_scale" in p:
        out["range_scale"] = p["range_scale"]
    if "latency_s" in p:
        out["latency_s"] = p["latency_s"]
    return out


def _chunk(args) -> list[tuple[int, dict]]:
    idx, cfg, sc = args
    return [(i, trial(i, cfg, sc)) for i in idx]


@dataclass
class StudyResult:
    """Per-method arrays over trials: estimates (n, 3), sigma (n, 3), rejected, missed outliers."""

    config: StudyConfig
    n_trials: int
    truth_deg: tuple
    estimates: dict
    sigma: dict
    rejected: dict
    missed: dict
    crb: dict = field(default_factory=dict)
    other: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        methods = list(self.estimates)
        shown = ", ".join(methods[:4]) + (f" and {len(methods) - 4} more" if len(methods) > 4 else "")
        return f"StudyResult({self.n_trials} trials, {len(methods)} methods: {printable(shown, 100)})"


def run_study(cfg: StudyConfig, n_trials: int, *, workers: int = 1, crb: bool = True,
              scheduler: str | None = None, progress: Progress | None = None) -> StudyResult:
    """Run trials 0..n_trials-1 of ``cfg`` on ``workers`` local processes, or on the Dask
    cluster of ``scheduler`` (``usblcal._parallel``): each trial is seeded from (seed, its
    index) only, so the result is the serial one whatever the engine and the number of
    workers. ``progress(n)``: called with the number of trials each finished chunk held."""
    n_trials = _check.integer("n_trials", n_trials, _check.Range(2, 10 ** 7))
    workers = _check.integer("workers", workers, _check.Range(1, 1024))
    crb = _check.flag("crb", crb)
    sc = study_scenario(cfg)
    parts = task_chunks(n_trials, workers, scheduler)
    done = run_tasks(_chunk, [(idx, cfg, sc) for idx in parts], workers=workers, scheduler=scheduler,
                     progress=progress, weights=[len(idx) for idx in parts])
    rows = [r for part in done for r in part]
    rows.sort(key=lambda t: t[0])
    methods = list(rows[0][1])
    est = {m: np.array([r[1][m][0] for r in rows]) for m in methods}
    sig = {m: np.array([r[1][m][1] for r in rows]) for m in methods}
    rej = {m: np.array([r[1][m][2] for r in rows]) for m in methods}
    missed = {m: np.array([r[1][m][3] for r in rows]) for m in methods}
    other = {m: {k: np.array([r[1][m][4].get(k, np.nan) for r in rows]) for k in rows[0][1][m][4]} for m in methods}
    res = StudyResult(cfg, n_trials, tuple(sc.misalignment_deg), est, sig, rej, missed, other=other)
    if crb:
        res.crb = study_crb(cfg, sc)
    return res


def study_crb(cfg: StudyConfig, sc: Scenario) -> dict:
    """Cramer-Rao bound of the angles for each method's parameter set (the line method's: the
    angles with the transponder known)."""
    out = {}
    noise = cfg.noise_model()
    line_bound = cramer_rao(sc, LsqCalibrator(estimate_transponder="fixed", **noise), seed=cfg.seed)
    for m in LINE_METHODS:
        out[m] = np.array([line_bound.sigma[a] for a in ANGLES])
    for label, opts in cfg.lsq_options():
        b = cramer_rao(sc, LsqCalibrator(**noise, **opts), seed=cfg.seed)
        out[label] = np.array([b.sigma[a] for a in ANGLES])
    return out


def summarize(res: StudyResult) -> list[dict]:
    """One row per method and angle: bias, sd, rmse, crb, sd/crb, coverage (degrees)."""
    rows = []
    truth = np.asarray(res.truth_deg)
    for m, E in res.estimates.items():
        ok = np.all(np.isfinite(E), axis=1)
        err = E[ok] - truth
        S = res.sigma[m][ok]
        for k, a in enumerate(ANGLES):
            e = err[:, k]
            crb = float(res.crb[m][k]) if m in res.crb else float("nan")
            sd = float(e.std(ddof=1)) if len(e) > 1 else float("nan")
            cov = float(np.mean(np.abs(e) <= S[:, k])) if np.all(np.isfinite(S[:, k])) and len(e) else float("nan")
            rows.append({"method": m, "angle": a.replace("_deg", ""),
                         "bias": float(e.mean()) if len(e) else float("nan"),
                         "sd": sd, "rmse": float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan"), "crb": crb,
                         "sd_over_crb": sd / crb if crb > 0 else float("nan"), "coverage": cov,
                         "n_ok": int(ok.sum()), "rejected_mean": float(res.rejected[m][ok].mean()) if ok.any() else 0.0,
                         "outliers_kept": int(res.missed[m][ok].sum())})
    return rows


def other_table(res: StudyResult) -> str:
    """Markdown table of the other free parameters of the least squares: mean and SD over
    trials (transponder errors in m; range scale; latency in s), with the truth."""
    truth = {"transponder_h_err_m": "0 (size of the error)", "transponder_u_err_m": "0",
             "range_scale": f"{1 + res.config.range_error:g}", "latency_s": f"{res.config.latency_s:g}"}
    out = ["| method | parameter | truth | mean | SD |", "|---|---|---:|---:|---:|"]
    for m, d in res.other.items():
        for k, v in d.items():
            v = v[np.isfinite(v)]
            if len(v):
                out.append(f"| {m} | {k} | {truth[k]} | {v.mean():.5f} | "
                           f"{v.std(ddof=1) if len(v) > 1 else float('nan'):.5f} |")
    return "\n".join(out) if len(out) > 2 else ""


def markdown_table(rows: list[dict]) -> str:
    """Markdown table of :func:`summarize` rows (angles in degrees)."""
    out = ["| method | angle | bias (deg) | SD (deg) | RMSE (deg) | CRB (deg) | SD/CRB | 1-sigma coverage |",
           "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        cov = MISSING if not math.isfinite(r["coverage"]) else f"{number(100 * r['coverage'], 1)} %"
        out.append(f"| {r['method']} | {r['angle']} | {number(r['bias'])} | {number(r['sd'])} | {number(r['rmse'])} | "
                   f"{number(r['crb'])} | {number(r['sd_over_crb'], 2)} | {cov} |")
    return "\n".join(out)


_FREE_T = ("lsq", ())


def _variations() -> dict[str, list[StudyConfig]]:
    v: dict[str, list[StudyConfig]] = {"chen2013": [StudyConfig()]}
    v["depth"] = [StudyConfig(name=f"depth {d:g} m", depth_m=float(d)) for d in (50, 100, 300, 1000, 2000)]
    v["d_ratio"] = [StudyConfig(name=f"offset d = {r:g} x depth", d_ratio=r) for r in (0.0, 0.03, 0.1, 0.25, 0.5)]
    v["angular_noise"] = [StudyConfig(name=f"angular noise {s:g} deg", sigma_angle_deg=s)
                          for s in (0.1, 0.25, 0.5, 1.0)]
    v["outliers"] = [StudyConfig(name="5 % outliers of 20-100 m", outlier_fraction=0.05,
                                 lsq=(("lsq (huber)", ()), ("lsq (cauchy)", (("loss", "cauchy"),))))]
    v["sound_speed"] = [StudyConfig(name="1 % sound-speed (range) error", range_error=0.01,
                                    lsq=(_FREE_T, ("lsq + range scale", (("solve_range_scale", True),))))]
    v["latency"] = [StudyConfig(name="20 ms latency", latency_s=0.02,
                                lsq=(_FREE_T, ("lsq + latency", (("solve_latency", True),))))]
    v["transponder_error"] = [StudyConfig(name="0.5 m transponder position error", transponder_error_m=0.5,
                                          lsq=(_FREE_T, ("lsq (transponder fixed)",
                                                         (("estimate_transponder", "fixed"),))))]
    v["lines"] = [StudyConfig(name=f"{n} line{'s' if n > 1 else ''}", n_lines=n,
                              lsq=(_FREE_T, ("lsq (transponder fixed)", (("estimate_transponder", "fixed"),))))
                  for n in (1, 8)]
    return v


#: The study's scenario variations, by name (``usblcal study --variation NAME``).
VARIATIONS = _variations()
