"""Settle a target system's angle convention on the crew's own system (``usblcal convention-check``).

The crew logs one survey with the target system's alignment at zero and one or more with a
known deliberate offset entered in that system (e.g. roll +3, or heading +4, pitch +5,
roll +6 at once). usblcal fits each survey with its own estimator (frames of
conventions.md) and gets C_0 (zero) and C_i (offset i), the transceiver -> vessel rotation
each survey's fixes show. A system that takes the entered values as the transceiver's
orientation C_e and outputs ``C_e r_t`` in place of the raw fix r_t makes the fixes look as
if the transceiver were mounted with C_0 C_e^T, so

    A_i = C_i^T C_0        the rotation (b axes) the system applied in survey i

(docs/conventions.md, "Values entered in another system"). Each candidate convention
predicts A_i from the entered values (:meth:`~usblcal.report.export.VendorConvention.applied_rotation`);
the residual rotation vector rotvec(A_pred^T A_i) is compared with its covariance,
propagated from the fits' covariances (numerically, through the exact rotations; the zero
survey is shared, so the surveys' residuals are correlated and treated jointly).

The candidates (:func:`candidate_family`) are every convention of the form "the three
named angles are right-handed rotations about usblcal's starboard, forward and up axes,
each axis used once, each angle with its own sign, applied in one of the six orders" (288
conventions; a convention that wants the inverse, the correction, is the same family with
the order reversed and the signs flipped, so it is in it), and the system's own entry of
:data:`~usblcal.report.export.VENDORS` when that is not already one of them.

A convention is decided only when the best candidate fits (chi-square of the residuals
within the ``p_fit`` limit) and every other candidate's prediction differs from the best's
by at least ``k_sigma`` standard deviations (so noise would have to move the estimate by
k/2 sigma to choose a wrong one). Otherwise the check refuses and says what stays open and
how large an offset settles it: an angle's sign and axis need an offset of about
k * sigma / |axis difference| in that angle; the order of two angles needs one survey with
both offset by about sqrt(k * sigma) radians each (two orders differ by the product of the
angles).

The decided convention is saved as a local conventions file (:func:`write_conventions`,
format in docs/export.md) that ``usblcal export``, ``calibrate`` and ``report`` read with
``--conventions``: the system's row is then "confirmed on this system (date, file)".
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import itertools
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import _check
from .._io import write_json_atomic
from ..calibration import Calibration
from ..frames import C_bt2misalignment
from .vendors import VendorConvention, vendor

__all__ = ["CONVENTIONS_FORMAT", "K_SIGMA", "P_FIT", "OffsetSurvey", "ConventionCheck", "LocalConvention",
           "candidate_family", "describe", "check_convention", "write_conventions", "read_conventions",
           "conventions_from_result", "file_sha256"]

#: The "format" of a local conventions file.
CONVENTIONS_FORMAT = "usblcal-conventions-1"
#: Two candidates are told apart when their predictions differ by this many sigma.
K_SIGMA = 8.0
#: The best candidate must fit with a chi-square below its (1 - P_FIT) quantile.
P_FIT = 1e-4
#: A floor on the residual covariance (deg^2): noise-free fits are not infinitely sure.
_FLOOR_DEG2 = 1e-8

_AXES = {"X": ("starboard", np.array([1.0, 0.0, 0.0])), "Y": ("forward", np.array([0.0, 1.0, 0.0])),
         "Z": ("up", np.array([0.0, 0.0, 1.0]))}
_SENSE = {("X", 1): "bow up", ("X", -1): "bow down", ("Y", 1): "starboard down", ("Y", -1): "starboard up",
          ("Z", 1): "counter-clockwise seen from above", ("Z", -1): "clockwise seen from above"}
#: Fixed test values (deg) to tell whether two conventions are the same function.
_PROBES = ((7.0, -11.0, 13.0), (-3.0, 5.0, 17.0), (19.0, 2.0, -23.0))


def describe(c: VendorConvention) -> str:
    """A convention in words: what each entered angle does, and the order."""
    M = np.asarray(c.axes_in_b, dtype=float)
    seq = c.sequence.upper()
    parts = []
    for n, s, a in zip(c.names, c.signs, seq):
        u = M["XYZ".index(a)] * s
        k = int(np.argmax(np.abs(u)))
        if np.isclose(abs(u[k]), 1.0):
            letter, sign = "XYZ"[k], int(np.sign(u[k]))
            parts.append(f"{n} about {_AXES[letter][0]}, + {_SENSE[(letter, sign)]}")
        else:
            parts.append(f"{n} about the axis {np.round(u, 4).tolist()} (usblcal b)")
    order = list(c.names)[::-1] if c.inverse else list(c.names)
    how = ("the correction (vessel -> transceiver)" if c.inverse else "the transceiver's orientation "
           "(transceiver -> vessel)")
    return (f"the entered angles are {how}: {'; '.join(parts)}; "
            f"rotations composed {', then '.join(order)} (about the rotated axes)")


def _names3(values) -> tuple[str, str, str]:
    """Three angle names from a sequence of exactly three (the names of a convention)."""
    out = tuple(str(v) for v in values)
    if len(out) != 3:
        raise ValueError(f"a convention has three angle names, got {list(out)!r}")
    return out[0], out[1], out[2]


def _same(a: VendorConvention, b: VendorConvention) -> bool:
    if set(a.names) != set(b.names):
        return False
    for p in _PROBES:
        va = dict(zip(a.names, p))
        if not np.allclose(a.applied_rotation(va), b.applied_rotation(va), atol=1e-9):
            return False
    return True


def candidate_family(names: tuple[str, str, str] = ("heading", "pitch", "roll"), *, system: str = "candidate",
                     extra: tuple[VendorConvention, ...] = ()) -> list[VendorConvention]:
    """Every convention of the module docstring's family for these three angle names (288),
    plus each of ``extra`` that is not one of them."""
    out = []
    for order in itertools.permutations(names):
        for axes in itertools.permutations("XYZ"):
            for signs in itertools.product((1.0, -1.0), repeat=3):
                c = VendorConvention(key="candidate", system=system, enter_where="", axes="x starboard, y forward, "
                                     "z up (usblcal b)", convention="", axes_in_b=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                                                                  (0.0, 0.0, 1.0)),
                                     sequence="".join(axes), names=_names3(order),
                                     signs=_check.triple(signs, "signs"))
                out.append(c)
    for e in extra:
        if set(e.names) == set(names) and not any(_same(e, c) for c in out):
            out.append(e)
    return out


@dataclass
class OffsetSurvey:
    """One survey logged with ``entered`` ({angle name: degrees}, in the target system's
    names) entered in the target system; ``calibration``: usblcal's fit of it (a
    :class:`~usblcal.calibration.Calibration` with an angle covariance); ``label``: its file."""

    calibration: Calibration
    entered: dict[str, float]
    label: str = ""


def _cov(cal: Calibration, label: str) -> np.ndarray:
    cov = cal.angle_covariance()
    if cov is None or not np.all(np.isfinite(cov)):
        raise ValueError(f"{label}: the fit has no covariance of its angles ({cal.covariance_source}); the check "
                         "needs one to tell noise from a convention: log two or more lines, or fit with the least "
                         "squares (--method lsq)")
    return np.asarray(cov, dtype=float)


def _rotvec_deg(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation  # here: the command line's parser imports no scipy
    return np.degrees(Rotation.from_matrix(R).as_rotvec())


@dataclass
class ConventionCheck:
    """What :func:`check_convention` found (see the module docstring).

    decided: one convention is settled (``convention``); otherwise ``reasons`` say what stays
    open and the offsets that would settle it. ``applied``: per offset survey, the entered
    values, the rotation the system applied (rotation vector, deg, usblcal b axes) with its
    1-sigma, and, when decided, the applied values read in the decided convention.
    ``open``: the candidates not excluded (described), at most 12 shown.
    """

    system: str
    decided: bool
    convention: VendorConvention | None
    description: str
    matches_assumed: bool | None
    chi2: float
    chi2_limit: float
    dof: int
    k_sigma: float
    applied: list[dict]
    aspects: dict[str, str | None]
    reasons: list[str]
    open: list[str] = field(default_factory=list)
    n_candidates: int = 0

    def summary(self) -> str:
        name = vendor(self.system).system
        out = [f"Convention check of {name}: {self.n_candidates} candidate conventions, "
               f"{len(self.applied)} offset survey(s)"]
        for a in self.applied:
            entered = ", ".join(f"{k} {v:+g}" for k, v in a["entered_deg"].items())
            rv = ", ".join(f"{v:+.3f}" for v in a["rotation_vector_deg"])
            line = (f"  {a['label'] or 'offset'}: entered {entered}; the system applied a rotation of "
                    f"{a['angle_deg']:.3f} ± {a['sigma_deg']:.3f} deg (rotation vector stbd, fwd, up: {rv} deg)")
            if a.get("read_deg"):
                line += "; read in the decided convention: " + ", ".join(f"{k} {v:+.3f}" for k, v in
                                                                         a["read_deg"].items())
            out.append(line)
        for k, v in self.aspects.items():
            out.append(f"  {k}: {v if v else 'NOT DECIDED'}")
        if self.decided:
            out.append(f"DECIDED (best fit chi-square {self.chi2:.1f}, limit {self.chi2_limit:.1f} for {self.dof} "
                       f"degrees of freedom; every other candidate excluded by at least {self.k_sigma:g} sigma): "
                       f"{self.description}")
            if self.matches_assumed is not None:
                out.append("this is the convention usblcal assumed for " + name if self.matches_assumed else
                           f"this DIFFERS from the convention usblcal assumed for {name} "
                           f"({vendor(self.system).convention}): export with --conventions to use the confirmed one")
        else:
            out.append("NOT DECIDED: " + " ".join(self.reasons))
            if self.open:
                out.append(f"  candidates still open ({len(self.open)}" + (", 12 shown" if len(self.open) > 12 else "")
                           + "):")
                out += [f"    - {d}" for d in self.open[:12]]
        return "\n".join(out)

    def to_dict(self) -> dict:
        return {"system": self.system, "decided": self.decided,
                "convention": None if self.convention is None else self.convention.definition(),
                "description": self.description, "matches_assumed": self.matches_assumed, "chi2": self.chi2,
                "chi2_limit": self.chi2_limit, "dof": self.dof, "k_sigma": self.k_sigma, "applied": self.applied,
                "aspects": self.aspects, "reasons": self.reasons, "open": self.open,
                "n_candidates": self.n_candidates}


def _structure(c: VendorConvention) -> tuple[dict, list]:
    """({name: (axis letter, sign)}, order of application) of a family member."""
    M = np.asarray(c.axes_in_b, dtype=float)
    axis = {}
    for n, s, a in zip(c.names, c.signs, c.sequence.upper()):
        u = M["XYZ".index(a)] * s
        k = int(np.argmax(np.abs(u)))
        axis[n] = ("XYZ"[k], int(np.sign(u[k])))
    order = list(c.names)[::-1] if c.inverse else list(c.names)
    return axis, order


def check_convention(system: str, zero: Calibration, offsets: list[OffsetSurvey], *, k_sigma: float = K_SIGMA,
                     p_fit: float = P_FIT) -> ConventionCheck:
    """Which convention ``system`` (a key of :data:`~usblcal.report.export.VENDORS` or an
    alias) uses, from usblcal's fit of the survey logged at zero alignment (``zero``, a
    :class:`~usblcal.calibration.Calibration`) and of each survey in ``offsets``.
    Angles in degrees, rotations in usblcal's b axes (conventions.md)."""
    entry = vendor(system)
    if not offsets:
        raise ValueError("give at least one survey logged with a deliberate offset entered in the system")
    k_sigma = _check.number("k_sigma", k_sigma, _check.K_SIGMA)
    p_fit = _check.number("p_fit", p_fit, _check.Range(0.0, 1.0, lo_open=True, hi_open=True))
    names = entry.names
    for o in offsets:
        bad = sorted(set(o.entered) - set(names))
        if bad:
            raise ValueError(f"{o.label or 'offset survey'}: {entry.system} has no angle named "
                             f"{', '.join(map(repr, bad))}; its angles are {', '.join(names)}")
        if not all(math.isfinite(float(v)) for v in o.entered.values()):
            raise ValueError(f"{o.label or 'offset survey'}: the entered values must be finite numbers")
    cands = candidate_family(names, system=entry.system, extra=(entry,))
    m = len(offsets)
    x0 = np.array(zero.misalignment_deg, dtype=np.float64)
    xs = [np.array(o.calibration.misalignment_deg, dtype=np.float64) for o in offsets]
    covs = [_cov(zero, "the zero survey")] + [_cov(o.calibration, o.label or f"offset survey {i + 1}")
                                              for i, o in enumerate(offsets)]

    from ..frames import misalignment2C_bt

    def applied(x0v: np.ndarray, xiv: np.ndarray) -> np.ndarray:
        return misalignment2C_bt(*xiv).T @ misalignment2C_bt(*x0v)

    A_obs = [applied(x0, x) for x in xs]
    # Jacobian of the stacked perturbation rotvec(A_hat^T A(x)) with respect to (x0, x1..xm)
    h = 1e-3
    J = np.zeros((3 * m, 3 * (m + 1)))
    for p in range(m + 1):
        for j in range(3):
            d = np.zeros(3)
            d[j] = h
            for i in range(m):
                if p not in (0, i + 1):
                    continue
                hi = applied(x0 + d, xs[i]) if p == 0 else applied(x0, xs[i] + d)
                lo = applied(x0 - d, xs[i]) if p == 0 else applied(x0, xs[i] - d)
                J[3 * i:3 * i + 3, 3 * p + j] = (_rotvec_deg(A_obs[i].T @ hi) - _rotvec_deg(A_obs[i].T @ lo)) / (2 * h)
    P = np.zeros((3 * (m + 1), 3 * (m + 1)))
    for p, cov in enumerate(covs):
        P[3 * p:3 * p + 3, 3 * p:3 * p + 3] = cov
    S = J @ P @ J.T + _FLOOR_DEG2 * np.eye(3 * m)
    W = np.linalg.inv(S)
    preds = [[c.applied_rotation(o.entered) for o in offsets] for c in cands]

    def stacked(R_list, other):
        return np.concatenate([_rotvec_deg(a.T @ b) for a, b in zip(R_list, other)])

    chi = np.array([float(r @ W @ r) for r in (stacked(pr, A_obs) for pr in preds)])
    best = int(np.argmin(chi))
    from scipy.stats import chi2
    limit = float(chi2.ppf(1.0 - p_fit, 3 * m))
    sep = np.array([math.sqrt(max(float(d @ W @ d), 0.0)) for d in (stacked(preds[best], pr) for pr in preds)])
    keep = [i for i in range(len(cands)) if i == best or sep[i] < k_sigma or chi[i] <= limit]
    sig_each = [math.sqrt(float(np.max(np.linalg.eigvalsh(S[3 * i:3 * i + 3, 3 * i:3 * i + 3])))) for i in range(m)]
    sigma = max(sig_each)
    applied_rows: list[dict] = []
    for i, o in enumerate(offsets):
        rv = _rotvec_deg(A_obs[i])
        applied_rows.append({"label": o.label, "entered_deg": {k: float(v) for k, v in o.entered.items()},
                             "rotation_vector_deg": [float(v) for v in rv], "angle_deg": float(np.linalg.norm(rv)),
                             "sigma_deg": sig_each[i]})
    reasons: list[str] = []
    fits = chi[best] <= limit
    decided = fits and len(keep) == 1
    structures = {i: _structure(cands[i]) for i in keep if np.allclose(np.abs(np.asarray(cands[i].axes_in_b)).sum(1),
                                                                       1.0)}
    aspects: dict[str, str | None] = {}
    if not fits:
        rv_txt = ", ".join(f"{v:+.3f}" for v in applied_rows[0]["rotation_vector_deg"])
        reasons.append(f"no candidate convention explains the change between the surveys: the best, "
                       f"{describe(cands[best])}, leaves a chi-square of {chi[best]:.1f} (limit {limit:.1f} for "
                       f"{3 * m} degrees of freedom; the first offset survey shows a rotation vector of {rv_txt} deg). "
                       "Check the values entered and their names, that the offset was entered in "
                       f"{entry.system} and nowhere else, and that nothing else changed between the surveys (heading "
                       "reference, motion sensor, lever arm, sound speed, the transponder).")
    best_axis, best_order = _structure(cands[best]) if best in structures else ({}, [])
    untested: list[str] = []     # after the offsets that were entered but too small
    for n in names:
        seen = {structures[i][0][n] for i in structures}
        if fits and len(seen) == 1 and len(structures) == len(keep):
            a, s = next(iter(seen))
            aspects[n] = f"about {_AXES[a][0]}, + {_SENSE[(a, s)]}"
            continue
        aspects[n] = None
        if not fits:
            continue
        ub = _AXES[best_axis[n][0]][1] * best_axis[n][1]
        gaps = [float(np.linalg.norm(ub - _AXES[structures[i][0][n][0]][1] * structures[i][0][n][1]))
                for i in structures if structures[i][0][n] != best_axis[n]]
        need = k_sigma * sigma / (min(gaps) if gaps else 2.0)
        e_max = max(abs(float(o.entered.get(n, 0.0))) for o in offsets)
        if e_max == 0:
            untested.append(f"no survey has a {n} offset, so {n}'s axis and sign are open: log one with {n} "
                           f"offset by at least {need:.2f} deg.")
        else:
            reasons.append(f"the {n} offset entered ({e_max:g} deg) is too small for the noise (1-sigma of the "
                           f"applied rotation {sigma:.3f} deg): to tell {n}'s axis and sign it must be at least "
                           f"{need:.2f} deg ({k_sigma:g} sigma between the candidates).")
    reasons += untested
    pairs_open = []
    for a, b in itertools.combinations(names, 2):
        seen = {structures[i][1].index(a) < structures[i][1].index(b) for i in structures}
        if len(seen) > 1 or len(structures) != len(keep):
            pairs_open.append((a, b))
    if fits and best in structures:
        aspects["order"] = None if pairs_open else ", then ".join(best_order)
    else:
        aspects["order"] = None
    if fits and pairs_open:
        need = math.degrees(math.sqrt(k_sigma * math.radians(sigma)))
        txt = " and ".join(f"{a}/{b}" for a, b in pairs_open)
        reasons.append(f"the order in which the angles are applied ({txt}) cannot be told from these surveys "
                       f"(a single-angle offset looks the same in every order): log one survey with both angles of "
                       f"each pair offset by at least {need:.1f} deg (e.g. " +
                       ", ".join(f"{n} {need * (1 + 0.25 * j):+.1f}" for j, n in enumerate(names)) +
                       "; unequal values also tell the angles apart).")
    if fits and not decided and not reasons:
        reasons.append(f"{len(keep)} candidates predict the same within {k_sigma:g} sigma; log larger offsets.")
    conv = None
    matches = None
    if decided:
        cand = cands[best]
        conv = replace(entry, axes_in_b=cand.axes_in_b, sequence=cand.sequence, names=cand.names, signs=cand.signs,
                       inverse=cand.inverse, convention=describe(cand), confirmed=True, assumption="")
        matches = _same(conv, entry)
        for i, row in enumerate(applied_rows):
            alpha, beta, gamma = C_bt2misalignment(A_obs[i])
            row["read_deg"] = conv.convert(float(alpha), float(beta), float(gamma))
    return ConventionCheck(system=entry.key, decided=decided, convention=conv,
                           description=describe(cands[best]) if decided else "", matches_assumed=matches,
                           chi2=float(chi[best]), chi2_limit=limit, dof=3 * m, k_sigma=float(k_sigma),
                           applied=applied_rows, aspects=aspects, reasons=reasons,
                           open=[] if decided else [describe(cands[i]) for i in sorted(keep, key=lambda i: chi[i])],
                           n_candidates=len(cands))


