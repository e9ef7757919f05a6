"""``usblcal boxin PINGS --svp SVP.csv``: transponder positions from two-way travel times."""

from __future__ import annotations

from .. import _check
from ._args import (
    add_comment_arg,
    add_fit_args,
    add_table_args,
    fit_options,
    input_table,
    integer,
    lever_arm,
    output_text,
    ping_reading,
    read_table,
    table_input,
)
from ._commands import add_command
from ._grid import epsg_code
from ._output import print_warnings_and_write_json, shown_input
from ._progress import bar
from ._sound import add_sound_args, read_profile


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("pings", type=input_table,
                   help="ping table, CSV or Parquet ('-': stdin)")
    p.add_argument("--lever-arm", type=lever_arm, default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="antenna -> transducer, body frame, m")
    add_sound_args(p)
    p.add_argument("--solve-lever-arm", action="store_true", help="solve the lever arm (headings all round)")
    p.add_argument("--crs", type=epsg_code, metavar="EPSG", help="the pings' grid EPSG: fit in true metres")
    p.add_argument("--duplicates", choices=("first", "drop", "keep"), default="first",
                   help="same-time replies (default first)")
    p.add_argument("--exact-rays", action="store_true",
                   help="trace each eigenray exactly (slower)")
    add_fit_args(p, loss_scale_default="1.345; Cauchy 2.385", reject_aliases=("--reject-at",))
    p.add_argument("--max-iter", type=integer(_check.ITERATIONS), default=50, metavar="N",
                   help="iterations per solve (default 50)")
    p.add_argument("--json", type=output_text, metavar="OUT",
                   help="write the result JSON ('-': stdout)")
    add_comment_arg(p)
    add_table_args(p, main="pings", svp=True)
    return p


def run(args) -> int:
    from ..estimate.boxin import BoxIn
    from ..read.pings import read_pings
    svp = read_profile(args)
    pings = read_table(read_pings, shown_input(args.pings), table_input(args.pings), **ping_reading(args, main=True))
    est = BoxIn(sound_model=args.model, speed_mps=args.sound_speed, solve_travel_time_bias=args.solve_turnaround,
                solve_sound_speed_scale=args.solve_sound_speed_scale, bias_s=args.delay,
                solve_lever_arm=args.solve_lever_arm, sigma_travel_time_s=args.sigma_travel_time,
                max_iter=args.max_iter, duplicates=args.duplicates,
                ray_table=not args.exact_rays, extend_profile=args.svp_extend, **fit_options(args))
    with bar(args, None, "box-in: pings modelled", "ping", unit_scale=True) as b:
        r = est.fit(pings, svp, args.lever_arm, args.surface_height, progress=b.update, crs=args.crs).result_
    print(f"usblcal boxin: {shown_input(args.pings)}: {len(pings)} pings to {len(r.transponders)} transponder(s); "
          f"model {r.model}"
          + (f", profile {args.svp} ({len(svp)} samples)" if svp is not None else ""))
    if r.projection is not None:
        pr = r.projection
        print(f"latitude and longitude projected into {pr['crs']}" + (" (no --crs: at the data's centre)" if
              pr["kind"] == "local-tm" else "") + "; heights as the table gives them")
    if est.grid_ is not None and (r.projection is None or r.projection["kind"] == "epsg"):
        print(est.grid_.summary(what="transponders"))
    print()
    head = f"{'transponder':<12} {'easting':>13} {'northing':>13} {'height':>10} {'sE mm':>7} {'sN mm':>7} " \
           f"{'sU mm':>7} {'bias ms':>8} {'used':>9} {'rms us':>8} {'rms mm':>7}"
    print(head)
    print("-" * len(head))
    for t in r.transponders:
        b = f"{t.travel_time_bias_s * 1e3:7.3f}" + (" " if args.solve_turnaround else "*")
        print(f"{t.id:<12} {t.transponder_n[0]:13.3f} {t.transponder_n[1]:13.3f} {t.transponder_n[2]:10.3f} "
              f"{t.sigma_n_m[0] * 1e3:7.1f} {t.sigma_n_m[1] * 1e3:7.1f} {t.sigma_n_m[2] * 1e3:7.1f} {b} "
              f"{t.n_used:>4}/{t.n_pings:<4} {t.rms_s * 1e6:8.1f} {t.rms_m * 1e3:7.1f}")
    if not args.solve_turnaround:
        print("* travel-time bias given (--delay), not solved")
    for t in r.transponders:
        if t.latitude_deg is not None:
            print(f"{t.id:<12} latitude {t.latitude_deg:.9f}, longitude {t.longitude_deg:.9f} (WGS 84)")
    if r.settings.get("attitude") != "given":
        print("no attitude columns: attitude taken as 0 (the lever arm is zero)")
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
