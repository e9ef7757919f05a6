"""``usblcal boxin PINGS --svp SVP.csv``: transponder positions from two-way travel times."""

from __future__ import annotations

from .. import _check
from ..correct.soundspeed import MODELS
from ._args import (
    add_comment_arg,
    add_fit_args,
    add_svp_extend_arg,
    add_table_args,
    fit_options,
    input_file,
    input_table,
    integer,
    lever_arm,
    number,
    output_text,
    ping_reading,
    read_table,
    svp_reading,
    table_input,
)
from ._commands import add_command
from ._grid import epsg_code
from ._output import print_warnings_and_write_json, shown_input
from ._progress import bar


def add_sound_args(p) -> None:
    """The travel-time model's options (usblcal boxin; calibrate --method lsq --pings)."""
    p.add_argument("--svp", type=input_file, metavar="SVP.csv",
                   help="sound-velocity profile: depth (m, down), speed (m/s)")
    p.add_argument("--surface-height", type=number(_check.HEIGHT_M), default=0.0, metavar="U",
                   help="grid height U of the sea surface (default 0); depth = U - transponder U")
    p.add_argument("--svp-thin", type=number(_check.SOUND_SPEED_TOL_MPS), default=0.0, metavar="M/S",
                   help="thin the profile to the fewest samples within M/S of it "
                        "(speeds up dense casts; docs/box-in.md)")
    add_svp_extend_arg(p)
    p.add_argument("--model", choices=MODELS, default="raytrace", help="sound-speed model (default raytrace)")
    p.add_argument("--sound-speed", type=number(_check.SOUND_SPEED_MPS), metavar="M/S",
                   help="speed for --model constant (default: the profile's harmonic mean)")
    p.add_argument("--turnaround", action="store_true",
                   help="solve a travel-time bias (turn-around delay) per transponder")
    p.add_argument("--delay", type=number(_check.TIME_BIAS_S), default=0.0, metavar="S",
                   help="known travel-time bias (turn-around delay), s: subtracted; the start value with --turnaround")
    p.add_argument("--scale", action="store_true", help="solve a sound-speed scale")
    p.add_argument("--sigma-travel-time", "--sigma", dest="sigma_travel_time", type=number(_check.SIGMA_TIME_S),
                   default=5e-5, metavar="S", help="a-priori two-way time sigma, s (default 5e-5)")


def read_profile(args):
    """The profile of --svp (thinned with --svp-thin), or None; checks that the model has what it needs."""
    from ..read.svp import read_svp
    from . import UsageError
    if args.svp is None and not (args.model == "constant" and args.sound_speed):
        raise UsageError("--svp is needed (or --model constant --sound-speed M/S)")
    svp = read_table(read_svp, str(args.svp), args.svp, **svp_reading(args)) if args.svp else None
    if svp is not None and args.svp_thin > 0:
        n0 = len(svp)
        svp = svp.thinned(args.svp_thin)
        print(f"profile thinned from {n0} to {len(svp)} samples (within {args.svp_thin:g} m/s)")
    if svp is not None:
        print_profile_notes(args, svp)
    return svp


def print_profile_notes(args, svp) -> None:
    """Say how the profile of --svp is modelled: thinned when long (docs/limits.md), and its
    end speeds held beyond it with --svp-extend."""
    used = svp.modelled
    if used is not svp:
        print(f"profile {args.svp}: {len(svp)} samples modelled as {len(used)} (thinned within "
              f"{used.meta['thin_tol_mps']:g} m/s; docs/limits.md)")
    if getattr(args, "svp_extend", False):
        print(f"profile {args.svp}: its end speeds are held beyond {svp.depth_m[0]:g} and {svp.depth_m[-1]:g} m "
              f"deep where the fixes need them (--svp-extend)")


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("pings", type=input_table,
                   help="ping table (CSV or Parquet, see docs/box-in.md; '-': read it from standard input)")
    p.add_argument("--lever-arm", type=lever_arm, default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="GNSS antenna -> transducer in the body frame (x starboard, y forward, z up), m")
    add_sound_args(p)
    p.add_argument("--solve-lever-arm", action="store_true", help="solve the lever arm (needs headings all round)")
    p.add_argument("--crs", type=epsg_code, metavar="EPSG",
                   help="the ping table's map grid: the box-in works in true metres about the pings (the grid's "
                        "scale factor and convergence taken out) and gives the transponders back in this grid")
    p.add_argument("--exact-rays", action="store_true",
                   help="trace every eigenray exactly, not by the profile's ray table (slower; docs/box-in.md)")
    add_fit_args(p, loss_scale_default="1.345 Huber, 2.385 Cauchy", reject_aliases=("--reject-at",))
    p.add_argument("--max-iter", type=integer(_check.ITERATIONS), default=50, metavar="N",
                   help="Levenberg-Marquardt iterations per solve (default 50)")
    p.add_argument("--json", type=output_text, metavar="OUT",
                   help="write the box-in result JSON to OUT ('-': standard output)")
    add_comment_arg(p)
    add_table_args(p, main="pings", svp=True)
    return p


