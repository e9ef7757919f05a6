"""The batch manifest: ``usblcal batch MANIFEST`` (docs/batch.md).

A manifest lists surveys, each the settings of one ``usblcal calibrate`` job, read with
the job file's machinery (``cli._config``: the same keys, the same checks, the same
messages). It is one of:

- a **CSV table**, one survey a row: a column per setting of ``calibrate`` (its option
  without the dashes, ``lever_arm`` or ``lever-arm``; positional ones by name, ``survey``),
  and optional columns ``name`` (the survey's folder among the outputs), the job fields
  of ``[job]`` (``vessel``, ``date``, ``location``, ...) and ``usbl_model``,
  ``usbl_serial`` (the USBL transceiver, a ``[[job.systems]]`` entry). An empty cell is a
  setting not given. A switch is ``true``/``false``; an option of several values
  (``sigma_gnss``) takes them separated by spaces; a repeatable one (``spin``) by ``;``.
- a **TOML file** with one ``[[survey]]`` table per survey, each holding ``name`` and the
  ``[survey.job]`` and ``[survey.calibrate]`` tables of a job file; top-level ``[job]`` and
  ``[calibrate]`` tables are defaults for every survey (an entry's keys replace them).
- a **folder of job files**: every ``*.toml`` in it (sorted by name), one job each, named by
  its file name.

Relative paths are the manifest's folder's (a job file's own folder, in a folder of job
files). A column or key that is no setting, a CSV table with a header and no rows, and two
surveys whose names differ only in case are refused for the whole manifest before
anything runs; a survey whose entry cannot be used (a bad value, a job file that does not
load) is a failed survey, reported with its error, and the others run.
"""

from __future__ import annotations

import csv
import re
import tomllib
from pathlib import Path

from ..batch import BatchEntry
from ._config import (
    JOB_FIELDS,
    LIMITS_TABLE,
    ConfigError,
    JobFile,
    _limits_table,
    _unknown,
    job_metadata,
    load_job_file,
    setting_keys,
)

__all__ = ["read_manifest", "META_COLUMNS", "BATCH_OWNS", "COMMAND"]

#: The command a manifest's entries run.
COMMAND = "calibrate"
#: CSV columns that are the job's metadata, not settings.
META_COLUMNS = ("name",) + JOB_FIELDS + ("usbl_model", "usbl_serial")
#: Settings the batch sets itself for every survey (its outputs), refused in a manifest.
BATCH_OWNS = ("json", "report")
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
_NO_STDIN = "{label}: survey '-' (standard input) cannot be read in a batch: give the table's file"
_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")


def _safe_name(text: str) -> str:
    name = _SAFE.sub("_", str(text).strip()).strip("._")
    return name[:100]


def _check_keys(where: str, keys, known: dict) -> None:
    for k in keys:
        key = str(k).strip().replace("-", "_")
        if key in BATCH_OWNS:
            raise ConfigError(f"{where}: {k!r}: the batch writes each survey's result and report itself "
                              f"(OUT/NAME/result.json, OUT/NAME/report.html); remove it")
        if key not in known:
            raise _unknown(where, k, list(known))


def _cell(action, text: str):
    """A CSV cell as the job file would have it (a switch's bool, several values a list)."""
    import argparse
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse.BooleanOptionalAction)):
        low = text.strip().lower()
        return True if low in _TRUE else False if low in _FALSE else text
    if isinstance(action, argparse._AppendAction):
        return [t.strip() for t in text.split(";") if t.strip()]
    if action.nargs in ("+", "*") or (isinstance(action.nargs, int) and action.nargs > 1):
        return text.split()
    return text


