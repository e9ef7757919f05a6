"""``usblcal ingest LOG [LOG...] --out SURVEY``: raw telegram logs -> the survey table.

Reads GNSS, heading/attitude and USBL telegrams from logger files (docs/ingest.md),
aligns them in time, projects them, undoes the USBL system's motion compensation and
splits the survey into lines. Prints a summary of every bad line and refused fix.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..align.lines import SPLIT_RANGES, LineSplit
from ..read.telegrams import ENGINES
from ._args import add_comment_arg, as_output, comment_prefix, input_file, number, output_file, output_table, triple
from ._commands import add_command
from ._output import write_table
from ._progress import bar

if TYPE_CHECKING:
    from ..align.ingest import IngestConfig

__all__ = ["register", "run", "config_from_args", "prepare", "paths"]


def _in_range(key: str):
    """argparse type: a number in the library's plausible range LIMITS[key] (so a NaN, an
    infinity, a zero chunk size or a negative gap is refused, naming the option)."""
    from ..read.telegrams.checks import LIMITS
    lim = LIMITS[key]

    def parse(text: str):
        try:
            return lim.check("value", float(text))
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {lim.describe()}, got {text!r}") from None
    parse.__name__ = key
    return parse


def _vector(key: str):
    """argparse type: X,Y,Z, each in LIMITS[key]."""
    from ..read.telegrams.checks import LIMITS
    lim = LIMITS[key]

    def parse(text: str):
        v = triple(text)
        try:
            return tuple(lim.check("value", x) for x in v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"each of the three must be {lim.describe()}, got {text!r}") from None
    parse.__name__ = key
    return parse


def _telegram_name(name: str, text: str) -> str:
    from ..read.telegrams import TELEGRAMS
    if name not in TELEGRAMS and name != "EM3000":
        raise argparse.ArgumentTypeError(f"{name!r} is not a telegram the reader knows (known: "
                                         f"{', '.join(sorted(TELEGRAMS))}, EM3000; e.g. GGA, not GPGGA) in {text!r}")
    return name


def _source(kinds: tuple[str, ...]):
    """argparse type: the name of a telegram of one of ``kinds`` (or EM3000 for heading/attitude)."""
    from ..read.telegrams import TELEGRAMS
    def parse(text: str) -> str:
        ok = [n for n, t in TELEGRAMS.items() if t.kind in kinds] + (["EM3000"] if kinds != ("position",) else [])
        if text not in ok:
            raise argparse.ArgumentTypeError(f"{text!r} is not one of {', '.join(ok)}")
        return text
    parse.__name__ = "telegram"
    return parse


def _named_settings(text: str, what: str, keys: tuple[str, ...], example: str) -> tuple[str, dict[str, str]]:
    """(telegram NAME, {key: value}) of ``NAME:key=value,key=value``, the keys among ``keys``."""
    try:
        name, rest = text.split(":", 1)
        kv = dict(item.split("=", 1) for item in rest.split(",") if item)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME:{example}, got {text!r}") from None
    _telegram_name(name, text)
    unknown = set(kv) - set(keys)
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown {what} setting(s) {sorted(unknown)} in {text!r} "
                                         f"({', '.join(keys)})")
    return name, kv


def _stream(text: str) -> tuple[str, dict]:
    """NAME:key=value,key=value (keys: source, latency, max_gap)."""
    from ..read.telegrams import StreamSettings
    name, kv = _named_settings(text, "stream", ("source", "latency", "max_gap"), "source=logger,latency=0.02,max_gap=1")
    try:
        kw: dict[str, Any] = {"time_source": kv.get("source"), "latency": float(kv.get("latency", 0.0)),
                              "max_gap": float(kv["max_gap"]) if "max_gap" in kv else None}
    except ValueError:
        raise argparse.ArgumentTypeError(f"latency and max_gap must be numbers in {text!r}") from None
    try:
        StreamSettings(**kw)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{exc} in {text!r}") from None
    return name, kw


def _convention(text: str) -> tuple[str, dict]:
    """NAME:roll=tss|tate-bryant,roll_sign=-1,pitch_sign=-1,heave_sign=-1 (roll: the telegram's
    default definition when not given)."""
    from ..read.telegrams import Convention, ReaderOptions
    name, kv = _named_settings(text, "convention", ("roll", "roll_sign", "pitch_sign", "heave_sign"),
                               "roll=tss,roll_sign=-1")
    try:
        conv: dict[str, Any] = {"roll_definition": kv.pop("roll", ReaderOptions().convention(name).roll_definition),
                                **{k: float(v) for k, v in kv.items()}}
        Convention(**conv)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{exc} in {text!r}") from None
    return name, conv


def _em3000(text: str) -> tuple[str, float, float]:
    from ..read.telegrams.checks import check_number
    parts = text.rsplit(",", 2)
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected FILE,START_EPOCH_S,RATE_HZ, got {text!r}")
    try:
        start, rate = float(parts[1]), float(parts[2])
        check_number("START", start, "em3000_start")
        check_number("RATE", rate, "em3000_rate")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected FILE,START_EPOCH_S,RATE_HZ ({exc}), got {text!r}") from None
    return parts[0], start, rate


def _date(text: str) -> str:
    from ..read.telegrams.checks import check_date
    try:
        check_date("date", text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _layout_spec(text: str) -> str:
    from ..read.telegrams import layout
    try:
        layout(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _lat_lon(text: str) -> str:
    """LAT,LON (degrees) or empty (the mean position)."""
    from ..read.telegrams.checks import check_number
    if text:
        try:
            la, lo = (float(v) for v in text.split(","))
            check_number("LAT", la, "latitude")
            check_number("LON", lo, "longitude")
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees ({exc}), got {text!r}") from None
    return text


def register(sub):
    """Add ``usblcal ingest`` and its options to the sub-command parsers ``sub``."""
    p = add_command(sub, __name__, description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", type=input_file, metavar="LOG", help="logger files (text telegrams)")
    p.add_argument("--out", required=True, type=output_table, help="survey table to write (.csv or .parquet)")
    g = p.add_argument_group("logger")
    g.add_argument("--layout", default="bare", type=_layout_spec,
                   help="bare, iso, navipac or regex:<pattern with (?P<time>) and "
                   "(?P<sentence>)> (default bare)")
    g.add_argument("--time-format", help="strptime format of a regex layout's time group (default ISO-8601)")
    g.add_argument("--policy", choices=("raise", "warn", "skip"), default="warn", help="bad lines: raise, warn "
                   "and skip (default), or skip")
    g.add_argument("--stream", type=_stream, action="append", default=[], metavar="NAME:source=..,latency=..",
                   help="per-telegram timing: source sentence|logger, latency s (subtracted), max_gap s")
    g.add_argument("--date", type=_date, help="YYYY-MM-DD for logs with no date at all")
    g.add_argument("--chunk-mb", type=_in_range("chunk_mb"), default=8.0,
                   help="read files in chunks of this size (default 8 MB; "
                   "larger is faster, smaller keeps the peak memory down)")
    g.add_argument("--engine", choices=ENGINES, default="auto",
                   help="reader: compiled (the C splitter, built at installation), numpy (numpy/polars only; "
                        "same results, slower) or auto (compiled when built; default)")
    g.add_argument("--em3000", type=_em3000, action="append", default=[], metavar="FILE,START,RATE",
                   help="EM Attitude 3000 binary file, epoch of its first record, records per second")
    g = p.add_argument_group("geometry")
    m = g.add_mutually_exclusive_group()
    m.add_argument("--epsg", type=_in_range("epsg"), help="project into this EPSG grid (e.g. 3826)")
    m.add_argument("--utm", action="store_true", help="automatic WGS 84 UTM zone (default)")
    m.add_argument("--local-tm", nargs="?", const="", metavar="LAT,LON", type=_lat_lon,
                   help="local transverse Mercator at LAT,LON (default the mean position)")
    g.add_argument("--height", choices=("ellipsoidal", "geoid"), default="ellipsoidal",
                   help="antenna heights: GGA altitude + geoid separation (default) or above the geoid")
    g.add_argument("--max-gap", type=_in_range("max_gap"), default=2.0,
                   help="longest stream gap around a fix, s (default 2)")
    g.add_argument("--position-source", type=_source(("position",)), help="GGA or RMC (default GGA if logged)")
    g.add_argument("--heading-source", type=_source(("heading", "attitude")),
                   help="HDT, PASHR, PRDID, EM3000 (default: first logged)")
    g.add_argument("--attitude-source", type=_source(("attitude",)),
                   help="TSS1, PASHR, PRDID, PHTRO, EM3000 (default: first logged)")
    g = p.add_argument_group("USBL")
    g.add_argument("--transponder", help="transponder code to keep (needed when several are logged)")
    g.add_argument("--convention", type=_convention, action="append", default=[], metavar="NAME:roll=..",
                   help="attitude telegram signs: NAME:roll=tss|tate-bryant,roll_sign=-1,pitch_sign=-1")
    g.add_argument("--psimssb-north-up", choices=("x-east", "x-north"), help="axes of $PSIMSSB north-up fixes "
                   "(unconfirmed: required to use them)")
    g.add_argument("--psimssb-utm-epsg", type=_in_range("epsg"),
                   help="EPSG of $PSIMSSB UTM (U) fixes (required to use them)")
    g.add_argument("--ptsax-frame", choices=("raw", "levelled"), help="$PTSAX fixes raw or levelled (required)")
    g.add_argument("--ptsax-transceiver-depth", type=_in_range("ptsax_transceiver_depth"),
                   help="GAPS array depth, m (required for $PTSAX)")
    g.add_argument("--evologics-axes", choices=("rfu", "frd"), help="USBLLONG device axes (required)")
    g.add_argument("--accept-filtered-fixes", action="store_true", help="use USBL fixes the system marks as "
                   "filtered ($PSIMSSB F; refused by default: they lag and smooth the measurement)")
    g.add_argument("--accept-predicted-fixes", action="store_true", help="use USBL fixes the system marks as "
                   "predicted ($PSIMSSB P; refused by default: no measurement)")
    g.add_argument("--usbl-lever-arm", type=_vector("lever_arm"), metavar="X,Y,Z",
                   help="GNSS antenna -> transceiver in the body frame (x starboard, y forward, z up), m, as "
                        "entered in the USBL system; required (0,0,0 when the positions are already the "
                        "transceiver's): absolute fixes are turned back with it, relative fixes place the transponder "
                        "with it")
    g.add_argument("--usbl-alignment", type=_vector("alignment"), default=(0.0, 0.0, 0.0), metavar="A,B,G",
                   help="alignment the USBL system applied to absolute fixes (deg, conventions.md)")
    g.add_argument("--depth-datum-height", type=_in_range("depth_datum_height"), default=0.0,
                   help="height of the USBL depth datum, m")
    g.add_argument("--pings", type=output_table, help="write the ping table (travel-time telegrams) here")
    g.add_argument("--ping-turnaround", type=_in_range("ping_turnaround"), default=0.0, metavar="S",
                   help="transponder turn-around, s: the ping table's two-way travel time is 2 x the logged "
                        "one-way time + this (default 0)")
    g = p.add_argument_group("lines")
    g.add_argument("--lines", default="auto", help="auto (default), none (one line) or a CSV of line,start,end")
    d = LineSplit()
    g.add_argument("--turn-angle", "--course-tol", dest="turn_angle", type=number(SPLIT_RANGES["turn_angle"]),
                   default=d.turn_angle, metavar="DEG",
                   help=f"auto split: a turn is a change of course over ground of more than DEG between the "
                        f"--turn-length of track before a fix and after it (default {d.turn_angle:g}; --course-tol "
                        f"is its former name, once a band around each fix's course)")
    g.add_argument("--turn-length", type=number(SPLIT_RANGES["turn_length"]), default=d.turn_length, metavar="M",
                   help=f"auto split: the track length over which a turn's change of course is measured, m (default "
                        f"{d.turn_length:g}; wander across the course up to about M x tan(DEG) / 4 is not a turn)")
    g.add_argument("--min-speed", type=number(SPLIT_RANGES["min_speed"]), default=d.min_speed, metavar="M/S",
                   help=f"auto split: slower (over {d.window:g} s) is a loiter, m/s (default {d.min_speed:g})")
    g.add_argument("--min-length", type=number(SPLIT_RANGES["min_length"]), default=d.min_length, metavar="M",
                   help=f"auto split: shortest line, m (default {d.min_length:g})")
    g.add_argument("--min-aspect", type=number(SPLIT_RANGES["min_aspect"]), default=d.min_aspect, metavar="R",
                   help=f"auto split: least along-track extent over cross-track spread of a line (default "
                        f"{d.min_aspect:g})")
    g.add_argument("--max-offset", type=number(SPLIT_RANGES["max_offset"]), metavar="M",
                   help="auto split: farthest a line's course passes from the transponder, m (default half the depth)")
    g.add_argument("--lines-table", type=output_table, help="line table CSV (default OUT with .lines.csv)")
    g.add_argument("--lines-plot", type=output_file, help="line split PNG (default OUT with .lines.png)")
    add_comment_arg(p)
    return p


def config_from_args(args) -> IngestConfig:
    """The :class:`IngestConfig` the command line describes."""
    from ..align.ingest import IngestConfig
    from ..align.lines import read_windows
    from ..align.project import ProjectionSpec
    from ..read.telegrams import Convention, ReaderOptions, ReadSettings, StreamSettings
    opts = ReaderOptions(conventions={n: Convention(**kw) for n, kw in args.convention},
                         psimssb_north_up_axes=args.psimssb_north_up, psimssb_utm_epsg=args.psimssb_utm_epsg,
                         ptsax_frame=args.ptsax_frame, ptsax_transceiver_depth=args.ptsax_transceiver_depth,
                         evologics_axes=args.evologics_axes, usbl_accept_filtered=args.accept_filtered_fixes,
                         usbl_accept_predicted=args.accept_predicted_fixes)
    read = ReadSettings(layout=args.layout, time_format=args.time_format, policy=args.policy,
                        streams={n: StreamSettings(**kw) for n, kw in args.stream}, options=opts, date=args.date,
                        chunk_bytes=int(args.chunk_mb * 2 ** 20), engine=args.engine)
    if args.epsg is not None:
        proj = ProjectionSpec("epsg", epsg=int(args.epsg))
    elif args.local_tm is not None:
        origin = None
        if args.local_tm:
            try:
                la, lo = (float(v) for v in args.local_tm.split(","))
            except ValueError:
                raise ValueError(f"--local-tm expects LAT,LON, got {args.local_tm!r}") from None
            origin = (la, lo)
        proj = ProjectionSpec("local-tm", origin=origin)
    else:
        proj = ProjectionSpec("utm")
    lines = (args.lines if args.lines in ("auto", "none")
             else read_windows(args.lines, comment_prefix=comment_prefix(args)))
    return IngestConfig(read=read, projection=proj, height=args.height, position_source=args.position_source,
                        heading_source=args.heading_source, attitude_source=args.attitude_source,
                        transponder=args.transponder, max_gap=args.max_gap, lines=lines,
                        split=LineSplit(turn_angle=args.turn_angle, turn_length=args.turn_length,
                                        min_speed=args.min_speed, min_length=args.min_length,
                                        min_aspect=args.min_aspect, max_offset=args.max_offset),
                        usbl_lever_arm=args.usbl_lever_arm, usbl_alignment=args.usbl_alignment,
                        depth_datum_height=args.depth_datum_height, em3000=args.em3000,
                        ping_turnaround=args.ping_turnaround)


def prepare(args) -> None:
    """The default line table and plot beside --out (outputs checked before the run)."""
    stem = Path(args.out).with_suffix("")
    if not args.lines_table:
        args.lines_table = as_output(f"{stem}.lines.csv", output_table)
    if not args.lines_plot:
        args.lines_plot = as_output(f"{stem}.lines.png")


def paths(args):
    """Inputs the option types do not mark: a --lines CSV and --em3000 files."""
    ins = [("--lines", args.lines)] if args.lines not in ("auto", "none") else []
    return ins + [("--em3000", e[0]) for e in args.em3000], []


def _log_bytes(paths) -> int | None:
    """The logs' total size (for the progress bar; None when one cannot be sized)."""
    import os
    try:
        return sum(os.path.getsize(p) for p in paths)
    except OSError:
        return None


