"""The job's metadata: who, where, with what, for whom, and who signs the calibration off.

:class:`JobInfo` holds what a client expects on a calibration report beside the numbers
(the vendors' own reports carry the same): the vessel, client, project and location; the
USBL and transponder models and serial numbers; the weather and the problems met; the
geodesy in and out; where the transponder position came from; the sound-velocity profile;
and the sign-off (prepared by, checked by, client representative, each with a date); the
report's revision (its first issue is revision 0).

Every field is text (at most :data:`MAX_FIELD_CHARS` characters, never empty), or absent.
The report prints an absent field as "not given" rather than leaving it out, so that a
missing name is seen. It comes from the job file's ``[job]`` table and from ``--meta
KEY=VALUE`` on the command line (docs/job-file.md), and it is carried in the result JSON
under ``job`` (docs/json-result.md), so ``usblcal report RESULT.json`` shows it too.
"""

from __future__ import annotations

import datetime as _dt
import difflib
from dataclasses import dataclass, field, replace
from typing import Any

__all__ = ["JobInfo", "JOB_FIELDS", "JOB_LABELS", "JOB_GROUPS", "SYSTEM_FIELDS", "MAX_FIELD_CHARS", "NOT_GIVEN",
           "job_text", "parse_meta"]

#: Longest text of one metadata field.
MAX_FIELD_CHARS = 500
#: What the report prints for a field that was not given.
NOT_GIVEN = "not given"
#: The fields of one ``systems`` entry (``role`` required).
SYSTEM_FIELDS = ("role", "model", "serial", "notes")

#: The text fields, by group, with the label the report prints.
JOB_GROUPS: dict[str, tuple[tuple[str, str], ...]] = {
    "job": (("vessel", "vessel"), ("client", "client"), ("project", "project"), ("location", "location"),
            ("date", "date of the calibration"), ("operator", "operator"), ("notes", "notes"),
            ("revision", "revision of this report")),
    "equipment": (("usbl_model", "USBL model"), ("usbl_serial", "USBL serial number"),
                  ("transponder_model", "transponder model"), ("transponder_serial", "transponder serial number"),
                  ("transponder_source", "transponder position from"),
                  ("transponder_sigma", "transponder position 1-sigma"),
                  ("svp_file", "sound-velocity profile (file)"), ("svp_time", "sound-velocity profile (time)")),
    "conditions": (("weather_wave", "weather: wave"), ("weather_wind", "weather: wind"),
                   ("problems", "problems encountered")),
    "geodesy": (("datum_in", "datum in"), ("projection_in", "projection in"), ("datum_out", "datum out"),
                ("projection_out", "projection out")),
    "sign_off": (("prepared_by", "prepared by"), ("prepared_date", "prepared on"), ("checked_by", "checked by"),
                 ("checked_date", "checked on"), ("client_rep", "client representative"),
                 ("client_rep_date", "client representative on")),
}
#: Field name -> label.
JOB_LABELS: dict[str, str] = {k: lab for grp in JOB_GROUPS.values() for k, lab in grp}
#: Every text field of ``[job]`` (besides ``systems`` and ``extra``).
JOB_FIELDS: tuple[str, ...] = tuple(JOB_LABELS)


def job_text(where: str, value) -> str:
    """``value`` as a metadata text (a date or time written ISO, a whole number as digits),
    or ValueError naming ``where``: not text, empty, or longer than MAX_FIELD_CHARS."""
    if isinstance(value, bool) or not isinstance(value, (str, int, _dt.date, _dt.datetime, _dt.time)):
        raise ValueError(f"{where}: must be text, got {value!r}")
    text = value.isoformat() if isinstance(value, (_dt.date, _dt.datetime, _dt.time)) else str(value)
    text = text.strip()
    if not text:
        raise ValueError(f"{where}: is empty")
    if len(text) > MAX_FIELD_CHARS:
        raise ValueError(f"{where}: is {len(text)} characters long; at most {MAX_FIELD_CHARS} are accepted")
    return text


def _unknown(where: str, key: str, known) -> ValueError:
    near = difflib.get_close_matches(key, list(known), n=1)
    return ValueError(f"{where}: unknown key {key!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
                      + f"; known: {', '.join(known)}")


def parse_meta(text: str) -> tuple[str, str]:
    """``KEY=VALUE`` of ``--meta`` into (key, value), the key one of JOB_FIELDS ('-' and
    '_' alike), or ValueError saying what was wrong."""
    key, sep, value = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep or not key:
        raise ValueError(f"expected KEY=VALUE (e.g. vessel='MV Example'), got {text!r}")
    if key not in JOB_FIELDS:
        raise _unknown("the job's metadata", key, JOB_FIELDS)
    return key, job_text(key, value)


