"""Do the data fit the declared form of the fixes? (docs/survey-table.md, "The form check")

A table of vectors can be read as raw transceiver-frame fixes, as levelled (head-up) fixes
or as north-up fixes (:data:`usblcal.read.survey.FIXES_FORMS`). Read in the wrong form, the
fixes carry a rotation that changes from fix to fix: levelled fixes read as raw keep the
vessel's pitch and roll, north-up fixes read as head-up keep its heading. One constant
misalignment cannot take that out, so the residuals follow the attitude.

:func:`check_fixes_form` fits the survey as each form the table could be. Each fit is the
rotation C (transceiver -> body, the misalignment) and the transponder T that bring the
fixes closest to the geometry, T = p + C_nb (l + C r_t) (frames of docs/conventions.md),
by Gauss-Newton from Kabsch's closed-form rotation, with gross outliers left out. It
compares the fits' residual RMS (a robust RMS: the median of the squared residuals scaled
to an RMS, so outliers do not decide). How far two readings differ is the RMS left when one
is fitted to the other's georeferenced fixes with the same freedom (a rotation, a shift):

- ``wrong form``: another form's RMS is smaller than the declared one's by the factor
  ``form_worse_factor``, and the two readings differ by at least
  ``form_separation_factor`` times the best RMS. The check names the form the data fit.
- ``cannot tell apart``: for some form the vessel moved too little (the two differ by less
  than ``form_separation_factor`` times the RMS), or the RMS do not differ by ``form_worse_factor``.
  Said, never refused: the declared form is taken as given.
- ``consistent``: every other form is told apart and fits worse by ``form_worse_factor``.
- ``not checked``: position fixes (the table holds positions, not vectors).

The check costs a few fits of at most ``form_max_fixes`` fixes (an even subsample of a larger
survey): about 0.1 s on the demo survey (docs/survey-table.md).
"""

from __future__ import annotations

import time as _time
from dataclasses import asdict, dataclass, field

import numpy as np

from .._check import Range
from .._types import Vector
from ..frames import (
    C_bt2misalignment,
    attitude2C_nb,
    levelled2raw,
    misalignment2C_bt,
    misalignment_derivatives,
    northup2raw,
    raw2levelled,
    raw2northup,
    rotate,
    rotate_T,
)
from ..geometry import circular_stats_deg
from ..read.survey import Survey, fixes_form
from .sanity import Finding
from .thresholds import USBLCAL, check_settings, setting

__all__ = ["FORM_CANDIDATES", "FormThresholds", "FormFit", "FormCheck", "check_fixes_form", "reinterpret_fixes"]

#: The forms a table of vectors can be read as (the position form holds positions).
FORM_CANDIDATES = ("raw", "levelled", "north-up")
#: chi-square median with 3 degrees of freedom: median(|e|^2) / this is the per-axis variance.
_CHI2_3_MEDIAN = 2.365974
_DESCRIBE = {"raw": "raw (transceiver frame, not motion-compensated)", "levelled": "levelled (head-up)",
             "north-up": "north-up"}
_FOLLOW = {frozenset(("raw", "levelled")): "the pitch and roll", frozenset(("levelled", "north-up")): "the heading",
           frozenset(("raw", "north-up")): "the heading, pitch and roll"}


@dataclass(frozen=True)
class FormThresholds:
    """The decision rule of the form check (module docstring); all usblcal's choices."""

    form_worse_factor: float = setting(1.25, Range(1.0, 100.0, lo_open=True), USBLCAL,
                                  "refuse the declared fixes form when another form's residual RMS is smaller by "
                                  "this factor")
    form_separation_factor: float = setting(0.5, Range(0.0, 100.0, lo_open=True), USBLCAL,
                                       "two forms are told apart only when their fixes differ, beyond a rotation "
                                       "and a shift of the transponder, by this many times the residual RMS")
    form_max_fixes: int = setting(4000, Range(100, 10_000_000, integer=True), USBLCAL,
                             "the fixes the form check fits (an even subsample of a larger survey)")

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass
class FormFit:
    """The fit of the survey read as ``form``: ``rms_m`` the robust residual RMS (m),
    ``misalignment_deg`` the fitted (alpha, beta, gamma), ``separation_m`` how far the fixes
    read this way are from the declared ones beyond a rotation and a shift of the transponder
    (RMS, m; 0 for the declared form), ``outliers`` the fixes left out of the fit."""

    form: str
    rms_m: float
    misalignment_deg: tuple[float, float, float]
    separation_m: float
    outliers: int

    def to_dict(self) -> dict:
        """The fit as plain JSON-able values."""
        return asdict(self)