def _read_csv(path: Path, known: dict) -> list[BatchEntry]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            rows = [(reader.line_num, row) for row in reader]
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text") from None
    except csv.Error as exc:
        raise ConfigError(f"{path}: not a readable CSV table: {exc}") from None
    rows = [(n, r) for n, r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ConfigError(f"{path}: empty: a header row of settings (survey, transponder_depth, lever_arm, ...) and "
                          f"one row per survey are needed")
    head_line, head = rows[0]
    if len(rows) == 1:
        raise ConfigError(f"{path} line {head_line} (header): a header and no survey rows: nothing to run; add one row "
                          f"per survey")
    cols = [c.strip() for c in head]
    meta = [c for c in cols if c.replace("-", "_") in META_COLUMNS]
    _check_keys(f"{path} line {head_line} (header)", [c for c in cols if c not in meta and c], known)
    if "" in cols:
        raise ConfigError(f"{path} line {head_line} (header): column {cols.index('') + 1} has no name")
    seen = set()
    for c in cols:
        key = c.replace("-", "_")
        if key in seen:
            raise ConfigError(f"{path} line {head_line} (header): column {c!r} is given twice")
        seen.add(key)
    jobs = []
    for i, (line, row) in enumerate(rows[1:]):
        label = f"{path} line {line}"
        if len(row) != len(cols):
            jobs.append(BatchEntry(i, "", label, error=f"{label}: {len(row)} cells for {len(cols)} columns"))
            continue
        settings: dict[str, object] = {}
        raw_meta: dict[str, object] = {}
        name = ""
        for c, v in zip(cols, row):
            key, v = c.replace("-", "_"), v.strip()
            if not v:
                continue
            if key == "name":
                name = v
            elif key in META_COLUMNS:
                raw_meta[key] = v
            else:
                settings[key] = _cell(known[key], v)
        system = {k: raw_meta.pop(f"usbl_{k}") for k in ("model", "serial") if f"usbl_{k}" in raw_meta}
        if system:
            raw_meta["systems"] = [{"role": "USBL transceiver", **system}]
        jobs.append(_job(i, name, label, path, raw_meta, settings))
    return jobs


def _job(i: int, name: str, label: str, path: Path, raw_meta: dict, settings: dict, base: Path | None = None,
         limits: dict | None = None) -> BatchEntry:
    """A BatchEntry of checked metadata and settings as written (errors kept on the job);
    ``limits``: its QC limits (a TOML manifest's ``[limits]``, names checked)."""
    survey = settings.get("survey")
    default = f"{i + 1:03d}" + (f"-{Path(str(survey)).stem}" if isinstance(survey, str) and survey else "")
    job = BatchEntry(i, _safe_name(name) or default, label, survey=str(survey or ""))
    if survey == "-":
        job.error = _NO_STDIN.format(label=label)
        return job
    if name and not _safe_name(name):
        job.error = f"{label}: name {name!r} has no letter or digit to name its output folder"
        return job
    try:
        job.meta = job_metadata(raw_meta, label)
    except ConfigError as exc:
        job.error = str(exc)
        return job
    job.payload = JobFile(path=path, job=job.meta, settings={COMMAND: settings}, label=label,
                          base=base if base is not None else path.absolute().parent, limits=dict(limits or {}))
    return job


def _merged(defaults: dict, entry: dict) -> dict:
    out = {str(k).replace("-", "_"): v for k, v in defaults.items()}
    out.update({str(k).replace("-", "_"): v for k, v in entry.items()})
    return out


def _read_toml(path: Path, known: dict) -> list[BatchEntry]:
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not a valid TOML file: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text (a TOML file is UTF-8)") from None
    for k in raw:
        if k not in ("job", COMMAND, "survey", LIMITS_TABLE):
            raise _unknown(f"{path}: table [{k}]", k, ("job", COMMAND, "survey", LIMITS_TABLE))
    limits = _limits_table(raw.get(LIMITS_TABLE, {}), path)
    entries = raw.get("survey")
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        raise ConfigError(f"{path}: no [[survey]] entries (one per survey, each with [survey.calibrate] settings); "
                          f"a single job file runs with usblcal calibrate --config")
    defaults = raw.get(COMMAND, {})
    meta_defaults = raw.get("job", {})
    if not isinstance(defaults, dict) or not isinstance(meta_defaults, dict):
        raise ConfigError(f"{path}: [job] and [{COMMAND}] must be tables (defaults for every survey)")
    _check_keys(f"{path}: [{COMMAND}]", defaults, known)
    jobs = []
    for i, e in enumerate(entries):
        label = f"{path} [[survey]] {i + 1}" + (f" ({e['name']})" if isinstance(e.get("name"), str) else "")
        extra = [k for k in e if k not in ("name", "job", COMMAND, LIMITS_TABLE)]
        if extra:
            raise _unknown(label, extra[0], ("name", "job", COMMAND, LIMITS_TABLE))
        own_limits = _limits_table(e.get(LIMITS_TABLE, {}), label)
        settings, meta = e.get(COMMAND, {}), e.get("job", {})
        if not isinstance(settings, dict) or not isinstance(meta, dict):
            raise ConfigError(f"{label}: job and {COMMAND} must be tables ([survey.job], [survey.{COMMAND}])")
        _check_keys(f"{label} [{COMMAND}]", settings, known)
        name = e.get("name", "")
        if not isinstance(name, str):
            raise ConfigError(f"{label}: name must be text, got {name!r}")
        jobs.append(_job(i, name, label, path, {**meta_defaults, **meta}, _merged(defaults, settings),
                         limits={**limits, **own_limits}))
    return jobs


def _read_folder(path: Path, known: dict, commands) -> list[BatchEntry]:
    files = sorted(p for p in path.iterdir() if p.suffix.lower() == ".toml" and p.is_file())
    if not files:
        raise ConfigError(f"{path}: a folder with no job files (*.toml) in it")
    jobs = []
    for i, f in enumerate(files):
        job = BatchEntry(i, _safe_name(f.stem) or f"{i + 1:03d}", str(f))
        try:
            jf = load_job_file(f, commands)
            if COMMAND not in jf.settings:
                raise ConfigError(f"{f}: no [{COMMAND}] table: nothing to calibrate")
            for k in jf.settings[COMMAND]:
                if str(k).replace("-", "_") in BATCH_OWNS:
                    _check_keys(f"{f}: [{COMMAND}]", [k], known)
            jf.base = f.absolute().parent      # absolute: a worker elsewhere (a cluster) finds the same files
            job.payload, job.meta = jf, jf.job
            job.survey = str(jf.settings[COMMAND].get("survey", ""))
            if job.survey == "-":
                raise ConfigError(_NO_STDIN.format(label=f))
        except ConfigError as exc:
            job.error = str(exc)
        jobs.append(job)
    return jobs


def read_manifest(path, parser) -> list[BatchEntry]:
    """The surveys of the manifest at ``path`` (module docstring), in its order, with
    unique output names; ``parser``: the ``usblcal`` parser (the settings of calibrate).
    Raises ConfigError for a manifest that cannot be used as a whole."""
    p = Path(path)
    choices = parser._subparsers._group_actions[0].choices
    known = setting_keys(choices[COMMAND], former=True)
    if p.is_dir():
        jobs = _read_folder(p, known, tuple(choices))
    elif not p.exists():
        raise ConfigError(f"{p}: manifest not found")
    elif p.suffix.lower() == ".csv":
        jobs = _read_csv(p, known)
    elif p.suffix.lower() == ".toml":
        jobs = _read_toml(p, known)
    else:
        raise ConfigError(f"{p}: a manifest is a CSV table (.csv), a TOML file (.toml) or a folder of job files")
    by_name: dict[str, BatchEntry] = {}
    for j in jobs:
        key = j.name.casefold()         # 'X' and 'x' are one folder on a case-insensitive file system
        if key in by_name:
            other = by_name[key]
            same = "the same name" if other.name == j.name else "names that differ only in case"
            raise ConfigError(f"{j.label} and {other.label} have {same} {j.name!r}" +
                              (f" and {other.name!r}" if other.name != j.name else "") +
                              ": one would overwrite the other's results; give each survey its own name")
        by_name[key] = j
    return jobs