# ------------------------------------------------------------------ the local conventions file


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class LocalConvention:
    """A convention confirmed on the crew's own system: the system's key, the convention (a
    :class:`~usblcal.report.export.VendorConvention` marked confirmed), the date, the file it
    was read from, and the check's record (inputs with hashes, evidence)."""

    key: str
    convention: VendorConvention
    date: str
    file: str = ""
    record: dict = field(default_factory=dict)

    def stamp(self) -> dict:
        """What an export row shows: {"date", "file", "checked_at"}."""
        return {"date": self.date, "file": self.file, "checked_at": self.record.get("checked_at")}

    def matches(self, entry: VendorConvention) -> bool:
        """Whether it is the same convention (function) as ``entry``."""
        return _same(self.convention, entry)

    @classmethod
    def from_check(cls, check: ConventionCheck, *, inputs: list[dict], command: str | None = None,
                   now: _dt.datetime | None = None) -> LocalConvention:
        """From a decided :class:`ConventionCheck`; ``inputs``: [{"role", "path", "sha256",
        "entered_deg"?}] of the surveys."""
        if not check.decided or check.convention is None:
            raise ValueError("the convention is not decided: nothing to save (" + " ".join(check.reasons) + ")")
        from .. import __version__
        now = now or _dt.datetime.now(_dt.UTC)
        rec = {"system": vendor(check.system).system, "checked_at": now.strftime("%Y-%m-%dT%H:%M:%SZ"),
               "usblcal_version": __version__, "command": command, "inputs": inputs,
               "description": check.description, "matches_assumed": check.matches_assumed,
               "evidence": {"chi2": check.chi2, "chi2_limit": check.chi2_limit, "dof": check.dof,
                            "k_sigma": check.k_sigma, "applied": check.applied}}
        return cls(key=check.system, convention=check.convention, date=now.strftime("%Y-%m-%d"), record=rec)

    def to_dict(self) -> dict:
        return {**self.record, "confirmed_on": self.date, "convention": self.convention.definition(),
                **({"file": self.file} if self.file else {})}

    @classmethod
    def from_dict(cls, key: str, d: dict, *, where: str, file: str = "") -> LocalConvention:
        """Read one system's entry; errors name ``where`` (file and key) and the field."""
        def bad(f, why):
            return ValueError(f"{where}.{f}: {why}")
        if not isinstance(d, dict):
            raise ValueError(f"{where}: must be an object, got {type(d).__name__}")
        try:
            entry = vendor(key)
        except KeyError as exc:
            raise ValueError(f"{where}: {exc.args[0]}") from None
        date = d.get("confirmed_on")
        try:
            _dt.date.fromisoformat(str(date))
        except ValueError:
            raise bad("confirmed_on", f"a date YYYY-MM-DD, got {date!r}") from None
        c = d.get("convention")
        if not isinstance(c, dict):
            raise bad("convention", "missing or not an object")
        try:
            M = np.asarray(c.get("axes_in_b"), dtype=float)
        except (TypeError, ValueError):
            raise bad("convention.axes_in_b", "3 rows of 3 numbers") from None
        if M.shape != (3, 3) or not np.all(np.isfinite(M)) or not np.allclose(M @ M.T, np.eye(3), atol=1e-9) \
                or not np.isclose(np.linalg.det(M), 1.0, atol=1e-9):
            raise bad("convention.axes_in_b", "must be a rotation (3 orthonormal rows, right-handed)")
        seq = c.get("sequence")
        if not isinstance(seq, str) or sorted(seq) != ["X", "Y", "Z"]:
            raise bad("convention.sequence", f"X, Y and Z once each (e.g. 'ZXY'), got {seq!r}")
        names = c.get("names")
        if not isinstance(names, list) or sorted(map(str, names)) != sorted(entry.names):
            raise bad("convention.names", f"{entry.system}'s angles {list(entry.names)} in some order, got {names!r}")
        signs = c.get("signs")
        if not isinstance(signs, list) or len(signs) != 3 or any(s not in (1, -1, 1.0, -1.0) or isinstance(s, bool)
                                                                 for s in signs):
            raise bad("convention.signs", f"three of +1 or -1, got {signs!r}")
        inverse = c.get("inverse", False)
        if not isinstance(inverse, bool):
            raise bad("convention.inverse", f"true or false, got {inverse!r}")
        stated = replace(entry, axes_in_b=tuple(map(tuple, M.tolist())), sequence=seq, names=_names3(names),
                         signs=_check.triple(signs, "signs"), inverse=inverse)
        conv = replace(stated, confirmed=True, assumption="", convention=describe(stated),
                       source=f"confirmed on this system ({date}, {file or d.get('file') or 'local conventions'})")
        rec = {k: v for k, v in d.items() if k not in ("convention", "confirmed_on", "file")}
        return cls(key=entry.key, convention=conv, date=str(date), file=file or str(d.get("file", "")), record=rec)


