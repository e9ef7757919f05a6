"""Systematic-error sensitivity: what each systematic error of a planned survey does to each
method, with and without the matching unknown solved (``usblcal study --systematic``,
docs/monte-carlo.md).

For a planned pattern (a :class:`~usblcal.simulate.Scenario`, by default the eight
lines of the Chen 2013 trial: :func:`~usblcal.design.plan.plan_scenario`), each systematic error of
:data:`SYSTEMATIC_ERRORS` is put into the simulated data in turn, at a settable size, and
the survey is calibrated by

- the line method (roll from X; only when every leg is a line), as it is, and, where it
  can take the matching quantity, given it (the profile; the face speed);
- the joint least squares (transponder free, the simulated heading, attitude and GNSS
  noise in its noise model), without and with the matching unknown solved.

Each trial ``i`` draws its survey from ``SeedSequence(seed, spawn_key=(i,))``, the same for
every error (common random numbers), so trials are reproducible on their own and a run on
several processes equals the serial one. The bias of a fit is the mean error (estimate -
truth) of each angle over the trials, with its standard error; for the least squares, also
how often the chi-square test of its variance factor flagged the fit (p < 0.001).

Errors (size and unit; what solves it):

=====================  ==================================================  ===========================
name                   put into the data                                    the matching unknown
=====================  ==================================================  ===========================
``range_scale``        measured ranges x (1 + size)                         ``--solve-range-scale``
``refraction``         fixes through a linear profile, size m/s faster at   the profile given (``--svp``)
                       the surface than at the transponder (1500 m/s there)
``array_sound_speed``  true face speed (1 + size) x 1500 m/s in uniform     ``--solve-array-sound-speed``
                       water (the USBL reads it correctly at its face)      (line method: given)
``latency``            fixes measured size s after their stamps             ``--solve-latency``
``transponder``        the given transponder size m east of the truth       the transponder free
                                                                            (without: held)
``lever_arm``          the given lever arm size m off in x, y and z         the lever arm under a 1 m prior
``gyro_bias``          recorded heading + size deg                          none: aliases alpha
``motion_bias``        recorded pitch and roll + size deg                   none: aliases beta and gamma
=====================  ==================================================  ===========================

A gyro bias is a rotation of the body frame about the vertical, indistinguishable in any
data from the heading misalignment (one to one); a pitch or roll bias of the motion
sensor likewise from the pitch and roll misalignments. No survey pattern can separate them:
the calibration absorbs them, and is right for that installation only as long as those
biases stay.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from .. import _check
from .._parallel import run_tasks, task_chunks
from .._text import MISSING, number, printable
from .._types import Progress
from ..correct.refraction import FixModel
from ..estimate.line import LineMethodEstimator
from ..estimate.lsq import LsqCalibrator
from ..read.svp import SoundSpeedProfile
from ..simulate.survey import LinePlan, Noise, Scenario, simulate_survey
from .plan import plan_scenario

__all__ = ["SYSTEMATIC_ERRORS", "SystematicEffect", "SystematicConfig", "systematic_trial", "run_systematic",
           "SystematicResult", "systematic_table", "parse_systematic"]

#: the speed at the transponder of the refraction profile, and of the uniform water of the
#: face-speed error (m/s)
BASE_SPEED_MPS = 1500.0


@dataclass(frozen=True)
class SystematicEffect:
    """One kind of systematic error in the data (a description, not an exception): its name,
    default size, unit, range of sizes, what it is, the least squares' matching unknown (None:
    none separates it), what the line method can be given for it (None: nothing), and what
    it aliases when nothing separates it."""

    name: str
    size: float
    unit: str
    sizes: _check.Range
    what: str
    lsq_unknown: str | None
    line_given: str | None = None
    aliases: str = ""


SYSTEMATIC_ERRORS = {e.name: e for e in (
    SystematicEffect("range_scale", 0.01, "", _check.Range(-0.2, 0.2), "measured ranges x (1 + size)",
                     "--solve-range-scale"),
    SystematicEffect("refraction", 40.0, "m/s", _check.Range(-200.0, 200.0, unit="m/s"),
                     "fixes through a linear profile, size m/s faster at the surface than at the transponder",
                     "--svp (the profile given)", "--svp"),
    SystematicEffect("array_sound_speed", 0.01, "", _check.Range(-0.1, 0.1),
                     "true array-face speed (1 + size) x the water's 1500 m/s", "--solve-array-sound-speed",
                     "--array-sound-speed"),
    SystematicEffect("latency", 0.02, "s", _check.Range(-5.0, 5.0, unit="s"),
                     "fixes measured size s after their stamps", "--solve-latency"),
    SystematicEffect("transponder", 0.5, "m", _check.Range(-1000.0, 1000.0, unit="m"),
                     "the given transponder size m east of the truth", "transponder free (without: held fixed)"),
    SystematicEffect("lever_arm", 0.1, "m", _check.Range(-10.0, 10.0, unit="m"),
                     "the given lever arm size m off in x, y and z", "--solve-lever-arm --lever-arm-sigma 1"),
    SystematicEffect("gyro_bias", 0.1, "deg", _check.Range(-10.0, 10.0, unit="deg"), "recorded heading + size",
                     None, aliases="alpha (heading misalignment) one to one"),
    SystematicEffect("motion_bias", 0.05, "deg", _check.Range(-10.0, 10.0, unit="deg"),
                     "recorded pitch and roll + size", None,
                     aliases="beta and gamma (pitch and roll misalignment) one to one"),
)}


#: Old names of this module -> the new ones; the old still work, with a DeprecationWarning.
_RENAMED = {"SystematicError": "SystematicEffect"}


def __getattr__(name: str) -> object:
    """The renamed names under their old spelling (:data:`_RENAMED`), with a DeprecationWarning."""
    if name in _RENAMED:
        new = _RENAMED[name]
        warnings.warn(f"usblcal.design.systematic.{name} is deprecated: it is named {new} now (it describes a "
                      f"systematic effect, it is not an exception)", DeprecationWarning, stacklevel=2)
        return globals()[new]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def parse_systematic(specs) -> tuple[tuple[str, float], ...]:
    """(name, size) pairs from specs "NAME" or "NAME=SIZE" (none: every error at its default
    size); ValueError naming the spec when a name is unknown or a size out of its range."""
    if not specs:
        return tuple((e.name, e.size) for e in SYSTEMATIC_ERRORS.values())
    out = []
    for spec in specs:
        name, eq, value = str(spec).partition("=")
        name = name.strip()
        if name not in SYSTEMATIC_ERRORS:
            raise ValueError(f"--systematic {spec!r}: unknown error {name!r}; one of {', '.join(SYSTEMATIC_ERRORS)}")
        e = SYSTEMATIC_ERRORS[name]
        if not eq:
            out.append((name, e.size))
            continue
        try:
            size = float(value)
        except ValueError:
            raise ValueError(f"--systematic {spec!r}: the size must be a number, got {value!r}") from None
        why = e.sizes.problem(size)
        if why is not None:
            raise ValueError(f"--systematic {spec!r}: the size of {name} {why}, got {value.strip()}")
        out.append((name, size))
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class SystematicConfig:
    """A systematic-error study: the planned survey (``scenario``; None: the Chen 2013 trial's eight
    lines from ``plan_scenario("chen2013")``), the errors as (name, size) pairs, the root seed,
    and the least squares' base options (added to every lsq fit)."""

    scenario: Scenario | None = None
    errors: tuple = ()
    seed: int = 20130607
    lsq: tuple = ()

    def __post_init__(self):
        if self.scenario is not None and not isinstance(self.scenario, Scenario):
            raise ValueError("scenario must be a usblcal.simulate.Scenario or None")
        if self.scenario is not None and self.scenario.refraction is not None:
            raise ValueError("the planned scenario must have straight fixes: the refraction error is put in by "
                             "the study")
        object.__setattr__(self, "errors", parse_systematic([f"{n}={s!r}" for n, s in self.errors]))
        _check.integer("seed", self.seed, _check.SEED)
        try:
            LsqCalibrator(**dict(self.lsq))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"lsq options: {exc}") from None

    def planned(self) -> Scenario:
        """The scenario the errors are put into: the given one, else the Chen 2013 trial's pattern
        (``plan_scenario("chen2013")``)."""
        return self.scenario if self.scenario is not None else plan_scenario("chen2013")

    def noise_model(self) -> dict:
        """The least squares' noise model: the planned survey's USBL, heading, attitude and GNSS noise."""
        nz: Noise = self.planned().noise
        return dict(sigma_range_m=max(nz.sigma_range_m, 1e-3), sigma_angle_deg=max(nz.sigma_angle_deg, 1e-3),
                    navigation_noise=nz.navigation)


