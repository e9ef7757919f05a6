"""The report's job sections: job and equipment, the calibration record, sensor statistics,
sign-off, and the verdicts of the checks (docs/report.md).

What a client expects on a calibration report beside the numbers (the vendors' own reports
carry the same): who, where, with what and for whom; the first and last sample; samples
total and used; the transponder before and after with its standard deviations; DRMS,
2DRMS, the average range, the estimated angle accuracy and accuracy as % of slant range
before and after; the transducer offsets and alignment with their 1-sigma; the sensor
statistics; and a sign-off block. A field not given is printed "not given", a column the
survey does not have "not in the data": nothing is left out silently.

:func:`verdicts` is the one place the headline and the checks section take their words
and colours from, so the two cannot disagree: the checks run on the calibration survey are
**calibration QC**; **verification** is reported only for a separate survey.
"""

from __future__ import annotations

import datetime as _dt

from .._text import is_finite_number, number
from ..calibration import Calibration
from ._markup import block, e, table
from .job import NOT_GIVEN, JobInfo
from .limits import CHECK_LIMITS, Limits
from .summary import angle_accuracy, fix_accounting, sensor_statistics

__all__ = ["NOT_IN_DATA", "verdicts", "job_section", "record_section", "sensors_section", "signoff_section",
           "transponder_origin", "given_sigma", "Document", "document_section", "page_rules", "appendix_section",
           "READING_GUIDE"]

#: The revision of a report whose job gives none: its first issue.
FIRST_ISSUE = "0"

#: What the report prints for a figure the survey does not hold.
NOT_IN_DATA = "not in the data"


def _state(checks: list[dict]) -> str:
    """'pass' (every check passed), 'advisory' (only advisory checks failed), 'fail', 'none'."""
    if not checks:
        return "none"
    failed = [c for c in checks if not c.get("passed")]
    if not failed:
        return "pass"
    return "advisory" if all(c.get("advisory") for c in failed) else "fail"


_CLASS = {"pass": "pass", "advisory": "unconf", "fail": "fail", "none": "none"}


def verdicts(qc: list[dict], verification: list[dict] | None, why_not: str | None = None) -> dict:
    """{'qc': (text, css class), 'verification': (text, css class)} of the checks.

    qc: the checks on the calibration survey (calibration QC); verification: the checks of
    a separate survey (None: none was verified; ``why_not`` says why when it was given but
    is not separate). QC reads "Calibration QC: n of m passed", green when all passed, amber
    when only advisory checks failed (an installation check), red otherwise; verification
    "Verification: PASS" or "Verification: FAIL (n of m passed)", or "none" in grey."""
    n = sum(bool(c.get("passed")) for c in qc)
    st = _state(qc)
    qc_text = ("Calibration QC: no check could be run" if st == "none" else
               f"Calibration QC: {n} of {len(qc)} passed" + {"pass": "", "advisory": " (advisory only: see Checks)",
                                                             "fail": " (see Checks)"}[st])
    out = {"qc": (qc_text, _CLASS[st])}
    if verification is None:
        out["verification"] = ("Verification: none" + (f" ({why_not})" if why_not else
                                                      " (no separate verification survey was checked)"), "none")
    else:
        nv = sum(bool(c.get("passed")) for c in verification)
        ok = bool(verification) and nv == len(verification)
        text = (("Verification: PASS" if ok else "Verification: FAIL") + f" ({nv} of {len(verification)} passed)"
                if verification else "Verification: FAIL (nothing could be checked)")
        out["verification"] = (text, "pass" if ok else "fail")
    return out


def _rows(job: JobInfo, group: str) -> list[list]:
    return [[label, ("html", _given(text))] for _, label, text in job.rows(group)]


def _given(text: str) -> str:
    return f"<i class=small>{NOT_GIVEN}</i>" if text == NOT_GIVEN else e(text)


def _system(job: JobInfo, words: tuple[str, ...]) -> dict | None:
    """The first ``systems`` entry whose role names one of ``words`` (any case)."""
    return next((s for s in job.systems if any(w in s.get("role", "").lower() for w in words)), None)


_USBL, _TRANSPONDER = ("usbl", "transceiver"), ("transponder", "beacon", "responder")


