"""The alignment already in the system, composed with the residual, and which values the survey determined.

A HiPAP, Ranger 2 or GAPS outputs fixes already turned by the alignment entered in it. A
calibration of those fixes is the **residual**: typing it in would replace the old alignment
by the residual. The value to enter is the composition of the two rotations, C_new = C_res
C_cur (:func:`usblcal.frames.compose_misalignment`, docs/conventions.md), never the sum of
their angles.

:func:`current_alignment` converts what the crew says the system holds, in that system's own
convention (the table of :mod:`usblcal.report.export`), to usblcal's at the edge.
:func:`determination` says, for one value and its 1-sigma, whether this survey determined it
to the job's requirement (:data:`REQUIRE_DEG`). :func:`alignment_block` is the result JSON's
``alignment`` block (docs/json-result.md): current (as given and in usblcal's convention),
residual, new and new's 1-sigma, and the verdict per angle; :func:`alignment_text` prints
the same side by side.
"""

from __future__ import annotations

from .. import _check
from ..calibration import Calibration, CurrentAlignment
from ..frames import C_bt2misalignment
from .export import NOT_DETERMINED, REQUIRE_DEG, RESIDUAL_NOTE, convention_of, determination, vendor

__all__ = ["current_alignment", "parse_alignment", "alignment_block", "alignment_text", "verdict_line",
           "mounting_view"]

_HPR = ("heading", "pitch", "roll")
_ABG = ("alpha", "beta", "gamma")


def parse_alignment(text: str) -> dict[str, float]:
    """``NAME=DEG,NAME=DEG,...`` -> {name: degrees} (names in lower case; which names a system
    takes is :func:`current_alignment`'s to check), or ValueError saying what is wrong
    (``usblcal._check.named_values``, the one NAME=VALUE reader)."""
    return _check.named_values("", str(text), None, _check.ANGLE_DEG)


def current_alignment(system: str, values_deg: dict[str, float], *, source: str = "given",
                      local: dict | None = None) -> CurrentAlignment:
    """The alignment ``values_deg`` ({angle name: deg}, the three angles of ``system``'s
    convention, e.g. heading, pitch, roll for ``apos``) entered in ``system`` (a key or alias of
    :data:`~usblcal.report.export.VENDORS`), in usblcal's convention too. Each of the system's
    three angles must be given (none is taken as 0 silently); all zeros may be named heading,
    pitch, roll in any system (zero is zero in every convention): the fixes are uncorrected.
    In usblcal's own convention heading, pitch, roll name alpha, beta, gamma (the angles about
    up, starboard and forward; alpha is counter-clockwise, the opposite of a heading's sense).
    ``local``: conventions confirmed on the crew's own systems (as for the export); the
    system's confirmed convention converts the values when it is there."""
    v = convention_of(system, local)
    vals = {str(k).lower(): float(x) for k, x in values_deg.items()}
    if vals and set(vals) == set(_HPR) and (v.names == _ABG or all(x == 0.0 for x in vals.values())):
        vals = {n: vals[h] for n, h in zip(v.names, _HPR)}
    unknown = sorted(set(vals) - set(v.names))
    missing = [n for n in v.names if n not in vals]
    if unknown or missing:
        raise ValueError(f"the current alignment in {v.system}'s convention needs its three angles "
                         f"{', '.join(v.names)}" + (f"; no angle named {', '.join(map(repr, unknown))}" if unknown
                                                    else "") + (f"; missing {', '.join(missing)}" if missing else ""))
    a, b, g = (round(float(x), 12) + 0.0 for x in C_bt2misalignment(v.applied_rotation(vals)))   # no "-0.0000"
    return CurrentAlignment(system=vendor(system).key, values_deg={n: vals[n] for n in v.names},
                            misalignment_deg=(a, b, g), source=source)


def _angles(x) -> dict[str, float]:
    return {n: float(v) + 0.0 for n, v in zip(("alpha", "beta", "gamma"), x)}      # + 0.0: no "-0.0000"


def _sigmas(cal: Calibration) -> dict[str, float | None]:
    return {n: cal.sigma(f"{n}_deg") for n in ("alpha", "beta", "gamma")}


def alignment_block(cal: Calibration, require_deg: float = REQUIRE_DEG) -> dict:
    """The result JSON's ``alignment`` block (docs/json-result.md) of ``cal``, whose angles
    are the residual on the fixes as logged and whose ``current_alignment`` is what the
    system held (None: not given, and the block says the angles are residuals)."""
    cur = cal.current_alignment
    out: dict = {"current_given": cur is not None, "require_deg": float(require_deg),
                 "current": None if cur is None else {"system": cur.system, "as_given_deg": dict(cur.values_deg),
                                                      "usblcal_deg": _angles(cur.misalignment_deg),
                                                      "source": cur.source},
                 "residual_deg": _angles(cal.misalignment_deg), "residual_sigma_deg": _sigmas(cal),
                 "new_deg": None, "new_sigma_deg": None}
    final = cal
    if cur is not None:
        final = cal.composed()
        out["new_deg"], out["new_sigma_deg"] = _angles(final.misalignment_deg), _sigmas(final)
    verdicts = {}
    for n, s in _sigmas(final).items():
        ok, why = determination(s, require_deg)
        verdicts[n] = {"determined": ok, "sigma_deg": s, "reason": why}
    out["determined"] = verdicts
    out["statement"] = ("values to enter: the composition of the current alignment and the residual" if cur
                        is not None else RESIDUAL_NOTE)
    return out


