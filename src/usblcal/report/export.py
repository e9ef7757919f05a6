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

from dataclasses import dataclass, field

import numpy as np

from .vendors import VENDOR_ALIASES, VENDORS, VendorConvention, system_keys, vendor

__all__ = ["VendorConvention", "ExportRow", "VENDORS", "VENDOR_ALIASES", "DOUBLE_CORRECTION_WARNING", "vendor",
           "system_keys", "export_angles", "export_table", "export_text"]

#: Shown with every export: a correction applied twice doubles the error.
DOUBLE_CORRECTION_WARNING = (
    "Enter the correction in ONE place only: either the USBL system (e.g. APOS transducer alignment) or the "
    "navigation software (e.g. Qinsy, NaviPac), never both. Applied in both, the misalignment is corrected twice "
    "and the positioning error doubles (with opposite-sign conventions, it can cancel or double without warning)."
)


@dataclass
class ExportRow:
    """The values to enter into one target system (degrees) and how sure we are of them."""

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

    @property
    def status(self) -> str:
        """'confirmed on this system', 'confirmed' or 'UNCONFIRMED'."""
        return "confirmed on this system" if self.confirmed_on else ("confirmed" if self.confirmed else "UNCONFIRMED")

    def to_dict(self) -> dict:
        return {"key": self.key, "system": self.system, "enter_where": self.enter_where,
                "values_deg": self.values_deg, "sigma_deg": self.sigma_deg, "axes": self.axes,
                "convention": self.convention, "confirmed": self.confirmed, "status": self.status,
                "confirmed_on": self.confirmed_on, "source": self.source, "assumption": self.assumption,
                "notes": list(self.notes)}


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
                  keys: list[str] | None = None, local: dict | None = None) -> list[ExportRow]:
    """The misalignment (usblcal's alpha, beta, gamma, degrees) for each target system
    (``keys``: these systems only, names or aliases; None: all).

    cov_deg2: optional 3x3 covariance of (alpha, beta, gamma) in deg^2; each system's
    1-sigma follows by first-order propagation through the exact conversion.
    local: {system key: :class:`~usblcal.report.conventions.LocalConvention`}, conventions
    confirmed on the crew's own system; they replace the assumed entries and the row says so.
    """
    x = np.array([alpha_deg, beta_deg, gamma_deg], dtype=float)
    cov = None if cov_deg2 is None else np.asarray(cov_deg2, dtype=float)
    local = local or {}
    rows = []
    for entry in VENDORS if keys is None else [vendor(k) for k in keys]:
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
                        source=v.source, assumption=v.assumption)
        if here is not None:
            row.confirmed_on = here.stamp()
            if not here.matches(entry):
                row.notes.append(f"the convention confirmed on this system differs from the one usblcal assumed "
                                 f"({entry.convention}): these values follow the confirmed one")
        rows.append(row)
    return rows


def export_table(calibration, *, keys: list[str] | None = None, local: dict | None = None) -> list[ExportRow]:
    """Export rows of a :class:`~usblcal.calibration.Calibration` (or a result dict, read as
    one), with sigmas when it has a covariance. A result dict's ``local_conventions`` (written
    by ``calibrate --conventions``) are used, ``local`` on top of them (see :func:`export_angles`)."""
    from ..calibration import Calibration
    cal = calibration if isinstance(calibration, Calibration) else Calibration.from_dict(calibration)
    if isinstance(calibration, dict) and calibration.get("local_conventions"):
        from .conventions import conventions_from_result
        local = {**conventions_from_result(calibration), **(local or {})}
    return export_angles(*cal.misalignment_deg, cal.angle_covariance(), keys=keys, local=local)


def _values(r: ExportRow) -> str:
    return ", ".join(f"{n} {v:+.4f}" + ("" if r.sigma_deg.get(n) is None else f" ± {r.sigma_deg[n]:.4f}")
                     for n, v in r.values_deg.items())


def export_text(rows: list[ExportRow], *, compact: bool = False) -> str:
    """Plain-text 'values to enter' table for the terminal; ``compact``: one line per system
    (values and status; the conventions in words are in ``usblcal export``)."""
    out = ["Values to enter (degrees; docs/export.md)", "WARNING: " + DOUBLE_CORRECTION_WARNING, ""]
    for r in rows:
        status = r.status
        if r.confirmed_on:
            status += f" ({r.confirmed_on.get('date', '?')}, {r.confirmed_on.get('file', '?')})"
        out.append(f"{r.system:<30} {_values(r)}   [{status}]")
        if compact:
            continue
        out.append(f"{'':<30} {r.convention}")
        if r.assumption:
            out.append(f"{'':<30} assumption: {r.assumption}")
        for note in r.notes:
            out.append(f"{'':<30} note: {note}")
    if compact and any(not r.confirmed for r in rows):
        out.append("UNCONFIRMED: the convention is assumed (usblcal export RESULT.json says which); settle it on your "
                   "system with usblcal convention-check before entering the value")
    return "\n".join(out)
