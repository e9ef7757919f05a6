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

from ..frames import misalignment2C_bt

__all__ = ["VendorConvention", "ExportRow", "VENDORS", "VENDOR_ALIASES", "DOUBLE_CORRECTION_WARNING", "vendor",
           "system_keys", "export_angles", "export_table", "export_text", "shown_systems"]

#: Shown with every export: a correction applied twice doubles the error.
DOUBLE_CORRECTION_WARNING = (
    "Enter the correction in ONE place only: either the USBL system (e.g. APOS transducer alignment) or the "
    "navigation software (e.g. Qinsy, NaviPac), never both. Applied in both, the misalignment is corrected twice "
    "and the positioning error doubles (with opposite-sign conventions, it can cancel or double without warning)."
)

_B = np.eye(3)
_FRD = np.array([[0.0, 1.0, 0.0],    # X forward  = b's y
                 [1.0, 0.0, 0.0],    # Y starboard = b's x
                 [0.0, 0.0, -1.0]])  # Z down     = -b's z


@dataclass(frozen=True)
class VendorConvention:
    """One target system's angle convention, as data.

    axes_in_b: 3x3, row k is the vendor's k-th vessel axis resolved in usblcal's b.
    sequence: the vendor's rotation order as scipy intrinsic axes ("ZYX": R = Rz Ry Rx
    about the vendor's own axes); names: the angle name of each factor, in that order.
    signs: multiplied into each decomposed angle; inverse: decompose C_v^T (the vendor
    wants the rotation vessel -> transceiver, i.e. the correction) instead of C_v.
    """

    key: str
    system: str
    enter_where: str
    axes: str
    convention: str
    axes_in_b: tuple
    sequence: str
    names: tuple[str, str, str]
    signs: tuple[float, float, float] = (1.0, 1.0, 1.0)
    inverse: bool = False
    confirmed: bool = False
    source: str = ""
    assumption: str = ""

    def matrix(self, C_bt: np.ndarray) -> np.ndarray:
        """The rotation this system's three angles describe, in its own axes."""
        M = np.asarray(self.axes_in_b, dtype=float)
        C_v = M @ np.asarray(C_bt, dtype=float) @ M.T
        return C_v.T if self.inverse else C_v

    def convert(self, alpha_deg: float, beta_deg: float, gamma_deg: float) -> dict[str, float]:
        """usblcal's (alpha, beta, gamma) in degrees -> {angle name: value in degrees}."""
        C = self.matrix(misalignment2C_bt(alpha_deg, beta_deg, gamma_deg))
        from scipy.spatial.transform import Rotation  # here: building the command line imports no scipy
        v = Rotation.from_matrix(C).as_euler(self.sequence, degrees=True)
        return {n: float(s * x) + 0.0 for n, s, x in zip(self.names, self.signs, v)}

    def applied_rotation(self, values_deg: dict[str, float]) -> np.ndarray:
        """The rotation (3x3, usblcal's b axes) a system following this convention applies to
        its raw transceiver-frame fixes when ``values_deg`` ({angle name: degrees}; a name
        left out is 0) are entered: it takes them as C_bt and outputs ``C r_t``. The inverse
        of :meth:`convert`: ``applied_rotation(convert(a, b, g)) == misalignment2C_bt(a, b, g)``."""
        unknown = sorted(set(values_deg) - set(self.names))
        if unknown:
            raise ValueError(f"{self.system}: no angle named {', '.join(map(repr, unknown))}; its angles are "
                             f"{', '.join(self.names)}")
        x = [s * float(values_deg.get(n, 0.0)) for n, s in zip(self.names, self.signs)]
        from scipy.spatial.transform import Rotation
        R = Rotation.from_euler(self.sequence, x, degrees=True).as_matrix()
        M = np.asarray(self.axes_in_b, dtype=float)
        return M.T @ (R.T if self.inverse else R) @ M

    def definition(self) -> dict:
        """The convention as data (the local conventions file, docs/export.md)."""
        return {"axes_in_b": [list(map(float, r)) for r in self.axes_in_b], "sequence": self.sequence,
                "names": list(self.names), "signs": [float(x) for x in self.signs], "inverse": bool(self.inverse)}


_ORDER_HPR = ("heading", "pitch", "roll")
_ATTITUDE_STYLE = ("transceiver orientation in the vessel frame like a vessel attitude: heading + clockwise, "
                   "pitch + bow up, roll + starboard down, applied heading, then pitch, then roll")
_ATTITUDE_ASSUMED = ("assumed the attitude-sensor convention (heading clockwise +, pitch bow up +, roll starboard "
                     "down +) for the transceiver's orientation; ")