def transponder_origin(result: dict, job: JobInfo, inputs: dict) -> tuple[str, str]:
    """(where the transponder position came from, its 1-sigma) in words: the job's fields
    when given, else what the result says (a box-in file, solved by least squares, given);
    ``inputs``: the calibration's provenance inputs."""
    settings = block(result, "settings")
    mode = settings.get("estimate_transponder")
    sig = block(result, "sigma")
    solved = [sig.get(f"transponder_{a}_m") for a in "enu"]
    if job.transponder_source is not None:
        src = job.transponder_source
    elif inputs.get("transponder_from"):
        src = f"box-in file {inputs['transponder_from']}" + (", then solved by the calibration" if mode in
                                                              ("free", "prior") else "")
    elif mode == "free":
        src = "solved by the calibration (least squares, free), started at the given position"
    elif mode == "prior":
        src = "solved by the calibration (least squares) with a prior about the given position"
    else:
        src = "given (surveyed), held fixed by the calibration"
    given = given_sigma(result)
    if job.transponder_sigma is not None:
        sd = job.transponder_sigma
    elif len(nums := [v for v in solved if isinstance(v, (int, float))]) == 3:
        sd = "E {:.3f}, N {:.3f}, U {:.3f} m (solved)".format(*nums)
    elif isinstance(settings.get("transponder_sigma"), list):
        sd = "E {:.3f}, N {:.3f}, U {:.3f} m (the prior)".format(*settings["transponder_sigma"])
    elif given is not None:
        sd = "E {:.3f}, N {:.3f}, U {:.3f} m (the box-in's)".format(*given)
    else:
        sd = NOT_GIVEN
    return src, sd


def given_sigma(result: dict) -> list[float] | None:
    """The 1-sigma (E, N, U, m) of the transponder position given to the calibration, when
    the result has it (``transponder_given_sigma``: from the box-in file it was read from)."""
    v = result.get("transponder_given_sigma")
    if isinstance(v, list) and len(v) == 3 and all(is_finite_number(x) for x in v):
        return [float(x) for x in v]
    return None


class Document:
    """What identifies the printed report: its document number (the run id of the result it
    certifies, else of the run writing it), revision (the job's ``revision``, else 0, the
    first issue), issue date and the running header's vessel and job."""

    def __init__(self, job: JobInfo, number: str | None, issued: str):
        self.number = number or "not recorded"
        self.revision = job.revision or FIRST_ISSUE
        self.revision_given = job.revision is not None
        self.issued = issued
        self.vessel = job.vessel or "vessel not given"
        self.job = " / ".join(v for v in (job.project, job.client) if v) or "job not given"


def document_section(doc: Document) -> str:
    """The document control block under the title: number, revision, issue date, vessel, job."""
    rows: list[list] = [["document number", ("html", f"<code>{e(doc.number)}</code>")],
                        ["revision", doc.revision + ("" if doc.revision_given else " (first issue)")],
                        ["issue date", doc.issued], ["vessel and job (project / client)",
                                                     f"{doc.vessel} \u2014 {doc.job}"]]
    return "<div id=document>" + table(["document control", ""], rows, left=2) + "</div>"


def _css_string(text: str) -> str:
    """``text`` as a CSS string literal (quotes, backslashes and line ends escaped)."""
    out = "".join(f"\\{ord(c):x} " if c in "\"\\\n\r<>" or ord(c) < 32 else c for c in str(text))
    return f'"{out}"'


def page_rules(doc: Document) -> str:
    """The print style sheet's page boxes: the running header (vessel and job; the document
    number and revision) and footer (issue date; page n of m) on every printed page."""
    box = "font:7.5pt Helvetica,Arial,sans-serif;color:#444"
    left = _css_string(f"{doc.vessel} \u2014 {doc.job}")
    right = _css_string(f"USBL calibration {doc.number} rev {doc.revision}")
    issued = _css_string(f"issued {doc.issued}")
    return ("@page{size:A4;margin:15mm;"
            f"@top-left{{content:{left};{box}}}@top-right{{content:{right};{box}}}"
            f"@bottom-left{{content:{issued};{box}}}"
            f'@bottom-right{{content:"page " counter(page) " of " counter(pages);{box}}}}}')


