"""One calibration: everything a fit solved, applied to fixes the same way by every consumer.

A :class:`Calibration` is what ``usblcal calibrate`` writes and what ``apply``, ``verify``,
``report``, export and the Python API read back: the misalignment (``C_bt``, transceiver ->
body, docs/conventions.md), the transponder, the lever arm, the range scale, the latency,
the sound-speed model of the fixes, the covariance with named parameters, the method, the
convention and where it came from (provenance). :meth:`Calibration.georeference` turns a
survey's fixes into transponder positions with all of it; nothing else re-implements that.

Frames: n = ENU grid (U up), b = (starboard, forward, up) at the GNSS antenna, t =
transceiver. Angles in degrees at this interface.

JSON: :meth:`Calibration.to_dict` is the ``calibration`` block of the result JSON
(docs/json-result.md, ``result_version`` 2); :meth:`Calibration.from_dict` also reads a
version-1 result (the top-level keys, no block).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field, replace
from datetime import UTC
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _check
from ._check import finite_or_none
from ._result import OLD_METHODS as _OLD_METHODS
from ._result import ResultError
from ._types import Vector
from .frames import CONVENTION, compose_misalignment, composition_jacobian, misalignment2C_bt
from .geometry import PositioningStats, georeference_survey, positioning_stats, shifted_by_latency
from .read.survey import Survey

if TYPE_CHECKING:
    from .correct.refraction import FixModel

__all__ = ["RESULT_VERSION", "Provenance", "Calibration", "CurrentAlignment", "ANGLE_NAMES"]

#: Version of the result JSON layout written by this usblcal (docs/json-result.md).
RESULT_VERSION = 2
#: The names of the three misalignment angles in ``parameter_names`` (output units: degrees).
ANGLE_NAMES = ("alpha_deg", "beta_deg", "gamma_deg")


@dataclass(frozen=True)
class Provenance:
    """Where a calibration came from: usblcal's version, the run id stamped on every output of
    the run that made it, the exact command (None from the Python API), the inputs by role
    (e.g. ``{"survey": "s.csv", "svp": "cast.csv"}``) and the UTC time it was made (ISO-8601)."""

    usblcal_version: str
    run_id: str | None = None
    command: str | None = None
    inputs: dict[str, str] = field(default_factory=dict)
    created_utc: str | None = None

    def to_dict(self) -> dict:
        """The provenance as plain JSON-able values (``created_utc``: ISO 8601, UTC)."""
        return {"usblcal_version": self.usblcal_version, "run_id": self.run_id, "command": self.command,
                "inputs": dict(self.inputs), "created_utc": self.created_utc}

    @classmethod
    def from_dict(cls, d: dict | None) -> Provenance:
        """The inverse of :meth:`to_dict`; missing keys (or ``d`` None) give the defaults."""
        d = d or {}
        return cls(usblcal_version=str(d.get("usblcal_version", "?")), run_id=d.get("run_id"),
                   command=d.get("command"), inputs={str(k): str(v) for k, v in (d.get("inputs") or {}).items()},
                   created_utc=d.get("created_utc"))

    @classmethod
    def now(cls, *, command: str | None = None, inputs: dict[str, str] | None = None) -> Provenance:
        """This usblcal, the current run's id (``usblcal._io.current_run_id``) and the time now."""
        from datetime import datetime

        from . import __version__
        from ._io import current_run_id
        return cls(usblcal_version=__version__, run_id=current_run_id(), command=command,
                   inputs={k: str(v) for k, v in (inputs or {}).items() if v is not None},
                   created_utc=datetime.now(UTC).isoformat(timespec="seconds"))


