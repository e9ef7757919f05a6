"""The joint least squares' model options: what is free and the noise model (calibrate
--method lsq, plan; docs/least-squares.md)."""

from __future__ import annotations

import sys

from .. import _check
from ..noise import NavigationNoise
from ._args import add_switch, deprecated, fit_options, number, vector3
from ._errors import UsageError

__all__ = ["add_lsq_model_args", "lsq_options"]


def add_lsq_model_args(g) -> None:
    """Which parameters are free and the noise model (calibrate --method lsq, plan)."""
    g.add_argument("--transponder-sigma", type=vector3(_check.PRIOR_SIGMA_M, "sigmas SE,SN,SU (m)"), metavar="SE,SN,SU",
                   help="lsq: transponder prior 1-sigma, m")
    g.add_argument("--fix-transponder", action="store_true", help="lsq: hold the transponder fixed")
    add_switch(g, "--solve-range-scale", old=("--range-scale",), help="lsq: solve a range scale factor")
    add_switch(g, "--solve-lever-arm", help="lsq: solve the lever arm (weak)")
    g.add_argument("--lever-arm-sigma", type=number(_check.SIGMA_M), metavar="M",
                   help="lsq: its prior 1-sigma, m (default 0.1)")
    add_switch(g, "--solve-latency", old=("--latency",), help="lsq: solve the USBL-navigation latency")
    g.add_argument("--sigma-range", type=number(_check.SIGMA_M), default=0.2, metavar="M",
                   help="lsq: range 1-sigma, m (default 0.2)")
    g.add_argument("--sigma-angle", type=number(_check.SIGMA_ANGLE_DEG), default=0.25, metavar="DEG",
                   help="lsq: angle 1-sigma, deg (default 0.25)")
    g.add_argument("--sigma-heading", type=number(_check.NAV_SIGMA_DEG), default=0.0, metavar="DEG",
                   help="lsq: heading 1-sigma, deg (default 0)")
    g.add_argument("--sigma-pitch-roll", type=number(_check.NAV_SIGMA_DEG), default=0.0, metavar="DEG",
                   help="lsq: pitch, roll 1-sigma, deg (default 0)")
    g.add_argument("--sigma-gnss", type=number(_check.NAV_SIGMA_M), nargs=2, default=(0.0, 0.0), metavar=("H", "V"),
                   help="lsq: GNSS 1-sigma H, V, m (default 0 0)")


def lsq_options(args) -> dict:
    """LsqCalibrator settings from the parsed options."""
    if args.fix_transponder and args.transponder_sigma is not None:
        raise UsageError("--fix-transponder and --transponder-sigma exclude each other")
    mode = "fixed" if args.fix_transponder else ("prior" if args.transponder_sigma is not None else "free")
    if args.lever_arm_sigma is not None and not args.solve_lever_arm:
        print(deprecated("--lever-arm-sigma without --solve-lever-arm", "--solve-lever-arm --lever-arm-sigma M"),
              file=sys.stderr)
    lever = args.solve_lever_arm or args.lever_arm_sigma is not None
    # the library's default prior when solved without a sigma; none given when not solved (as recorded before)
    sigma = {} if lever and args.lever_arm_sigma is None else {"sigma_lever_arm_m": args.lever_arm_sigma}
    return dict(estimate_transponder=mode, sigma_transponder_m=args.transponder_sigma,
                solve_range_scale=args.solve_range_scale, solve_lever_arm=lever, **sigma,
                solve_latency=args.solve_latency, sigma_range_m=args.sigma_range, sigma_angle_deg=args.sigma_angle,
                navigation_noise=NavigationNoise(sigma_heading_deg=args.sigma_heading,
                                                 sigma_pitch_deg=args.sigma_pitch_roll,
                                                 sigma_roll_deg=args.sigma_pitch_roll,
                                                 sigma_gnss_h_m=args.sigma_gnss[0],
                                                 sigma_gnss_v_m=args.sigma_gnss[1]),
                ship_motion=not getattr(args, "no_ship_motion", False),
                **(fit_options(args) if hasattr(args, "reject_sigma") else {}))
