"""Argument parsing helpers shared by the sub-commands."""

from __future__ import annotations

import argparse

__all__ = ["triple", "add_fit_args", "fit_options"]


def triple(text: str) -> tuple[float, float, float]:
    """Parse 'A,B,C' into three floats (argparse type)."""
    parts = text.replace(" ", "").split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    try:
        a, b, c = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from None
    return a, b, c


def add_fit_args(g, *, loss_scale_default: str, reject_aliases: tuple[str, ...] = (), what: str = "") -> None:
    """The fit options every estimator shares, by one set of names (docs/least-squares.md,
    "How the fit runs"): --loss, --loss-scale, --reject-sigma (with the command's former
    name as an alias) and, unless the command has its own, --max-iter."""
    from ..estimate.backbone import LOSSES
    g.add_argument("--loss", choices=LOSSES, default="huber", help=f"{what}robust loss of the first stage (default huber)")
    g.add_argument("--loss-scale", type=float, default=None, metavar="K",
                   help=f"{what}robust loss threshold, in robust spreads of the residuals (default {loss_scale_default})")
    g.add_argument("--reject-sigma", *reject_aliases, dest="reject_sigma", type=float, default=4.0, metavar="K",
                   help=f"{what}reject what exceeds K robust spreads of the residuals (default 4; 0: no rejection, the "
                        f"robust fit is final)")


def fit_options(args) -> dict:
    """Estimator settings of :func:`add_fit_args`' options (--reject-sigma 0: None, no rejection)."""
    out = {"loss": args.loss, "reject_sigma": args.reject_sigma or None}
    if args.loss_scale is not None:
        out["loss_scale"] = args.loss_scale
    return out