def run(args) -> int:
    from ..estimate.boxin import BoxIn
    from ..read.pings import read_pings
    svp = read_profile(args)
    pings = read_table(read_pings, shown_input(args.pings), table_input(args.pings), **ping_reading(args, main=True))
    est = BoxIn(model=args.model, speed_mps=args.sound_speed, fit_bias=args.turnaround, fit_scale=args.scale,
                bias_s=args.delay,
                fit_lever_arm=args.solve_lever_arm, sigma_travel_time_s=args.sigma_travel_time, max_iter=args.max_iter,
                ray_table=not args.exact_rays, extend_profile=args.svp_extend, **fit_options(args))
    with bar(args, None, "box-in: pings modelled", "ping", unit_scale=True) as b:
        r = est.fit(pings, svp, args.lever_arm, args.surface_height, progress=b.update, crs=args.crs).result_
    print(f"usblcal boxin: {shown_input(args.pings)}: {len(pings)} pings to {len(r.transponders)} transponder(s); "
          f"model {r.model}"
          + (f", profile {args.svp} ({len(svp)} samples)" if svp is not None else ""))
    if est.grid_ is not None:
        print(est.grid_.summary(what="transponders"))
    print()
    head = f"{'transponder':<12} {'easting':>13} {'northing':>13} {'height':>10} {'sE mm':>7} {'sN mm':>7} " \
           f"{'sU mm':>7} {'bias ms':>8} {'used':>9} {'rms us':>8} {'rms mm':>7}"
    print(head)
    print("-" * len(head))
    for t in r.transponders:
        b = f"{t.travel_time_bias_s * 1e3:7.3f}" + (" " if args.turnaround else "*")
        print(f"{t.id:<12} {t.transponder_n[0]:13.3f} {t.transponder_n[1]:13.3f} {t.transponder_n[2]:10.3f} "
              f"{t.sigma_n_m[0] * 1e3:7.1f} {t.sigma_n_m[1] * 1e3:7.1f} {t.sigma_n_m[2] * 1e3:7.1f} {b} "
              f"{t.n_used:>4}/{t.n_pings:<4} {t.rms_s * 1e6:8.1f} {t.rms_m * 1e3:7.1f}")
    if not args.turnaround:
        print("* travel-time bias given (--delay), not solved")
    print()
    if "sound_speed_scale" in r.parameters:
        print(f"sound-speed scale {r.sound_speed_scale:.6f} +- {r.sigma['sound_speed_scale']:.6f}")
    if "lever_x_m" in r.parameters:
        print("lever arm (b) " + ", ".join(f"{r.parameters[k]:.3f} +- {r.sigma[k]:.3f}"
                                           for k in ("lever_x_m", "lever_y_m", "lever_z_m")) + " m")
    rej = r.rejected
    print(f"pings used {r.n_used}, rejected {rej['total']}"
          + (" (" + ", ".join(f"{k}: {v}" for k, v in rej["by_reason"].items()) + ")" if rej["total"] else "")
          + f"; residual RMS {r.rms_s * 1e6:.1f} us ({r.rms_m * 1e3:.1f} mm one-way range); sigma0 {r.sigma0:.3f}")
    if r.settings.get("ray_table"):
        s = r.settings
        print(f"eigenrays by the profile's ray table: one-way times within {s['ray_table_error_bound_s']:.1e} s of the "
              f"exact eigenray; {s['ray_table_exact_rays']} rays out of its range traced exactly")
    print(est.solution_.variance_test.summary())
    print_warnings_and_write_json(args, r.warnings, r)
    return 0