def crs_hint(projector, p) -> str:
    """The line that tells which --crs the ingested table needs (its grid's EPSG code and
    point scale factor at the middle of the track ``p``, E and N), or "" for a projection
    with no EPSG code (--local-tm: true scale at its origin)."""
    code = projector.crs.to_epsg()
    if code is None or len(p) == 0:
        return ""
    from ..align.grid import SurveyGrid
    k = SurveyGrid.about(code, p[:, 0], p[:, 1]).scale_factor
    return (f"the table is in grid EPSG:{code} (point scale factor {k:.6f} at the survey): give --crs {code} to "
            f"calibrate, boxin, apply and verify it, so they work in true metres (docs/survey-table.md)")


def run(args) -> int:
    """Run ``usblcal ingest``; returns the exit status."""
    import polars as pl

    from ..align.ingest import ingest
    from ..align.lines import plot_lines
    from ..read.survey import SurveyError, survey_from_frame
    from ..read.telegrams import LogWarning
    prepare(args)          # (main has; a no-op then)
    cfg = config_from_args(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        with bar(args, _log_bytes(args.logs), "reading logs", "B", unit_scale=True) as b:
            res = ingest(args.logs, cfg, progress=b.update)
    for w in caught:
        if issubclass(w.category, LogWarning):
            print(f"usblcal ingest: warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    out = Path(args.out)
    lt, lp = Path(args.lines_table), Path(args.lines_plot)
    track = res.track
    labels = track.get_column("line").to_numpy().astype(object)
    p = track.select("easting", "northing").to_numpy()
    write_table(res.lines, lt)
    plot_lines(lp, p, labels, res.transponder, title=f"line split: {out.name}")
    print(f"usblcal ingest: {len(args.logs)} log(s)")
    print(res.summary.format())
    print()
    with pl.Config(tbl_rows=100, tbl_hide_dataframe_shape=True, float_precision=2):
        print(res.lines.with_columns(pl.from_epoch(pl.col("start"), time_unit="s").alias("start"),
                                     pl.from_epoch(pl.col("end"), time_unit="s").alias("end")))
    print(f"approximate transponder (uncalibrated fixes): E {res.transponder[0]:.2f} N {res.transponder[1]:.2f} "
          f"U {res.transponder[2]:.2f}")
    try:
        survey_from_frame(res.survey, source=str(out))
    except SurveyError as exc:
        # A refusal writes nothing (the line table and plot are staged, not committed); the
        # line table printed above shows the lines found.
        raise SurveyError(f"the ingested survey is not usable: nothing written ({out}, {lt}, {lp}); "
                          f"the lines found are listed above: {exc}") from None
    write_table(res.survey, out)
    print(f"wrote {out} ({res.survey.height} fixes), {lt}, {lp}")
    hint = crs_hint(res.projector, p)
    if hint:
        print(hint)
    if args.pings:
        if res.pings is None:
            print("no travel-time telegrams: no ping table written")
        else:
            write_table(res.pings, Path(args.pings))
            print(f"wrote {args.pings} ({res.pings.height} pings)")
    return 0