def _linear_profile(depth_m: float, drop_mps: float) -> SoundSpeedProfile:
    return SoundSpeedProfile(np.array([0.0, depth_m]), np.array([BASE_SPEED_MPS + drop_mps, BASE_SPEED_MPS]),
                             source=f"<linear {BASE_SPEED_MPS + drop_mps:g} -> {BASE_SPEED_MPS:g} m/s>")


_UNIFORM = SoundSpeedProfile(np.array([0.0, 12000.0]), np.array([BASE_SPEED_MPS, BASE_SPEED_MPS]),
                             source=f"<uniform {BASE_SPEED_MPS:g} m/s>")


def _fits(name: str, size: float, sc: Scenario) -> tuple[Scenario, dict, dict]:
    """The scenario with the error put in, and the (label -> options) of the line method's and the
    least squares' fits: "without" and, where there is one, "with" the matching unknown.
    Line-method options: the LineMethodEstimator's ``refraction``; lsq options: LsqCalibrator settings."""
    depth = -float(sc.transponder_n[2])
    line: dict[str, dict] = {"without": {}}
    lsq: dict[str, dict] = {"without": {}}
    if name == "range_scale":
        lsq["with"] = {"solve_range_scale": True}
    elif name == "refraction":
        model = FixModel(_linear_profile(depth, size))
        sc = replace(sc, refraction=model)
        line["with"], lsq["with"] = {"refraction": model}, {"refraction": model}
    elif name == "array_sound_speed":
        face = BASE_SPEED_MPS * (1.0 + size)
        sc = replace(sc, refraction=FixModel(_UNIFORM, array_sound_speed_mps=face))
        line["with"] = {"refraction": FixModel(_UNIFORM, array_sound_speed_mps=face)}
        lsq["with"] = {"refraction": FixModel(_UNIFORM), "solve_array_sound_speed": True}
    elif name == "latency":
        sc = replace(sc, latency_s=size)
        lsq["with"] = {"solve_latency": True}
    elif name == "transponder":
        lsq["without"], lsq["with"] = {"estimate_transponder": "fixed"}, {}
    elif name == "lever_arm":
        lsq["with"] = {"solve_lever_arm": True, "sigma_lever_arm_m": 1.0}
    return sc, line, lsq


