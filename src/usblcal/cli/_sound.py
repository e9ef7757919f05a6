"""Sound speed as the commands take it: the travel-time model and its profile (boxin,
calibrate --pings: :func:`add_sound_args`, :func:`read_profile`) and how the USBL formed
its fixes through the water column (calibrate, simulate: :func:`add_fix_model_args`,
:func:`fix_model`; docs/sound-speed.md)."""

from __future__ import annotations

from .. import _check
from ..correct.soundspeed import MODELS
from ._args import add_svp_extend_arg, add_switch, input_file, number, read_table, svp_reading
from ._errors import UsageError

__all__ = ["add_sound_args", "read_profile", "print_profile_notes", "add_fix_model_args", "fix_model"]


def add_sound_args(p) -> None:
    """The travel-time model's options (usblcal boxin; calibrate --method lsq --pings)."""
    p.add_argument("--svp", type=input_file, metavar="SVP.csv", help="sound-velocity profile: depth, speed")
    p.add_argument("--surface-height", type=number(_check.HEIGHT_M), default=0.0, metavar="U",
                   help="grid height of the sea surface (default 0)")
    p.add_argument("--svp-thin", type=number(_check.SOUND_SPEED_TOL_MPS), default=0.0, metavar="M/S",
                   help="thin the profile to within M/S of it")
    add_svp_extend_arg(p)
    p.add_argument("--model", choices=MODELS, default="raytrace", metavar="MODEL",
                   help=f"{', '.join(m for m in MODELS if m != 'raytrace')} or raytrace (default)")
    p.add_argument("--sound-speed", type=number(_check.SOUND_SPEED_MPS), metavar="M/S",
                   help="the speed of --model constant")
    add_switch(p, "--solve-turnaround", old=("--turnaround",),
               help="solve a travel-time bias per transponder")
    p.add_argument("--delay", type=number(_check.TIME_BIAS_S), default=0.0, metavar="S",
                   help="known travel-time bias, s (default 0)")
    add_switch(p, "--solve-sound-speed-scale", old=("--scale",), help="solve a sound-speed scale")
    p.add_argument("--sigma-travel-time", "--sigma", dest="sigma_travel_time", type=number(_check.SIGMA_TIME_S),
                   default=5e-5, metavar="S", help="two-way time 1-sigma, s (default 5e-5)")


def read_profile(args):
    """The profile of --svp (thinned with --svp-thin), or None; checks that the model has what it needs."""
    from ..read.svp import read_svp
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


def add_fix_model_args(g) -> list:
    """How the USBL formed its fixes through the water column (calibrate, simulate); returns the actions."""
    speed = number(_check.SOUND_SPEED_MPS)
    return [
        g.add_argument("--array-sound-speed", type=speed, metavar="M/S",
                       help="true speed at the transceiver's face"),
        g.add_argument("--usbl-sound-speed", type=speed, metavar="M/S",
                       help="the speed the USBL formed ranges with"),
        g.add_argument("--usbl-array-sound-speed", type=speed, metavar="M/S",
                       help="the face speed the USBL assumed"),
        g.add_argument("--fixes-raytraced", action="store_true",
                       help="the USBL ray-traced its fixes itself"),
    ]


_FIX_OPTIONS = ("array_sound_speed", "usbl_sound_speed", "usbl_array_sound_speed", "fixes_raytraced")


def fix_model(args, profile):
    """The FixModel of the parsed options with ``profile`` (None without a profile; options
    of the fix model without a profile are refused)."""
    given = [f"--{k.replace('_', '-')}" for k in _FIX_OPTIONS if getattr(args, k, None)]
    if profile is None:
        if given:
            raise UsageError(f"{', '.join(given)} need(s) --svp SVP.csv (the profile the fixes were formed through)")
        return None
    from ..correct.refraction import FixModel
    return FixModel(profile, usbl_sound_speed_mps=args.usbl_sound_speed, array_sound_speed_mps=args.array_sound_speed,
                    array_assumed_speed_mps=args.usbl_array_sound_speed, raytraced=args.fixes_raytraced,
                    surface_height=getattr(args, "surface_height", 0.0),
                    extend_profile=bool(getattr(args, "svp_extend", False)))
