"""How many of a result's fixes were used, and why the others were not.

Works on the public JSON contract (docs/json-result.md), by the result's ``method``: least
squares reports its ``rejected`` block; the seed method leaves whole lines out of its mean
(not converged). Angles, sigmas and what they mean are the result's
:class:`~usblcal.calibration.Calibration` (its covariance and ``covariance_source``).
"""

from __future__ import annotations

__all__ = ["ANGLES", "fix_accounting"]

ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")

_LEFT_OUT = "line left out of the mean (not converged)"


def fix_accounting(result: dict) -> dict:
    """{'total', 'used', 'rejected': {reason: count}} of the result's fixes.

    Least squares (``method`` 'lsq'): its ``rejected`` block. The seed method: a line left
    out of the mean (not converged) counts all its fixes as rejected with that reason.
    """
    lines = [ln for ln in result.get("lines", []) if isinstance(ln, dict)]
    total = int(sum(int(ln.get("n_fixes", 0)) for ln in lines))
    if result.get("method") == "lsq":
        rej = result.get("rejected") or {}
        by = {str(k): int(v) for k, v in (rej.get("by_reason") or {}).items()}
        n_rej = int(rej.get("total", sum(by.values())))
        res = result.get("residuals") or {}
        used = int(res.get("n_used", total - n_rej))
        return {"total": max(total, used + n_rej), "used": used, "rejected": by}
    used_labels = set(result.get("lines_used") or [ln.get("line") for ln in lines])
    left_out = sum(int(ln.get("n_fixes", 0)) for ln in lines if ln.get("line") not in used_labels)
    by = {_LEFT_OUT: left_out} if left_out else {}
    return {"total": total, "used": total - left_out, "rejected": by}
