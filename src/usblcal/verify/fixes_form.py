"""Do the data fit the declared form of the fixes? (docs/survey-table.md, "The form check")

A table of vectors can be read as raw transceiver-frame fixes, as levelled (head-up) fixes
or as north-up fixes (:data:`usblcal.read.survey.FIXES_FORMS`). Read in the wrong form, the
fixes carry a rotation that changes from fix to fix: levelled fixes read as raw keep the
vessel's pitch and roll, north-up fixes read as head-up keep its heading. One constant
misalignment cannot take that out, so the residuals follow the attitude.

:func:`check_fixes_form` fits the survey as each form the table could be. Each fit is the
rotation C (transceiver -> body, the misalignment) and the transponder T that bring the
fixes closest to the geometry, T = p + C_nb (l + C r_t) (frames of docs/conventions.md),
by alternating closed forms (Kabsch's SVD for C, the mean for T), with gross outliers left
out. It compares the fits' residual RMS (a robust RMS: the median of the squared residuals
scaled to an RMS, so outliers do not decide):

- ``wrong form``: another form's RMS is smaller than the declared one's by the factor
  ``form_worse_factor``, and the two forms differ, beyond one constant rotation, by at least
  ``form_separation_factor`` times the best RMS. The check names the form the data fit.
- ``cannot tell apart``: for some form the vessel moved too little (the two differ by less
  than ``form_separation_factor`` times the RMS), or the RMS do not differ by ``form_worse_factor``.
  Said, never refused: the declared form is taken as given.
- ``consistent``: every other form is told apart and fits worse by ``form_worse_factor``.
- ``not checked``: position fixes (the table holds positions, not vectors).

The check costs a few fits of at most ``form_max_fixes`` fixes (an even subsample of a larger
survey): milliseconds (docs/survey-table.md gives the figure on the demo survey).
"""

from __future__ import annotations

import time as _time
from dataclasses import asdict, dataclass, field

import numpy as np

from .._check import Range
from .._types import Vector
from ..frames import C_bt2misalignment, attitude2C_nb, levelled2raw, northup2raw, raw2levelled, raw2northup, rotate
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
                                       "two forms are told apart only when their fixes differ, beyond one constant "
                                       "rotation, by at least this many times the residual RMS")
    form_max_fixes: int = setting(4000, Range(100, 10_000_000, integer=True), USBLCAL,
                             "the fixes the form check fits (an even subsample of a larger survey)")

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass
class FormFit:
    """The fit of the survey read as ``form``: ``rms_m`` the robust residual RMS (m),
    ``misalignment_deg`` the fitted (alpha, beta, gamma), ``separation_m`` how far the fixes
    read this way are from the declared ones beyond one constant rotation (RMS, m; 0 for the
    declared form), ``outliers`` the fixes left out of the fit."""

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


def _kabsch(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The rotation R (3x3) minimising sum w |a - R b|^2 (rows of a and b)."""
    M = (a * w[:, None]).T @ b
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def _robust_rms(e2: np.ndarray) -> float:
    """An RMS of residual vectors from the median of their squared norms (3 components each)."""
    return float(np.sqrt(3.0 * np.median(e2) / _CHI2_3_MEDIAN)) if e2.size else float("nan")


def _fit(r_t: np.ndarray, p_n: np.ndarray, C_nb: np.ndarray, lever: np.ndarray, T0: np.ndarray,
         iterations: int = 30) -> tuple[float, np.ndarray, int]:
    """(robust RMS, fitted C_bt, outliers) of T = p + C_nb (l + C_bt r_t), C_bt and T free."""
    w = np.ones(len(r_t))
    T = T0.copy()
    base = p_n + rotate(C_nb, lever)                      # the transceiver in n
    C = np.eye(3)
    for k in range(iterations):
        g_b = np.einsum("nji,nj->ni", C_nb, T - base)     # C_nb^T (T - transceiver): the fix the geometry wants, b
        C = _kabsch(g_b, r_t, w)
        T_i = base + rotate(C_nb, rotate(C, r_t))
        T_new = (T_i * w[:, None]).sum(axis=0) / w.sum()
        e2 = np.einsum("ij,ij->i", T_i - T_new, T_i - T_new)
        if k >= 3:                                        # leave gross outliers out once the fit has settled
            w = (e2 <= 16.0 * np.median(e2) + 1e-12).astype(float)
        if np.linalg.norm(T_new - T) < 1e-9:
            T = T_new
            break
        T = T_new
    return _robust_rms(e2), C, int((w == 0).sum())


def _separation(a: np.ndarray, b: np.ndarray) -> float:
    """RMS of a - R b (m) after the best constant rotation R: how far two readings differ."""
    R = _kabsch(a, b, np.ones(len(a)))
    d = a - b @ R.T
    return float(np.sqrt(np.mean(np.einsum("ij,ij->i", d, d))))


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
    fits = []
    for f, r in readings.items():
        rms, C, out = _fit(r, sub.p_n, C_nb, lever, T0)
        a, b, g = C_bt2misalignment(C)
        fits.append(FormFit(f, rms, (float(a), float(b), float(g)),
                            0.0 if f == declared else _separation(r, readings[declared]), out))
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
            why.append(f"{f.form} (the two readings differ by {f.separation_m:.2f} m beyond a constant misalignment, "
                       f"under {th.form_separation_factor:g} times the residual RMS {noise:.2f} m: the vessel moved "
                       f"too little, {moved})")
        else:
            why.append(f"{f.form} (residual RMS {f.rms_m:.2f} m against {d.rms_m:.2f} m: within the factor "
                       f"{th.form_worse_factor:g})")
    return "cannot tell apart", best.form if best.form != declared and best.form in told else declared, (
        f"the data cannot tell the declared form ({declared}) from " + "; nor from ".join(why)
        + f": the fixes are taken as {declared}, as declared")
