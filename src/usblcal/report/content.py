"""What the calibration report shows, decided apart from how it is drawn.

:func:`report_content` takes a result dict and, optionally, its survey and a verification,
and decides the report's content: the positioning before and after (the result's stored
figures, or computed from the survey), the calibration QC and verification checks (run
here on the survey when no verification is given), their verdicts and the limits each was
judged by. :mod:`.html` renders a :class:`ReportContent`; it computes nothing of its own
beyond the layout. See docs/report.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..calibration import Calibration
from ..read.survey import Survey
from ..verify.checks import VerifyThresholds
from ..verify.thresholds import CalibrationThresholds, from_mapping
from . import sections
from ._markup import block
from .alignment import mounting_view
from .job import JobInfo
from .limits import Limits

__all__ = ["ReportContent", "report_content"]


@dataclass
class ReportContent:
    """The decided content of one report (the input of :func:`usblcal.report.html.render_report`).

    result: the result dict shown; cal: it as a :class:`~usblcal.calibration.Calibration`;
    survey: the survey given (figures, data quality), or None; job: the job's metadata;
    thresholds, verify_thresholds: the limits of the calibration QC and of the spin and
    transit checks; before, after: the positioning dicts (None without a survey or stored
    figures) and pos_note how they were obtained; qc: the calibration QC checks (dicts);
    verification: the checks of a separate verification survey (None without one);
    verification_warnings: its warnings (or those of the checks run here); checks_run_here:
    the spin and transit checks were run on the calibration survey by the report itself;
    same_survey: why the verification given is the calibration survey (None when it is not); verdicts: the headline
    words of :func:`.sections.verdicts`; limits, verification_limits: how each limit is
    shown (:class:`.limits.Limits`); diagnostics: the ``figures`` of the diagnostics read
    after a calibration (:mod:`usblcal.verify.diagnostics`: stored in the result, or computed
    here on the survey), None without them."""

    result: dict
    cal: Calibration
    survey: Survey | None
    job: JobInfo
    thresholds: CalibrationThresholds
    verify_thresholds: VerifyThresholds
    before: dict | None
    after: dict | None
    pos_note: str
    qc: list[dict]
    verification: list[dict] | None
    verification_warnings: list[str] = field(default_factory=list)
    checks_run_here: bool = False
    same_survey: str | None = None
    verdicts: dict = field(default_factory=dict)
    limits: Limits | None = None
    verification_limits: Limits | None = None
    diagnostics: dict | None = None


def _positioning(stored: dict, survey: Survey | None, cal: Calibration) -> tuple[dict | None, dict | None, str]:
    """Before, after and how they were obtained: the result's stored positioning ``stored``
    when it is of this survey (or there is no survey), else computed here with the whole
    calibration."""
    if stored and (survey is None or (stored.get("before") or {}).get("n_fixes") == len(survey)):
        return (stored.get("before"), stored.get("after"),
                "as computed by the estimator when it made the calibration (stored in the result)")
    if survey is None:
        return None, None, ""
    note = ("computed here from the survey with the whole calibration (angles, transponder, lever arm"
            + (f", range scale {cal.range_scale:.5f}" if cal.range_scale != 1.0 else "")
            + (f", latency {cal.latency_s:.4f} s" if cal.latency_s else "")
            + (", the fixes through the sound-velocity profile" if cal.fix_model is not None else "")
            + "), over all fixes")
    return (cal.positioning(survey, calibrated=False).to_dict(), cal.positioning(survey).to_dict(), note)


def _diagnostics(result: dict, survey: Survey | None, cal: Calibration, thresholds: CalibrationThresholds
                 ) -> tuple[list[dict], dict | None]:
    """The diagnostics' QC rows and figures: the result's stored ``diagnostics`` (made by
    ``calibrate`` with its given values and tide table), else computed here on the survey
    (without a tide table or given values), else none."""
    stored = block(result, "diagnostics")
    rows = stored.get("checks")
    if isinstance(rows, list):
        return [r for r in rows if isinstance(r, dict)], block(stored, "figures") or None
    if survey is None or cal.transponder_n is None:
        return [], None
    from ..verify.diagnostics import diagnostics
    d = diagnostics(survey, cal, thresholds)
    return [c.to_dict() for c in d.checks], d.figures


def report_content(result: dict, survey: Survey | None = None, *, verification: dict | None = None,
                   run_checks: bool = True, job: JobInfo | dict | None = None,
                   thresholds: CalibrationThresholds | None = None,
                   verify_thresholds: VerifyThresholds | None = None) -> ReportContent:
    """Decide what the report of ``result`` shows (the arguments are those of
    :func:`usblcal.report.html.build_report`).

    Raises ValueError when a survey is given but the result has no transponder position."""
    from ..verify import calibration_checks, verify
    cal = Calibration.from_dict(result, source="the result")
    if survey is not None and cal.transponder_n is None:
        raise ValueError("the result has no transponder_n: give the transponder position")
    stored_th = block(result, "thresholds")
    thresholds = thresholds or from_mapping(CalibrationThresholds, stored_th.get("calibration"),
                                            "the result's thresholds.calibration")
    verify_thresholds = verify_thresholds or from_mapping(VerifyThresholds, stored_th.get("verify"),
                                                          "the result's thresholds.verify")
    if not isinstance(job, JobInfo):
        job = JobInfo.from_dict(job if job is not None else (result.get("job") or None), where="the result's job")
    stored = block(result, "positioning")
    before, after, pos_note = _positioning(stored, survey, cal)
    ver: list[dict] | None = None
    vwarn: list[str] = []
    auto = False
    same = verification.get("same_survey_as_calibration") if verification is not None else None
    separate = verification is not None and not same
    # calibration QC is of the calibration's own survey: the stored positioning, or the survey
    # given when it is that survey (not a separate verification survey)
    own = stored.get("after") if stored else (None if separate else after)
    limits = Limits.of(thresholds, verify_thresholds, block(stored_th, "set_by"))
    ver_limits = (Limits.of(None, verification.get("thresholds") if isinstance(verification.get("thresholds"), dict)
                            else {}, block(verification, "thresholds_set_by"), unknown="the verification run")
                  if verification is not None else limits)
    # the installation check judges the mounting (the new value when the current alignment is known)
    qc = [c.to_dict() for c in calibration_checks(mounting_view(result), own["sd_enu_m"] if own else None,
                                                  thresholds, own.get("mean_slant_range_m") if own else None)]
    # the diagnostics are of the calibration survey: never computed on a separate verification survey
    diag_rows, diag_figures = _diagnostics(result, None if separate else survey, cal, thresholds)
    qc += diag_rows
    if verification is not None:
        vwarn = list(verification.get("warnings", []))
        if same:
            # shown as QC, they keep the limits of the verification run that made them
            qc += [{**c, "source_shown": ver_limits.source(c)} for c in verification.get("checks", [])]
        else:
            ver = list(verification.get("checks", []))
    elif run_checks and survey is not None:
        v = verify(survey, cal, verify_thresholds)
        qc += [c.to_dict() for c in v.checks]
        vwarn = [w for w in v.warnings if not w.startswith("no spin station")]
        auto = True
    verdicts = sections.verdicts(qc, ver, why_not=None if not same else
                                 "the survey given as the verification is the calibration survey")
    return ReportContent(result=result, cal=cal, survey=survey, job=job, thresholds=thresholds,
                         verify_thresholds=verify_thresholds, before=before, after=after, pos_note=pos_note,
                         qc=qc, verification=ver, verification_warnings=vwarn, checks_run_here=auto,
                         same_survey=same, verdicts=verdicts, limits=limits, verification_limits=ver_limits,
                         diagnostics=diag_figures)