def job_section(result: dict, cal: Calibration, job: JobInfo, *, written: str, version: str,
                command: str | None = None) -> str:
    """Job and equipment: the job, the equipment (with the transponder's origin and the
    profile), conditions, geodesy and how the report was made. A USBL or transponder model
    or serial not given is taken from the ``systems`` entry whose role names it."""
    prov = cal.provenance
    inputs = dict(prov.inputs)
    src, sd = transponder_origin(result, job, inputs)
    usbl, tp = _system(job, _USBL), _system(job, _TRANSPONDER)
    derived = {"transponder_source": (src, "from the result"), "transponder_sigma": (sd, "from the result"),
               "svp_file": (inputs.get("svp") or "none used (no --svp)", "from the result"),
               "usbl_model": ((usbl or {}).get("model"), "from systems"),
               "usbl_serial": ((usbl or {}).get("serial"), "from systems"),
               "transponder_model": ((tp or {}).get("model"), "from systems"),
               "transponder_serial": ((tp or {}).get("serial"), "from systems")}
    eq = _rows(job, "equipment")
    for row, (k, _, text) in zip(eq, job.rows("equipment")):
        value, how = derived.get(k, (None, ""))
        if text == NOT_GIVEN and value is not None and value != NOT_GIVEN:
            row[1] = ("html", e(value) + f" <span class=small>({how})</span>")
    for s in job.systems:
        if s is not usbl and s is not tp:
            eq.append([s.get("role", "system"), " ".join(x for x in (s.get("model"), s.get("serial") and
                                                                      f"serial {s['serial']}", s.get("notes")) if x)])
    made: list[list] = [["report written", written], ["usblcal version of the report", version],
            ["command that wrote the report", ("html", f"<code>{e(command)}</code>" if command else
                                               "<i class=small>not recorded</i>")],
            ["usblcal version of the result", prov.usblcal_version],
            ["command that made the result", ("html", f"<code>{e(prov.command)}</code>" if prov.command else
                                              "<i class=small>not recorded (made from the Python API or an older "
                                              "usblcal)</i>")],
            ["result made", prov.created_utc or "not recorded"],
            ["job file", job.file or "none"]]
    extra: list[list] = [[k, v] for k, v in job.extra.items()]
    return ("<h2 id=job>Job and equipment</h2>"
            + "<h3>Job</h3>" + table(["", ""], _rows(job, "job"), left=2)
            + "<h3>Equipment</h3>" + table(["", ""], eq, left=2)
            + "<h3>Conditions</h3>" + table(["", ""], _rows(job, "conditions"), left=2)
            + "<h3>Geodesy</h3>" + table(["", ""], _rows(job, "geodesy"), left=2)
            + ("<h3>Further fields</h3>" + table(["", ""], extra, left=2) if extra else "")
            + "<h3>This report</h3>" + table(["", ""], made, left=2)
            + "<p class=small>Fields come from the job file's <code>[job]</code> table and the command's "
              "<code>--meta KEY=VALUE</code>; a field not given says so.</p>")


def _time(t: float, utc: bool) -> str:
    def iso(x):
        return _dt.datetime.fromtimestamp(x, _dt.UTC).strftime("%Y-%m-%d %H:%M:%S")
    if utc:
        return iso(t) + " UTC"
    if 1e8 < t < 4e9:        # seconds that read as an epoch (1973-2096): say so, but do not claim UTC
        return f"{t:.3f} s ({iso(t)} if these are UTC epoch seconds; the table does not say)"
    return f"{t:.3f} s (the table's own time scale)"


