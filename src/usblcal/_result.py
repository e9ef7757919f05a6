"""The result JSON checked at the edge: its size, its depth, and every documented key.

A result file (``usblcal calibrate --json``, docs/json-result.md) is read by ``apply``,
``verify``, ``report``, ``export`` and :func:`usblcal.load_calibration`. All of them read
it through :func:`read_result`, which refuses, naming the file and the key:

- a file larger than :data:`MAX_RESULT_BYTES`, or nested deeper than :data:`MAX_DEPTH`
  (found by a scan of the bytes, before ``json.loads`` recurses);
- text that is not UTF-8 or not JSON, ``NaN``/``Infinity`` literals, and a top level that
  is not an object;
- any key of :data:`SCHEMA` (one row per documented key: its type, shape, range, allowed
  values) whose value breaks its rule, and the rules between keys (:data:`RELATIONS`:
  ``parameter_names`` against the covariance's size; a covariance that is not symmetric or
  not positive semi-definite).

Keys not in the table are tolerated as they are (the contract lets new keys be added); the
size and depth bounds hold for them too.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from . import _check
from ._check import Range
from ._errors import InputError
from ._text import printable

__all__ = ["MAX_RESULT_BYTES", "MAX_DEPTH", "RESULT_VERSIONS", "METHODS", "SCHEMA", "RELATIONS", "Rule",
           "ResultError", "read_result", "read_json", "parse_json", "parse_result", "check_result",
           "json_depth"]

#: The largest result file read, bytes (a result of 1,000 lines with their histories is a few MB).
MAX_RESULT_BYTES = 64 * 1024 * 1024
#: The deepest nesting of arrays and objects read (a line-method or least-squares result nests 5 deep).
MAX_DEPTH = 32
#: The ``result_version`` values this usblcal reads.
RESULT_VERSIONS = (1, 2)
#: The estimators a result can come from (``method``; ``given``: angles given by hand).
METHODS = ("line-iterative", "lsq", "boxin", "given")
#: old ``method`` values of a result -> their names now (``seed-iterative``: the line method's
#: name in results of usblcal 0.1.0, still read)
OLD_METHODS = {"seed-iterative": "line-iterative"}

_SIGMA = Range(0.0)                          # a 1-sigma or spread: finite, >= 0
_COUNT = Range(0, integer=True)              # a count: a whole number >= 0


class ResultError(InputError):
    """A result file (or another JSON input) that cannot be used: the message names the file
    (``path``, when known) and the key (``key``, when one key is wrong)."""

    def __init__(self, message: str, *, path: str | None = None, key: str | None = None):
        self.key = key
        super().__init__(message, path=path)


# ---- rules ------------------------------------------------------------------------------------

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    return {bool: "a boolean", str: "a string", list: "a list", dict: "an object"}.get(
        type(v), "a number" if _is_number(v) else type(v).__name__)


@dataclass(frozen=True)
class Rule:
    """What one key may hold.

    kind: ``number``, ``string``, ``bool``, ``object``, ``list`` or ``vector`` (a list of
    ``length`` numbers); null: None is allowed; range: the numbers' range (``_check.Range``,
    or one per component of a vector); enum: the allowed values; old: old values also read
    (not listed in the message, a result of an older usblcal); items: for a list, the kind
    of each item (``string``, ``number`` or ``object``); length: a list's or vector's length;
    null_items: a list's items may be null; keys: the keys an object must have.
    """

    kind: str
    null: bool = False
    range: Range | tuple[Range, ...] | None = None
    enum: tuple | None = None
    old: tuple = ()
    items: str | None = None
    length: int | None = None
    null_items: bool = False
    keys: tuple[str, ...] = ()

    def problem(self, v: Any) -> str | None:
        """Why ``v`` breaks this rule, or None."""
        if v is None:
            return None if self.null else "must have a value, got null"
        if self.kind == "number":
            return self._number(v, self.range if isinstance(self.range, Range) else None)
        if self.kind == "string":
            if not isinstance(v, str):
                return f"must be a string, got {_kind(v)}"
        elif self.kind == "bool":
            if not isinstance(v, bool):
                return f"must be true or false, got {_kind(v)}"
        elif self.kind == "object":
            if not isinstance(v, dict):
                return f"must be an object, got {_kind(v)}"
            missing = [k for k in self.keys if k not in v]
            if missing:
                return f"must have the keys {', '.join(self.keys)}: missing {', '.join(missing)}"
        elif self.kind in ("list", "vector"):
            if not isinstance(v, list):
                return f"must be a list, got {_kind(v)}"
            if self.length is not None and len(v) != self.length:
                return f"must have {self.length} values, got {len(v)}"
            return self._items(v)
        if self.enum is not None and v not in self.enum and v not in self.old:
            return f"must be one of {', '.join(repr(x) for x in self.enum)}, got {printable(repr(v))}"
        return None

    def _number(self, v: Any, rng: Range | None) -> str | None:
        if not _is_number(v):
            return f"must be a number, got {_kind(v)} {printable(repr(v), 40)}"
        if not math.isfinite(float(v)):
            return f"must be a finite number, got {v!r}"
        if self.enum is not None and v not in self.enum:
            return f"must be one of {', '.join(repr(x) for x in self.enum)}, got {v!r}"
        return None if rng is None else rng.problem(v)

    def _items(self, v: list) -> str | None:
        kind = "number" if self.kind == "vector" else self.items
        for i, x in enumerate(v):
            if x is None and self.null_items:
                continue
            if kind == "number":
                rng = self.range[i] if isinstance(self.range, tuple) else self.range
                why = self._number(x, rng)
            elif kind == "string":
                why = None if isinstance(x, str) else f"must be a string, got {_kind(x)}"
            elif kind == "object":
                why = None if isinstance(x, dict) else f"must be an object, got {_kind(x)}"
            else:
                why = None
            if why is not None:
                return f"[{i}] {why}"
        return None


NUM = Rule("number")
NUM_OR_NULL = Rule("number", null=True)
SIGMA_OR_NULL = Rule("number", null=True, range=_SIGMA)
COUNT = Rule("number", range=_COUNT)
TEXT = Rule("string")
TEXT_OR_NULL = Rule("string", null=True)
FLAG = Rule("bool")
OBJECT = Rule("object")
OBJECT_OR_NULL = Rule("object", null=True)
ANGLE = Rule("number", range=_check.ANGLE_DEG)
ANGLE_OR_NULL = Rule("number", null=True, range=_check.ANGLE_DEG)
TEXTS = Rule("list", items="string")
OBJECTS = Rule("list", items="object")
VEC3 = Rule("vector", length=3)
POSITION = Rule("vector", length=3, range=_check.POSITION_N)
POSITION_OR_NULL = Rule("vector", length=3, null=True, range=_check.POSITION_N)
LEVER_ARM = Rule("vector", length=3, range=_check.LEVER_ARM_M)
ANGLES3 = Rule("vector", length=3, range=_check.ANGLE_DEG)
LABEL = Rule("string")         # a line label is written as a string (docs/survey-table.md)

SIGMA = Rule("number", range=_SIGMA)
SIGMA3 = Rule("vector", length=3, range=_SIGMA)
#: A positioning block (``geometry.PositioningStats.to_dict``): every key, finite numbers
#: (the report computes with each; a value written null as not finite is refused here).
_POSITIONING = (("n_fixes", COUNT), ("bias_enu_m", VEC3), ("sd_enu_m", SIGMA3), ("rms_enu_m", SIGMA3),
                ("drms_m", SIGMA), ("two_drms_m", SIGMA), ("mean_slant_range_m", SIGMA),
                ("sd_pct_of_range", SIGMA3), ("drms_pct_of_range", SIGMA))
POSITIONING = Rule("object", keys=tuple(k for k, _ in _POSITIONING))

#: One row per documented key of the result JSON (docs/json-result.md): (path, rule). A
#: path's parts are keys; ``[]`` is each item of a list, ``{}`` each value of an object. A
#: row is checked where its parent is present and of the parent's kind; keys are optional
#: unless :data:`REQUIRED` names them.
SCHEMA: tuple[tuple[str, Rule], ...] = (
    ("result_version", Rule("number", enum=RESULT_VERSIONS)),
    ("alpha_deg", ANGLE), ("beta_deg", ANGLE), ("gamma_deg", ANGLE),
    ("method", Rule("string", enum=METHODS, old=tuple(OLD_METHODS))),
    ("convention", TEXT),
    ("roll_from", Rule("string", null=True, enum=("x", "z", "both"))),
    ("std_deg", OBJECT_OR_NULL),
    ("std_deg.alpha", SIGMA_OR_NULL), ("std_deg.beta", SIGMA_OR_NULL), ("std_deg.gamma", SIGMA_OR_NULL),
    ("lines_used", Rule("list", items="string")),
    ("tol_deg", Rule("number", null=True, range=_SIGMA)),
    ("max_iter", Rule("number", null=True, range=_COUNT)),
    ("transponder_n", POSITION),
    ("transponder_given", POSITION_OR_NULL),
    ("lever_arm_b", LEVER_ARM),
    ("warnings", TEXTS),
    ("lines", OBJECTS),
    ("lines[].line", LABEL),
    ("lines[].alpha_deg", ANGLE_OR_NULL), ("lines[].beta_deg", ANGLE_OR_NULL), ("lines[].gamma_deg", ANGLE_OR_NULL),
    ("lines[].iterations", Rule("number", null=True, range=_COUNT)),
    ("lines[].converged", Rule("bool", null=True)),
    ("lines[].course_deg", NUM_OR_NULL), ("lines[].d_m", NUM_OR_NULL), ("lines[].P_Tz_m", NUM_OR_NULL),
    ("lines[].n_fixes", Rule("number", null=True, range=_COUNT)),
    ("lines[].roll_from", Rule("string", null=True, enum=("x", "z", "both"))),
    ("lines[].warnings", TEXTS),
    ("lines[].gamma_sensitivity_deg_per_m", NUM_OR_NULL),
    ("lines[].history", OBJECTS),
    *((f"lines[].history[].{k}", NUM_OR_NULL) for k in ("k", "d_alpha", "d_beta", "d_gamma", "alpha", "beta",
                                                        "gamma", "m_xy", "m_yz", "mean_x", "mean_z", "ratio")),
    ("lines[].history[].clipped", Rule("bool", null=True)),
    ("positioning", Rule("object", null=True, keys=("before", "after"))),
    ("positioning.before", POSITIONING), ("positioning.after", POSITIONING),
    *((f"positioning.{w}.{k}", r) for w in ("before", "after") for k, r in _POSITIONING),
    ("sound_speed", OBJECT_OR_NULL),
    ("job", OBJECT_OR_NULL),
    ("thresholds", OBJECT_OR_NULL),
    ("thresholds.calibration", OBJECT_OR_NULL), ("thresholds.verify", OBJECT_OR_NULL),
    ("thresholds.sanity", OBJECT_OR_NULL),
    ("survey_fingerprint", OBJECT_OR_NULL),
    ("survey_fingerprint.n_fixes", COUNT),
    ("survey_fingerprint.first_time", NUM_OR_NULL), ("survey_fingerprint.last_time", NUM_OR_NULL),
    ("survey_fingerprint.sha256", TEXT_OR_NULL), ("survey_fingerprint.sha256_time_position", TEXT_OR_NULL),
    ("survey_fingerprint.path", TEXT_OR_NULL),
    ("survey_reading", OBJECT_OR_NULL),
    ("usblcal_version", TEXT_OR_NULL), ("run_id", TEXT_OR_NULL),
    ("sanity", OBJECT_OR_NULL), ("sanity.verdict", TEXT_OR_NULL), ("sanity.findings", OBJECTS),
    ("local_conventions", OBJECT_OR_NULL), ("local_conventions.{}", OBJECT),
    # least squares (docs/least-squares.md) and version 1
    ("parameters", OBJECT_OR_NULL), ("parameters.{}", Rule("number", null=True)),
    ("sigma", OBJECT_OR_NULL), ("sigma.{}", SIGMA_OR_NULL),
    ("correlation", OBJECT_OR_NULL), ("correlation.names", TEXTS),
    ("correlation.matrix", Rule("list", null=True)),                   # its rows: RELATIONS
    ("range_scale", Rule("number", null=True, range=_check.RANGE_SCALE)),
    ("latency_s", Rule("number", null=True, range=_check.LATENCY_S)),
    ("residuals", OBJECT_OR_NULL),
    ("residuals.rms_m", OBJECT), ("residuals.rms_m.{}", SIGMA_OR_NULL),
    ("residuals.rms_pct_slant_range", OBJECT), ("residuals.rms_pct_slant_range.{}", SIGMA_OR_NULL),
    ("residuals.mean_slant_range_m", SIGMA_OR_NULL), ("residuals.n_used", COUNT),
    ("residuals.robust_spread", SIGMA_OR_NULL), ("residuals.sigma0", SIGMA_OR_NULL),
    ("rejected", OBJECT_OR_NULL), ("rejected.total", COUNT), ("rejected.by_reason", OBJECT),
    ("rejected.by_reason.{}", COUNT), ("rejected.bound_sigma", NUM_OR_NULL),
    ("variance_test", OBJECT_OR_NULL),
    *((f"variance_test.{k}", NUM_OR_NULL) for k in ("chi2", "dof", "variance_factor", "p_upper", "p_lower", "alpha")),
    ("variance_test.verdict", TEXT_OR_NULL), ("variance_test.consistent", Rule("bool", null=True)),
    ("variance_factor", SIGMA_OR_NULL), ("iterations", Rule("number", null=True, range=_COUNT)),
    ("converged", Rule("bool", null=True)), ("settings", OBJECT_OR_NULL),
    ("ship_motion", OBJECT_OR_NULL), ("ship_motion.modelled", Rule("bool", null=True)),
    ("ship_motion.reason", TEXT_OR_NULL), ("ship_motion.n_no_transmit_pose", COUNT),
    ("ship_motion.sound_speed_mps", Rule("number", null=True, range=_check.SOUND_SPEED_MPS)),
    ("lines[].n_used", Rule("number", null=True, range=_COUNT)),
    ("lines[].n_rejected", Rule("number", null=True, range=_COUNT)),
    ("lines[].rms_m", OBJECT_OR_NULL), ("lines[].rms_m.{}", SIGMA_OR_NULL),
    ("lines[].mean_slant_range_m", SIGMA_OR_NULL),
    # the calibration block (version 2)
    ("calibration", OBJECT),
    ("calibration.misalignment_deg", ANGLES3),
    ("calibration.transponder_n", POSITION_OR_NULL),
    ("calibration.lever_arm_b", LEVER_ARM),
    ("calibration.range_scale", Rule("number", range=_check.RANGE_SCALE)),
    ("calibration.latency_s", Rule("number", range=_check.LATENCY_S)),
    ("calibration.sound_speed", OBJECT_OR_NULL),
    ("calibration.sound_speed.depth_m", Rule("list", items="number")),
    ("calibration.sound_speed.speed_mps", Rule("list", items="number", range=_check.SOUND_SPEED_MPS)),
    ("calibration.sound_speed.usbl_sound_speed_mps", Rule("number", null=True, range=_check.SOUND_SPEED_MPS)),
    ("calibration.sound_speed.array_sound_speed_mps", Rule("number", null=True, range=_check.SOUND_SPEED_MPS)),
    ("calibration.sound_speed.array_assumed_speed_mps", Rule("number", null=True, range=_check.SOUND_SPEED_MPS)),
    ("calibration.sound_speed.fixes_raytraced", Rule("bool", null=True)),
    ("calibration.sound_speed.surface_height", NUM_OR_NULL),
    ("calibration.sound_speed.casts", OBJECTS),
    ("calibration.parameter_names", Rule("list", items="string", null=True)),
    ("calibration.covariance", Rule("list", null=True)),               # its rows: RELATIONS
    ("calibration.covariance_source", TEXT),
    ("calibration.method", Rule("string", enum=METHODS, old=tuple(OLD_METHODS))),
    ("calibration.convention", TEXT),
    ("calibration.provenance", OBJECT_OR_NULL),
    ("calibration.provenance.usblcal_version", TEXT_OR_NULL),
    ("calibration.provenance.run_id", TEXT_OR_NULL),
    ("calibration.provenance.command", TEXT_OR_NULL),
    ("calibration.provenance.inputs", OBJECT_OR_NULL),
    ("calibration.provenance.inputs.{}", TEXT_OR_NULL),
    ("calibration.provenance.created_utc", TEXT_OR_NULL),
    # the alignment already in the system, composed (docs/json-result.md, The alignment block)
    ("calibration.current_alignment", OBJECT_OR_NULL),
    ("calibration.current_alignment.system", TEXT),
    ("calibration.current_alignment.values_deg", OBJECT), ("calibration.current_alignment.values_deg.{}", ANGLE),
    ("calibration.current_alignment.misalignment_deg", ANGLES3),
    ("calibration.current_alignment.source", TEXT_OR_NULL),
    ("alignment", OBJECT_OR_NULL),
    ("alignment.current_given", Rule("bool")),
    ("alignment.require_deg", Rule("number", range=_SIGMA)),
    ("alignment.current", OBJECT_OR_NULL), ("alignment.current.system", TEXT),
    ("alignment.current.as_given_deg", OBJECT), ("alignment.current.as_given_deg.{}", ANGLE),
    ("alignment.current.usblcal_deg", OBJECT), ("alignment.current.usblcal_deg.{}", ANGLE),
    ("alignment.current.source", TEXT_OR_NULL),
    ("alignment.residual_deg", OBJECT_OR_NULL), ("alignment.residual_deg.{}", ANGLE_OR_NULL),
    ("alignment.residual_sigma_deg", OBJECT_OR_NULL), ("alignment.residual_sigma_deg.{}", SIGMA_OR_NULL),
    ("alignment.new_deg", OBJECT_OR_NULL), ("alignment.new_deg.{}", ANGLE_OR_NULL),
    ("alignment.new_sigma_deg", OBJECT_OR_NULL), ("alignment.new_sigma_deg.{}", SIGMA_OR_NULL),
    ("alignment.determined", OBJECT_OR_NULL), ("alignment.determined.{}", OBJECT),
    ("alignment.determined.{}.determined", Rule("bool")),
    ("alignment.determined.{}.sigma_deg", SIGMA_OR_NULL), ("alignment.determined.{}.reason", TEXT_OR_NULL),
    ("alignment.statement", TEXT_OR_NULL),
    # whether the fixes fit their declared form (usblcal.verify.fixes_form)
    ("fixes_form", Rule("object", null=True, keys=("declared", "verdict"))),
    ("fixes_form.declared", Rule("string", enum=("raw", "levelled", "north-up", "position"))),
    ("fixes_form.verdict", Rule("string", enum=("consistent", "cannot tell apart", "wrong form", "not checked"))),
    ("fixes_form.checked", TEXTS), ("fixes_form.fits_form", TEXT_OR_NULL), ("fixes_form.message", TEXT_OR_NULL),
    ("fixes_form.figures", OBJECT_OR_NULL), ("fixes_form.figures.{}", OBJECT),
    ("fixes_form.figures.{}.rms_m", SIGMA_OR_NULL), ("fixes_form.figures.{}.separation_m", NUM_OR_NULL),
    ("fixes_form.figures.{}.misalignment_deg", Rule("vector", length=3, null=True)),
    ("fixes_form.figures.{}.outliers", Rule("number", null=True, range=_COUNT)),
    ("fixes_form.motion_sd_deg", OBJECT_OR_NULL), ("fixes_form.motion_sd_deg.{}", SIGMA_OR_NULL),
    ("fixes_form.n_fixes", Rule("number", null=True, range=_COUNT)),
    ("fixes_form.thresholds", OBJECT_OR_NULL), ("fixes_form.thresholds.{}", NUM_OR_NULL),
    ("fixes_form.seconds", SIGMA_OR_NULL),
    # the survey's map grid and the true-metre plane the fit worked in (docs/survey-table.md)
    ("grid", OBJECT_OR_NULL),
    ("grid.crs", TEXT), ("grid.worked_in", TEXT),
    ("grid.scale_factor", Rule("number", range=Range(0.5, 2.0))), ("grid.convergence_deg", ANGLE),
    ("grid.centre_lat_deg", Rule("number", range=Range(-90.0, 90.0))),
    ("grid.centre_lon_deg", Rule("number", range=Range(-180.0, 180.0))),
    ("grid.centre_grid_m", Rule("vector", length=2)),
    # the diagnostics read after a calibration (usblcal.verify.diagnostics): QC rows and figures
    ("diagnostics", OBJECT_OR_NULL), ("diagnostics.checks", OBJECTS),
    ("diagnostics.checks[].check", TEXT), ("diagnostics.checks[].subject", TEXT_OR_NULL),
    ("diagnostics.checks[].measured", NUM_OR_NULL), ("diagnostics.checks[].threshold", NUM_OR_NULL),
    ("diagnostics.checks[].unit", TEXT_OR_NULL), ("diagnostics.checks[].passed", FLAG),
    ("diagnostics.checks[].criterion", TEXT_OR_NULL), ("diagnostics.checks[].source", TEXT_OR_NULL),
    ("diagnostics.checks[].advisory", Rule("bool", null=True)), ("diagnostics.checks[].detail", OBJECT_OR_NULL),
    ("diagnostics.figures", OBJECT_OR_NULL),
    *((f"diagnostics.figures.{k}{tail}", rule) for k in ("heading_sectors", "lines") for tail, rule in (
        ("", OBJECT_OR_NULL), (".groups", OBJECTS), (".groups[].group", TEXT), (".groups[].sd_pct", NUM),
        (".groups[].n_fixes", COUNT), (".p_value", NUM_OR_NULL), (".sd_ratio", NUM_OR_NULL))),
    ("diagnostics.figures.gnss_height", OBJECT_OR_NULL),
    ("diagnostics.figures.gnss_height.hours", Rule("list", items="number")),
    ("diagnostics.figures.gnss_height.height_m", Rule("list", items="number")),
    ("diagnostics.figures.gnss_height.tide_m", Rule("list", items="number", null=True)),
    ("diagnostics.figures.gnss_height.tide", TEXT_OR_NULL),
    ("diagnostics.figures.gnss_height.drift_m_per_h", NUM_OR_NULL),
    ("diagnostics.figures.gnss_height.sd_m", NUM_OR_NULL),
    ("diagnostics.figures.misalignment_blocks", OBJECT_OR_NULL),
    ("diagnostics.figures.misalignment_blocks.by", Rule("string", enum=("line", "hour"))),
    ("diagnostics.figures.misalignment_blocks.blocks", OBJECTS),
    ("diagnostics.figures.misalignment_blocks.blocks[].block", TEXT),
    ("diagnostics.figures.misalignment_blocks.blocks[].alpha_deg", ANGLE),
    ("diagnostics.figures.misalignment_blocks.blocks[].beta_deg", ANGLE),
    ("diagnostics.figures.misalignment_blocks.blocks[].gamma_deg", ANGLE),
    ("diagnostics.figures.misalignment_blocks.blocks[].sigma_deg", Rule("vector", length=3, range=_SIGMA)),
    ("diagnostics.figures.misalignment_blocks.mean_deg", Rule("vector", length=3, null=True)),
    ("diagnostics.figures.misalignment_blocks.p_value", NUM_OR_NULL),
    ("verdict", OBJECT_OR_NULL), ("verdict.line", TEXT_OR_NULL), ("verdict.qc", OBJECTS),
    ("verdict.qc_failed", Rule("bool", null=True)), ("verdict.exit_status", Rule("number", null=True, range=_COUNT)),
)

#: Keys a result must have: version 2 (with ``calibration``) its angles there; version 1
#: (without) the top-level angles.
REQUIRED_V2 = ("calibration.misalignment_deg",)
REQUIRED_V1 = ("alpha_deg", "beta_deg", "gamma_deg")


# ---- walking the table ------------------------------------------------------------------------

def _at(doc: Any, parts: Sequence[str], where: str = "") -> list[tuple[str, Any]]:
    """Every (path, value) that ``parts`` names in ``doc`` (``[]``: each list item, ``{}``:
    each object value); a part whose parent is absent or of another kind names nothing."""
    if not parts:
        return [(where, doc)]
    head, rest = parts[0], parts[1:]
    out: list[tuple[str, Any]] = []
    if head.endswith("[]"):
        key = head[:-2]
        v = doc.get(key) if isinstance(doc, dict) else None
        if isinstance(v, list):
            base = f"{where}.{key}" if where else key
            for i, x in enumerate(v):
                out += _at(x, rest, f"{base}[{i}]")
        return out
    if head == "{}":
        if isinstance(doc, dict):
            for k, x in doc.items():
                out += _at(x, rest, f"{where}.{printable(k, 40)}" if where else printable(k, 40))
        return out
    if isinstance(doc, dict) and head in doc:
        return _at(doc[head], rest, f"{where}.{head}" if where else head)
    return out


def _any_non_finite(doc: Any) -> bool:
    todo = [doc]
    while todo:
        v = todo.pop()
        if type(v) is float:
            if v - v != 0.0:            # nan or +-inf
                return True
        elif type(v) is dict:
            todo.extend(v.values())
        elif type(v) is list:
            todo.extend(v)
    return False


def _non_finite(doc: Any) -> tuple[str, float] | None:
    """The path and value of the first NaN or infinity anywhere in ``doc`` (JSON's ``NaN``
    and ``Infinity`` literals, which usblcal never writes), or None. Iterative: the depth is
    bounded before parsing."""
    if not _any_non_finite(doc):
        return None
    todo: list[tuple[str, Any]] = [("", doc)]
    while todo:
        where, v = todo.pop()
        if isinstance(v, float) and not math.isfinite(v):
            return where or "the value", v
        if isinstance(v, dict):
            todo += [(f"{where}.{printable(k, 40)}" if where else printable(k, 40), x) for k, x in v.items()]
        elif isinstance(v, list):
            todo += [(f"{where}[{i}]", x) for i, x in enumerate(v)]
    return None


def _split(path: str) -> list[str]:
    return path.split(".")


def _matrix(v: Any, key: str, n: int | None, *, entries: Range | None = None) -> list[list[float]]:
    """A list of ``n`` rows of ``n`` finite numbers (n None: square of any size)."""
    if not isinstance(v, list):
        raise ResultError(f"{key} must be a list of rows, got {_kind(v)}")
    size = len(v) if n is None else n
    if len(v) != size:
        raise ResultError(f"{key} must have {size} rows (one per parameter name), got {len(v)}")
    for i, row in enumerate(v):
        if not isinstance(row, list) or len(row) != size:
            got = f"{len(row)} values" if isinstance(row, list) else _kind(row)
            raise ResultError(f"{key}[{i}] must be a list of {size} numbers, got {got}")
        for j, x in enumerate(row):
            if not _is_number(x) or not math.isfinite(float(x)):
                raise ResultError(f"{key}[{i}][{j}] must be a finite number, got "
                                  f"{_kind(x) if not _is_number(x) else repr(x)}")
            if entries is not None and (why := entries.problem(x)) is not None:
                raise ResultError(f"{key}[{i}][{j}] {why}")
    return [[float(x) for x in row] for row in v]


def _symmetric_psd(C: list[list[float]], key: str, names: Sequence[str] | None) -> None:
    import numpy as np
    A = np.asarray(C, dtype=float)
    for i in range(len(A)):
        if A[i, i] < 0:
            who = f" ({printable(names[i], 40)})" if names and i < len(names) else ""
            raise ResultError(f"{key}[{i}][{i}]{who}: a variance, negative ({A[i, i]:.6g})")
    if A.size == 0:
        return
    scale = max(float(np.max(np.abs(A))), 1e-300)
    asym = float(np.max(np.abs(A - A.T)))
    if asym > 1e-9 * scale:
        raise ResultError(f"{key}: not symmetric (max |C - C^T| = {asym:.3g})")
    low = float(np.min(np.linalg.eigvalsh((A + A.T) / 2)))
    if low < -1e-9 * scale:
        raise ResultError(f"{key}: not positive semi-definite (smallest eigenvalue {low:.3g})")


def _covariance(doc: dict) -> None:
    cal = doc.get("calibration")
    if not isinstance(cal, dict) or cal.get("covariance") is None:
        return
    names = cal.get("parameter_names")
    if names is None:
        names = ["alpha_deg", "beta_deg", "gamma_deg"]
    if len(set(names)) != len(names):
        raise ResultError("calibration.parameter_names: a name is given twice")
    C = _matrix(cal["covariance"], "calibration.covariance", len(names))
    _symmetric_psd(C, "calibration.covariance", names)


def _correlation(doc: dict) -> None:
    corr = doc.get("correlation")
    if not isinstance(corr, dict) or corr.get("matrix") is None:
        return
    names = corr.get("names")
    R = _matrix(corr["matrix"], "correlation.matrix", None if names is None else len(names),
                entries=Range(-1.0 - 1e-9, 1.0 + 1e-9))
    _symmetric_psd(R, "correlation.matrix", names)


def _angles_agree(doc: dict) -> None:
    cal = doc.get("calibration")
    if not isinstance(cal, dict):
        return
    top = [doc.get(k) for k in REQUIRED_V1]
    if all(v is None for v in top):
        return
    if any(v is None for v in top):
        missing = [k for k, v in zip(REQUIRED_V1, top) if v is None]
        raise ResultError(f"{', '.join(missing)}: missing beside the others (the file was edited)")
    block = cal["misalignment_deg"]
    if max(abs(float(a) - float(b)) for a, b in zip(top, block) if a is not None) > 1e-9:
        raise ResultError(f"alpha_deg, beta_deg, gamma_deg {tuple(top)} disagree with the calibration block's "
                          f"{tuple(block)}: the file was edited or mixed")


def _version(doc: dict) -> None:
    v = doc.get("result_version")
    if v == 2 and not isinstance(doc.get("calibration"), dict):
        raise ResultError("result_version 2 needs the calibration block (missing 'calibration')")


#: Rules between keys, each raising :class:`ResultError` naming the key.
RELATIONS: tuple[Callable[[dict], None], ...] = (_version, _covariance, _correlation, _angles_agree)


def check_result(doc: Any, *, source: str = "<memory>") -> dict:
    """``doc`` (a parsed result JSON) checked against :data:`SCHEMA` and :data:`RELATIONS`;
    returned as it is. Raises :class:`ResultError` ``"{source}: {key}: {why}"``."""
    if not isinstance(doc, dict):
        raise ResultError(f"not a usblcal result (a JSON object with a calibration block), "
                          f"got {_kind(doc)}", path=source)
    for path, rule in SCHEMA:
        for where, v in _at(doc, _split(path)):
            why = rule.problem(v)
            if why is not None:
                raise ResultError(f"{where}{'' if why.startswith('[') else ' '}{why}", path=source, key=where)
    required = REQUIRED_V2 if "calibration" in doc else REQUIRED_V1
    for key in required:
        if not _at(doc, _split(key)):
            raise ResultError(f"not a usblcal result (missing {key!r})", path=source)
    bad = _non_finite(doc)
    if bad is not None:
        raise ResultError(f"{bad[0]} must be a finite number, got {bad[1]!r} (a result never holds NaN "
                          "or Infinity)", path=source)
    try:
        for relation in RELATIONS:
            relation(doc)
    except ResultError as exc:
        raise ResultError(str(exc), path=source, key=exc.key) from None
    return doc


# ---- reading ----------------------------------------------------------------------------------

def json_depth(data: bytes, limit: int = MAX_DEPTH) -> int:
    """The deepest nesting of arrays and objects in the JSON text ``data`` (brackets inside
    strings not counted; a quote after an odd run of backslashes is escaped), counted in
    chunks with numpy, stopping at the first chunk that goes past ``limit``."""
    import numpy as np
    depth = deepest = 0
    quotes = 0                      # real quotes so far: odd inside a string
    run = 0                         # backslashes at the end of the previous chunk
    for k in range(0, len(data), _CHUNK):
        a = np.frombuffer(data, dtype=np.uint8, count=min(_CHUNK, len(data) - k), offset=k)
        bs = a == 0x5C
        last = np.maximum.accumulate(np.where(bs, -1, np.arange(a.size)))   # last non-backslash
        q = np.flatnonzero(a == 0x22)
        if q.size:
            before = np.where(q > 0, last[np.maximum(q - 1, 0)], -1)
            n_bs = np.where(q > 0, q - 1 - before, 0) + np.where(before < 0, run, 0)
            real = q[n_bs % 2 == 0]
        else:
            real = q
        opening = (a == 0x5B) | (a == 0x7B)
        closing = (a == 0x5D) | (a == 0x7D)
        b = np.flatnonzero(opening | closing)
        if b.size:
            inside = (np.searchsorted(real, b) + quotes) % 2 == 1
            b = b[~inside]
            step = np.where(opening[b], 1, -1)
            if step.size:
                levels = depth + np.cumsum(step, dtype=np.int64)
                deepest = max(deepest, int(levels.max()))
                depth = int(levels[-1])
        quotes += int(real.size)
        run = run + a.size if last[-1] < 0 else a.size - 1 - int(last[-1])
        if deepest > limit:
            break
    return deepest


_CHUNK = 1 << 22


def parse_json(data: bytes, *, source: str, what: str = "a result file", finite: bool = True) -> Any:
    """The bytes of a JSON input (a result, a verification, a conventions file) bounded
    (:data:`MAX_RESULT_BYTES`, :data:`MAX_DEPTH`, checked before ``json.loads`` recurses),
    decoded as UTF-8 and parsed; no NaN or infinity anywhere. Raises :class:`ResultError`
    naming ``source`` (``finite`` False: the caller checks finiteness itself)."""
    if len(data) > MAX_RESULT_BYTES:
        raise ResultError(f"{len(data):,} bytes, larger than {what} can be "
                          f"({MAX_RESULT_BYTES:,} bytes, docs/limits.md)", path=source)
    depth = json_depth(data)
    if depth > MAX_DEPTH:
        raise ResultError(f"nested more than {MAX_DEPTH} deep: not {what} of usblcal (docs/limits.md)", path=source)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ResultError(f"not UTF-8 text (byte {exc.start + 1})", path=source) from None
    try:
        doc = json.loads(text)
    except RecursionError:          # only text that is no JSON gets past the scan so deep
        raise ResultError(f"nested too deep: not {what} of usblcal (docs/limits.md)", path=source) from None
    except ValueError as exc:
        raise ResultError(f"not a JSON file ({printable(str(exc))})", path=source) from None
    bad = _non_finite(doc) if finite else None
    if bad is not None:
        raise ResultError(f"{bad[0]} must be a finite number, got {bad[1]!r} (usblcal never writes NaN "
                          "or Infinity)", path=source)
    return doc


def parse_result(data: bytes, *, source: str) -> dict:
    """The bytes of a result file, bounded and parsed (:func:`parse_json`), then checked
    (:func:`check_result`)."""
    return check_result(parse_json(data, source=source, finite=False), source=source)   # check_result: finite


def read_json(path: str | os.PathLike, *, what: str) -> Any:
    """A JSON input file other than a result (``what``: e.g. ``"a verification file"``),
    bounded and parsed as a result is (:func:`parse_json`); standard input for a path with a
    true ``is_stdin``."""
    stdin = bool(getattr(path, "is_stdin", False))
    return parse_json(_read_bytes(path), source="standard input" if stdin else str(path), what=what)


def _read_bytes(path: str | os.PathLike) -> bytes:
    if getattr(path, "is_stdin", False):
        stream = sys.stdin
        if stream is None or stream.isatty():
            raise ResultError("'-' reads the result from standard input, but standard input is a terminal: "
                              "pipe or redirect a result JSON in")
        raw = getattr(stream, "buffer", stream)
        data = raw.read(MAX_RESULT_BYTES + 1)
        return data.encode("utf-8") if isinstance(data, str) else data
    with open(path, "rb") as fh:
        return fh.read(MAX_RESULT_BYTES + 1)


_STDIN_CACHE: dict[tuple[int, str | None], bytes] = {}


def read_result(path: str | os.PathLike) -> dict:
    """The result JSON at ``path`` checked (:func:`parse_result`); a path with a true
    ``is_stdin`` (``cli._args.StdinPath``, the command line's ``-``) is standard input, read
    once per run (``usblcal._io.current_run_id``) and kept, so two readers in one run (verify
    reads the calibration and the result's keys) see the same bytes. Raises
    :class:`ResultError` (a ValueError) or OSError."""
    stdin = bool(getattr(path, "is_stdin", False))
    source = "standard input" if stdin else str(path)
    if stdin:
        from ._io import current_run_id
        key = (id(sys.stdin), current_run_id())
        if key not in _STDIN_CACHE:
            _STDIN_CACHE.clear()
            _STDIN_CACHE[key] = _read_bytes(path)
        data = _STDIN_CACHE[key]
    else:
        data = _read_bytes(path)
    return parse_result(data, source=source)
