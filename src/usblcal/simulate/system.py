"""What a simulated USBL system and its navigation software output (frames of conventions.md).

A HiPAP, Ranger 2 or GAPS applies the alignment entered in it before it outputs a fix, and
usually levels the fix (head-up), rotates it north-up, or hands it to navigation software
that outputs the transponder's position. This module makes those outputs from a simulated
survey of raw fixes:

- :func:`alignment_values` reads ``"heading=H,pitch=P,roll=R"`` in a named system's
  convention (:data:`usblcal.report.export.VENDORS`);
- :func:`current_rotation` turns the values into the rotation the system applies (3x3, b axes);
- :func:`system_output` applies it to every fix (``C_e r_t``), as the system would;
- :func:`fixes_table` writes the survey table with the fixes in one output form
  (:data:`FIXES_FORMS`: raw, levelled, north-up, position).

usblcal's own convention names its angles alpha, beta, gamma (Chen's heading, pitch and roll
misalignment: alpha counter-clockwise seen from above, beta bow up, gamma starboard down);
``heading``, ``pitch`` and ``roll`` are taken as those names there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
import polars as pl

from .. import _check
from .._types import Vector
from ..frames import C_bt2misalignment, attitude2C_nb, georeference, misalignment2C_bt, raw2levelled, rot_z, rotate
from ..read.survey import Survey
from .names import FIXES_FORM_NAMES
from .survey import SimulatedSurvey, system_applies

__all__ = ["FIXES_FORMS", "USBLCAL_ALIASES", "alignment_values", "current_rotation", "system_output",
           "residual_misalignment", "fixes_table", "fix_columns", "FieldOutput", "field_output"]

#: The output forms of the fixes, and the columns each writes (besides time, line, the
#: antenna's position and the attitude).
FIXES_FORMS: dict[str, tuple[str, str, str]] = dict(zip(FIXES_FORM_NAMES, (
    ("x", "y", "z"), ("x", "y", "z"), ("fix_east", "fix_north", "fix_up"),
    ("fix_easting", "fix_northing", "fix_height"))))
#: In usblcal's own convention, the attitude-style names stand for Chen's alpha, beta, gamma.
USBLCAL_ALIASES = {"heading": "alpha", "pitch": "beta", "roll": "gamma"}


def _convention(system: str):
    from ..report.export import vendor  # here: importing simulate costs no report (nor scipy)
    try:
        return vendor(system)
    except KeyError as exc:
        raise ValueError(str(exc.args[0])) from None


def alignment_values(text: str | Mapping[str, float], system: str = "usblcal") -> dict[str, float]:
    """The alignment entered in ``system``: ``"heading=1.5,pitch=-0.2,roll=0.3"`` (or a mapping)
    -> {the system's angle name: degrees}; a name left out is 0. ValueError naming what is
    wrong (an unknown system or angle, a name given twice, a value that is not a number of
    degrees)."""
    c = _convention(system)
    aliases = USBLCAL_ALIASES if c.key == "usblcal" else None
    if isinstance(text, Mapping):
        text = ",".join(f"{k}={v}" for k, v in text.items())
    vals = _check.named_values(f"current alignment ({c.system})", text, c.names, _check.ANGLE_DEG, aliases)
    return {n: vals.get(n, 0.0) for n in c.names}


def current_rotation(values: str | Mapping[str, float], system: str = "usblcal") -> np.ndarray:
    """The rotation C_e (3x3, usblcal's b axes, transceiver -> vessel) that ``system`` applies to
    its raw fixes when ``values`` (see :func:`alignment_values`) are entered in it
    (``VendorConvention.applied_rotation``). For usblcal's own convention, C_e =
    ``misalignment2C_bt(alpha, beta, gamma)``."""
    return _convention(system).applied_rotation(alignment_values(values, system))


def system_output(survey: Survey, current_alignment: str | Mapping[str, float] | None,
                  system: str = "usblcal") -> Survey:
    """The survey as ``system`` outputs it with ``current_alignment`` entered: every raw fix r_t
    (t) becomes C_e r_t (:func:`current_rotation`; :func:`~usblcal.simulate.survey.system_applies`).
    A calibration of the output then measures the residual: the true misalignment C_bt
    composed with the entered one, C_bt C_e^T (:func:`residual_misalignment`). None: the
    survey unchanged.
    ``meta["current_alignment"]`` records the system and the values."""
    if current_alignment is None:
        return survey
    vals = alignment_values(current_alignment, system)
    c = _convention(system)
    out = system_applies(survey, c.applied_rotation(vals))
    return replace(out, meta={**out.meta, "current_alignment": {"system": c.key, "values_deg": vals}})


def residual_misalignment(misalignment_deg: Vector, current_alignment: str | Mapping[str, float] | None,
                          system: str = "usblcal") -> tuple[float, float, float]:
    """The misalignment (alpha, beta, gamma, deg; conventions.md) the fixes of
    :func:`system_output` show when the transceiver's true misalignment is ``misalignment_deg``:
    C_bt C_e^T, the residual a calibration of the system's output finds."""
    C_bt = misalignment2C_bt(*_check.vector("misalignment_deg", misalignment_deg, _check.ANGLE_DEG))
    C = C_bt if current_alignment is None else C_bt @ current_rotation(current_alignment, system).T
    a, b, g = C_bt2misalignment(C)
    return float(a), float(b), float(g)


def fix_columns(form: str) -> tuple[str, str, str]:
    """The three columns that hold the fixes in ``form`` (:data:`FIXES_FORMS`)."""
    return FIXES_FORMS[_check.choice("fixes form", form, FIXES_FORMS)]


def fixes_table(survey: Survey, form: str = "raw", lever_arm_b: Vector = (0.0, 0.0, 0.0)) -> pl.DataFrame:
    """The survey table with its fixes in ``form``:

    - ``raw``: x, y, z, the fix in the transceiver frame t (the survey table of docs/survey-table.md);
    - ``levelled``: x, y, z levelled head-up (``frames.raw2levelled``: pitch and roll removed;
      x starboard and y forward in the horizontal, z up); ``usblcal calibrate --levelled`` reads it;
    - ``north-up``: fix_east, fix_north, fix_up, the levelled fix rotated by the row's heading
      (grid east, grid north, up: the vector from the transceiver to the transponder in n);
    - ``position``: fix_easting, fix_northing, fix_height, the transponder's position in n (grid,
      U up) as navigation software computes it: p + C_nb (l + r), with the row's antenna
      position p and attitude and ``lever_arm_b`` l (b, m).

    Every form but ``raw`` adds a text column ``fix_form`` holding the form's name in each row,
    so a reader can tell."""
    cols = fix_columns(form)
    df = survey.to_frame()
    r = np.asarray(survey.r_t, dtype=float)
    if form == "raw":
        return df
    if form == "levelled":
        v = raw2levelled(r, survey.pitch, survey.roll)
    elif form == "north-up":
        v = rotate(rot_z(-np.asarray(survey.heading, dtype=float), degrees=True),
                   raw2levelled(r, survey.pitch, survey.roll))
    else:
        C_nb = attitude2C_nb(survey.heading, survey.pitch, survey.roll)
        v = georeference(survey.p_n, C_nb, r, _check.vector("lever arm", lever_arm_b, _check.LEVER_ARM_M))
    df = df.drop("x", "y", "z")
    return df.with_columns(*(pl.Series(c, v[:, k]) for k, c in enumerate(cols)),
                           pl.lit(form).alias("fix_form"))


@dataclass
class FieldOutput:
    """A simulated survey as the system and its navigation software output it.

    simulated: the survey of raw fixes and its truth; output: the survey with the current
    alignment applied (:func:`system_output`; still transceiver-frame vectors); fixes: the
    form of ``table`` (:data:`FIXES_FORMS`); table: the survey table to write; truth: the
    simulated truth plus ``fixes_form``, ``current_alignment`` (system and values, or None) and
    ``residual_deg`` (alpha, beta, gamma a calibration of the output finds)."""

    simulated: SimulatedSurvey
    output: Survey
    fixes: str
    table: pl.DataFrame
    truth: dict

    def __repr__(self) -> str:
        return f"FieldOutput({len(self.output)} fixes, {self.fixes} fixes, residual {self.truth['residual_deg']} deg)"


def field_output(sim: SimulatedSurvey, *, current_alignment: str | Mapping[str, float] | None = None,
                 system: str = "usblcal", fixes: str = "raw") -> FieldOutput:
    """What the crew records of ``sim``: its fixes with ``current_alignment`` (entered in
    ``system``'s convention; None: none) applied by the system, written in the form ``fixes``
    (the position form with the scenario's lever arm, as the navigation software is set up)."""
    fix_columns(fixes)
    out = system_output(sim.survey, current_alignment, system)
    lever = sim.truth["lever_arm_b"]
    mis = (sim.truth["alpha_deg"], sim.truth["beta_deg"], sim.truth["gamma_deg"])
    entered = out.meta.get("current_alignment")
    truth = {**sim.truth, "fixes_form": fixes, "current_alignment": entered,
             "residual_deg": list(residual_misalignment(mis, current_alignment, system))}
    return FieldOutput(simulated=sim, output=out, fixes=fixes, table=fixes_table(out, fixes, lever), truth=truth)