@dataclass(frozen=True)
class CurrentAlignment:
    """The alignment already entered in the USBL system when the survey was logged: the
    system applied it to every fix, so a calibration of those fixes is a residual.

    system: the key of the convention table it was given in (``report.export.VENDORS``,
    e.g. ``kongsberg``); values_deg: the values as given, {that system's angle name: deg};
    misalignment_deg: the same alignment in usblcal's convention (alpha, beta, gamma, deg),
    converted at the edge (``report.export.current_alignment``); source: where it was given
    (``--current-alignment``, a job file's ``[system]``). All zeros: the fixes are uncorrected."""

    system: str
    values_deg: dict[str, float]
    misalignment_deg: tuple[float, float, float]
    source: str = "given"

    def __post_init__(self) -> None:
        c = _check
        object.__setattr__(self, "misalignment_deg", c.vector("current misalignment_deg", self.misalignment_deg,
                                                              c.ANGLE_DEG))
        object.__setattr__(self, "values_deg", {str(k): _finite(v, f"current alignment {k}")
                                                for k, v in dict(self.values_deg).items()})

    @property
    def uncorrected(self) -> bool:
        """True when nothing is entered in the system (all zeros): the fixes are raw."""
        return all(v == 0.0 for v in self.misalignment_deg)

    def to_dict(self) -> dict:
        """The ``current_alignment`` of the calibration block (docs/json-result.md)."""
        return {"system": self.system, "values_deg": dict(self.values_deg),
                "misalignment_deg": list(self.misalignment_deg), "source": self.source}

    @classmethod
    def from_dict(cls, d: dict) -> CurrentAlignment:
        """The inverse of :meth:`to_dict`."""
        if not isinstance(d, dict):
            raise ValueError(f"current_alignment must be an object, got {d!r}")
        return cls(system=str(d["system"]), values_deg=dict(d["values_deg"]),
                   misalignment_deg=_check.triple([_finite(v, "current_alignment misalignment_deg")
                                                   for v in d["misalignment_deg"]], "current_alignment"),
                   source=str(d.get("source", "given")))