def _given(name: str, size: float, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The transponder and lever arm the estimators are given."""
    T = np.asarray(sc.transponder_n, dtype=float).copy()
    lever = np.asarray(sc.lever_arm_b, dtype=float).copy()
    if name == "transponder":
        T[0] += size
    elif name == "lever_arm":
        lever += size
    return T, lever


def _recorded(name: str, size: float, survey):
    """The survey as recorded: ranges scaled, heading or attitude biased."""
    if name == "range_scale":
        return replace(survey, r_t=survey.r_t * (1.0 + size))
    if name == "gyro_bias":
        return replace(survey, heading=np.mod(survey.heading + size, 360.0))
    if name == "motion_bias":
        return replace(survey, pitch=survey.pitch + size, roll=survey.roll + size)
    return survey


def _all_lines(sc: Scenario) -> bool:
    return all(isinstance(ln, LinePlan) for ln in sc.lines)


def systematic_trial(i: int, cfg: SystematicConfig, name: str, size: float) -> dict:
    """Trial ``i`` of the error ``name`` at ``size``: {fit label: (error (3,) deg, chi-square
    verdict or None)}; labels "line without", "line with", "lsq without", "lsq with" (those
    that apply). A fit that fails gives NaN errors."""
    base = cfg.planned()
    sc, line_fits, lsq_fits = _fits(name, size, base)
    rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(int(i),)))
    survey = _recorded(name, size, simulate_survey(sc, rng).survey)
    T, lever = _given(name, size, base)
    truth = np.asarray(sc.misalignment_deg, dtype=float)
    out = {}
    if _all_lines(sc):
        for label, opts in line_fits.items():
            try:
                r = LineMethodEstimator(**opts).fit(survey, T, lever).result_
                out[f"line {label}"] = (np.array([r.alpha_deg, r.beta_deg, r.gamma_deg]) - truth, None)
            except (ValueError, np.linalg.LinAlgError):
                out[f"line {label}"] = (np.full(3, np.nan), None)
    for label, opts in lsq_fits.items():
        try:
            est = LsqCalibrator(**{**cfg.noise_model(), **dict(cfg.lsq), **opts}).fit(survey, T, lever)
            vtest = est.result_.variance_test or {}
            out[f"lsq {label}"] = (np.array(est.misalignment_) - truth, vtest.get("verdict"))
        except (ValueError, np.linalg.LinAlgError):
            out[f"lsq {label}"] = (np.full(3, np.nan), None)
    return out


def _chunk(args):
    idx, cfg, name, size = args
    return [(i, systematic_trial(i, cfg, name, size)) for i in idx]


@dataclass
class SystematicResult:
    """Per error (name, size): {fit label: errors (n, 3) deg} and {fit label: verdicts (n,)}."""

    config: SystematicConfig
    n_trials: int
    errors: dict = field(default_factory=dict)
    verdicts: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        names = list(dict.fromkeys(name for name, _ in self.errors))
        return (f"SystematicResult({self.n_trials} trials, {len(self.errors)} cases of {len(names)} errors: "
                f"{printable(', '.join(names), 100)})")

    def rows(self) -> list[dict]:
        """One row per error and method: the bias (mean error) and its standard error of each
        angle without and with the matching unknown, the chi-square flag rates, what solves it."""
        out = []
        for (name, size), fits in self.errors.items():
            e = SYSTEMATIC_ERRORS[name]
            for method in ("line", "lsq"):
                if f"{method} without" not in fits:
                    continue
                row = {"error": name, "size": size, "unit": e.unit, "method": method,
                       "unknown": e.lsq_unknown if method == "lsq" else e.line_given,
                       "separable": e.lsq_unknown is not None, "aliases": e.aliases, "n_trials": self.n_trials}
                for side in ("without", "with"):
                    E = fits.get(f"{method} {side}")
                    if E is None:
                        row[side] = None
                        continue
                    ok = np.all(np.isfinite(E), axis=1)
                    Ek = E[ok]
                    se = Ek.std(axis=0, ddof=1) / math.sqrt(len(Ek)) if len(Ek) > 1 else np.full(3, np.nan)
                    v = self.verdicts.get((name, size), {}).get(f"{method} {side}")
                    row[side] = {"bias_deg": [float(x) for x in (Ek.mean(axis=0) if len(Ek) else np.full(3, np.nan))],
                                 "se_deg": [float(x) for x in se], "n_ok": int(ok.sum()),
                                 "flagged": (None if v is None or all(x is None for x in v)
                                             else float(np.mean([x == "too_large" for x in v])))}
                out.append(row)
        return out


def run_systematic(cfg: SystematicConfig, n_trials: int, *, workers: int = 1, scheduler: str | None = None,
                   progress: Progress | None = None) -> SystematicResult:
    """Trials 0..n_trials-1 of every error of ``cfg`` (its default errors when none given) on
    ``workers`` local processes or the Dask cluster of ``scheduler`` (the same result as
    serial: each trial is seeded from its index). ``progress(n)``: called with the number
    of trials of each finished chunk."""
    n_trials = _check.integer("n_trials", n_trials, _check.Range(2, 10 ** 6))
    workers = _check.integer("workers", workers, _check.Range(1, 1024))
    res = SystematicResult(cfg, n_trials)
    for name, size in cfg.errors:
        parts = task_chunks(n_trials, workers, scheduler)
        done = run_tasks(_chunk, [(idx, cfg, name, size) for idx in parts], workers=workers, scheduler=scheduler,
                         progress=progress, weights=[len(idx) for idx in parts])
        rows = [r for part in done for r in part]
        rows.sort(key=lambda t: t[0])
        labels = list(rows[0][1])
        res.errors[(name, size)] = {lab: np.array([r[1][lab][0] for r in rows]) for lab in labels}
        res.verdicts[(name, size)] = {lab: [r[1][lab][1] for r in rows] for lab in labels}
    return res


def _cell(side: dict | None) -> list[str]:
    if side is None:
        return [MISSING] * 3
    return [number(b, spec="+.4f") + (f" ± {number(s)}" if math.isfinite(b) and math.isfinite(s) else "")
            for b, s in zip(side["bias_deg"], side["se_deg"])]


def _flag(side: dict | None) -> str:
    return MISSING if side is None or side["flagged"] is None else f"{number(100 * side['flagged'], 0)} %"


def systematic_table(res: SystematicResult) -> str:
    """Markdown table of :meth:`SystematicResult.rows`: bias (deg, ± its standard error) of each
    angle without and with the matching unknown, the least squares' chi-square flag rate, and
    what solves the error or what it aliases."""
    head = ("| error | size | method | alpha without | beta without | gamma without | flagged | "
            "matching unknown | alpha with | beta with | gamma with | flagged |")
    out = [head, "|---|---:|---|---:|---:|---:|---:|---|---:|---:|---:|---:|"]
    for r in res.rows():
        size = f"{r['size']:g}{' ' + r['unit'] if r['unit'] else ''}"
        unknown = r["unknown"] or (f"none: aliases {r['aliases']}" if r["aliases"] else MISSING)
        if not r["separable"] and r["method"] == "line":
            unknown = f"none: aliases {r['aliases']}"
        out.append(f"| {r['error']} | {size} | {r['method']} | " + " | ".join(_cell(r["without"])) +
                   f" | {_flag(r['without'])} | {unknown} | " + " | ".join(_cell(r["with"]))
                   + f" | {_flag(r['with'])} |")
    return "\n".join(out)