def write_conventions(path: str | os.PathLike, conventions: list[LocalConvention]) -> Path:
    """Write a local conventions file (JSON, docs/export.md) whole or not at all."""
    doc = {"format": CONVENTIONS_FORMAT, "systems": {c.key: {k: v for k, v in c.to_dict().items() if k != "file"}
                                                     for c in conventions}}
    return write_json_atomic(path, doc)


def read_conventions(path: str | os.PathLike) -> dict[str, LocalConvention]:
    """{system key: LocalConvention} of a local conventions file; a file that is not one is
    refused naming the file and the field."""
    from .._result import ResultError, read_json
    doc = read_json(path, what="a conventions file")
    if not isinstance(doc, dict) or doc.get("format") != CONVENTIONS_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ResultError(f"not a usblcal conventions file (format {got!r}, expected {CONVENTIONS_FORMAT!r}; "
                          "written by usblcal convention-check --save)", path=str(path))
    systems = doc.get("systems")
    if not isinstance(systems, dict) or not systems:
        raise ResultError("'systems' must be an object with at least one system", path=str(path))
    out = {}
    for key, d in systems.items():
        lc = LocalConvention.from_dict(key, d, where=f"{path}: systems.{key}", file=str(path))
        if lc.key in out:
            raise ResultError(f"systems.{key}: {lc.key} is given twice", path=str(path))
        out[lc.key] = lc
    return out


def conventions_from_result(result: dict) -> dict[str, LocalConvention]:
    """The ``local_conventions`` a result JSON carries (``calibrate --conventions``)."""
    block = result.get("local_conventions") or {}
    if not isinstance(block, dict):
        raise ValueError("the result's local_conventions must be an object {system: entry}")
    return {k: LocalConvention.from_dict(k, d, where=f"the result's local_conventions.{k}",
                                         file=str(d.get("file", "")) if isinstance(d, dict) else "")
            for k, d in block.items()}
