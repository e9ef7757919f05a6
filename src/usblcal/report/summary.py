"""What a result dict says about its angles and fixes, whichever method wrote it.

Works on the public JSON contract: the seed method's ``SeedResult.to_dict()`` (per-line
estimates, their mean and sample standard deviation) and the least-squares contract
(``sigma``, ``correlation``, ``rejected``). Angles in degrees, usblcal's convention.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ANGLES", "angle_sigmas", "angle_covariance", "fix_accounting", "is_least_squares",
           "range_scale"]

ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")


def is_least_squares(result: dict) -> bool:
    """True when the result carries the least-squares sigma/correlation keys."""
    return isinstance(result.get("sigma"), dict) and any(k in result["sigma"] for k in ANGLES)


def _used_lines(result: dict) -> list[dict]:
    used = set(result.get("lines_used") or [ln.get("line") for ln in result.get("lines", [])])
    return [ln for ln in result.get("lines", []) if ln.get("line") in used]


def angle_covariance(result: dict) -> np.ndarray | None:
    """3x3 covariance (deg^2) of (alpha, beta, gamma), or None when the result has none.

    Least squares: from ``sigma`` and ``correlation``. Seed method: the sample covariance
    of the per-line estimates divided by the number of lines (the covariance of their
    mean, which is the estimate); None with fewer than two lines.
    """
    if is_least_squares(result):
        sig = np.array([float(result["sigma"].get(k, math.nan)) for k in ANGLES])
        corr = np.eye(3)
        c = result.get("correlation") or {}
        names, mat = c.get("names"), c.get("matrix")
        if names and mat:
            M = np.asarray(mat, dtype=float)
            for i, a in enumerate(ANGLES):
                for j, b in enumerate(ANGLES):
                    if a in names and b in names:
                        corr[i, j] = M[names.index(a), names.index(b)]
        return corr * np.outer(sig, sig)
    lines = _used_lines(result)
    if len(lines) < 2:
        return None
    A = np.array([[float(ln[k]) for k in ANGLES] for ln in lines])
    return np.cov(A, rowvar=False, ddof=1) / len(lines)


def angle_sigmas(result: dict) -> tuple[dict[str, float | None], str]:
    """({angle key: 1-sigma in degrees or None}, how the sigma was obtained)."""
    cov = angle_covariance(result)
    if cov is None:
        return {k: None for k in ANGLES}, "not available (one line only)"
    sig = {k: (float(math.sqrt(max(cov[i, i], 0.0))) if math.isfinite(cov[i, i]) else None)
           for i, k in enumerate(ANGLES)}
    if is_least_squares(result):
        return sig, "least-squares 1-sigma (from the normal equations)"
    return sig, (f"standard error of the mean of {len(_used_lines(result))} line estimates "
                 "(between-line standard deviation / sqrt(lines))")


def fix_accounting(result: dict) -> dict:
    """{'total', 'used', 'rejected': {reason: count}} of the result's fixes.

    Least squares: its ``rejected`` block. Seed method: a line left out of the mean (not
    converged) counts all its fixes as rejected with that reason.
    """
    lines = result.get("lines", [])
    total = int(sum(int(ln.get("n_fixes", 0)) for ln in lines))
    rej = result.get("rejected")
    if isinstance(rej, dict):
        by = {str(k): int(v) for k, v in (rej.get("by_reason") or {}).items()}
        n_rej = int(rej.get("total", sum(by.values())))
        res = result.get("residuals") or {}
        used = int(res.get("n_used", total - n_rej))
        return {"total": max(total, used + n_rej), "used": used, "rejected": by}
    used_labels = {ln.get("line") for ln in _used_lines(result)}
    by: dict[str, int] = {}
    for ln in lines:
        if ln.get("line") not in used_labels:
            by["line left out of the mean (not converged)"] = by.get("line left out of the mean (not converged)", 0) \
                + int(ln.get("n_fixes", 0))
    used = total - sum(by.values())
    return {"total": total, "used": used, "rejected": by}


def range_scale(result: dict) -> float:
    """The result's solved range scale factor (fixes are divided by it), 1.0 when it has none."""
    v = result.get("range_scale")
    if v is None:
        v = (result.get("parameters") or {}).get("range_scale")
    return 1.0 if v is None else float(v)