def record_section(result: dict, cal: Calibration, job: JobInfo, survey, before: dict | None,
                   after: dict | None) -> str:
    """The calibration record: samples, the transponder before and after, DRMS, the average
    range, the angle accuracy, the transducer offsets and alignment with their 1-sigma."""
    acc = fix_accounting(result)
    rows: list[list] = []
    if survey is not None and len(survey):
        rows += [["first sample", _time(float(survey.time[0]), survey.time_is_utc)],
                 ["last sample", _time(float(survey.time[-1]), survey.time_is_utc)]]
    else:
        rows += [["first sample", "not known without the survey"], ["last sample", "not known without the survey"]]
    if acc["total"]:
        pct = 100.0 * acc["used"] / acc["total"]
        rows.append(["samples used of total", f"{acc['used']} of {acc['total']} ({pct:.1f} %)"])
    elif survey is not None:
        rows.append(["samples used of total", f"{len(survey)} in the survey (the result does not say how many it "
                                              "used)"])
    else:
        rows.append(["samples used of total", "not in the result"])
    given = result.get("transponder_given")
    sig = block(result, "sigma")
    sd_after = [sig.get(f"transponder_{a}_m") for a in "enu"]
    tn = result.get("transponder_n") or []
    settings = block(result, "settings")
    prior = settings.get("transponder_sigma")
    boxin = given_sigma(result)
    sd_before = (f" ± {job.transponder_sigma}" if job.transponder_sigma is not None else
                 " ± " + ", ".join(number(v, 3) for v in prior) + " (the prior)" if isinstance(prior, list) and
                 len(prior) == 3 else " ± " + ", ".join(number(v, 3) for v in boxin) + " (the box-in's 1-sigma)"
                 if boxin is not None else " (1-sigma not given)")
    rows.append(["transponder before (E, N, U, m)", ", ".join(number(v, 3) for v in given) + sd_before
                 if isinstance(given, list) else "not recorded (the position given to the calibration)"])
    rows.append(["transponder after (E, N, U, m)", ", ".join(number(v, 3) for v in tn)
                 + (" ± " + ", ".join(number(v, 3) for v in sd_after)
                    if all(isinstance(v, (int, float)) for v in sd_after) else " (not solved: the position given)")])
    for label, key, dec in (("DRMS (m)", "drms_m", 3), ("2DRMS (m)", "two_drms_m", 3),
                            ("average slant range (m)", "mean_slant_range_m", 1)):
        rows.append([label, ("html", "before " + number((before or {}).get(key), dec) + " — after "
                             + number((after or {}).get(key), dec))])
    ab, aa = angle_accuracy(before), angle_accuracy(after)
    rows.append(["estimated angle accuracy (deg)", ("html", "before " + number((ab or {}).get("angle_deg"), 3)
                                                     + " — after " + number((aa or {}).get("angle_deg"), 3))])
    rows.append(["accuracy (% of slant range)", ("html", "before " + number((ab or {}).get("pct_of_slant_range"), 3)
                                                  + " — after " + number((aa or {}).get("pct_of_slant_range"), 3))])
    lx, ly, lz = cal.lever_arm_b
    ls = [sig.get(f"lever_{a}_m") for a in "xyz"]
    solved = all(isinstance(v, (int, float)) for v in ls)
    rows.append(["transducer offset forward, starboard, down (m)",
                 f"{ly:.3f}, {lx:.3f}, {-lz:.3f}" + (f" ± {ls[1]:.3f}, {ls[0]:.3f}, {ls[2]:.3f} (solved)" if solved
                                                     else " (given)")])
    al = block(result, "alignment")
    new, nsig = al.get("new_deg"), al.get("new_sigma_deg") or {}
    for label, k in (("roll alignment (deg)", "gamma_deg"), ("pitch alignment (deg)", "beta_deg"),
                     ("heading alignment (deg)", "alpha_deg")):
        s = cal.sigma(k)
        text = f"{float(result[k]):+.4f}" + ("" if s is None else f" ± {s:.4f} (1-sigma)")
        if isinstance(new, dict):           # the mounting: the current alignment composed with the residual
            ns = nsig.get(k[:-4])
            text = (f"{float(new[k[:-4]]):+.4f}" + ("" if ns is None else f" ± {ns:.4f} (1-sigma)")
                    + f"; residual {text}")
        elif al and not al.get("current_given"):
            text += " (a residual: the current alignment of the system is not given)"
        rows.append([label, text])
    return ("<h2 id=record>Calibration record</h2>" + table(["", ""], rows, left=2)
            + "<p class=small>DRMS about the known transponder (before: no calibration; after: with it). The angle "
              "accuracy is the angle the DRMS subtends at the average slant range, atan(DRMS / range); accuracy as "
              "% of slant range is 100 DRMS / range. Offsets: the lever arm from the GNSS antenna to the "
              "transceiver. Roll, pitch and heading alignment are usblcal's gamma, beta and alpha (the appendix "
              "gives their axes and signs); the values to enter per system are under Values to enter.</p>")