@dataclass(frozen=True)
class Calibration:
    """A USBL calibration (module docstring).

    misalignment_deg: (alpha, beta, gamma), C_bt = Rz(alpha) Rx(beta) Ry(gamma), degrees;
    transponder_n: (E, N, U) in the survey's grid, U up (None: not known to the calibration);
    lever_arm_b: antenna -> transceiver in b, m; range_scale: the fixes' ranges are divided
    by it (1: none); latency_s: the navigation and attitude are taken this long after each
    fix's stamp (0: none); fix_model: how the USBL formed its fixes through the water column
    (:class:`usblcal.correct.refraction.FixModel`, None: straight lines);
    parameter_names / covariance: the named parameters of ``covariance`` (P, P) in output
    units (deg, m, s; None: no covariance), ``covariance_source`` says how it was obtained;
    method: the estimator (``line-iterative`` or ``lsq``; ``seed-iterative`` is read as the first);
    convention: ``frames.CONVENTION``;
    current_alignment: what the USBL system held when the fixes were logged
    (:class:`CurrentAlignment`; None: not given, so the angles are a residual to compose with
    whatever the system holds, :meth:`composed`); grid: the survey's map grid (see the field).
    """

    misalignment_deg: tuple[float, float, float]
    transponder_n: tuple[float, float, float] | None
    lever_arm_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    range_scale: float = 1.0
    latency_s: float = 0.0
    fix_model: Any = None
    parameter_names: tuple[str, ...] = ANGLE_NAMES
    covariance: np.ndarray | None = None
    covariance_source: str = "none"
    method: str = "given"
    convention: str = CONVENTION
    provenance: Provenance = field(default_factory=lambda: Provenance.now())
    current_alignment: CurrentAlignment | None = None
    #: the survey's map grid the calibration was made in (the result JSON's ``grid`` block,
    #: ``usblcal.align.grid.SurveyGrid.describe``): ``transponder_n`` is in that grid, and
    #: fixes are georeferenced in true metres about the survey (None: the grid is taken as
    #: true metres)
    grid: dict | None = None

    def __post_init__(self) -> None:
        c = _check
        object.__setattr__(self, "misalignment_deg", c.vector("misalignment_deg", self.misalignment_deg, c.ANGLE_DEG))
        if self.transponder_n is not None:
            object.__setattr__(self, "transponder_n", c.vector("transponder_n", self.transponder_n, c.POSITION_N))
        object.__setattr__(self, "lever_arm_b", c.vector("lever_arm_b", self.lever_arm_b, c.LEVER_ARM_M))
        object.__setattr__(self, "range_scale", c.number("range_scale", self.range_scale, c.RANGE_SCALE))
        object.__setattr__(self, "latency_s", c.number("latency_s", self.latency_s, c.LATENCY_S))
        if self.convention != CONVENTION:
            raise ValueError(f"a calibration in convention {self.convention!r}; this usblcal reads {CONVENTION!r}")
        if self.covariance is not None:
            cov = np.asarray(self.covariance, dtype=float)
            P = len(self.parameter_names)
            if cov.shape != (P, P):
                raise ValueError(f"covariance must be ({P}, {P}) for parameters {list(self.parameter_names)}, "
                                 f"got shape {cov.shape}")
            object.__setattr__(self, "covariance", cov)
        if self.fix_model is not None:
            from .correct.refraction import FixModel
            if not isinstance(self.fix_model, FixModel):
                raise ValueError("fix_model must be a usblcal.correct.refraction.FixModel (or None)")

    # ------------------------------------------------------------------ values
    @property
    def C_bt(self) -> np.ndarray:
        """Transceiver -> body rotation (3, 3)."""
        return misalignment2C_bt(*self.misalignment_deg)

    @property
    def alpha_deg(self) -> float:
        return self.misalignment_deg[0]

    @property
    def beta_deg(self) -> float:
        return self.misalignment_deg[1]

    @property
    def gamma_deg(self) -> float:
        return self.misalignment_deg[2]

    def sigma(self, name: str) -> float | None:
        """1-sigma of parameter ``name`` (output units), None when there is no covariance or
        the parameter was not solved."""
        if self.covariance is None or name not in self.parameter_names:
            return None
        i = self.parameter_names.index(name)
        v = float(self.covariance[i, i])
        return math.sqrt(v) if math.isfinite(v) and v >= 0 else None

    def angle_covariance(self) -> np.ndarray | None:
        """(3, 3) covariance of (alpha, beta, gamma), deg^2, or None."""
        if self.covariance is None or not all(a in self.parameter_names for a in ANGLE_NAMES):
            return None
        ix = [self.parameter_names.index(a) for a in ANGLE_NAMES]
        return self.covariance[np.ix_(ix, ix)]

    def composed(self) -> Calibration:
        """The calibration of the raw fixes: the misalignment a system must hold, C_new = C_res
        C_cur (:func:`usblcal.frames.compose_misalignment`; this calibration's angles are the
        residual C_res on fixes the system had turned by ``current_alignment`` C_cur), with its
        covariance propagated through the composition (the current alignment is exact; the
        other parameters unchanged). ``current_alignment`` of the result is None: it applies to
        raw fixes. Refused without a current alignment."""
        cur = self.current_alignment
        if cur is None:
            raise ValueError("the current alignment of the system is not given: the angles are a residual to compose "
                             "with whatever the system holds (give it, e.g. --current-alignment heading=H,pitch=P,"
                             "roll=R --current-system apos; all zeros when the fixes were uncorrected)")
        new = compose_misalignment(self.misalignment_deg, cur.misalignment_deg)
        cov = self.covariance
        if cov is not None and all(a in self.parameter_names for a in ANGLE_NAMES):
            J = np.eye(len(self.parameter_names))
            ix = [self.parameter_names.index(a) for a in ANGLE_NAMES]
            J[np.ix_(ix, ix)] = composition_jacobian(self.misalignment_deg, cur.misalignment_deg)
            cov = J @ np.asarray(cov, dtype=float) @ J.T
        return replace(self, misalignment_deg=new, covariance=cov, current_alignment=None)

    def with_geometry(self, *, transponder_n: Vector | None = None, lever_arm_b: Vector | None = None) -> Calibration:
        """The same calibration about another transponder (E, N, U in n, m) or lever arm (x
        starboard, y forward, z up in b, m); given values win, None keeps this one's."""
        return replace(self, transponder_n=self.transponder_n if transponder_n is None else tuple(transponder_n),
                       lever_arm_b=self.lever_arm_b if lever_arm_b is None else tuple(lever_arm_b))

    def __repr__(self) -> str:
        a, b, g = self.misalignment_deg
        extra = []
        if self.range_scale != 1.0:
            extra.append(f"range_scale={self.range_scale:.6f}")
        if self.latency_s != 0.0:
            extra.append(f"latency_s={self.latency_s:.4f}")
        if self.fix_model is not None:
            extra.append("through a sound-velocity profile")
        if self.current_alignment is not None:
            extra.append(f"residual to the {self.current_alignment.system} alignment in the system")
        if self.grid is not None:
            extra.append(f"in grid {self.grid.get('crs')}, applied in true metres")
        return (f"Calibration({self.method}: alpha={a:.4f}, beta={b:.4f}, gamma={g:.4f} deg"
                + (", " + ", ".join(extra) if extra else "") + ")")

    # ------------------------------------------------------------ the map grid
    def survey_grid(self) -> Any:
        """The :class:`usblcal.align.grid.SurveyGrid` of ``grid`` (its local plane centred where
        the calibration's was), or None without a grid."""
        if self.grid is None:
            return None
        from .align.grid import SurveyGrid  # here: a calibration without a grid imports no pyproj
        g = self.grid
        return SurveyGrid.at(str(g["crs"]), float(g["centre_lat_deg"]), float(g["centre_lon_deg"]))

    def with_grid(self, crs: int | str | None, survey: Survey) -> Calibration:
        """This calibration with the map grid ``crs`` (EPSG code or ``EPSG:code``) of
        ``survey``'s positions and its transponder, the local plane about ``survey``
        (``--crs`` of apply, verify and report). ``crs`` None, or the grid it has already:
        unchanged. A calibration made in another grid is refused (ValueError)."""
        if crs is None:
            return self
        from .align.grid import SurveyGrid, grid_crs
        name = grid_crs(crs)[1]
        if self.grid is not None:
            if self.grid.get("crs") != name:
                raise ValueError(f"the calibration was made in grid {self.grid.get('crs')}, not {name}: its "
                                 f"transponder is in {self.grid.get('crs')}")
            return self
        return replace(self, grid=SurveyGrid.about(crs, survey.p_n[:, 0], survey.p_n[:, 1]).describe())

    def in_plane(self, survey: Survey) -> tuple[Calibration, Survey]:
        """(this calibration, ``survey``) in the local plane of ``grid``: the transponder and
        the survey's positions and headings in true metres about the survey
        (:meth:`usblcal.align.grid.SurveyGrid.survey_to_plane`), the calibration without a
        grid. Without a grid, or for a survey already in a plane (``meta["grid"]``): as given."""
        g = self.survey_grid()
        if g is None or "grid" in survey.meta:
            return self, survey
        T = None if self.transponder_n is None else _check.triple(g.to_plane(self.transponder_n))
        return replace(self, transponder_n=T, grid=None), g.survey_to_plane(survey)

    # ------------------------------------------------------------ applying it
    def georeference(self, survey: Survey, *, calibrated: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Transponder position of every fix of ``survey`` in n, (N, 3), and the mask (N,) of the
        fixes that have one, with the whole calibration: the latency shifts the navigation and
        attitude, the range scale divides the fixes, the fix model turns each fix into its
        straight-line equivalent (through the profile; needs ``transponder_n`` for its depth),
        then T_i = p_i + C_nb,i (l_b + C_bt r_i). ``calibrated=False``: the same fixes with no
        misalignment, scale, latency or profile applied (the "before" of a report).
        With a ``grid``, the fixes are georeferenced in true metres in its local plane and
        the positions given back in the grid (:meth:`in_plane`)."""
        g = self.survey_grid()
        if g is not None and "grid" not in survey.meta:
            cal, plane = self.in_plane(survey)
            P, ok = cal.georeference(plane, calibrated=calibrated)
            P = np.array(P, dtype=float)
            fin = np.isfinite(P).all(axis=1)
            P[fin] = g.to_grid(P[fin])
            return P, ok
        if not calibrated:
            P = georeference_survey(survey, self.lever_arm_b, None)
            return P, np.ones(len(survey), dtype=bool)
        s = shifted_by_latency(survey, self.latency_s) if self.latency_s else survey
        if self.range_scale != 1.0:
            s = replace(s, r_t=s.r_t / self.range_scale)
        ok = np.ones(len(survey), dtype=bool)
        if self.fix_model is not None:
            if self.transponder_n is None:
                raise ValueError("this calibration's fixes go through a sound-velocity profile, which needs the "
                                 "transponder's depth: give the transponder (--transponder E,N,U)")
            from .correct.refraction import straight_line_survey
            s, sl = straight_line_survey(self.fix_model, s, self.transponder_n, self.lever_arm_b, self.C_bt)
            ok = np.asarray(sl.ok, dtype=bool)
        return georeference_survey(s, self.lever_arm_b, self.C_bt), ok

    def positioning(self, survey: Survey, *, calibrated: bool = True, transponder_n: Vector | None = None,
                    mask: np.ndarray | None = None) -> PositioningStats:
        """Scatter of the fixes georeferenced with (or, ``calibrated=False``, without) this
        calibration about ``transponder_n`` (default the calibration's), over ``mask`` and the
        fixes that have a position. With a ``grid``: in true metres, in its local plane
        (``transponder_n`` given in the grid)."""
        g = self.survey_grid()
        if g is not None and "grid" not in survey.meta:
            cal, plane = self.in_plane(survey)
            T_p = None if transponder_n is None else _check.triple(g.to_plane(transponder_n))
            return cal.positioning(plane, calibrated=calibrated, transponder_n=T_p, mask=mask)
        T = self.transponder_n if transponder_n is None else tuple(transponder_n)
        if T is None:
            raise ValueError("positioning needs the transponder's position (--transponder E,N,U)")
        P, ok = self.georeference(survey, calibrated=calibrated)
        use = ok if mask is None else (ok & np.asarray(mask, dtype=bool))
        return positioning_stats(survey, T, self.lever_arm_b, positions_n=P, mask=use)

    # ------------------------------------------------------------------- JSON
    def to_dict(self) -> dict:
        """The ``calibration`` block of the result JSON (docs/json-result.md)."""
        cov = None if self.covariance is None else [[finite_or_none(v) for v in row] for row in self.covariance]
        return {
            "misalignment_deg": list(self.misalignment_deg),
            "transponder_n": None if self.transponder_n is None else list(self.transponder_n),
            "lever_arm_b": list(self.lever_arm_b), "range_scale": self.range_scale, "latency_s": self.latency_s,
            "sound_speed": None if self.fix_model is None else _fix_model_to_dict(self.fix_model),
            "parameter_names": list(self.parameter_names), "covariance": cov,
            "covariance_source": self.covariance_source, "method": self.method, "convention": self.convention,
            "provenance": self.provenance.to_dict(),
            # the alignment already in the system (docs/json-result.md); null: the angles are a residual
            "current_alignment": None if self.current_alignment is None else self.current_alignment.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "<memory>") -> Calibration:
        """From a result JSON object (version 2: its ``calibration`` block; version 1: the
        top-level keys). Refuses another convention, and angles, positions, scales or
        latencies that are not finite and plausible, naming ``source`` and the key."""
        if not isinstance(d, dict):
            raise ResultError("not a usblcal result (a JSON object with alpha_deg, beta_deg, gamma_deg)",
                              path=str(source))
        conv = d.get("convention", CONVENTION)
        if conv != CONVENTION:
            raise ResultError(f"written in convention {conv!r}, expected {CONVENTION!r}", path=str(source))
        try:
            cal = cls._from_result(d)
            grid = d.get("grid")
            return cal if grid is None else replace(cal, grid=_grid_block(grid))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            what = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            if isinstance(exc, KeyError):
                raise ResultError(f"not a usblcal result (missing {what!r})", path=str(source)) from None
            raise ResultError(str(what), path=str(source)) from None

    @classmethod
    def _from_result(cls, d: dict) -> Calibration:
        """The calibration of a result object (version 2: its block; version 1: the top level)."""
        if isinstance(d.get("calibration"), dict):
            cal = cls._from_block(d["calibration"])
            top = [d.get(k) for k in ANGLE_NAMES]
            if any(v is not None for v in top):       # the flat keys must say the same as the block
                vals = tuple(_finite(v, k) for k, v in zip(ANGLE_NAMES, top))
                if max(abs(a - b) for a, b in zip(vals, cal.misalignment_deg)) > 1e-9:
                    raise ValueError(f"alpha_deg, beta_deg, gamma_deg {vals} disagree with the calibration block's "
                                     f"{cal.misalignment_deg}: the file was edited or mixed")
            return cal
        return cls._from_v1(d)

    @classmethod
    def _from_block(cls, c: dict) -> Calibration:
        cov = c.get("covariance")
        return cls(misalignment_deg=_check.triple([_finite(v, "misalignment_deg") for v in c["misalignment_deg"]],
                                                    "misalignment_deg"),
                   transponder_n=None if c.get("transponder_n") is None else tuple(c["transponder_n"]),
                   lever_arm_b=tuple(c.get("lever_arm_b") or (0.0, 0.0, 0.0)),
                   range_scale=float(c.get("range_scale", 1.0)), latency_s=float(c.get("latency_s", 0.0)),
                   fix_model=_fix_model_from_dict(c.get("sound_speed")),
                   parameter_names=tuple(c.get("parameter_names") or ANGLE_NAMES),
                   covariance=None if cov is None else np.array([[math.nan if v is None else float(v) for v in row]
                                                                 for row in cov]),
                   covariance_source=str(c.get("covariance_source", "none")), method=_method(c.get("method", "?")),
                   convention=str(c.get("convention", CONVENTION)),
                   provenance=Provenance.from_dict(c.get("provenance")),
                   current_alignment=None if c.get("current_alignment") is None
                   else CurrentAlignment.from_dict(c["current_alignment"]))

    @classmethod
    def _from_v1(cls, d: dict) -> Calibration:
        """A version-1 result: the angles, transponder, lever arm and (least squares) range
        scale, latency, sigma and correlation at the top level."""
        angles = _check.triple([_finite(d[k], k) for k in ANGLE_NAMES])
        params = d.get("parameters") or {}
        names, cov, how = _v1_covariance(d)
        scale = d.get("range_scale", params.get("range_scale", 1.0))
        return cls(misalignment_deg=angles, transponder_n=None if d.get("transponder_n") is None else
                   tuple(d["transponder_n"]), lever_arm_b=tuple(d.get("lever_arm_b") or (0.0, 0.0, 0.0)),
                   range_scale=float(1.0 if scale is None else scale),
                   latency_s=float(d.get("latency_s", params.get("latency_s", 0.0)) or 0.0),
                   parameter_names=names, covariance=cov, covariance_source=how, method=_method(d.get("method", "?")),
                   provenance=Provenance(usblcal_version=str(d.get("usblcal_version", "?")), run_id=d.get("run_id")))

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> Calibration:
        """Read a result JSON written by ``usblcal calibrate --json``, checked at the edge
        against the result's schema (``usblcal._result.read_result``: size, depth, every
        documented key) before :meth:`from_dict`. A path with a true ``is_stdin`` (the
        command line's ``-``) is standard input."""
        from ._result import read_result
        d = read_result(path)
        return cls.from_dict(d, source="standard input" if getattr(path, "is_stdin", False) else str(path))

    # ------------------------------------------------------------- from fits
    @classmethod
    def from_line_result(cls, result: Any, *, fix_model: FixModel | None = None,
                         provenance: Provenance | None = None) -> Calibration:
        """From a :class:`~usblcal.estimate.line.LineMethodResult`: the mean over the lines used; its
        covariance is the sample covariance of those lines' estimates divided by their number
        (the covariance of the mean), None with fewer than two lines. (``result`` is typed
        ``Any``: this module does not import the estimators, docs/architecture.md.)"""
        used = [ln for ln in result.lines if ln.line in set(result.lines_used)]
        cov, how = None, "not available (one line only)"
        if len(used) >= 2:
            A = np.array([[ln.alpha_deg, ln.beta_deg, ln.gamma_deg] for ln in used])
            cov = np.cov(A, rowvar=False, ddof=1) / len(used)
            how = (f"standard error of the mean of {len(used)} line estimates "
                   "(between-line standard deviation / sqrt(lines))")
        return cls(misalignment_deg=(result.alpha_deg, result.beta_deg, result.gamma_deg),
                   transponder_n=result.transponder_n, lever_arm_b=result.lever_arm_b,
                   fix_model=fix_model, covariance=cov, covariance_source=how, method=result.method,
                   provenance=provenance or Provenance.now())

    @classmethod
    def from_seed_result(cls, result: Any, **kw: Any) -> Calibration:
        """Deprecated spelling of :meth:`from_line_result` (kept for one release)."""
        warnings.warn("Calibration.from_seed_result is deprecated: use Calibration.from_line_result",
                      DeprecationWarning, stacklevel=2)
        return cls.from_line_result(result, **kw)

    @classmethod
    def from_lsq_result(cls, result: Any, *, fix_model: FixModel | None = None,
                        provenance: Provenance | None = None) -> Calibration:
        """From a least-squares result (:class:`~usblcal.estimate.lsq.LsqResult`): the solved
        transponder, lever arm, range scale and latency, and the covariance of the free
        parameters (output units). (``result`` is typed ``Any``, as for :meth:`from_line_result`.)"""
        names = tuple(result.correlation_names)
        cov = np.asarray(result.covariance, dtype=float) if result.covariance is not None else None
        if cov is not None and cov.shape != (len(names), len(names)):
            names = tuple(result.parameters)
        return cls(misalignment_deg=(result.alpha_deg, result.beta_deg, result.gamma_deg),
                   transponder_n=tuple(result.transponder_n), lever_arm_b=tuple(result.lever_arm_b),
                   range_scale=float(result.range_scale), latency_s=float(result.latency_s), fix_model=fix_model,
                   parameter_names=names, covariance=cov,
                   covariance_source="least-squares 1-sigma (from the normal equations, scaled by the a-posteriori "
                                     "variance factor)",
                   method=result.method, provenance=provenance or Provenance.now())


def _method(value) -> str:
    """A result's ``method``, an old name read as the new one (``seed-iterative`` is ``line-iterative``)."""
    m = str(value)
    return _OLD_METHODS.get(m, m)


def _grid_block(g) -> dict:
    """The result's ``grid`` block, checked for what :meth:`Calibration.survey_grid` needs."""
    if not isinstance(g, dict) or not isinstance(g.get("crs"), str):
        raise ValueError(f"grid must be an object with its crs (docs/json-result.md), got {g!r}")
    for k, lim in (("centre_lat_deg", 90.0), ("centre_lon_deg", 180.0)):
        if abs(_finite(g.get(k), f"grid.{k}")) > lim:
            raise ValueError(f"grid.{k} {g[k]!r} is outside +-{lim:g} deg")
    return dict(g)


def _finite(v, name: str) -> float:
    if isinstance(v, (bool, str)) or v is None:
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return x


def _v1_covariance(d: dict) -> tuple[tuple[str, ...], np.ndarray | None, str]:
    """Names, covariance and its source from a version-1 result: least squares from
    ``sigma`` and ``correlation``; the line method from its lines (covariance of the mean)."""
    sigma = d.get("sigma")
    if isinstance(sigma, dict) and any(k in sigma for k in ANGLE_NAMES):
        corr = d.get("correlation") or {}
        names = tuple(corr.get("names") or [k for k in sigma])
        s = np.array([math.nan if sigma.get(k) is None else float(sigma[k]) for k in names])
        M = np.asarray(corr.get("matrix"), dtype=float) if corr.get("matrix") else np.eye(len(names))
        return names, M * np.outer(s, s), "least-squares 1-sigma (from the normal equations)"
    used = set(d.get("lines_used") or [ln.get("line") for ln in d.get("lines", [])])
    lines = [ln for ln in d.get("lines", []) if isinstance(ln, dict) and ln.get("line") in used]
    if len(lines) >= 2:
        A = np.array([[float(ln[k]) for k in ANGLE_NAMES] for ln in lines])
        return (ANGLE_NAMES, np.cov(A, rowvar=False, ddof=1) / len(lines),
                f"standard error of the mean of {len(lines)} line estimates (between-line standard deviation / "
                "sqrt(lines))")
    return ANGLE_NAMES, None, "not available (one line only)"


def _fix_model_to_dict(m) -> dict:
    """A FixModel with the samples its models traced through (the profile's ``modelled``
    form: itself, or thinned when it is long), so the result JSON alone applies it the same."""
    used = m.profile.modelled
    out = {**m.describe(), "uniform": m.profile.uniform, "depth_m": [float(v) for v in used.depth_m],
           "speed_mps": [float(v) for v in used.speed_mps]}
    if m.casts is not None:     # each cast with its samples, so apply and verify trace the same water in time
        out["casts"] = [{**c, "depth_m": [float(v) for v in p.modelled.depth_m],
                         "speed_mps": [float(v) for v in p.modelled.speed_mps]}
                        for c, p in zip(m.casts.describe(), m.casts.profiles)]
    return out


def _profile_of(d: dict, what: str):
    """The profile of a result's samples ``d["depth_m"]``, ``d["speed_mps"]`` (``what``: whose, for errors)."""
    if "depth_m" not in d or "speed_mps" not in d:
        raise ValueError(f"{what} has no profile samples (depth_m, speed_mps): the fix model cannot be applied")
    import polars as pl

    from .read.svp import SoundSpeedProfile, svp_from_frame
    prof = svp_from_frame(pl.DataFrame({"depth": [float(v) for v in d["depth_m"]],
                                        "speed": [float(v) for v in d["speed_mps"]]}),
                          source=str(d.get("profile", "<result JSON>")))
    if d.get("uniform"):
        prof = SoundSpeedProfile(prof.depth_m, prof.speed_mps, source=prof.source, meta={"uniform": True})
    return prof


def _fix_model_from_dict(d: dict | None):
    if not d:
        return None
    from .correct.refraction import FixModel
    prof = _profile_of(d, "sound_speed")
    casts = None
    if d.get("casts"):
        from .correct.timed import DEFAULT_TIME_BINS, TimedProfiles
        casts = TimedProfiles.of([(float(c["time_s"]), _profile_of(c, f"sound_speed.casts[{i}]"))
                                  for i, c in enumerate(d["casts"])],
                                 n_bins=int(d.get("time_bins", DEFAULT_TIME_BINS)))
    return FixModel(prof, casts=casts, usbl_sound_speed_mps=d.get("usbl_sound_speed_mps"),
                    extend_profile=bool(d.get("extend_profile")),
                    array_sound_speed_mps=d.get("array_sound_speed_mps"),
                    array_assumed_speed_mps=d.get("array_assumed_speed_mps"), raytraced=bool(d.get("fixes_raytraced")),
                    surface_height=float(d.get("surface_height", 0.0)))