@dataclass
class FormCheck:
    """The form check of one survey: ``declared`` form, the ``checked`` forms, ``verdict``
    (``consistent``, ``cannot tell apart``, ``wrong form``, ``not checked``), ``fits_form``
    the form the data fit best, ``fits`` (:class:`FormFit` per form), the vessel's motion
    (``motion_deg``: SD of pitch, roll and heading), ``n_fixes`` fitted, ``message`` in a
    surveyor's words, ``thresholds`` and ``seconds`` (the cost)."""

    declared: str
    checked: tuple[str, ...]
    verdict: str
    fits_form: str | None
    fits: list[FormFit]
    motion_deg: dict
    n_fixes: int
    message: str
    thresholds: FormThresholds = field(default_factory=FormThresholds)
    seconds: float = 0.0

    def __repr__(self) -> str:
        return f"FormCheck(declared {self.declared}: {self.verdict}, {self.n_fixes} fixes)"

    @property
    def refused(self) -> bool:
        """True when the declared form is clearly wrong."""
        return self.verdict == "wrong form"

    def fit(self, form: str) -> FormFit | None:
        """The fit of ``form`` (None when not checked)."""
        return next((f for f in self.fits if f.form == form), None)

    def finding(self) -> Finding | None:
        """The sanity finding of the check: an error ``fixes-form`` for a wrong form, a
        warning ``fixes-form-undecided`` when forms cannot be told apart, else None."""
        if self.verdict == "wrong form":
            return Finding("fixes-form", "error", self.message, f"--fixes {self.fits_form}")
        if self.verdict == "cannot tell apart":
            return Finding("fixes-form-undecided", "warning", self.message, None)
        return None

    def table(self) -> str:
        """The fits as a small text table (console)."""
        lines = [f"{'read as':<10} {'residual RMS m':>14} {'differs by m':>13}  alpha, beta, gamma deg"]
        for f in self.fits:
            mark = " (declared)" if f.form == self.declared else ""
            lines.append(f"{f.form:<10} {f.rms_m:>14.3f} {f.separation_m:>13.3f}  "
                         + ", ".join(f"{v:+.3f}" for v in f.misalignment_deg) + mark)
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The JSON ``fixes_form`` block (docs/json-result.md): declared, checked, verdict,
        fits_form, message, figures (each form's fit), motion, thresholds, cost."""
        return {"declared": self.declared, "checked": list(self.checked), "verdict": self.verdict,
                "fits_form": self.fits_form, "message": self.message,
                "figures": {f.form: {k: v for k, v in f.to_dict().items() if k != "form"} for f in self.fits},
                "motion_sd_deg": dict(self.motion_deg), "n_fixes": self.n_fixes,
                "thresholds": asdict(self.thresholds), "seconds": self.seconds}


def reinterpret_fixes(survey: Survey, declared: str, form: str) -> np.ndarray:
    """The raw fixes (N, 3, frame t) the survey would have had, had its table's vectors been
    read as ``form`` instead of ``declared`` (both among :data:`FORM_CANDIDATES`): the
    table's vectors are made again from the survey's raw fixes with the declared form, then
    read as ``form``."""
    declared, form = fixes_form(declared), fixes_form(form)
    r = np.asarray(survey.r_t, dtype=float)
    if declared == form:
        return r
    h, p, ro = survey.heading, survey.pitch, survey.roll
    table = {"raw": lambda: r, "levelled": lambda: raw2levelled(r, p, ro),
             "north-up": lambda: raw2northup(r, h, p, ro)}[declared]()
    return {"raw": lambda v: v, "levelled": lambda v: levelled2raw(v, p, ro),
            "north-up": lambda v: northup2raw(v, h, p, ro)}[form](table)


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3x3) minimising sum |a_i - C b_i|^2 over the rows (Kabsch's SVD)."""
    U, _, Vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def _robust_rms(e2: np.ndarray) -> float:
    """An RMS of residual vectors from the median of their squared norms (3 components each)."""
    return float(np.sqrt(3.0 * np.median(e2) / _CHI2_3_MEDIAN)) if e2.size else float("nan")


def _solve(base: np.ndarray, C_nb: np.ndarray, r_t: np.ndarray, T0: np.ndarray, rounds: int = 3,
           iterations: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares of T = base_i + C_nb,i C_bt r_i (n frame) over C_bt (alpha, beta, gamma)
    and T, by Gauss-Newton from Kabsch's rotation with T at T0, in ``rounds``: after each but
    the last, gross outliers (squared residual above 16 times the median) are left out. Returns (squared residual norms,
    (alpha, beta, gamma) deg, the fixes used)."""
    g_b = rotate_T(C_nb, T0 - base)                       # the fix the geometry wants, in b
    ang = np.array(C_bt2misalignment(_kabsch(g_b, r_t)), dtype=float)
    T = T0.astype(float).copy()
    w = np.ones(len(r_t))
    for rnd in range(rounds):
        for _ in range(iterations):
            m = base + rotate(C_nb, rotate(misalignment2C_bt(*ang), r_t))
            e = T - m
            v = np.stack([rotate(C_nb, rotate(D, r_t)) for D in misalignment_derivatives(*ang)])   # de/dangle = -v
            H = np.zeros((6, 6))
            H[:3, :3] = w.sum() * np.eye(3)
            H[:3, 3:] = -np.einsum("n,knj->jk", w, v)
            H[3:, :3] = H[:3, 3:].T
            H[3:, 3:] = np.einsum("n,knj,lnj->kl", w, v, v)
            grad = np.concatenate([np.einsum("n,nj->j", w, e), -np.einsum("n,knj,nj->k", w, v, e)])
            step = np.linalg.lstsq(H, -grad, rcond=1e-12)[0]
            T += step[:3]
            ang += np.degrees(step[3:])
            if np.abs(step[:3]).max() < 1e-7 and np.degrees(np.abs(step[3:])).max() < 1e-8:
                break
        e = T - (base + rotate(C_nb, rotate(misalignment2C_bt(*ang), r_t)))
        e2 = np.einsum("ij,ij->i", e, e)
        if rnd < rounds - 1:
            w = (e2 <= 16.0 * np.median(e2) + 1e-12).astype(float)
    return e2, ang, w


def _fit(r_t: np.ndarray, p_n: np.ndarray, C_nb: np.ndarray, lever: np.ndarray, T0: np.ndarray
         ) -> tuple[float, tuple[float, float, float], int]:
    """(robust RMS, fitted (alpha, beta, gamma) deg, outliers) of T = p + C_nb (l + C_bt r_t)."""
    e2, ang, w = _solve(p_n + rotate(C_nb, lever), C_nb, r_t, T0)
    return _robust_rms(e2), (float(ang[0]), float(ang[1]), float(ang[2])), int((w == 0).sum())


def _separation(r_f: np.ndarray, r_d: np.ndarray, C_nb: np.ndarray, misalignment_deg) -> float:
    """How far reading ``r_f`` is from the fitted declared reading ``r_d`` (RMS, m) beyond what
    the fit's own freedom (one rotation, a shift of the transponder) takes out: the fit of
    C_nb C r_f + T to C_nb C_d r_d, noise-free up to the data they share."""
    target = rotate(C_nb, rotate(misalignment2C_bt(*misalignment_deg), r_d))
    e2, _, _ = _solve(-target, C_nb, r_f, np.zeros(3), rounds=1)
    return float(np.sqrt(np.mean(e2)))


def check_fixes_form(survey: Survey, transponder_n: Vector, lever_arm_b: Vector = (0.0, 0.0, 0.0),
                     declared: str | None = None, thresholds: FormThresholds | None = None) -> FormCheck:
    """Fit ``survey`` as each form its table could be and say whether the ``declared`` form
    (default: the survey's own, ``meta["reading"]["fixes"]["form"]``, else raw) fits
    (module docstring). ``transponder_n`` (n, m) starts the fits (the transponder is free in
    them); ``lever_arm_b`` antenna -> transceiver (b, m). Returns a :class:`FormCheck`;
    ``finding()`` gives its sanity finding."""
    th = thresholds or FormThresholds()
    t0 = _time.perf_counter()
    if declared is None:
        declared = ((survey.meta.get("reading") or {}).get("fixes") or {}).get("form", "raw")
    declared = fixes_form(declared)
    n = len(survey)
    motion = {"pitch": float(np.std(survey.pitch)) if n else 0.0, "roll": float(np.std(survey.roll)) if n else 0.0,
              "heading": float(circular_stats_deg(survey.heading)[1]) if n else 0.0}
    if declared not in FORM_CANDIDATES:
        return FormCheck(declared, (), "not checked", None, [], motion, 0,
                         f"not checked: {declared} fixes are positions, which cannot be read as another form",
                         th, _time.perf_counter() - t0)
    idx = np.arange(n) if n <= th.form_max_fixes else np.linspace(0, n - 1, th.form_max_fixes).round().astype(int)
    sub = survey.subset(idx)
    C_nb = attitude2C_nb(sub.heading, sub.pitch, sub.roll)
    lever = np.asarray(lever_arm_b, dtype=float)
    T0 = np.asarray(transponder_n, dtype=float)
    readings = {f: reinterpret_fixes(sub, declared, f) for f in FORM_CANDIDATES}
    fitted = {f: _fit(r, sub.p_n, C_nb, lever, T0) for f, r in readings.items()}
    fits = [FormFit(f, rms, ang, 0.0 if f == declared else
                    _separation(readings[f], readings[declared], C_nb, fitted[declared][1]), out)
            for f, (rms, ang, out) in fitted.items()]
    verdict, best, message = _decide(declared, fits, motion, th)
    return FormCheck(declared, FORM_CANDIDATES, verdict, best, fits, motion, len(idx), message, th,
                     _time.perf_counter() - t0)


def _decide(declared: str, fits: list[FormFit], motion: dict, th: FormThresholds) -> tuple[str, str, str]:
    """(verdict, the form the data fit best, the message) of the module docstring's rule."""
    by = {f.form: f for f in fits}
    d = by[declared]
    noise = min(f.rms_m for f in fits)
    best = min(fits, key=lambda f: f.rms_m)
    told = {f.form for f in fits if f.form != declared and f.separation_m >= th.form_separation_factor * noise}
    better = [f for f in fits if f.form in told and d.rms_m > th.form_worse_factor * f.rms_m]
    moved = (f"pitch SD {motion['pitch']:.2f} deg, roll SD {motion['roll']:.2f} deg, heading SD "
             f"{motion['heading']:.1f} deg")
    if better:
        f = min(better, key=lambda x: x.rms_m)
        alike = [x for x in better if x is not f and x.rms_m <= th.form_worse_factor * f.rms_m]
        look = (f"these fixes look {_DESCRIBE[f.form]}: declare --fixes {f.form}" if not alike else
                f"these fixes look {' or '.join(_DESCRIBE[x.form] for x in [f, *alike])} (the data cannot tell "
                f"those apart: {moved}): declare the form the system outputs, "
                + " or ".join(f"--fixes {x.form}" for x in [f, *alike]))
        return "wrong form", f.form, (
            f"the fixes do not fit the declared form ({declared}): the residuals follow "
            f"{_FOLLOW[frozenset((declared, f.form))]} (residual RMS {d.rms_m:.2f} m read as {declared}, "
            f"{f.rms_m:.2f} m read as {f.form}: {d.rms_m / f.rms_m:.1f} times, the limit is {th.form_worse_factor:g}); "
            + look)
    worse = {f.form for f in fits if f.form in told and f.rms_m > th.form_worse_factor * d.rms_m}
    others = [f for f in fits if f.form != declared]
    if all(f.form in worse for f in others):
        return "consistent", declared, (
            f"the fixes fit the declared form ({declared}): residual RMS {d.rms_m:.2f} m, against "
            + ", ".join(f"{f.rms_m:.2f} m read as {f.form}" for f in others))
    alike = [f for f in others if f.form not in worse]
    why = []
    for f in alike:
        if f.form not in told:
            why.append(f"{f.form} (the two readings differ by {f.separation_m:.2f} m beyond a misalignment, "
                       f"under {th.form_separation_factor:g} times the residual RMS {noise:.2f} m: the vessel moved "
                       f"too little, {moved})")
        else:
            why.append(f"{f.form} (residual RMS {f.rms_m:.2f} m against {d.rms_m:.2f} m: within the factor "
                       f"{th.form_worse_factor:g})")
    return "cannot tell apart", best.form if best.form != declared and best.form in told else declared, (
        f"the data cannot tell the declared form ({declared}) from " + "; nor from ".join(why)
        + f": the fixes are taken as {declared}, as declared")
