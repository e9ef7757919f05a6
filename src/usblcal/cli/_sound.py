"""Sound speed as the commands take it: the travel-time model and its profile (boxin,
calibrate --pings: :func:`add_sound_args`, :func:`read_profile`) and how the USBL formed
its fixes through the water column (calibrate, simulate: :func:`add_fix_model_args`,
:func:`fix_model`; docs/sound-speed.md)."""

from __future__ import annotations

import argparse

from .. import _check
from ..correct.soundspeed import MODELS
from ._args import InputPath, add_svp_extend_arg, add_switch, input_file, number, read_table, svp_reading
from ._errors import UsageError

__all__ = ["add_sound_args", "read_profile", "print_profile_notes", "add_fix_model_args", "fix_model",
           "cast_time", "svp_file", "SvpAction"]


def cast_time(text: str) -> float | None:
    """The time of ``FILE@TIME`` as the survey table takes it: seconds, or an ISO-8601
    date-time with a date (UTC epoch seconds; no zone: UTC). None when ``text`` is neither."""
    import datetime as dt
    import math
    try:
        v = float(text)
        return v if math.isfinite(v) else None
    except ValueError:
        pass
    try:
        t = dt.datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        return None
    if "T" not in text and " " not in text.strip():
        return None                      # a date alone is no time of a cast
    return (t if t.tzinfo else t.replace(tzinfo=dt.UTC)).timestamp()


def svp_file(text: str) -> InputPath:
    """argparse type of ``--svp``: a profile file to read, or ``FILE@TIME`` (one cast of
    several; :func:`cast_time`). Returns the file as an input path (so that no output may
    overwrite it, and a job file's relative path is taken from the job file's folder) whose
    ``cast_time`` is the time in s, or None. A name whose part after its last '@' is no
    time is a file name as it stands."""
    name, at, when = str(text).rpartition("@")
    t = cast_time(when) if at and name else None
    path = input_file(name if t is not None else text)
    path.cast_time = t          # type: ignore[attr-defined]
    return path


class SvpAction(argparse.Action):
    """``--svp FILE`` or ``--svp FILE@TIME``, repeatable: ``args.svp`` is the first file (as
    before), ``args.svp_casts`` every (file, time or None) in order."""

    def __call__(self, parser, namespace, values, option_string=None):
        path = values if isinstance(values, InputPath) else svp_file(str(values))
        casts = list(getattr(namespace, "svp_casts", None) or [])
        casts.append((path, getattr(path, "cast_time", None)))
        namespace.svp_casts = casts
        if getattr(namespace, self.dest, None) is None:
            setattr(namespace, self.dest, path)


def add_sound_args(p) -> None:
    """The travel-time model's options (usblcal boxin; calibrate --method lsq --pings)."""
    p.add_argument("--svp", action=SvpAction, type=svp_file, metavar="SVP.csv",
                   help="sound-velocity profile; casts: FILE@TIME")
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


def read_casts(args):
    """(casts, profile) of --svp (docs/sound-speed.md, "Sound speed that changes in time"):
    casts, a :class:`~usblcal.correct.timed.TimedProfiles` when --svp gave several casts (a
    table with a time column, or several FILE@TIME), else None; profile, the one profile
    already read when --svp gave one file without a time (not thinned), else None."""
    import math
    entries = list(getattr(args, "svp_casts", None) or [])
    if not entries and getattr(args, "svp", None) is not None:       # a job file's svp: one entry
        entries = [(args.svp, getattr(args.svp, "cast_time", None))]
    if not entries or (len(entries) == 1 and entries[0][1] is not None):
        return None, None
    from ..correct.timed import TimedProfiles
    from ..read.svp import read_svp_casts
    if len(entries) > 1 and any(t is None for _, t in entries):
        raise UsageError(f"--svp given {len(entries)} times: give each cast as FILE@TIME (TIME in the survey's "
                         f"time: seconds or an ISO-8601 date-time), or one table with a time column")
    casts = []
    for path, t in entries:
        got = read_table(read_svp_casts, str(path), path, **svp_reading(args))
        if t is None:
            casts += [(c.time_s, c.profile) for c in got]
        elif len(got) > 1 or not math.isnan(got[0].time_s):    # the file has its own time column
            raise UsageError(f"--svp {path}@{t:g}: the file has a time column of its own; give it without @TIME")
        else:
            casts.append((t, got[0].profile))
    if len(casts) < 2:
        return None, (casts[0][1] if casts else None)
    if args.svp_thin > 0:
        casts = [(t, p.thinned(args.svp_thin)) for t, p in casts]
    try:
        return TimedProfiles.of(casts), None
    except ValueError as exc:
        raise UsageError(f"--svp: {exc}") from None


def read_profile(args, casts: bool = False):
    """The profile of --svp (thinned with --svp-thin), or None; checks that the model has what it
    needs. ``casts``: several casts in time are taken (``args.svp_timed``, :func:`read_casts`;
    the profile returned is the first cast); without it they are refused."""
    from ..read.svp import read_svp
    if args.svp is None and not (args.model == "constant" and args.sound_speed):
        raise UsageError("--svp is needed (or --model constant --sound-speed M/S)")
    timed, one = read_casts(args) if args.svp else (None, None)
    if timed is not None and not casts:
        raise UsageError("several casts in time (--svp FILE@TIME, or a time column) serve the fixes' model of "
                         "calibrate only: give one profile here")
    args.svp_timed = timed
    if timed is not None:
        svp = timed.profiles[0]
    elif one is not None:
        svp = one
    else:
        entries = list(getattr(args, "svp_casts", None) or [])
        path = entries[0][0] if entries else args.svp
        svp = read_table(read_svp, str(path), path, **svp_reading(args)) if args.svp else None
    if svp is not None and args.svp_thin > 0 and timed is None:   # casts in time: each thinned by read_casts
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
    timed = getattr(args, "svp_timed", None)
    if timed is not None:
        print(f"sound speed in time: {len(timed)} casts from {timed.times_s[0]:.3f} to {timed.times_s[-1]:.3f} s, "
              f"each fix through the water of its time ({timed.n_bins} time bins; docs/sound-speed.md)")
    return FixModel(profile, casts=timed, usbl_sound_speed_mps=args.usbl_sound_speed,
                    array_sound_speed_mps=args.array_sound_speed,
                    array_assumed_speed_mps=args.usbl_array_sound_speed, raytraced=args.fixes_raytraced,
                    surface_height=getattr(args, "surface_height", 0.0),
                    extend_profile=bool(getattr(args, "svp_extend", False)))
