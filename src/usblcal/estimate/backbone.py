"""One estimation backbone: robust least squares over residual blocks, for every estimator.

The least-squares calibration (:mod:`usblcal.estimate.lsq`), the box-in
(:mod:`usblcal.estimate.boxin`), the joint fit (:mod:`usblcal.estimate.joint`) and the
survey design's Cramer-Rao bound (:mod:`usblcal.design.plan`) all go through this module,
so that they share one path from a fit to its sigmas, correlations, rejection counts and
warnings, and one set of option names (:class:`SolveSettings`).

**Parameters.** A :class:`ParameterSpace` of :class:`Param`: each has its internal name,
whose suffix is the internal unit (``alpha_rad``), and its output name and unit
(``alpha_deg``; output = factor x internal + offset). Estimates and sigmas are reported
under the output names; the solver works in internal units.

**Objective.** A list of residual blocks (:class:`ResidualBlock`). A block holds ``n``
items (a fix, a ping, a prior) of ``k`` whitened residuals each (residual / a-priori
sigma, so that a good item's squared norm is a chi-square with k degrees of freedom) and
returns them with their Jacobian against the full parameter vector, for any subset of its
items. Robust blocks (``robust = True``: observations) take the robust loss and can be
rejected item by item; the others (priors) always count in full. The normal equations
A = sum J^T W J and g = sum J^T W r are accumulated block by block and, with
``chunk_size``, a chunk of items at a time, so that no Jacobian of all items is ever held
(memory of order P^2 for P unknowns, besides the blocks' own data).

**Fit** (:func:`solve`):

1. items a block cannot use (non-finite values) are set aside with the block's reason;
2. robust stage: Levenberg-Marquardt on iteratively re-weighted normal equations with a
   Huber loss (Cauchy: Huber first, then Cauchy from there) on each item's whitened norm.
   The loss threshold is ``loss_scale`` x the *robust spread* of the block's residuals:
   sqrt(median(squared norms) / median of chi-square(k)), i.e. 1.4826 x the median
   absolute residual for k = 1, re-estimated after each solve until it changes by less
   than 2 % (never below :data:`SCALE_FLOOR`, so that round-off in noise-free data is not
   magnified). So the loss adapts to residuals larger (or smaller) than the a-priori
   sigma says, and a wide first spread is the continuation from a poor start;
3. rejection: an item whose normalised components (a block's own, e.g. range and angle
   of a fix) exceed ``reject_sigma`` x the block's robust spread is rejected, with the
   names of the components as its reason; an item the model cannot predict (a ping with
   no eigenray) is rejected with the block's ``bad_reason``;
4. plain weighted least squares on the kept items, from the robust solution, rejection
   re-checked until the kept set no longer changes. Covariance sigma0^2 A^-1, sigma0^2 =
   chi^2 / (m - P) the a-posteriori variance factor (m scalar residuals kept).

With several robust blocks (observation types: fixes and pings in the joint fit), one
variance factor for all would keep their a-priori relative weights, wrong whenever one
type's a-priori sigma is off. So each type is weighted by its own variance: 1 / spread^2 in
the robust stage, then, in the final stage, by its variance component chi^2_b / r_b (r_b =
m_b - tr(A^-1 A_b) its redundancy, A_b its share of the normal matrix; Helmert's
estimate), re-solved until the weights change by less than 1 %. Priors keep their weight.
A single robust block keeps its a-priori weights (the variance factor scales the
covariance, and says how far the a-priori sigma is off).

With ``reject_sigma=None`` nothing is rejected for its size: the robust fit (at the
data-scaled threshold) is the final estimate and its covariance is the sandwich
H^-1 G H^-1 of the M-estimator (H the Hessian of the robust cost, G the outer product of
its gradients), which stays honest when the residuals are not Gaussian.

**Is the fit consistent with the stated noise?** Every solve tests the a-posteriori variance
factor: if the noise model were right, chi^2 (the sum of the squared whitened residuals of the
kept items, at their a-priori sigmas) would be a chi-square with m - P degrees of freedom. The
test (:class:`VarianceTest`, :data:`VARIANCE_TEST_ALPHA`) gives the probability of a chi^2 at
least as large (``p_upper``) and at most as small (``p_lower``); below the level, the fit is
flagged in words (:func:`fit_warnings`) with the likely causes its blocks name
(:attr:`ResidualBlock.misfit_causes`). With several observation types each is tested too, on
its own chi^2_b and redundancy r_b.

**Results**: :func:`uncertainty` (covariance, sigmas, correlations in output units),
:func:`rejection_counts`, :func:`parameter_warnings` and :func:`fit_warnings`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import _check
from .._check import finite_or_none
from .._special import gamma_median, regularized_gamma
from .._types import Indices

__all__ = ["LOSSES", "SCALE_FLOOR", "WARN_SIGMA", "Param", "ParameterSpace", "ResidualBlock", "PriorBlock",
           "SolveSettings", "FitOptions", "Solution", "Uncertainty", "solve", "normal_equations", "invert_information",
           "uncertainty", "rejection_counts", "parameter_warnings", "fit_warnings", "robust_spread", "robust_rho",
           "VARIANCE_TEST_ALPHA", "VarianceTest", "variance_test", "variance_warnings"]

#: The robust losses, in one order for every estimator ("linear": plain least squares).
LOSSES = ("huber", "cauchy", "linear")
#: The robust spread is never taken below this fraction of the a-priori sigma.
SCALE_FLOOR = 0.1
#: Eigenvalue ratio (of the unit-diagonal normal matrix) below which it is singular.
SINGULAR_RATIO = 1e-13
_MAX_SCALE_ROUNDS = 20
_SCALE_STABLE = 0.02
_MAX_REJECTION_ROUNDS = 10
_WEIGHTS_STABLE = 0.01
_RESOLVABLE = 1e-6      # a chi^2 decrease the cost need not resolve (a millionth of a sigma squared)

#: Default bounds above which a parameter's 1-sigma (output units) is reported as poorly
#: determined, by the parameter's kind.
WARN_SIGMA = {"angle_deg": 0.05, "transponder_m": 0.5, "range_scale": 0.002, "sound_speed_scale": 0.002,
              "lever_m": 0.5, "latency_s": 0.005, "travel_time_bias_s": 0.001, "array_sound_speed_mps": 1.0}


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Param:
    """One unknown: internal ``name`` (suffix = internal unit), ``output`` name (suffix =
    output unit) with output = factor x internal + offset; ``kind`` picks its bound in
    :data:`WARN_SIGMA`; ``unit`` is the output unit in messages."""

    name: str
    output: str = ""
    factor: float = 1.0
    offset: float = 0.0
    kind: str = ""
    unit: str = ""

    def __post_init__(self):
        if not self.output:
            object.__setattr__(self, "output", self.name)


class ParameterSpace:
    """The full parameter vector of a fit: an ordered tuple of :class:`Param`."""

    def __init__(self, params: Sequence[Param]):
        self.params = tuple(params)
        self.names = tuple(p.name for p in self.params)
        self.outputs = tuple(p.output for p in self.params)
        if len(set(self.names)) != len(self.names) or len(set(self.outputs)) != len(self.outputs):
            raise ValueError("parameter names must be unique")

    def __len__(self) -> int:
        return len(self.params)

    def index(self, name: str) -> int:
        """Position of a parameter by internal or output name."""
        if name in self.names:
            return self.names.index(name)
        if name in self.outputs:
            return self.outputs.index(name)
        raise KeyError(f"no parameter {name!r}")

    def to_output(self, x: np.ndarray) -> np.ndarray:
        """The full vector ``x`` (internal units) in output units."""
        f = np.array([p.factor for p in self.params])
        o = np.array([p.offset for p in self.params])
        return np.asarray(x, dtype=float) * f + o

    def factors(self, free) -> np.ndarray:
        return np.array([self.params[i].factor for i in free], dtype=float)


# ------------------------------------------------------------------------------- blocks
class ResidualBlock:
    """Base of the residual blocks (module docstring). Subclasses set ``n``, ``k``,
    ``robust`` and implement :meth:`residuals`; the other hooks have defaults.

    ``label``: what the block is (messages); ``noun``: its items, plural ("fixes");
    ``source``: the file its data came from (messages); ``reject_advice``: what to check
    when many items are rejected; ``bad_reason``: the rejection reason of an item the
    model cannot predict.
    """

    label = "observations"
    noun = "items"
    source = ""
    robust = False
    k = 1
    n = 0
    reject_advice = "check the noise model and the data"
    bad_reason = "invalid"
    #: what can make this block's residuals larger than its noise model allows (words for the
    #: chi-square flag of :func:`fit_warnings`; an estimator may set its own per instance)
    misfit_causes: tuple = ("a noise model more optimistic than the data",)

    def residuals(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True,
                  cols: Indices | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Whitened residuals (n, k) of the items ``idx`` (all when None) at the full vector
        ``x`` and, with ``jac``, their Jacobian (n, k, P) on the columns ``cols`` (all when None)."""
        raise NotImplementedError

    def normal_terms(self, x: np.ndarray, idx: np.ndarray, cols: Sequence[int], jac: bool = True,
                     weighted: bool = True):
        """(s, products) of the items ``idx`` at ``x``: their squared whitened norms (n,) and,
        with ``jac``, a function of per-item weights w ((n,) or None: 1) that returns
        (J^T diag(w) J, J^T diag(w) r) on the columns ``cols`` (None without ``jac``). The
        fit accumulates its normal equations from these, a chunk of items at a time; a block
        may compute them without forming J (any orthonormal basis per item gives the same).
        ``weighted=False``: the products will be asked for with w = None (a block may then
        form them in the same pass as the norms)."""
        r, J = self.residuals(x, idx, jac, cols)
        s = np.einsum("nk,nk->n", r, r)
        return s, (None if J is None else (lambda w: _products(J, r, w)))

    def usable(self) -> np.ndarray:
        """Per item, the reason it cannot be used at all ("" = usable)."""
        return np.full(self.n, "", dtype=object)

    def usable_codes(self) -> tuple[list[str], np.ndarray]:
        """:meth:`usable` as (words, codes): a byte per item indexing the words, 0 being "" (a
        block with many items may give them directly, without an array of strings)."""
        return _reason_codes(self.usable())

    def prepare_final(self, x: np.ndarray, idx: np.ndarray) -> None:
        """Called at ``x`` before each rejection of the final stage (e.g. to re-linearise a whitener)."""

    def rejection_components(self, x: np.ndarray, idx: np.ndarray
                             ) -> tuple[np.ndarray, tuple[str, ...], int, np.ndarray | None]:
        """(Z, names, dof, bad): normalised ``|components|`` (n, c) of the items ``idx`` tested
        against the bound, the reason word of each component, the degrees of freedom of
        sum(Z^2) for a good item, and a mask of items the model cannot predict (or None).
        Default: the whitened norm, reason "residual"."""
        r, _ = self.residuals(x, idx, jac=False)
        return np.sqrt(np.einsum("nk,nk->n", r, r))[:, None], ("residual",), self.k, None

    def check_kept(self, kept: np.ndarray) -> None:
        """Raise ValueError if the kept items (bool mask) are too few for this block's unknowns."""

    def priors(self) -> list[tuple[int, float, str]]:
        """(parameter index, prior sigma (internal), advice) of parameters under a prior
        that is worth a warning when the data add little to it."""
        return []