def sensors_section(survey) -> str:
    """Sensor statistics from the survey's columns; "not in the data" where it has none."""
    st = sensor_statistics(survey)

    def mmm(d, decimals=2):
        return (" / ".join(number(d[k], decimals) for k in ("min", "mean", "max"))
                + f" (SD {number(d['sd'], decimals)})")

    def note(key) -> str:
        return f" <span class=small>({e(st[key + '_note'])})</span>" if st.get(key + "_note") else ""

    def figure(key, decimals):
        return ("html", (e(mmm(st[key], decimals)) if st[key] else f"<i class=small>{NOT_IN_DATA}</i>") + note(key))
    rows = [["GNSS HDOP min / mean / max", figure("hdop", 2)],
            ["GNSS satellites min / mean / max", figure("satellites", 1)],
            ["antenna height min / mean / max (m)", mmm(st["antenna_height_m"], 3) if st["antenna_height_m"]
             else ("html", f"<i class=small>{NOT_IN_DATA}</i> <span class=small>(the table has no height "
                           "column: 0 assumed)</span>")],
            ["pitch min / mean / max (deg)", mmm(st["pitch_deg"])],
            ["roll min / mean / max (deg)", mmm(st["roll_deg"])],
            ["heading circular mean / SD (deg)", " / ".join(number(v, 1) for v in st["heading_deg"])]]
    return ("<h2 id=sensors>Sensor statistics</h2>" + table(["", ""], rows, left=2)
            + "<p class=small>HDOP and satellites come from a column of the survey table named <code>hdop</code> or "
              "<code>satellites</code> (also <code>SVs</code>, <code>sats</code>, <code>num_sats</code>, ...), in any "
              "case; decimal commas are read.</p>")


def signoff_section(job: JobInfo) -> str:
    """Sign-off: prepared by, checked by, client representative, each with the name and date
    given (or "not given") and a blank line to sign."""
    line = "<span style='display:inline-block;width:16em;border-bottom:1px solid #333'>&nbsp;</span>"
    rows = [[role, ("html", _given(job.text(name))), ("html", _given(job.text(date))), ("html", line)]
            for role, name, date in (("Prepared by", "prepared_by", "prepared_date"),
                                     ("Checked by", "checked_by", "checked_date"),
                                     ("Client representative", "client_rep", "client_rep_date"))]
    return "<h2 id=signoff>Sign-off</h2>" + table(["", "name", "date", "signature"], rows, left=4)


#: The appendix "How to read this report": (topic, what a reader needs to know), in words
#: that need neither usblcal's documents nor its code.
READING_GUIDE: tuple[tuple[str, str], ...] = (
    ("This document",
     "The document number is the run id of the calibration it reports. The same id is in the result file, so "
     "report and result can be matched. The revision starts at 0 (the first issue); a later issue of the same "
     "calibration keeps the number and raises the revision. Every printed page carries the vessel, the job, the "
     "document number, the revision, the issue date and its page number."),
    ("The angles",
     "The misalignment is the rotation from the transceiver's axes to the vessel's axes (x starboard, y "
     "forward, z up). Alpha turns about the vertical (counter-clockwise seen from above), beta about the "
     "athwartships axis (bow up positive) and gamma about the fore-aft axis (starboard down positive); they "
     "are applied in that order. Each target system uses its own axes and signs: the values to enter are the "
     "same rotation converted exactly to each system."),
    ("Enter them once",
     "Enter the correction in the USBL system or in the navigation software, never in both. A yellow row "
     "(a convention not confirmed) gives the value under the assumption stated in its row: check it on one "
     "known case first."),
    ("The line method (Chen 2013)",
     "The vessel runs straight lines over the transponder. For each line the track's course is fitted, the "
     "fixes are corrected for the heading's deviation from the course and for the cross-track offset, and the "
     "three angles are found by iteration. The result is the mean over the lines; its 1-sigma is the "
     "standard error of that mean (the lines' scatter over the square root of their number)."),
    ("Least squares",
     "All fixes are fitted at once, with the noise of the USBL stated in advance. The 1-sigma comes from the "
     "fit's covariance. The variance test says whether the residuals agree with the stated noise."),
    ("Positioning before and after",
     "Every fix is turned into a transponder position without and with the calibration. SD is the scatter "
     "about the mean position. Bias is the mean minus the known position. DRMS is the root mean square "
     "horizontal distance from the known position (bias included); 2DRMS is twice that. The angle accuracy is "
     "the angle the DRMS subtends at the mean slant range."),
    ("Calibration QC and verification",
     "Calibration QC checks the calibration on the survey that made it: quality control, not proof. "
     "Verification checks it on a separate survey, and only that is reported as PASS or FAIL. Green passed, "
     "red failed, amber is an advisory (a look at the mounting, not a failure), grey means none was run."),
    ("Spin and transit checks",
     "A spin is a station over the transponder turned through several headings: the calibrated fixes must "
     "stay within a circle of a share of the slant range, and each heading's mean close to the centre. "
     "Transit lines are run in opposite directions: their mean positions must agree."),
    ("Diagnostics",
     "Four checks follow the calibration QC. Is the noise alike in every heading sector and on every line? "
     "Noise of its own in one sector is often aeration under astern propulsion. Does each solved lever arm, "
     "range scale or face speed agree with its measured value, in sigmas? Does the GNSS height follow the "
     "tide (or, without a tide table, hold steady)? Do the angles refitted on each leg or hour agree? A step "
     "is a pole that moved or a transceiver that slipped. The noise and GNSS height checks are advisory."),
    ("The residual figures",
     "A residual is a calibrated position minus the known transponder. A sinusoid against heading is roll or "
     "pitch left over. A trend with slant range is a sound-speed or range-scale error. A step or drift in time "
     "is a clock, a latency or a transponder that moved. A trend with the offset over the depth is ray "
     "bending."),
    ("Words",
     "A fix is one USBL position of the transponder. A leg is a labelled part of the survey; a line is a leg "
     "run straight. The slant range is the distance from the transceiver to the transponder. The lever arm "
     "is the offset from the GNSS antenna to the transceiver. \"Not given\" marks a field the job did not "
     "fill; \"not in the data\" a figure the survey does not hold."),
)