@dataclass(frozen=True)
class JobInfo:
    """The job's metadata (module docstring); every field text or None (not given).

    ``systems``: further equipment, each a dict of SYSTEM_FIELDS with ``role`` (what the
    system is: 'gyrocompass', 'GNSS', ...); ``extra``: any other named text fields;
    ``file``: the job file it came from (None: none)."""

    vessel: str | None = None
    client: str | None = None
    project: str | None = None
    location: str | None = None
    date: str | None = None
    operator: str | None = None
    notes: str | None = None
    revision: str | None = None
    usbl_model: str | None = None
    usbl_serial: str | None = None
    transponder_model: str | None = None
    transponder_serial: str | None = None
    transponder_source: str | None = None
    transponder_sigma: str | None = None
    svp_file: str | None = None
    svp_time: str | None = None
    weather_wave: str | None = None
    weather_wind: str | None = None
    problems: str | None = None
    datum_in: str | None = None
    projection_in: str | None = None
    datum_out: str | None = None
    projection_out: str | None = None
    prepared_by: str | None = None
    prepared_date: str | None = None
    checked_by: str | None = None
    checked_date: str | None = None
    client_rep: str | None = None
    client_rep_date: str | None = None
    systems: tuple[dict, ...] = ()
    extra: dict = field(default_factory=dict)
    file: str | None = None

    @classmethod
    def from_dict(cls, d: dict | None, where: str = "job") -> JobInfo:
        """From the ``job`` object of a result JSON or a job file's ``[job]`` table, checked:
        a field usblcal does not know is refused (ValueError naming it and the nearest
        known key), never ignored."""
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ValueError(f"{where}: must be an object of text fields, got {type(d).__name__}")
        kw: dict = {}
        for k, v in d.items():
            w = f"{where} {k}"
            if k in JOB_FIELDS:
                kw[k] = job_text(w, v)
            elif k == "file":
                kw[k] = None if v is None else str(v)
            elif k == "systems":
                if not isinstance(v, (list, tuple)):
                    raise ValueError(f"{w}: must be a list of tables (role, model, serial)")
                systems = []
                for i, s in enumerate(v, start=1):
                    ws = f"{where} systems entry {i}"
                    if not isinstance(s, dict):
                        raise ValueError(f"{ws}: must be a table (role, model, serial), got {s!r}")
                    for sk in s:
                        if sk not in SYSTEM_FIELDS:
                            raise _unknown(ws, sk, SYSTEM_FIELDS)
                    if "role" not in s:
                        raise ValueError(f"{ws}: has no 'role' (what the system is: 'USBL transceiver', "
                                         f"'gyrocompass', ...)")
                    systems.append({sk: job_text(f"{ws} {sk}", sv) for sk, sv in s.items()})
                kw[k] = tuple(systems)
            elif k == "extra":
                if not isinstance(v, dict):
                    raise ValueError(f"{w}: must be a table of text fields")
                kw[k] = {str(ek): job_text(f"{w} {ek}", ev) for ek, ev in v.items()}
            else:
                raise _unknown(where, k, JOB_FIELDS + ("systems", "extra"))
        return cls(**kw)

    def to_dict(self) -> dict:
        """The fields given (as the result JSON's ``job`` holds them); ``{}`` when none."""
        out: dict = {k: getattr(self, k) for k in JOB_FIELDS if getattr(self, k) is not None}
        if self.systems:
            out["systems"] = [dict(s) for s in self.systems]
        if self.extra:
            out["extra"] = dict(self.extra)
        if self.file is not None:
            out["file"] = self.file
        return out

    def with_fields(self, **values: str) -> JobInfo:
        """A copy with these text fields set (``--meta`` over the job file)."""
        for k, v in values.items():
            if k not in JOB_FIELDS:
                raise _unknown("job", k, JOB_FIELDS)
            values[k] = job_text(f"job {k}", v)
        fields: dict[str, Any] = dict(values)
        return replace(self, **fields)

    def text(self, name: str) -> str:
        """The field's text, or "not given"."""
        if name not in JOB_FIELDS:
            raise _unknown("job", name, JOB_FIELDS)
        v = getattr(self, name)
        return NOT_GIVEN if v is None else v

    def rows(self, group: str) -> list[tuple[str, str, str]]:
        """[(field, label, text or "not given")] of one of JOB_GROUPS."""
        return [(k, lab, self.text(k)) for k, lab in JOB_GROUPS[group]]

