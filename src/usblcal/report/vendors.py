"""The target systems' angle conventions, as data: how each USBL or navigation system wants the
misalignment entered (:class:`VendorConvention`, the table :data:`VENDORS`, :func:`vendor`).

:mod:`usblcal.report.export` turns a calibration into the values to enter with these
entries, and :mod:`usblcal.report.conventions` checks one on the crew's own system; both
import them from here (``report.export`` re-exports them under their old names).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import misalignment2C_bt

__all__ = ["VendorConvention", "VENDORS", "VENDOR_ALIASES", "vendor", "system_keys"]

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

#: The target systems' angle conventions, as data (docs/export.md has the table).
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
        source="docs/field-reference.md: Qinsy's signs are reported to be the opposite of APOS's; Qinsy's sign "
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
