"""Values to enter: the misalignment in each target system's sign convention.

usblcal's misalignment (conventions.md) is C_bt = Rz(alpha) Rx(beta) Ry(gamma), the
rotation from the transceiver frame t to the vessel frame b (x starboard, y forward, z
up): alpha about up (counter-clockwise seen from above, the opposite of a heading's
sense), beta about starboard (bow up +), gamma about forward (starboard down +).

Each target system is one :class:`VendorConvention` entry of :data:`VENDORS`, held as
data: the vendor's vessel axes written in ours (``axes_in_b``), the rotation order and
names of its three angles, per-angle signs, whether it wants the transceiver's
orientation or the inverse (the correction), the convention written out in words, and
whether the convention is confirmed, with the source. The conversion is exact (whole
rotations, not small-angle sign flips):

    C_v = M C_bt M^T        (M: rows are the vendor's axes resolved in b)
    C_v = R_a1(v1) R_a2(v2) R_a3(v3)   (the vendor's order, active right-handed rotations
                                         about the vendor's own axes)
    value_k = sign_k * v_k

and with ``inverse`` the decomposed matrix is C_v^T. A convention no public source settles
(docs/field-reference.md) is marked ``confirmed=False`` and the value is given under the stated assumption.

:meth:`VendorConvention.applied_rotation` is the other direction: the rotation a system
following the convention applies to its raw fixes when given values are entered. A
convention settled on the crew's own system by ``usblcal convention-check``
(:mod:`usblcal.report.conventions`) replaces the assumed entry through ``local=``: the row
is then marked "confirmed on this system (date, file)".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .vendors import VENDOR_ALIASES, VENDORS, VendorConvention, system_keys, vendor

__all__ = ["VendorConvention", "ExportRow", "VENDORS", "VENDOR_ALIASES", "DOUBLE_CORRECTION_WARNING", "vendor",
           "system_keys", "export_angles", "export_table", "export_text", "REQUIRE_DEG", "NOT_DETERMINED",
           "determination", "RESIDUAL_NOTE", "convention_of", "AFTER_ENTERING",
           "shown_systems"]

#: Shown with every export: a correction applied twice doubles the error.
DOUBLE_CORRECTION_WARNING = (
    "Enter the correction in ONE place only: either the USBL system (e.g. APOS transducer alignment) or the "
    "navigation software (e.g. Qinsy, NaviPac), never both. Applied in both, the misalignment is corrected twice "
    "and the positioning error doubles (with opposite-sign conventions, it can cancel or double without warning)."
)

#: The job's accuracy requirement by default (1-sigma, deg): the "estimated angle accuracy"
#: of a published APOS transducer-alignment report after calibration.
REQUIRE_DEG = 0.05
#: What a value the survey did not determine reads instead of a value to enter.
NOT_DETERMINED = "not determined by this survey: keep the current value"
#: What reveals a wrong value once it is entered (docs/verify.md): said with every value to enter.
AFTER_ENTERING = ("after entering, check it with usblcal verify on a new survey: a wrong pitch or roll moves each "
                  "heading's mean fixes of a spin over the transponder (about depth x error: 5.2 m per deg at 300 m); "
                  "a wrong heading separates the two sides of reciprocal lines (about 2.8 m per deg on +-160 m lines), "
                  "which a spin cannot see")
#: Said wherever the values are residuals (the current alignment of the system not given).
RESIDUAL_NOTE = ("these values are RESIDUALS, not values to enter: the fixes were already corrected by the alignment "
                 "entered in the USBL system, so they must be composed with whatever the system holds; give it "
                 "(--current-alignment heading=H,pitch=P,roll=R --current-system SYSTEM, or all zeros when the fixes "
                 "were uncorrected) to get the values to enter")


def determination(sigma_deg: float | None, require_deg: float) -> tuple[bool, str]:
    """(determined, reason) of one value with 1-sigma ``sigma_deg`` (None: unknown) against
    the requirement ``require_deg`` (1-sigma, deg): determined when the 1-sigma is known and at
    most the requirement."""
    if sigma_deg is None or not math.isfinite(sigma_deg):
        return False, (f"its 1-sigma is unknown (no covariance: one line only?), so it cannot be shown to meet the "
                       f"required {require_deg:g} deg")
    if sigma_deg > require_deg:
        return False, f"its 1-sigma {sigma_deg:.3f} deg exceeds the required {require_deg:g} deg"
    return True, f"its 1-sigma {sigma_deg:.3f} deg is within the required {require_deg:g} deg"



@dataclass
class ExportRow:
    """The values for one target system (degrees) and how sure we are of them.

    kind: ``new`` (the current alignment composed with the residual: values to enter),
    ``residual`` (the current alignment not given: not values to enter) or ``values`` (the
    angles as given to :func:`export_angles`). values_deg / sigma_deg: the new value (or the
    residual, or the angles) and its 1-sigma; current_deg, residual_deg: the current
    alignment and the residual in this system's convention (None when not known);
    offered / reasons: per angle, whether the survey determined it to ``require_deg``
    (None: no requirement applied) and why."""

    key: str
    system: str
    enter_where: str
    values_deg: dict[str, float]
    sigma_deg: dict[str, float | None]
    axes: str
    convention: str
    confirmed: bool
    source: str
    assumption: str = ""
    notes: list[str] = field(default_factory=list)
    #: set when the convention was confirmed on the crew's own system: {"date", "file", ...}
    confirmed_on: dict | None = None
    kind: str = "values"
    current_deg: dict[str, float] | None = None
    residual_deg: dict[str, float] | None = None
    offered: dict[str, bool] | None = None
    reasons: dict[str, str] = field(default_factory=dict)
    require_deg: float | None = None

    @property
    def status(self) -> str:
        """'confirmed on this system', 'confirmed' or 'UNCONFIRMED'."""
        return "confirmed on this system" if self.confirmed_on else ("confirmed" if self.confirmed else "UNCONFIRMED")

    def enter(self, name: str) -> float | None:
        """The value of angle ``name`` to enter, or None: the values are residuals, or the
        survey did not determine it (keep the current value)."""
        if self.kind == "residual" or (self.offered is not None and not self.offered.get(name, False)):
            return None
        return self.values_deg[name]

    def to_dict(self) -> dict:
        return {"key": self.key, "system": self.system, "enter_where": self.enter_where,
                "values_deg": self.values_deg, "sigma_deg": self.sigma_deg, "axes": self.axes,
                "convention": self.convention, "confirmed": self.confirmed, "status": self.status,
                "confirmed_on": self.confirmed_on, "source": self.source, "assumption": self.assumption,
                "notes": list(self.notes),
                # the current alignment, the residual and what to enter (docs/export.md)
                "kind": self.kind, "current_deg": self.current_deg, "residual_deg": self.residual_deg,
                "enter_deg": {n: self.enter(n) for n in self.values_deg}, "require_deg": self.require_deg,
                "determined": None if self.offered is None else
                {n: {"determined": self.offered[n], "reason": self.reasons.get(n, "")} for n in self.values_deg}}


def _jacobian(v: VendorConvention, x: np.ndarray, h: float = 1e-4) -> np.ndarray:
    J = np.empty((3, 3))
    for j in range(3):
        dx = np.zeros(3)
        dx[j] = h
        hi = np.array(list(v.convert(*(x + dx)).values()))
        lo = np.array(list(v.convert(*(x - dx)).values()))
        J[:, j] = (hi - lo) / (2 * h)
    return J


def export_angles(alpha_deg: float, beta_deg: float, gamma_deg: float, cov_deg2=None,
                  keys: list[str] | None = None, local: dict | None = None,
                  require_deg: float | None = None) -> list[ExportRow]:
    """The misalignment (usblcal's alpha, beta, gamma, degrees) for each target system
    (``keys``: these systems only, names or aliases, each system once; None: all).

    cov_deg2: optional 3x3 covariance of (alpha, beta, gamma) in deg^2; each system's
    1-sigma follows by first-order propagation through the exact conversion.
    local: {system key: :class:`~usblcal.report.conventions.LocalConvention`}, conventions
    confirmed on the crew's own system; they replace the assumed entries and the row says so.
    require_deg: the job's requirement (1-sigma, deg): each row says per angle whether its
    1-sigma meets it (:func:`determination`); None: no verdict.
    """
    x = np.array([alpha_deg, beta_deg, gamma_deg], dtype=float)
    cov = None if cov_deg2 is None else np.asarray(cov_deg2, dtype=float)
    local = local or {}
    rows = []
    for entry in VENDORS if keys is None else list({v.key: v for v in map(vendor, keys)}.values()):
        here = local.get(entry.key)
        v = entry if here is None else here.convention
        vals = v.convert(*x)
        vals = {n: vals[n] for n in entry.names}        # the system's usual order, whatever the composition
        if cov is not None and np.all(np.isfinite(cov)):
            J = _jacobian(v, x)
            sig = np.sqrt(np.clip(np.diag(J @ cov @ J.T), 0.0, None))
            sigma: dict[str, float | None] = {n: float(s) for n, s in zip(v.names, sig)}
        else:
            sigma = {n: None for n in v.names}
        sigma = {n: sigma[n] for n in entry.names}
        row = ExportRow(key=v.key, system=v.system, enter_where=v.enter_where, values_deg=vals,
                        sigma_deg=sigma, axes=v.axes, convention=v.convention, confirmed=v.confirmed,
                        source=v.source, assumption=v.assumption, require_deg=require_deg)
        if require_deg is not None:
            verdict = {n: determination(sigma[n], require_deg) for n in entry.names}
            row.offered = {n: ok for n, (ok, _) in verdict.items()}
            row.reasons = {n: why for n, (_, why) in verdict.items()}
        if here is not None:
            row.confirmed_on = here.stamp()
            if not here.matches(entry):
                row.notes.append(f"the convention confirmed on this system differs from the one usblcal assumed "
                                 f"({entry.convention}): these values follow the confirmed one")
        rows.append(row)
    return rows


def convention_of(key: str, local: dict | None = None) -> VendorConvention:
    """The convention of system ``key`` (or alias): the one confirmed on the crew's own
    system when ``local`` has it, else the entry of :data:`VENDORS`."""
    entry = vendor(key)
    here = (local or {}).get(entry.key)
    return entry if here is None else here.convention


def shown_systems(result: dict, systems: list[str] | None = None) -> list[str] | None:
    """The target systems to show (names or aliases): ``systems``, else the result's
    ``export_systems`` (the crew's own systems, ``calibrate --system``), else None (all)."""
    if systems:
        return list(systems)
    stored = result.get("export_systems") if isinstance(result, dict) else None
    return [str(k) for k in stored] if isinstance(stored, list) and stored else None


def export_table(calibration, *, keys: list[str] | None = None, local: dict | None = None,
                 require_deg: float | None = None, current=None) -> list[ExportRow]:
    """Export rows of a :class:`~usblcal.calibration.Calibration` (or a result dict, read as
    one), with sigmas when it has a covariance. A result dict's ``local_conventions`` (written
    by ``calibrate --conventions``) are used, ``local`` on top of them (see :func:`export_angles`).

    The calibration's angles are the residual on the fixes as logged. With its
    ``current_alignment`` (or ``current``, a :class:`~usblcal.calibration.CurrentAlignment`,
    over it) the rows are ``new``: the composition :meth:`Calibration.composed`, with the
    current alignment and the residual in each system's convention beside it; without one they
    are ``residual`` (not values to enter, :data:`RESIDUAL_NOTE`). require_deg: the job's
    requirement (default: the result's ``alignment.require_deg``, else :data:`REQUIRE_DEG`)."""
    from dataclasses import replace

    from ..calibration import Calibration
    cal = calibration if isinstance(calibration, Calibration) else Calibration.from_dict(calibration)
    if isinstance(calibration, dict):
        if calibration.get("local_conventions"):
            from .conventions import conventions_from_result
            local = {**conventions_from_result(calibration), **(local or {})}
        if require_deg is None and isinstance(calibration.get("alignment"), dict):
            require_deg = calibration["alignment"].get("require_deg")
    require_deg = REQUIRE_DEG if require_deg is None else float(require_deg)
    if current is not None:
        cal = replace(cal, current_alignment=current)
    cur = cal.current_alignment
    final = cal if cur is None else cal.composed()
    rows = export_angles(*final.misalignment_deg, final.angle_covariance(), keys=keys, local=local,
                         require_deg=require_deg)
    for row in rows:
        conv, names = convention_of(row.key, local), list(row.values_deg)
        residual = conv.convert(*cal.misalignment_deg)
        row.residual_deg = {n: residual[n] for n in names}
        row.kind = "residual" if cur is None else "new"
        if cur is not None:
            now = conv.convert(*cur.misalignment_deg)
            row.current_deg = {n: now[n] for n in names}
    return rows


def _values(r: ExportRow) -> str:
    return ", ".join(f"{n} {v:+.4f}" + ("" if r.sigma_deg.get(n) is None else f" ± {r.sigma_deg[n]:.4f}")
                     for n, v in r.values_deg.items())


def _angle_new(r: ExportRow, n: str) -> str:
    """One angle of a ``new`` row: current, residual, new with its 1-sigma, or not determined."""
    cur = "" if r.current_deg is None else f"current {r.current_deg[n]:+.4f}, "
    res = "" if r.residual_deg is None else f"residual {r.residual_deg[n]:+.4f}, "
    sig = r.sigma_deg.get(n)
    new = f"new {r.values_deg[n]:+.4f}" + ("" if sig is None else f" ± {sig:.4f}")
    if r.enter(n) is None:
        return f"{n}: {cur}{res}{new}: {NOT_DETERMINED.upper()} ({r.reasons.get(n, '')})"
    return f"{n}: {cur}{res}{new}: ENTER {r.values_deg[n]:+.4f}"


def _compact_new(r: ExportRow) -> str:
    parts = []
    for n, v in r.values_deg.items():
        sig = r.sigma_deg.get(n)
        was = "" if r.current_deg is None else f" (current {r.current_deg[n]:+.4f})"
        if r.enter(n) is None:
            parts.append(f"{n} KEEP CURRENT{was}, not determined"
                         + ("" if sig is None else f" (± {sig:.4f})"))
        else:
            parts.append(f"{n} {v:+.4f}" + ("" if sig is None else f" ± {sig:.4f}") + was)
    return ", ".join(parts)


def export_text(rows: list[ExportRow], *, compact: bool = False) -> str:
    """Plain-text 'values to enter' table for the terminal; ``compact``: one line per system
    (values and status; the conventions in words are in ``usblcal export``). Rows of kind
    ``residual`` are headed as residuals, not values to enter; in rows of kind ``new`` each
    angle shows the current value, the residual and the new value with its 1-sigma, and a value
    the survey did not determine reads :data:`NOT_DETERMINED` with the reason."""
    kind = rows[0].kind if rows else "values"
    if kind == "residual":
        out = ["Values to enter: NONE (the current alignment of the system is not given); the residuals in each "
               "system's convention (degrees; docs/export.md), NOT values to enter:",
               *([] if compact else ["NOTE: " + RESIDUAL_NOTE]), "WARNING: " + DOUBLE_CORRECTION_WARNING, ""]
    elif kind == "new":
        out = ["Values to enter (degrees; docs/export.md): the current alignment composed with the residual",
               "WARNING: " + DOUBLE_CORRECTION_WARNING, ""]
    else:
        out = ["Values to enter (degrees; docs/export.md)", "WARNING: " + DOUBLE_CORRECTION_WARNING, ""]
    for r in rows:
        status = r.status
        if r.confirmed_on:
            status += f" ({r.confirmed_on.get('date', '?')}, {r.confirmed_on.get('file', '?')})"
        if r.kind == "new" and not compact:
            out.append(f"{r.system:<30} [{status}]")
            out += [f"{'':<4}{_angle_new(r, n)}" for n in r.values_deg]
        elif r.kind == "new":
            out.append(f"{r.system:<30} {_compact_new(r)}   [{status}]")
        else:
            label = "residual " if r.kind == "residual" else ""
            out.append(f"{r.system:<30} {label}{_values(r)}   [{status}]")
        if compact:
            continue
        out.append(f"{'':<30} {r.convention}")
        if r.assumption:
            out.append(f"{'':<30} assumption: {r.assumption}")
        for note in r.notes:
            out.append(f"{'':<30} note: {note}")
    if kind == "new" and any(r.enter(n) is not None for r in rows for n in r.values_deg):
        out.append(("" if compact else "\n") + "CHECK: " + AFTER_ENTERING)
    if compact and any(not r.confirmed for r in rows):
        out.append("UNCONFIRMED: the convention is assumed (usblcal export RESULT.json says which); settle it on your "
                   "system with usblcal convention-check before entering the value")
    return "\n".join(out)