def alignment_text(block: dict) -> str:
    """The ``alignment`` block as text: current, residual and new side by side in usblcal's
    convention, with new's 1-sigma and whether the survey determined it."""
    res, sig = block["residual_deg"], block["residual_sigma_deg"]
    cur = block.get("current")
    if cur is None:
        lines = ["Alignment (usblcal's convention, deg): current alignment NOT GIVEN",
                 f"{'angle':<7} {'residual':>10} {'1-sigma':>8}  verdict"]
        for n in res:
            s = sig.get(n)
            d = block["determined"][n]
            lines.append(f"{n:<7} {res[n]:>+10.4f} {'-' if s is None else f'{s:.4f}':>8}  "
                         + ("determined" if d["determined"] else "not determined by this survey") + f" ({d['reason']})")
        lines.append("NOTE: " + RESIDUAL_NOTE)
        return "\n".join(lines)
    given = ", ".join(f"{k} {v:+g}" for k, v in cur["as_given_deg"].items())
    lines = [f"Alignment (usblcal's convention, deg): current as given in {vendor(cur['system']).system}: {given}",
             f"{'angle':<7} {'current':>10} {'residual':>10} {'new':>10} {'1-sigma':>8}  verdict"]
    new, nsig, c = block["new_deg"], block["new_sigma_deg"], cur["usblcal_deg"]
    for n in res:
        s = nsig.get(n)
        d = block["determined"][n]
        lines.append(f"{n:<7} {c[n]:>+10.4f} {res[n]:>+10.4f} {new[n]:>+10.4f} {'-' if s is None else f'{s:.4f}':>8}  "
                     + ("determined" if d["determined"] else NOT_DETERMINED) + f" ({d['reason']})")
    lines.append("new = the rotation of the residual composed with the current one (C_new = C_res C_cur), not the sum "
                 "of the angles")
    return "\n".join(lines)



def verdict_line(qc: list[dict], not_a_calibration: list[str], rows: list, current: CurrentAlignment | None
                 ) -> tuple[str, bool]:
    """(the one verdict line of ``usblcal calibrate``, whether calibration QC failed).

    qc: the calibration QC checks (``CheckResult.to_dict()``; an advisory failure does not
    fail it); not_a_calibration: the codes of the result checks that failed (docs/verify.md);
    rows: the export rows (:func:`~usblcal.report.export.export_table`); current: the current
    alignment (None: the values are residuals, nothing to enter)."""
    npass = sum(bool(c.get("passed")) for c in qc)
    failed = [str(c.get("check", "?")) for c in qc if not c.get("passed") and not c.get("advisory")]
    advisory = [str(c.get("check", "?")) for c in qc if not c.get("passed") and c.get("advisory")]
    if not_a_calibration:
        return (f"VERDICT: NOT A CALIBRATION ({', '.join(not_a_calibration)}): enter nothing", bool(failed))
    if failed:
        return f"VERDICT: calibration QC FAILED ({', '.join(failed)}): enter nothing", True
    qc_text = (f"calibration QC passed ({npass} of {len(qc)} checks passed"
               + (f"; only advisory failed: {', '.join(advisory)}" if advisory else "") + ")")
    if current is None:
        return (f"VERDICT: {qc_text}; the values are RESIDUALS (current alignment not given): enter nothing until "
                "it is given with --current-alignment", False)
    row = next((r for r in rows if r.key == current.system), rows[0] if rows else None)
    if row is None:
        return f"VERDICT: {qc_text}", False
    enter = [f"{n} {row.values_deg[n]:+.4f}" for n in row.values_deg if row.enter(n) is not None]
    keep = [n for n in row.values_deg if row.enter(n) is None]
    where = ("usblcal's convention (each system's values are above)" if row.key == "usblcal" else row.system)
    what = (f"enter in {where}: {', '.join(enter)}" if enter else f"enter nothing in {where}")
    if keep:
        what += f"; {', '.join(keep)}: {NOT_DETERMINED}"
    return f"VERDICT: {qc_text}; {what}", False


def mounting_view(result: dict) -> dict:
    """``result`` with the transceiver's mounting as its top-level angles (``alpha_deg``,
    ``beta_deg``, ``gamma_deg``): the new value of its ``alignment`` block when the current
    alignment is given (the residual alone says nothing of the mounting), else the result as
    it is. For the calibration QC's installation check."""
    new = (result.get("alignment") or {}).get("new_deg") if isinstance(result.get("alignment"), dict) else None
    if not isinstance(new, dict):
        return result
    return {**result, **{f"{k}_deg": float(new[k]) for k in ("alpha", "beta", "gamma")}}