def appendix_section(limits: Limits) -> str:
    """The appendix "How to read this report": :data:`READING_GUIDE` and every limit of the
    checks in force, with where it came from (:class:`usblcal.report.limits.Limits`)."""
    out = ["<section id=appendix><h2 id=how-to-read>Appendix: How to read this report</h2>"
           "<p>The sign-off follows this appendix.</p>"]
    out += [f"<h3>{e(topic)}</h3><p>{e(text)}</p>" for topic, text in READING_GUIDE]
    rows, seen = [], set()
    for check, (group, names) in CHECK_LIMITS.items():
        for n in names:
            if (group, n) in seen:
                continue
            seen.add((group, n))
            rows.append([check.split(":")[0], limit_words(n), limits.describe(group, n)])
    out.append("<h3>The limits</h3><p>Each limit of the checks, as used here. A default after IMCA S 017 is "
               "the practitioners' criterion as quoted in procedure notes; usblcal's own choices say so.</p>"
               + table(["check", "limit", "value and where it comes from"], rows, left=3))
    out.append("</section>")
    return "\n".join(out)


_LIMIT_WORDS = {
    "residual_sd_m": "residual SD of the calibrated fixes, length",
    "residual_sd_pct": "residual SD, share of the mean slant range (the larger limit applies)",
    "misalignment_deg": "largest misalignment angle before the mounting should be checked",
    "scale_min": "smallest range scale factor", "scale_max": "largest range scale factor",
    "spin_share_pct": "share of a spin's fixes that must lie within the circle",
    "spin_radius_pct": "radius of the spin circle, share of slant range",
    "surface_error_m": "allowance for the surface (GNSS, lever arm) error, added to the radius",
    "spin_heading_mean_pct": "largest offset of a heading's mean, share of slant range",
    "transit_agree_pct": "largest difference of the mean positions, share of slant range",
    "residual_variance_p_min": "smallest p-value of the test that the noise is alike in every group",
    "min_fixes_per_group": "fewest fixes of a heading sector, line or block tested",
    "solved_vs_given_sigmas": "largest difference of a solved value from the measured one, in sigmas",
    "gnss_height_drift_m_per_h": "largest drift of the GNSS height (less the tide), per hour",
    "gnss_height_sd_m": "largest spread of the GNSS height about its drift",
    "misalignment_constancy_p_min": "smallest p-value of the test that the angles per block agree",
}


def limit_words(name: str) -> str:
    """A threshold in a reader's words."""
    return _LIMIT_WORDS.get(name, name.replace("_", " "))