VENDORS: tuple[VendorConvention, ...] = (
    VendorConvention(
        key="usblcal", system="usblcal (this report)",
        enter_where="usblcal apply --calibration, or any tool reading usblcal's result JSON",
        axes="x starboard, y forward, z up (vessel frame b)",
        convention="C_bt = Rz(alpha) Rx(beta) Ry(gamma), transceiver -> vessel; alpha counter-clockwise about up "
                   "(opposite to heading's sense), beta bow up +, gamma starboard down +",
        axes_in_b=tuple(map(tuple, _B)), sequence="ZXY", names=("alpha", "beta", "gamma"),
        confirmed=True, source="conventions.md (usblcal's own definition)"),
    VendorConvention(
        key="kongsberg", system="Kongsberg APOS / HiPAP",
        enter_where="APOS: transducer alignment (roll, pitch, heading offsets of the transducer)",
        axes="X forward, Y starboard, Z down; heading-pitch-roll order",
        convention="transducer orientation in the vessel frame, C = Rz(heading) Ry(pitch) Rx(roll) about X forward, "
                   "Y starboard, Z down: heading + clockwise seen from above, pitch + bow up, roll + starboard down",
        axes_in_b=tuple(map(tuple, _FRD)), sequence="ZYX", names=_ORDER_HPR,
        confirmed=False,
        source="docs/field-reference.md: Kongsberg uses X forward, Y starboard, Z down with heading-pitch-roll "
               "order (axes and order confirmed)",
        assumption="no public source says whether APOS expects the transducer's orientation (transducer -> "
                   "vessel) or its inverse (the correction); the orientation is assumed"),
    VendorConvention(
        key="sonardyne", system="Sonardyne (Ranger 2 / CASIUS)",
        enter_where="Ranger 2: transceiver alignment (heading, pitch, roll) from the CASIUS result",
        axes="X starboard, Y forward, Z up (assumed); heading-pitch-roll order (assumed)",
        convention=_ATTITUDE_STYLE,
        axes_in_b=tuple(map(tuple, _B)), sequence="ZXY", names=_ORDER_HPR, signs=(-1.0, 1.0, 1.0),
        confirmed=False, source="none: no public source found gives Sonardyne's angle signs",
        assumption=_ATTITUDE_ASSUMED + "check against a CASIUS report before use"),
    VendorConvention(
        key="qinsy", system="QPS Qinsy",
        enter_where="Qinsy database setup: USBL system, transducer pitch/roll/heading correction",
        axes="as APOS, with every angle's sign reversed",
        convention="the APOS angles with opposite signs: heading + counter-clockwise, pitch + bow down, "
                   "roll + starboard up, in the APOS order (a correction, not the orientation)",
        axes_in_b=tuple(map(tuple, _FRD)), sequence="ZYX", names=_ORDER_HPR, signs=(-1.0, -1.0, -1.0),
        confirmed=False,
        source="docs/field-reference.md: Qinsy's signs are the opposite of APOS's (second-hand); Qinsy's sign "
               "conventions page gives heading + to starboard, pitch + bow up, roll + heeling to starboard for system "
               "offsets, without saying whether the USBL entry is the orientation or the correction",
        assumption="inherits the APOS entry's assumption (orientation, not correction) and takes 'opposite signs' "
                   "literally, angle by angle in the APOS order; if Qinsy wants the exact inverse rotation "
                   "instead, the values differ by products of the angles (0.02 deg at 1 deg, 0.16 deg at 3 deg; "
                   "docs/export.md)"),
    VendorConvention(
        key="eiva", system="EIVA NaviPac",
        enter_where="NaviPac Config: USBL/HPR transducer offsets, heading/pitch/roll correction",
        axes="X starboard, Y forward, Z up (Z up confirmed); angle signs assumed",
        convention=_ATTITUDE_STYLE,
        axes_in_b=tuple(map(tuple, _B)), sequence="ZXY", names=_ORDER_HPR, signs=(-1.0, 1.0, 1.0),
        confirmed=False,
        source="docs/field-reference.md: EIVA NaviPac uses Z up (NaviEdit Z down); the angle signs are not given",
        assumption=_ATTITUDE_ASSUMED + "check against NaviPac's documentation before use"),
)


#: Other names a crew uses for a system: the product (APOS, NaviPac) rather than the vendor.
VENDOR_ALIASES = {"apos": "kongsberg", "hipap": "kongsberg", "ranger": "sonardyne", "casius": "sonardyne",
                  "navipac": "eiva"}


def system_keys() -> list[str]:
    """Every name :func:`vendor` takes: the keys of :data:`VENDORS` and :data:`VENDOR_ALIASES`."""
    return [v.key for v in VENDORS] + list(VENDOR_ALIASES)


def vendor(key: str) -> VendorConvention:
    """The entry of :data:`VENDORS` with this key (or alias, :data:`VENDOR_ALIASES`; any case)."""
    k = VENDOR_ALIASES.get(str(key).lower(), str(key).lower())
    for v in VENDORS:
        if v.key == k:
            return v
    raise KeyError(f"unknown target system {key!r}; known: {', '.join(system_keys())}")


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
    (``keys``: these systems only, names or aliases, each system once; None: all).

    cov_deg2: optional 3x3 covariance of (alpha, beta, gamma) in deg^2; each system's
    1-sigma follows by first-order propagation through the exact conversion.
    local: {system key: :class:`~usblcal.report.conventions.LocalConvention`}, conventions
    confirmed on the crew's own system; they replace the assumed entries and the row says so.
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
                        source=v.source, assumption=v.assumption)
        if here is not None:
            row.confirmed_on = here.stamp()
            if not here.matches(entry):
                row.notes.append(f"the convention confirmed on this system differs from the one usblcal assumed "
                                 f"({entry.convention}): these values follow the confirmed one")
        rows.append(row)
    return rows


def shown_systems(result: dict, systems: list[str] | None = None) -> list[str] | None:
    """The target systems to show (names or aliases): ``systems``, else the result's
    ``export_systems`` (the crew's own systems, ``calibrate --system``), else None (all)."""
    if systems:
        return list(systems)
    stored = result.get("export_systems") if isinstance(result, dict) else None
    return [str(k) for k in stored] if isinstance(stored, list) and stored else None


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
