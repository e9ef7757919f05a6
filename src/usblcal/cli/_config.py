"""The job file: ``usblcal COMMAND --config job.toml`` (docs/job-file.md).

A TOML file (read with the standard library's ``tomllib``) holding the job's metadata in
``[job]``, what the USBL system holds in ``[system]`` (:data:`SYSTEM_KEYS`: the current
alignment, its convention and the job's requirement, for the commands that have those
options), the QC limits in ``[limits]`` (by the names of ``usblcal limits``, for every
command that has them; :data:`LIMITS_TABLE`) and, in a table named after each command (``[calibrate]``, ``[apply]``,
``[verify]``, ...), that command's settings: every option of the command, by its long
name without the dashes (``lever_arm`` or ``lever-arm``), and its positional arguments
by name (``survey``). A repeat run is ``usblcal calibrate --config job.toml``; options on
the command line override the file's (for a list option such as ``--spin``, the command
line's list replaces the file's; an option of a group of alternatives such as
``--transponder`` replaces the file's alternative).

Every value goes through the same checks as on the command line (the option's type,
range and choices), so a bad value is refused naming the file, the table and the key.
Relative paths are taken from the job file's folder. A key the command does not have, a
table that is no command, and a misspelt ``[job]`` field are refused, never ignored.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import difflib
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..report.job import JOB_FIELDS, MAX_FIELD_CHARS, SYSTEM_FIELDS, JobInfo
from ._args import InputPath, OutputDir, OutputPath, deprecated

__all__ = ["ConfigError", "JobFile", "JOB_FIELDS", "SYSTEM_FIELDS", "MAX_FIELD_CHARS", "NOT_SETTINGS", "load_job_file",
           "job_metadata", "setting_keys", "parse_args", "is_date_key", "is_time_key", "check_iso",
           "add_meta_arg", "job_of"]

#: The keys of the ``[system]`` table: the alignment already in the USBL system and the job's
#: requirement, for every command that has these options (calibrate, export, report).
SYSTEM_KEYS = ("current_alignment", "current_system", "require_deg")

#: The job file's table of QC limits: ``NAME = VALUE`` (usblcal.verify.limits), under each
#: command's own table and the command line's ``--limit``.
LIMITS_TABLE = "limits"

#: Options that are not settings of a job (help, version, the job file, how much is printed).
NOT_SETTINGS = ("help", "version", "config", "verbose", "quiet")


class ConfigError(Exception):
    """A job file that cannot be used (printed without a traceback, exit status 2)."""


@dataclass
class JobFile:
    """A loaded job file: ``job`` its metadata (:func:`job_metadata`), ``settings`` command
    name -> {key: value as written}."""

    path: Path
    job: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    #: How messages name it (default: ``path``), e.g. "manifest.csv line 4" for a batch entry.
    label: str | None = None
    #: The folder its relative paths are taken from (default: ``path``'s folder).
    base: Path | None = None
    #: The ``[system]`` table: what the USBL system holds (:data:`SYSTEM_KEYS`), as written.
    system: dict = field(default_factory=dict)
    #: The ``[limits]`` table: QC limit name -> value, as written (names checked).
    limits: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.label or str(self.path)


def _where(path, table: str | None = None, key: str | None = None) -> str:
    s = str(path)
    if table:
        s += f": [{table}]"
    if key:
        s += f" {key}"
    return s


def _unknown(where: str, key: str, known) -> ConfigError:
    near = difflib.get_close_matches(key, list(known), n=1)
    return ConfigError(f"{where}: unknown key {key!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
                       + f"; known: {', '.join(known)}")


def is_date_key(key: str) -> bool:
    """A ``[job]`` field that holds a date (``date``, ``*_date``: ISO date or date and time)."""
    return key == "date" or key.endswith("_date")


def is_time_key(key: str) -> bool:
    """A ``[job]`` field that holds a time (``*_time``: ISO date and time, date, or time of day)."""
    return key == "time" or key.endswith("_time")


def check_iso(where: str, key: str, value) -> None:
    """Refuse a date or time field (:func:`is_date_key`, :func:`is_time_key`) that is not ISO
    8601 (``2021-04-20``, ``2021-04-20T10:30:00Z``; a time field also ``10:30``): ConfigError
    naming ``where`` and the key. A TOML date, date-time or time is ISO already."""
    date_key, time_key = is_date_key(key), is_time_key(key)
    if not (date_key or time_key) or isinstance(value, (_dt.date, _dt.datetime)) \
            or (time_key and isinstance(value, _dt.time)):
        return
    text = value.strip() if isinstance(value, str) else None
    parsers = [_dt.date.fromisoformat, _dt.datetime.fromisoformat] + ([_dt.time.fromisoformat] if time_key else [])
    for parse in parsers:
        try:
            if text:
                parse(text)
                return
        except ValueError:
            pass
    from .._text import printable
    want = "an ISO date (YYYY-MM-DD) or date and time (YYYY-MM-DDTHH:MM:SS)" + (", or a time (HH:MM:SS)"
                                                                                if time_key else "")
    raise ConfigError(f"{where + ' ' if where else ''}{key}: {printable(value)!s} is not {want}")


def job_metadata(raw, path) -> dict:
    """The ``[job]`` table checked by :meth:`usblcal.report.job.JobInfo.from_dict`: the text
    fields of JOB_FIELDS (a TOML date is written as ISO text; a date or time field,
    :func:`check_iso`, must be ISO 8601), ``systems`` a list of tables of SYSTEM_FIELDS
    (``role`` required; a serial may be a whole number), ``extra`` a table of any other
    text fields; as a dict of the fields given."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{_where(path)}: 'job' must be a table ([job])")
    for k, v in raw.items():
        if isinstance(k, str) and k in JOB_FIELDS:
            check_iso(_where(path, "job"), k, v)
    try:
        return JobInfo.from_dict(raw, where=_where(path, "job")).to_dict()
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def load_job_file(path, commands) -> JobFile:
    """Read and check the job file at ``path`` (``commands``: the command names it may have
    tables for). The settings are kept as written; :func:`parse_args` checks them."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{p}: job file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a job file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not a valid TOML file: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not UTF-8 text (a TOML file is UTF-8)") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot be read: {exc.strerror or exc}") from None
    jf = JobFile(path=p)
    for k, v in raw.items():
        if k == "job":
            jf.job = job_metadata(v, p)
        elif k == "system":
            jf.system = _system_table(v, p)
        elif k == LIMITS_TABLE:
            jf.limits = _limits_table(v, p)
        elif k in commands:
            if not isinstance(v, dict):
                raise ConfigError(f"{_where(p)}: '{k}' must be a table ([{k}]) of that command's settings")
            jf.settings[k] = v
        elif isinstance(v, dict):
            raise _unknown(f"{_where(p)} table [{k}]", k, ("job", "system", LIMITS_TABLE) + tuple(commands))
        else:
            raise ConfigError(f"{_where(p)}: key {k!r} is outside a table: settings go in the table of their command "
                              f"([calibrate], [apply], ...), metadata in [job]")
    return jf


def _system_table(raw, path) -> dict:
    """The ``[system]`` table checked for its keys (:data:`SYSTEM_KEYS`; values are checked by
    each command's options in :func:`parse_args`)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{_where(path)}: 'system' must be a table ([system]) of {', '.join(SYSTEM_KEYS)}")
    out = {}
    for k, v in raw.items():
        key = k.replace("-", "_")
        if key not in SYSTEM_KEYS:
            raise _unknown(_where(path, "system"), k, SYSTEM_KEYS)
        if key in out:
            raise ConfigError(f"{_where(path, 'system')}: {k!r} given twice")
        out[key] = v
    return out


def _limits_table(raw, path) -> dict:
    """The ``[limits]`` table checked for its names (every limit of ``usblcal limits``; a
    close name is offered for a misspelt one). Its values are checked by each command that
    has the limit (:func:`parse_args`)."""
    from ..verify.limits import close_names, limits
    if not isinstance(raw, dict):
        raise ConfigError(f"{_where(path)}: '{LIMITS_TABLE}' must be a table ([{LIMITS_TABLE}]) of NAME = VALUE")
    known = [lim.name for lim in limits()]
    out = {}
    for k, v in raw.items():
        key = k.replace("-", "_")
        if key not in known:
            near = close_names(key, known)
            raise ConfigError(f"{_where(path, LIMITS_TABLE)}: unknown limit {k!r}"
                              + (f" (did you mean {' or '.join(near)}?)" if near else "")
                              + "; 'usblcal limits' lists them")
        if key in out:
            raise ConfigError(f"{_where(path, LIMITS_TABLE)}: {k!r} given twice")
        out[key] = v
    return out


def _key(action) -> str:
    if isinstance(action, argparse.BooleanOptionalAction):      # --x/--no-x: the key x, true or false
        return action.option_strings[0].lstrip("-").replace("-", "_")
    if action.option_strings:
        return max(action.option_strings, key=len).lstrip("-").replace("-", "_")
    return action.dest


def setting_keys(sub: argparse.ArgumentParser, *, former: bool = False) -> dict:
    """key -> action of every setting of the command ``sub`` (its options by long name
    without dashes, '-' written '_', and its positional arguments by name). ``former``: the
    deprecated former names of switches too (``range_scale`` for ``solve_range_scale``;
    ``cli._args.add_switch``), which a job file or a manifest may still hold."""
    out = {}
    for a in sub._actions:
        if a.dest == argparse.SUPPRESS or a.dest.startswith("_") or a.dest in NOT_SETTINGS \
                or isinstance(a, (argparse._HelpAction, argparse._VersionAction)) \
                or (not former and getattr(a, "replacement", None)):
            continue
        out[_key(a)] = a
    return out


def _as_text(where: str, value) -> str:
    if isinstance(value, bool):
        raise ConfigError(f"{where}: true/false is for a switch; this setting takes a value")
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return value
    if isinstance(value, (_dt.date, _dt.datetime, _dt.time)):
        return value.isoformat()
    if isinstance(value, list) and all(isinstance(x, (int, float, str)) and not isinstance(x, bool) for x in value):
        return ",".join(repr(x) if not isinstance(x, str) else x for x in value)
    raise ConfigError(f"{where}: cannot be {type(value).__name__} {value!r}")


def _rebased(out, base: Path):
    """``out`` (a relative input or output path) taken from ``base``, with its attributes
    (e.g. the ``cast_time`` of ``--svp FILE@TIME``)."""
    new = type(out)(str(base / str(out)))
    new.__dict__.update(out.__dict__)
    return new


def _one(action, where: str, value, base: Path):
    try:
        if isinstance(value, dict) and getattr(action.type, "mapping", False):
            out = action.type(value)
        else:
            text = _as_text(where, value)
            out = action.type(text) if action.type is not None else text
    except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if action.choices is not None and out not in action.choices:
        raise ConfigError(f"{where}: {out!r} is not one of {', '.join(map(repr, action.choices))}")
    if isinstance(out, (InputPath, OutputPath, OutputDir)) and str(out) != "-" and not os.path.isabs(out):
        out = _rebased(out, base)
    return out


def _convert(action, where: str, value, base: Path):
    """The value the option would have had on the command line, or ConfigError."""
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: is a switch: true or false, got {value!r}")
        return action.const if value else not action.const
    if isinstance(action, argparse.BooleanOptionalAction):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: is a switch: true or false, got {value!r}")
        return value
    if isinstance(action, argparse._AppendAction) or action.nargs in ("+", "*"):
        items = value if isinstance(value, list) else [value]
        if action.nargs == "+" and not items:
            raise ConfigError(f"{where}: needs at least one value")
        return [_one(action, f"{where} entry {i}", x, base) for i, x in enumerate(items, start=1)]
    if isinstance(action.nargs, int) and action.nargs > 1:
        if not isinstance(value, list) or len(value) != action.nargs:
            raise ConfigError(f"{where}: needs a list of {action.nargs} values, got {value!r}")
        return [_one(action, f"{where} value {i}", x, base) for i, x in enumerate(value, start=1)]
    return _one(action, where, value, base)


class _Unset:
    def __repr__(self) -> str:
        return "<not given>"


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """{command: its sub-parser} of usblcal's parser."""
    group = parser._subparsers
    choices = None if group is None else group._group_actions[0].choices
    assert isinstance(choices, dict), "the parser has no sub-commands"
    return choices


def _find(parser: argparse.ArgumentParser, argv: list[str]) -> tuple[str | None, str | None]:
    """The command and the --config value of ``argv`` (before ``--``), or None."""
    choices = _commands(parser)
    k = 0
    while k < len(argv) and argv[k].startswith("-") and argv[k] != "--":
        k += 1
    if k >= len(argv) or argv[k] not in choices:
        return None, None
    cmd, rest = argv[k], argv[k + 1:]
    for i, tok in enumerate(rest):
        if tok == "--":
            break
        if tok == "--config" and i + 1 < len(rest):
            return cmd, rest[i + 1]
        if tok.startswith("--config="):
            return cmd, tok.split("=", 1)[1]
    return cmd, None


def parse_args(parser: argparse.ArgumentParser, argv: list[str] | None, job: JobFile | None = None
               ) -> argparse.Namespace:
    """Parse ``argv`` as ``parser.parse_args`` does, with the settings of the job file of
    ``--config`` (if given) under the command line's: ``args.job`` holds the file's
    metadata (with ``file``, its path) and ``args.config_settings`` the keys it set.
    ``job``: a job already loaded (a batch manifest's entry, ``cli._manifest``) in place of
    ``--config``; its file is then an input of the run as a job file is."""
    import sys
    argv = list(sys.argv[1:] if argv is None else argv)
    cmd, cfg = _find(parser, argv)
    if job is not None and cfg is not None:
        raise ConfigError(f"{job.name}: a batch job takes no --config")
    if cfg is None and job is None:
        args = parser.parse_args(argv)
        if getattr(args, "config", None):
            raise ConfigError(f"give the job file as --config {args.config} (the option in full)")
        args.job, args.config_settings = {}, []
        return args
    choices = _commands(parser)
    if cmd is None:                             # _find gives a --config only after a command
        raise ConfigError(f"{job.name if job is not None else cfg}: no command to run")
    sub = choices[cmd]
    jf = job if job is not None else load_job_file(cfg, tuple(choices))
    base = jf.base if jf.base is not None else jf.path.parent
    name = jf.name
    keys = setting_keys(sub, former=True)
    provided: dict = {}                         # dest -> (key, value)
    own = {k.replace("-", "_") for k in jf.settings.get(cmd, {})}
    for k, v in jf.system.items():              # [system], under the command's own table
        if k in keys and k not in own:
            provided[keys[k].dest] = (k, _convert(keys[k], _where(name, "system", k), v, base))
    for k, v in jf.limits.items():              # [limits], the same (a limit's key is its name)
        if k in keys and k not in own:
            provided[keys[k].dest] = (k, _convert(keys[k], _where(name, LIMITS_TABLE, k), v, base))
    for k, v in jf.settings.get(cmd, {}).items():
        key = k.replace("-", "_")
        if key not in keys:
            raise _unknown(_where(name, cmd), k, list(keys))
        a = keys[key]
        if getattr(a, "replacement", None):         # a former name (cli._args.add_switch)
            print(deprecated(_where(name, cmd, k), a.replacement.lstrip("-").replace("-", "_")), file=sys.stderr)
        if a.dest in provided:
            raise ConfigError(f"{_where(name, cmd)}: {provided[a.dest][0]!r} and {k!r} are the same setting")
        provided[a.dest] = (k, _convert(a, _where(name, cmd, k), v, base))
    groups = [g for g in sub._mutually_exclusive_groups if any(a.dest in provided for a in g._group_actions)]
    for g in groups:
        named = [provided[a.dest][0] for a in g._group_actions if a.dest in provided]
        if len(named) > 1:
            raise ConfigError(f"{_where(name, cmd)}: {' and '.join(named)} exclude each other: give one")
    unset = _Unset()
    original = {}
    watch = {a.dest for g in groups for a in g._group_actions} | set(provided)
    for a in sub._actions:
        if a.dest not in watch:
            continue
        original[a.dest] = (a.default, a.required, a.nargs)
        a.default = None if isinstance(a, argparse._AppendAction) else unset
        if a.dest in provided:
            a.required = False
            if not a.option_strings:
                a.nargs = "?" if a.nargs is None else ("*" if a.nargs == "+" else a.nargs)
    for g in groups:
        g.required = False
    try:
        args = parser.parse_args(argv)
    finally:
        for a in sub._actions:
            if a.dest in original:
                a.default, a.required, a.nargs = original[a.dest]

    def given(a) -> bool:
        v = getattr(args, a.dest, unset)
        return v is not None if isinstance(a, argparse._AppendAction) else v is not unset

    overridden = {a.dest for g in groups if any(given(a) for a in g._group_actions) for a in g._group_actions}
    used = []
    for a in sub._actions:
        if a.dest not in original or given(a):
            continue
        if a.dest in provided and a.dest not in overridden:
            setattr(args, a.dest, provided[a.dest][1])
            used.append(provided[a.dest][0])
        else:
            setattr(args, a.dest, original[a.dest][0])
    args.job = {**jf.job, "file": str(jf.path)}
    args.config_settings = used
    if job is not None and getattr(args, "config", None) is None:
        args.config = InputPath(str(jf.path))      # the manifest is an input: no output may overwrite it
    return args


# ---- the job's metadata on the command line ------------------------------------------------

def _meta_item(text: str) -> tuple[str, str]:
    """--meta KEY=VALUE: a date or time field is ISO 8601 as in a job file (``cli._config.check_iso``)."""
    from ..report.job import parse_meta
    try:
        key, value = parse_meta(text)
        check_iso("", key, value)
    except (ValueError, ConfigError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return key, value


def add_meta_arg(p) -> None:
    """--meta KEY=VALUE (repeatable): a field of the job's metadata (usblcal.report.job), over
    the job file's ``[job]``."""
    p.add_argument("--meta", action="append", type=_meta_item, metavar="KEY=VALUE",
                   help="a field of the job's metadata (repeatable)")


def job_of(args, stored: dict | None = None) -> dict:
    """The job's metadata of a run, as the result JSON's ``job``: ``stored`` (a result's),
    under the job file's ``[job]``, under ``--meta`` (checked by JobInfo)."""
    from ..report.job import JobInfo
    job = JobInfo.from_dict({**(stored or {}), **(getattr(args, "job", None) or {})}, where="job")
    return job.with_fields(**dict(getattr(args, "meta", None) or [])).to_dict()