class PriorBlock(ResidualBlock):
    """Gaussian priors: residual (mean_j - x_j) / sigma_j for the parameters ``index``.

    ``advice``: when given, a parameter whose 1-sigma is more than half its prior's is
    reported as weakly observable, with this advice."""

    robust = False
    k = 1
    noun = "priors"

    def __init__(self, index, mean, sigma, *, label: str = "prior", advice: str | None = None):
        self.index = np.atleast_1d(np.asarray(index, dtype=int))
        self.mean = np.atleast_1d(np.asarray(mean, dtype=float))
        self.sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        if not (len(self.index) == len(self.mean) == len(self.sigma)):
            raise ValueError(f"{label}: index, mean and sigma must have the same length")
        if np.any(~(self.sigma > 0)) or not np.all(np.isfinite(self.sigma)):
            raise ValueError(f"{label}: prior sigmas must be finite and positive, got {self.sigma}")
        if not np.all(np.isfinite(self.mean)):
            raise ValueError(f"{label}: prior means must be finite, got {self.mean}")
        self.label = label
        self.advice = advice
        self.n = len(self.index)

    def residuals(self, x: np.ndarray, idx: np.ndarray | None = None, jac: bool = True,
                  cols: Indices | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        rows = np.arange(self.n) if idx is None else np.asarray(idx, dtype=int)
        r = ((self.mean - x[self.index]) / self.sigma)[rows, None]
        if not jac:
            return r, None
        J = np.zeros((len(rows), 1, len(x)))
        J[np.arange(len(rows)), 0, self.index[rows]] = -1.0 / self.sigma[rows]
        return r, (J if cols is None else J[:, :, list(cols)])

    def priors(self) -> list[tuple[int, float, str]]:
        if self.advice is None:
            return []
        return [(int(i), float(s), self.advice) for i, s in zip(self.index, self.sigma)]


# ------------------------------------------------------------------------- robust loss
def robust_rho(s: np.ndarray, loss: str, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust cost rho(s) of squared norms s at threshold c (scipy's conventions), its first
    derivative (the IRLS weight) and its second derivative."""
    rho, w = _rho_weight(s, loss, c)
    if loss == "linear":
        return rho, w, np.zeros_like(s)
    c2 = c * c
    if loss == "huber":
        big, rs = _huber_root(s, c2)
        return rho, w, np.where(big, -0.5 * c / (rs * rs * rs), 0.0)
    z = 1.0 + s / c2                                    # cauchy
    return rho, w, -1.0 / (c2 * z * z)


def _rho_weight(s: np.ndarray, loss: str, c: float) -> tuple[np.ndarray, np.ndarray]:
    """The first two of :func:`robust_rho`, the cost and the IRLS weight, for the passes that
    do not need the second derivative."""
    if loss == "linear":
        return s, np.ones_like(s)
    c2 = c * c
    if loss == "huber":
        big, rs = _huber_root(s, c2)
        return np.where(big, 2 * c * rs - c2, s), np.where(big, c / rs, 1.0)
    if loss == "cauchy":
        z = 1.0 + s / c2
        return c2 * np.log(z), 1.0 / z
    raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")


def _huber_root(s: np.ndarray, c2: float) -> tuple[np.ndarray, np.ndarray]:
    """(s > c^2, sqrt(max(s, c^2))): where the Huber loss is linear in the norm, and the norm there."""
    big = s > c2
    return big, np.sqrt(np.where(big, s, c2))


_CHI2_MEDIAN = {1: 0.45493642311957283, 2: 1.3862943611198906, 3: 2.3659738843753377}


def _chi2_median(dof: int) -> float:
    """Median of a chi-square with ``dof`` degrees of freedom."""
    if dof in _CHI2_MEDIAN:
        return _CHI2_MEDIAN[dof]
    return 2.0 * gamma_median(0.5 * dof)


def robust_spread(s: np.ndarray, dof: int) -> float:
    """Robust spread of items whose squared whitened norms are ``s`` (chi-square with
    ``dof`` degrees of freedom times spread^2 for good items): sqrt(median(s) / median of
    chi-square(dof)), 1.4826 x the median ``|residual|`` for dof = 1; never below
    :data:`SCALE_FLOOR`; 1 when there are no items."""
    return _spread_in_place(np.array(s, dtype=float), dof)


def _spread_in_place(s: np.ndarray, dof: int) -> float:
    """:func:`robust_spread` of the float array ``s``, which it reorders (no copy of all items)."""
    if s.size == 0:
        return 1.0
    v = math.sqrt(_median_in_place(s) / _chi2_median(dof))
    return max(v, SCALE_FLOOR) if math.isfinite(v) else 1.0


def _median_in_place(a: np.ndarray) -> float:
    """np.median of the float array ``a`` (NaN if it holds one), partitioning ``a`` itself
    (``overwrite_input``: no copy of all items)."""
    return float(np.median(a, overwrite_input=True))


# --------------------------------------------------------------------------- settings
@dataclass(frozen=True, kw_only=True)
class SolveSettings:
    """The fit's options, one set of names for every estimator.

    loss: one of :data:`LOSSES`; loss_scale: its threshold in units of the robust spread
    of the residuals; reject_sigma: rejection bound in the same units (None: no rejection,
    the robust fit is final); max_iter: Levenberg-Marquardt iterations per solve; tol: stop
    when the step's size sqrt(d^T A d) (in formal sigmas) is below it; chunk_size: items
    per chunk when accumulating the normal equations (None: a block at a time).
    """

    loss: str = "huber"
    loss_scale: float = 3.0
    reject_sigma: float | None = 4.0
    max_iter: int = 50
    tol: float = 1e-7
    chunk_size: int | None = None
    robust_tol: float = 1e-3

    def __post_init__(self):
        _check.choice("loss", self.loss, LOSSES)
        object.__setattr__(self, "loss_scale", _check.number("loss_scale", self.loss_scale, _check.POSITIVE))
        if self.reject_sigma is not None:
            object.__setattr__(self, "reject_sigma", _check.number("reject_sigma", self.reject_sigma, _check.POSITIVE))
        object.__setattr__(self, "max_iter", _check.integer("max_iter", self.max_iter, _check.COUNT))
        object.__setattr__(self, "tol", _check.number("tol", self.tol, _check.POSITIVE))
        if self.chunk_size is not None:
            object.__setattr__(self, "chunk_size", _check.integer("chunk_size", self.chunk_size, _check.COUNT))
        object.__setattr__(self, "robust_tol", _check.number("robust_tol", self.robust_tol, _check.POSITIVE))

    def to_dict(self) -> dict:
        return {"loss": self.loss, "loss_scale": self.loss_scale, "reject_sigma": self.reject_sigma,
                "max_iter": self.max_iter, "tol": self.tol, "chunk_size": self.chunk_size}


class FitOptions:
    """The fit options every estimator takes, by the same names (a mixin): loss, loss_scale,
    reject_sigma, max_iter, tol, chunk_size (:class:`SolveSettings`), warn_sigma (overrides
    of :data:`WARN_SIGMA`) and warn_correlation."""

    def _set_fit_options(self, *, loss: str, loss_scale: float, reject_sigma: float | None, max_iter: int,
                         tol: float, chunk_size: int | None, warn_sigma: dict | None, warn_correlation: float) -> None:
        st = SolveSettings(loss=loss, loss_scale=loss_scale, reject_sigma=reject_sigma, max_iter=max_iter, tol=tol,
                           chunk_size=chunk_size)
        self.loss, self.loss_scale, self.reject_sigma = st.loss, st.loss_scale, st.reject_sigma
        self.max_iter, self.tol, self.chunk_size = st.max_iter, st.tol, st.chunk_size
        if warn_sigma is not None and not isinstance(warn_sigma, dict):
            raise ValueError(f"warn_sigma must be a dict {{kind: bound}}, got {warn_sigma!r}")
        unknown = sorted(set(warn_sigma or {}) - set(WARN_SIGMA))
        if unknown:
            raise ValueError(f"warn_sigma: unknown key(s) {unknown}; known: {sorted(WARN_SIGMA)}")
        self.warn_sigma = {**WARN_SIGMA, **{k: _check.number(f"warn_sigma[{k!r}]", v, _check.POSITIVE)
                                            for k, v in (warn_sigma or {}).items()}}
        self.warn_correlation = _check.number("warn_correlation", warn_correlation, _check.UNIT_FRACTION)

    def solve_settings(self) -> SolveSettings:
        """The backbone settings (checked again: the attributes may have been changed)."""
        return SolveSettings(loss=self.loss, loss_scale=self.loss_scale, reject_sigma=self.reject_sigma,
                             max_iter=self.max_iter, tol=self.tol, chunk_size=self.chunk_size)


# --------------------------------------------------------------- normal equations
@dataclass
class _Pass:
    """One evaluation of the objective at x: robust cost, normal equations (or None), each
    block's share of A (or None), the squared whitened norms of each block's items (None
    when the pass was told not to keep them) and their unweighted sum per block."""

    cost: float
    A: np.ndarray | None
    g: np.ndarray | None
    s: list
    chi2: list
    A_blocks: list | None = None

    def normal(self) -> tuple[np.ndarray, np.ndarray, list]:
        """(A, g, A_blocks) of a pass evaluated with the Jacobian (``jac``)."""
        assert self.A is not None and self.g is not None and self.A_blocks is not None, "a pass without jac"
        return self.A, self.g, self.A_blocks


def _chunks(idx: np.ndarray, size: int | None):
    if size is None or len(idx) <= size:
        yield 0, idx
        return
    for lo in range(0, len(idx), size):
        yield lo, idx[lo:lo + size]


def _products(J: np.ndarray, r: np.ndarray, w: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(J^T diag(w) J, J^T diag(w) r) of one chunk: J (n, k, P) in either memory layout (item-
    major, or parameter-major as a block may build it: no copy of it is made), r (n, k), w (n,)
    per item (None: 1). The sqrt-weighted J times itself: numpy takes the symmetric product
    (syrk), many times faster than the general one of two arrays."""
    n, k, P = J.shape
    Jp = np.transpose(J, (2, 1, 0))
    if Jp.flags.c_contiguous:              # rows in (component, item) order
        Jf, rf = Jp.reshape(P, k * n), np.ascontiguousarray(r.T).reshape(k * n)
        sw = None if w is None else np.tile(np.sqrt(w), k)
    else:                                  # rows in (item, component) order
        Jf, rf = J.reshape(n * k, P).T, r.reshape(n * k)
        sw = None if w is None else np.repeat(np.sqrt(w), k)
    if sw is not None:
        Jf, rf = Jf * sw, rf * sw
    return Jf @ Jf.T, Jf @ rf


def _accumulate(blocks, items, x, free, loss, scales, jac, chunk, wts=None, keep_s: bool = True) -> _Pass:
    """Evaluate at x: the cost and (with ``jac``) the normal equations, each block's squared
    norms weighted by ``wts[b]`` (1 when None) and its robust loss at threshold
    ``scales[b]`` (in weighted units). ``s`` and ``chi2`` are unweighted; ``keep_s=False``:
    the squared norms of the items are not kept (only what the robust spread needs them for)."""
    P = len(free)
    A, g = np.zeros((P, P)), np.zeros(P)       # returned only with ``jac``
    cost, s_all, chi2 = 0.0, [], []
    A_blocks: list[np.ndarray] = []
    for b, blk in enumerate(blocks):
        idx = items[b]
        s_b = np.empty(len(idx)) if keep_s else None
        c2 = 0.0
        A_b = np.zeros((P, P))
        for lo, sel in _chunks(idx, chunk):
            if len(sel) == 0:
                continue
            wb = 1.0 if wts is None else wts[b]
            weighted = (blk.robust and loss != "linear") or wb != 1.0
            s, products = blk.normal_terms(x, sel, free, jac, weighted)
            if s_b is not None:
                s_b[lo:lo + len(sel)] = s
            c2 += float(s.sum())
            w: np.ndarray | None
            if blk.robust and loss != "linear":
                rho, w = _rho_weight(wb * s, loss, scales[b])
                w = w * wb
            else:
                rho, w = wb * s, (None if wb == 1.0 else np.full(len(s), wb))
            cost += float(rho.sum())
            if jac:
                dA, dg = products(w)
                A_b += dA
                g += dg
        if jac:
            A += A_b
            A_blocks.append(A_b)
        s_all.append(s_b)
        chi2.append(c2)
    return _Pass(cost, A if jac else None, g if jac else None, s_all, chi2, A_blocks if jac else None)


def normal_equations(blocks: Sequence[ResidualBlock], items: Sequence[np.ndarray], x: np.ndarray,
                     free: Indices, chunk_size: int | None = None) -> tuple[np.ndarray, np.ndarray, float, int]:
    """(A, g, chi^2, m) of plain least squares at ``x``: A = sum J^T J and g = sum J^T r over
    the items ``items[b]`` of each block (free columns, internal units), the sum of squared
    whitened residuals and their number."""
    free = np.asarray(free, dtype=int)
    p = _accumulate(blocks, [np.asarray(i, dtype=int) for i in items], np.asarray(x, dtype=float), free, "linear",
                    None, True, chunk_size)
    m = int(sum(len(i) * blk.k for blk, i in zip(blocks, items)))
    A, g, _ = p.normal()
    return A, g, float(sum(p.chi2)), m


def _sandwich(blocks, items, x, free, loss, scales, chunk, wts) -> tuple[np.ndarray, np.ndarray, int]:
    """H and G of the M-estimator at x: H = sum J^T (rho' I + 2 rho'' r r^T) J, G = sum
    J^T rho'^2 r r^T J over the robust blocks' items (priors: J^T J in both), and the
    number of robust items."""
    P = len(free)
    H, G, n_obs = np.zeros((P, P)), np.zeros((P, P)), 0
    for b, blk in enumerate(blocks):
        for _, sel in _chunks(items[b], chunk):
            if len(sel) == 0:
                continue
            r, J = blk.residuals(x, sel, True, free)
            r, J = r * math.sqrt(wts[b]), J * math.sqrt(wts[b])
            if not blk.robust:
                Jf = J.reshape(-1, P)
                H += Jf.T @ Jf
                G += Jf.T @ Jf
                continue
            n_obs += len(sel)
            s = np.einsum("nk,nk->n", r, r)
            _, d1, d2 = robust_rho(s, loss, scales[b]) if loss != "linear" else robust_rho(s, "linear", 1.0)
            Jr = np.einsum("nkp,nk->np", J, r)
            Js = (J * np.sqrt(d1)[:, None, None]).reshape(-1, P)      # rho' > 0
            H += Js.T @ Js + 2.0 * (Jr * d2[:, None]).T @ Jr
            G += (Jr * (d1 * d1)[:, None]).T @ Jr
    return H, G, n_obs


def invert_information(A: np.ndarray) -> tuple[np.ndarray, bool]:
    """(A^-1, singular): the inverse of a normal matrix, scaled to unit diagonal for the
    inversion; singular when its eigenvalue ratio is below :data:`SINGULAR_RATIO` (then
    the pseudo-inverse)."""
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return A.copy(), False
    dg = np.diag(A)
    d = np.sqrt(np.where(dg > 0, dg, 1.0))
    As = A / np.outer(d, d)
    As = 0.5 * (As + As.T)
    w = np.linalg.eigvalsh(As)
    singular = not (w[0] > SINGULAR_RATIO * w[-1])
    inv = np.linalg.pinv(As) if singular else np.linalg.inv(As)
    return inv / np.outer(d, d), singular


# ------------------------------------------------------------------ the variance test
#: Significance level of the chi-square test of the variance factor, each tail.
VARIANCE_TEST_ALPHA = 1e-3


@dataclass(frozen=True)
class VarianceTest:
    """The chi-square test of an a-posteriori variance factor (module docstring).

    chi2: sum of the squared whitened residuals (a-priori sigmas) of the kept items; dof: its
    degrees of freedom (m - P, or a type's redundancy r_b); variance_factor: chi2 / dof;
    p_upper, p_lower: P(X >= chi2), P(X <= chi2) for X a chi-square with dof degrees of
    freedom (None without redundancy); alpha: the level of each tail; verdict: "consistent",
    "too_large" (p_upper < alpha: the residuals are larger than the noise model allows),
    "too_small" (p_lower < alpha: the a-priori sigmas are pessimistic) or "no_redundancy".
    """

    chi2: float
    dof: float
    variance_factor: float
    p_upper: float | None
    p_lower: float | None
    alpha: float
    verdict: str

    @property
    def consistent(self) -> bool:
        return self.verdict in ("consistent", "no_redundancy")

    def summary(self) -> str:
        """One line for the terminal."""
        if self.verdict == "no_redundancy":
            return "chi-square test of the variance factor: no redundancy (no more residuals than unknowns)"
        word = {"consistent": "consistent with the stated noise",
                "too_large": "INCONSISTENT: residuals larger than the stated noise allows",
                "too_small": "INCONSISTENT: residuals smaller than the stated noise (sigmas pessimistic)"}[self.verdict]
        return (f"chi-square test of the variance factor: {self.variance_factor:.4g} on {self.dof:.6g} degrees of "
                f"freedom (chi-square {self.chi2:.6g}), P(larger) {_p(self.p_upper)}, P(smaller) "
                f"{_p(self.p_lower)}, level {self.alpha:g}: {word}")

    def to_dict(self) -> dict:
        f = finite_or_none
        return {"chi2": f(self.chi2), "dof": f(self.dof), "variance_factor": f(self.variance_factor),
                "p_upper": f(self.p_upper), "p_lower": f(self.p_lower), "alpha": self.alpha, "verdict": self.verdict,
                "consistent": self.consistent}


def _p(v: float | None) -> str:
    """'= 0.0123', '< 1e-300' or '= -' (no redundancy)."""
    return "= -" if v is None else (f"= {v:.3g}" if v >= 1e-300 else "< 1e-300")


def variance_test(chi2: float, dof: float, alpha: float = VARIANCE_TEST_ALPHA) -> VarianceTest:
    """The chi-square test of chi2 on dof degrees of freedom at level ``alpha`` per tail (both
    tails by ``usblcal._special``, which needs no scipy)."""
    chi2, dof = float(chi2), float(dof)
    if not (dof > 0.5 and math.isfinite(chi2)):
        return VarianceTest(chi2, dof, float("nan"), None, None, alpha, "no_redundancy")
    lo, up = regularized_gamma(0.5 * dof, 0.5 * chi2)
    verdict = "too_large" if up < alpha else ("too_small" if lo < alpha else "consistent")
    return VarianceTest(chi2, dof, chi2 / dof, up, lo, alpha, verdict)


# ----------------------------------------------------------------------- the solve
@dataclass
class Solution:
    """A solved fit (internal units). ``kept``/``reasons``: per block, the kept mask and the
    rejection reason of each item ("" = kept); ``information``: A at x over the kept items;
    ``covariance``: of the free parameters (scaled by the variance factor, or the sandwich
    when ``robust_final``); ``spread``: per robust block, the robust spread (in a-priori
    sigmas) its last rejection bound was scaled by (None for priors); ``block_weight``: the
    factor each block's squared residuals were weighted by (1 / spread^2 for robust blocks
    when there are several, else 1); ``block_sigma0``: per robust block, its residuals over
    their a-priori sigmas (its variance component sqrt(chi^2_b / r_b), r_b its redundancy,
    when there are several; else sigma0); ``block_chi2``/``block_m``: per block, the sum of
    squared whitened residuals of its kept items (unweighted) and their number of scalars;
    ``block_redundancy``: per block, r_b = m_b - tr(A^-1 A_b); ``variance_test``: the
    chi-square test of the a-priori-weighted residuals on m - P degrees of freedom
    (:class:`VarianceTest`), ``block_variance_test``: per robust block, its own (chi^2_b on
    r_b; None for priors)."""

    x: np.ndarray
    free: np.ndarray
    kept: list
    reasons: list
    information: np.ndarray
    covariance: np.ndarray
    variance_factor: float
    n_residuals: int
    singular: bool
    robust_final: bool
    spread: list
    block_weight: list
    block_sigma0: list
    block_chi2: list
    block_m: list
    iterations: int
    converged: bool
    variance_test: VarianceTest
    settings: SolveSettings = field(default_factory=SolveSettings)
    block_redundancy: list = field(default_factory=list)
    block_variance_test: list = field(default_factory=list)

    @property
    def sigma0(self) -> float:
        return math.sqrt(self.variance_factor) if self.variance_factor >= 0 else float("nan")


def _lm(blocks, items, x, free, loss, scales, wts, settings: SolveSettings, tol: float, keep_s: bool = False):
    """Levenberg-Marquardt (IRLS for robust losses) from x: (x, pass at x, iterations, converged).

    A step is taken when it does not raise the cost; each trial's Jacobian is computed with
    its residuals and kept when the step is taken. Converged when the next step's size
    sqrt(d^T A d) (its predicted decrease of chi^2, squared) is below ``tol``, when a
    step that would lower chi^2 by less than :data:`_RESOLVABLE` fails: the cost no longer
    resolves it (round-off, or a model evaluated to a tolerance, such as ray tracing), or
    when the step rounds to nothing in every parameter (x + d == x in doubles: with many
    items the formal sigmas can be below a parameter's resolution, and the iteration would
    otherwise repeat the same pass until ``max_iter``). ``keep_s``: the passes keep the items'
    squared norms (for the robust spread)."""
    chunk = settings.chunk_size
    cur = _accumulate(blocks, items, x, free, loss, scales, True, chunk, wts, keep_s)
    lam = 1e-6
    for it in range(1, settings.max_iter + 1):
        A, g, _ = cur.normal()
        D = np.diag(A).copy()
        D[D <= 0] = 1.0
        for _ in range(30):
            try:
                delta = -np.linalg.solve(A + lam * np.diag(D), g)
            except np.linalg.LinAlgError:
                lam = max(lam * 10.0, 1e-3)
                continue
            step2 = max(float(delta @ A @ delta), 0.0)
            if not math.isfinite(step2):
                lam = max(lam * 10.0, 1e-3)
                continue
            if math.sqrt(step2) < tol:
                return x, cur, it, True
            x_new = x.copy()
            x_new[free] += delta
            if np.array_equal(x_new, x):
                # the step is below the resolution of the parameters' doubles (a transponder at
                # 2.5e6 m moves by 4.7e-10 m at least): x, and so the pass, would not change
                return x, cur, it, True
            trial = _accumulate(blocks, items, x_new, free, loss, scales, True, chunk, wts, keep_s)
            if trial.cost <= cur.cost or not math.isfinite(cur.cost):
                break
            if step2 <= _RESOLVABLE:
                return x, cur, it, True
            lam = max(lam * 10.0, 1e-3)
        else:
            return x, cur, it, True       # no descent possible: at the minimum to machine precision
        x, cur = x_new, trial
        lam = max(lam / 10.0, 1e-12)
    return x, cur, settings.max_iter, False


def _variance_components(blocks, items, cur: _Pass, wts) -> list:
    """New weights of the robust blocks from their variance components at the pass ``cur``
    (solved with weights ``wts``): sigma_b^2 = w_b chi^2_b / r_b relative to the weights used,
    r_b = m_b - tr(A^-1 A_b) the block's redundancy; priors keep their weight 1."""
    A, _, A_blocks = cur.normal()
    Ainv, _ = invert_information(A)
    out = []
    for blk, idx, w, c2, A_b in zip(blocks, items, wts, cur.chi2, A_blocks):
        r_b = len(idx) * blk.k - float(np.sum(Ainv * A_b))      # tr(A^-1 A_b), both symmetric
        if not blk.robust or r_b <= 0.5:
            out.append(w)
            continue
        # sigma_b never below SCALE_FLOOR
        out.append(min(r_b / c2, 1.0 / SCALE_FLOOR ** 2) if c2 > 0 else 1.0 / SCALE_FLOOR ** 2)
    return out


def _spreads(blocks, s_list) -> list:
    """The robust spread of each robust block's squared norms ``s_list[b]``, which it reorders."""
    return [_spread_in_place(s, blk.k) if blk.robust else None for blk, s in zip(blocks, s_list)]


def _index(mask: np.ndarray) -> np.ndarray:
    """The rows where ``mask`` is true, as 32-bit indices when they fit (half the memory of a
    fit's per-item index arrays)."""
    idx = np.flatnonzero(mask)
    return idx.astype(np.int32) if len(mask) < 2 ** 31 else idx


def _reason_codes(reasons: np.ndarray) -> tuple[list[str], np.ndarray]:
    """A block's reasons (object array, "" = usable) as (words, codes): codes (uint8, one a
    row) index the words, 0 being "" (the words are copied: the fit appends its own)."""
    reasons = np.asarray(reasons, dtype=object)
    empty = reasons == ""
    codes = np.zeros(len(reasons), dtype=np.uint8)
    words = [""]
    if not empty.all():
        for w in sorted({str(v) for v in reasons[~empty]}):
            codes[reasons == w] = _word_code(words, w)
    return words, codes


def _word_code(words: list[str], word: str) -> int:
    """The code of ``word`` in ``words`` (appended when new)."""
    if word not in words:
        if len(words) >= 255:
            raise ValueError(f"more than 255 distinct rejection reasons ({word!r})")
        words.append(word)
    return words.index(word)


def _combine(names: tuple[str, ...], over: np.ndarray, words: list[str]) -> np.ndarray:
    """Reason codes in ``words`` (0: "", else the '+'-joined names of the components over the
    bound), per row (uint8)."""
    c = len(names)
    table = np.array([_word_code(words, "+".join(nm for j, nm in enumerate(names) if code >> j & 1))
                      for code in range(1 << c)], dtype=np.uint8)
    code = np.zeros(len(over), dtype=np.uint8)          # one byte a row (c <= 8 components)
    for j in range(c):
        code |= over[:, j].astype(np.uint8) << j
    return table[code]


def _check_enough(blocks, kept, P, rejected: bool) -> None:
    """ValueError unless the robust blocks' kept items give more scalar residuals than unknowns."""
    robust = [(blk, k) for blk, k in zip(blocks, kept) if blk.robust]
    total = sum(int(k.sum()) * blk.k for blk, k in robust)
    if total <= P:
        src = next((blk.source for blk, _ in robust if blk.source), "")
        what = ", ".join(f"{int(k.sum())} {blk.noun}" for blk, k in robust)
        raise ValueError(f"{src + ': ' if src else ''}" + (f"rejection left only {what}" if rejected else
                                                             f"only {what} usable") + f" for {P} parameters")


def _reject(blocks, x, usable_idx, kept, static, words, bound_sigma, chunk):
    """New reason codes per block (in ``words[b]``, see :func:`_reason_codes`) and the robust
    spread each block's bound was scaled by."""
    out: list[np.ndarray] = []
    spreads: list[float | None] = []
    for b, blk in enumerate(blocks):
        reasons = static[b].copy()
        if not blk.robust:
            out.append(reasons)
            spreads.append(None)
            continue
        idx = usable_idx[b]
        Z, names, dof, bad = blk.rejection_components(x, idx)
        good = kept[b][idx] if bad is None else kept[b][idx] & ~bad
        s = np.empty(int(good.sum()))        # the good items' sum(Z^2), a chunk at a time
        at, step = 0, max(chunk or len(idx), 1)
        for lo in range(0, len(idx), step):
            Zc = Z[lo:lo + step]
            sq = np.einsum("nc,nc->n", Zc, Zc)[good[lo:lo + step]]
            s[at:at + len(sq)] = sq
            at += len(sq)
        spread = _spread_in_place(s, dof)
        del s
        loc = (_combine(names, Z > bound_sigma * spread, words[b]) if bound_sigma is not None
               else np.zeros(len(idx), dtype=np.uint8))
        if bad is not None:
            loc[bad] = _word_code(words[b], blk.bad_reason)
        reasons[idx] = loc
        out.append(reasons)
        spreads.append(spread)
    return out, spreads


def solve(blocks: Sequence[ResidualBlock], x0: np.ndarray, free: Indices,
          settings: SolveSettings | None = None) -> Solution:
    """Fit the free parameters (indices into the full vector ``x0``) to the blocks (module
    docstring). Raises ValueError when too few items are usable or kept."""
    st = settings if settings is not None else SolveSettings()
    blocks = list(blocks)
    x = np.array(x0, dtype=float)
    free = np.asarray(free, dtype=int)
    P = len(free)
    # per item, the fit keeps a byte of reason code (static: why it cannot be used at all), a
    # kept flag and 4-byte indices: the reasons become words only in the Solution
    words, static = map(list, zip(*(blk.usable_codes() for blk in blocks)))
    usable_idx = [_index(c == 0) for c in static]
    kept = [c == 0 for c in static]
    _check_enough(blocks, kept, P, rejected=False)
    for blk, k in zip(blocks, kept):
        blk.check_kept(k)
    items = usable_idx
    iters, conv = 0, True
    loss = st.loss
    # several observation types: each weighted by its own robust spread, then variance component
    several = sum(blk.robust for blk in blocks) > 1

    def weighting(spreads):
        wts = [1.0 / sp ** 2 if (several and sp is not None) else 1.0 for sp in spreads]
        scales = [None if sp is None else st.loss_scale * sp * math.sqrt(w) for sp, w in zip(spreads, wts)]
        return wts, scales

    spreads = _spreads(blocks, _accumulate(blocks, items, x, free, "linear", None, False, st.chunk_size).s)
    wts, scales = weighting(spreads)
    # 1. robust stage, the loss threshold following the robust spread of the residuals
    if loss != "linear":
        for stage in (("huber",) if loss == "huber" else ("huber", "cauchy")):
            for _ in range(_MAX_SCALE_ROUNDS):
                x, cur, k, conv = _lm(blocks, items, x, free, stage, scales, wts, st, tol=max(st.tol, st.robust_tol),
                                      keep_s=True)
                iters += k
                new = _spreads(blocks, cur.s)
                cur.s = []
                stable = all(o is None or abs(nw / o - 1.0) <= _SCALE_STABLE for o, nw in zip(spreads, new))
                spreads = new
                wts, scales = weighting(spreads)
                if stable:
                    break
    robust_final = st.reject_sigma is None and loss != "linear"
    reasons, rej_spread = static, spreads
    # 2.-3. rejection and plain least squares on the kept items until the kept set (and, with
    # several observation types, their weights: variance components) no longer change
    weights_stable = True
    for round_ in range(_MAX_REJECTION_ROUNDS):
        for blk, idx in zip(blocks, usable_idx):
            blk.prepare_final(x, idx)
        items = []              # (rebuilt from the kept set below)
        new_reasons, new_spread = _reject(blocks, x, usable_idx, kept, static, words, st.reject_sigma, st.chunk_size)
        new_kept = [r == 0 for r in new_reasons]
        _check_enough(blocks, new_kept, P, rejected=True)
        for blk, k in zip(blocks, new_kept):
            blk.check_kept(k)
        if round_ > 0 and weights_stable and all(np.array_equal(a, b) for a, b in zip(new_kept, kept)):
            items = [_index(k) for k in kept]
            break
        kept, reasons, rej_spread = new_kept, new_reasons, new_spread
        del new_kept, new_reasons
        items = [_index(k) for k in kept]
        if robust_final:
            x, cur, k, conv = _lm(blocks, items, x, free, loss, scales, wts, st, tol=st.tol)
        else:
            x, cur, k, conv = _lm(blocks, items, x, free, "linear", None, wts, st, tol=st.tol)
            if several:
                new_wts = _variance_components(blocks, items, cur, wts)
                weights_stable = all(abs(n / o - 1.0) <= _WEIGHTS_STABLE for n, o in zip(new_wts, wts))
                wts_used, wts = wts, new_wts
        iters += k
    if several and not robust_final:
        wts = wts_used          # the covariance with the weights of the last solve
    # 4. the covariance of the final estimate
    final = _accumulate(blocks, items, x, free, "linear", None, True, st.chunk_size, wts)
    A, _, final_A_blocks = final.normal()
    m = int(sum(len(i) * blk.k for blk, i in zip(blocks, items)))
    dof = m - P
    vf = float(sum(w * c for w, c in zip(wts, final.chi2))) / dof if dof > 0 else float("nan")
    Ainv, singular = invert_information(A)
    if robust_final:
        H, G, n_obs = _sandwich(blocks, items, x, free, loss, scales, st.chunk_size, wts)
        Hinv, singular = invert_information(H)
        corr = n_obs / (n_obs - P) if n_obs > P else 1.0
        cov = Hinv @ (G * corr) @ Hinv
    else:
        cov = Ainv * (vf if math.isfinite(vf) else 1.0)
    block_s0, redundancy, block_tests = [], [], []
    for blk, idx, c2, A_b in zip(blocks, items, final.chi2, final_A_blocks):
        r_b = len(idx) * blk.k - float(np.sum(Ainv * A_b))
        redundancy.append(r_b)
        block_s0.append(None if not blk.robust else (math.sqrt(c2 / r_b) if several and r_b > 0 else
                                                      (math.sqrt(vf) if vf >= 0 else float("nan"))))
        block_tests.append(variance_test(c2, r_b) if blk.robust else None)
    reasons = [np.array(w, dtype=object)[c] for w, c in zip(words, reasons)]
    return Solution(x=x, free=free, kept=kept, reasons=reasons, information=A, covariance=cov, variance_factor=vf,
                    n_residuals=m, singular=singular, robust_final=robust_final, spread=rej_spread,
                    block_weight=list(wts), block_sigma0=block_s0, block_chi2=list(final.chi2),
                    block_m=[len(i) * blk.k for blk, i in zip(blocks, items)],
                    iterations=iters, converged=conv, settings=st, block_redundancy=redundancy,
                    variance_test=variance_test(float(sum(final.chi2)), dof), block_variance_test=block_tests)


# --------------------------------------------------------------------------- results
@dataclass
class Uncertainty:
    """Covariance (P, P), 1-sigma {output name: value} and correlation (P, P) of the free
    parameters, in output units; ``names`` are their output names, in order."""

    names: list
    covariance: np.ndarray
    sigma: dict
    correlation: np.ndarray


def uncertainty(covariance: np.ndarray, space: ParameterSpace, free: Indices) -> Uncertainty:
    """An internal-unit covariance of the free parameters in output units, with sigmas and
    correlations (0 where a sigma is 0)."""
    f = space.factors(free)
    cov = np.asarray(covariance, dtype=float) * np.outer(f, f)
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sig, sig)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    names = [space.outputs[i] for i in free]
    return Uncertainty(names=names, covariance=cov, sigma={n: float(s) for n, s in zip(names, sig)}, correlation=corr)


def rejection_counts(reasons: np.ndarray) -> dict:
    """{"total": rejected items, "by_reason": {reason: count}} of one block's reasons."""
    reasons = np.asarray(reasons, dtype=object)
    bad = reasons[reasons != ""]
    by: dict[str, int] = {}
    for r in bad:
        by[str(r)] = by.get(str(r), 0) + 1
    return {"total": int(len(bad)), "by_reason": dict(sorted(by.items()))}


SINGULAR_WARNING = ("the normal equations are singular: some parameters are not determined at all by this pattern "
                    "(see the correlations); their sigmas are from a pseudo-inverse and meaningless")


def parameter_warnings(space: ParameterSpace, free: Indices, unc: Uncertainty, *, singular: bool = False,
                       blocks: Sequence[ResidualBlock] = (), warn_sigma: dict | None = None,
                       warn_correlation: float = 0.95, advice: str = "fix one of them") -> list[str]:
    """Plain sentences on how well the free parameters are determined: singular normal
    equations; each 1-sigma above its kind's bound in ``warn_sigma``; each pair with
    ``|correlation|`` above ``warn_correlation`` (with ``advice``); each parameter under a prior
    (the blocks' :meth:`~ResidualBlock.priors`) whose 1-sigma is more than half the prior's."""
    ws = {**WARN_SIGMA, **(warn_sigma or {})}
    out = [SINGULAR_WARNING] if singular else []
    names, sigma, corr = unc.names, unc.sigma, unc.correlation
    for i, nm in zip(free, names):
        par = space.params[i]
        bound = ws.get(par.kind)
        if bound is not None and not sigma[nm] <= bound:
            out.append(f"{nm} is poorly determined: 1-sigma {sigma[nm]:.4g} {par.unit} exceeds {bound:g} {par.unit}"
                       .rstrip())
    p = len(names)
    for i in range(p):
        partners = [f"{names[j]} ({corr[i, j]:+.3f})" for j in range(i + 1, p) if abs(corr[i, j]) > warn_correlation]
        if partners:
            out.append(f"{names[i]} is not separable with this pattern from {', '.join(partners)} (correlation "
                       f"above {warn_correlation:g}): {advice}")
    pos = {int(j): n for j, n in zip(free, names)}
    for blk in blocks:
        for j, prior_sigma, adv in blk.priors():
            if j not in pos:
                continue
            par = space.params[j]
            s, ps = sigma[pos[j]], prior_sigma * abs(par.factor)
            if s > 0.5 * ps:
                out.append(f"{pos[j]} is weakly observable: its 1-sigma {s:.3g} {par.unit} is more than half its "
                           f"prior {ps:g} {par.unit}, so the result mostly repeats the prior ({adv})")
    return out


def variance_warnings(sol: Solution, blocks: Sequence[ResidualBlock]) -> list[str]:
    """The chi-square flag in words (:class:`VarianceTest`): a fit whose residuals are larger
    than the stated noise allows, with the likely causes its blocks name, or smaller (the
    a-priori sigmas pessimistic). Empty when the fit is consistent."""
    vt = sol.variance_test
    if vt is None or vt.consistent:
        return []
    per = [(blk, t) for blk, t in zip(blocks, sol.block_variance_test) if blk.robust and t is not None]
    each = ""
    if len(per) > 1:
        each = " By type: " + "; ".join(f"{blk.label} {t.variance_factor:.3g} on {t.dof:.0f} "
                                        f"({t.verdict.replace('_', ' ')})"
                                        for blk, t in per) + "."
    head = (f"variance factor {vt.variance_factor:.3g} on {vt.dof:.0f} degrees of freedom (chi-square "
            f"{vt.chi2:.4g}, p {_p(vt.p_upper if vt.verdict == 'too_large' else vt.p_lower)}, below {vt.alpha:g})")
    if vt.verdict == "too_large":
        bad = [blk for blk, t in per if t.verdict == "too_large"] or [blk for blk, _ in per]
        causes = list(dict.fromkeys(c for blk in bad for c in blk.misfit_causes))
        s0 = math.sqrt(vt.variance_factor)
        return [f"the fit is inconsistent with the stated noise: {head}: the residuals are {s0:.3g} times the a-priori "
                f"sigmas, more than noise of the stated size can give, so something the model leaves out is in the "
                f"data and the estimates may be biased by more than their 1-sigma (which are scaled by the variance "
                f"factor, but describe noise, not a bias).{each} Likely causes: " + "; ".join(causes)]
    return [f"the residuals are smaller than the stated noise allows: {head}: the a-priori sigmas are pessimistic "
            f"(the 1-sigmas are scaled by the variance factor, so they follow the data; a robust loss and rejection "
            f"are scaled by the residuals' spread).{each} Check the noise model"]


def fit_warnings(sol: Solution, space: ParameterSpace, blocks: Sequence[ResidualBlock], unc: Uncertainty, *,
                 warn_sigma: dict | None = None, warn_correlation: float = 0.95,
                 advice: str = "fix one of them") -> list[str]:
    """:func:`parameter_warnings`, then the fit's own: not converged, more than 20 % of a
    block's items rejected, the chi-square flag of the variance factor (:func:`variance_warnings`),
    and robust blocks whose residuals disagree with their noise models by different factors."""
    out = parameter_warnings(space, sol.free, unc, singular=sol.singular, blocks=blocks, warn_sigma=warn_sigma,
                             warn_correlation=warn_correlation, advice=advice)
    if not sol.converged:
        out.append(f"the least-squares iteration did not converge in {sol.settings.max_iter} iterations")
    for blk, kept in zip(blocks, sol.kept):
        n_rej = int((~kept).sum())
        if blk.robust and n_rej > 0.2 * blk.n:
            out.append(f"{n_rej} of {blk.n} {blk.noun} rejected (more than 20 %): {blk.reject_advice}")
    out += variance_warnings(sol, blocks)
    f = {blk.label: s for blk, s in zip(blocks, sol.block_sigma0) if blk.robust and s is not None and math.isfinite(s)}
    if len(f) > 1:
        lo, hi = min(f.values()), max(f.values())
        if lo > 0 and hi / lo > 2.0:
            each = ", ".join(f"{lab} {v:.3g}" for lab, v in f.items())
            out.append(f"the residuals over their a-priori sigmas differ between the observation types ({each}): "
                       f"each type was weighted by its own variance, but check their a-priori sigmas")
    return out
