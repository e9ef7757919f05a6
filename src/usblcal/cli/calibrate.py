"""``usblcal calibrate SURVEY --transponder=E,N,U``: the line method (Chen 2013) on a line survey, or
with ``--method lsq`` the joint least squares (docs/least-squares.md)."""

from __future__ import annotations

import sys

from .. import _check
from ..estimate.line import OLD_METHODS, ROLL_FROM
from ..verify import CalibrationThresholds, SanityThresholds, VerifyThresholds
from ._alignment import (
    add_alignment_args,
    add_conventions_arg,
    add_system_arg,
    alignment_of,
    conventions_block,
    local_conventions,
    systems_of,
)
from ._args import (
    add_comment_arg,
    add_fit_args,
    add_fixes_args,
    add_limit_arg,
    add_pdf_arg,
    add_ping_columns_arg,
    add_table_args,
    add_transponder_args,
    hide_options,
    input_file,
    input_table,
    integer,
    lever_arm,
    number,
    output_file,
    output_text,
    ping_reading,
    read_table,
    thresholds_of,
)
from ._commands import add_command
from ._config import add_meta_arg, job_of
from ._errors import UsageError
from ._lsq import add_lsq_model_args, lsq_options
from ._output import print_warnings_and_write_json, shown, shown_input
from ._renamed import renamed_value
from ._sound import add_fix_model_args, add_sound_args, fix_model, read_profile
from ._survey import read_survey_of


def add_survey_args(p, transponder_from: bool = False, svp: bool = False) -> None:
    """The survey table and its geometry (calibrate, apply): SURVEY ('-': standard input),
    the transponder (E,N,U or E,N,D), the lever arm, the fixes' form (--fixes) and the reader's settings."""
    p.add_argument("survey", type=input_table, help="survey table, CSV or Parquet ('-': stdin)")
    add_transponder_args(p, required=True, transponder_from=transponder_from)
    if transponder_from:
        p.add_argument("--transponder-id", metavar="ID", help="which transponder of the box-in or pings")
    p.add_argument("--lever-arm", type=lever_arm, metavar="X,Y,Z",
                   help="antenna -> transceiver, body frame, m")
    add_comment_arg(p)
    tables = add_table_args(p, main="survey", svp=svp, title="the tables and the fixes' form (docs/survey-table.md)")
    add_fixes_args(p, group=tables)


#: What ``calibrate --help`` shows on its first line (argparse's would list every option).
USAGE = "usblcal calibrate SURVEY --transponder E,N,U --lever-arm X,Y,Z [options]"

#: calibrate's options that ``--help`` does not list (docs/cli.md lists them; they work).
HIDDEN = ("--svp-columns", "--ping-columns", "--usbl-array-sound-speed", "--svp-thin", "--sigma-heading",
          "--sigma-pitch-roll", "--sigma-gnss", "--loss-scale", "--sound-speed", "--comment-prefix", "--history",
          "--sigma-travel-time")


def register(sub):
    p = add_command(sub, __name__, usage=USAGE,
                    description="Estimate the transceiver's misalignment (docs/method.md).")
    add_survey_args(p, transponder_from=True, svp=True)
    p.add_argument("--json", type=output_text, metavar="OUT", help="write the result JSON ('-': stdout)")
    p.add_argument("--report", type=output_file, metavar="OUT.html", help="write the HTML report")
    p.add_argument("--tide", type=input_file, metavar="TIDE.csv", help="tide table: check the GNSS height")
    add_pdf_arg(p)
    add_meta_arg(p)
    m = p.add_argument_group("the method (docs/method.md)")
    m.add_argument("--method", choices=("line", "lsq"), default="line", type=renamed_value("--method", OLD_METHODS),
                   help="line (Chen 2013, default) or lsq")
    line_only = [m.add_argument("--roll-from", choices=ROLL_FROM, help="line: roll from mean X (default), Z, both"),
                 m.add_argument("--tol", type=number(_check.TOL_DEG), metavar="DEG",
                                help="line: stop below this step (0.001 deg)")]
    m.add_argument("--max-iter", type=integer(_check.ITERATIONS), default=50, metavar="N",
                   help="iterations per line or solve (default 50)")
    line_only.append(m.add_argument("--history", action="store_true", help="line: print each line's iterations"))
    a = add_alignment_args(p)
    add_conventions_arg(a)
    add_system_arg(a)
    g = p.add_argument_group("QC limits and checks (docs/verify.md; usblcal limits)")
    add_limit_arg(g, "calibrate")
    g.add_argument("--crs", type=integer(_check.Range(1024, 999999, integer=True)), metavar="EPSG",
                   help="the grid's EPSG: fit in true metres")
    g.add_argument("--heading-reference", choices=("grid", "true"),
                   help="headings are grid (default) or true")
    fix_group = p.add_argument_group("sound speed of the fixes (docs/sound-speed.md)")
    add_fix_model_args(fix_group)
    solve_face = fix_group.add_argument("--solve-array-sound-speed", action="store_true",
                                        help="lsq: solve the face speed (needs --svp)")
    lsq_only = add_lsq_args(p)._group_actions + add_ping_args(p)._group_actions + [solve_face]
    lsq_only = [a for a in lsq_only if not getattr(a, "replacement", None)]      # a former name: its option's dest
    p.set_defaults(_line_only=[(max(a.option_strings, key=len), a.dest, a.default) for a in line_only],
                   _lsq_only=[(max(a.option_strings, key=len), a.dest, a.default) for a in lsq_only
                              if a.dest not in ("method", "svp", "surface_height", "svp_thin", "svp_extend")])
    hide_options(p, HIDDEN)
    return p


def check_method_options(args) -> None:
    """Refuse an option of the other method given on the command line (it would be silently
    ignored). A setting of the other method that comes from the job file (``roll_from`` for a
    --method lsq run) is not used, and said once on stderr: one job file serves both methods."""
    lsq = getattr(args, "method", "line") == "lsq"
    from_job = {str(k).replace("-", "_") for k in getattr(args, "config_settings", None) or []}
    given, unused = [], []
    for opt, dest, default in getattr(args, "_line_only" if lsq else "_lsq_only", []):
        if getattr(args, dest, default) == default:
            continue
        if opt.lstrip("-").replace("-", "_") in from_job:
            setattr(args, dest, default)
            unused.append(opt.lstrip("-").replace("-", "_"))
        else:
            given.append(opt)
    if unused and not getattr(args, "quiet", False):
        print(f"usblcal calibrate: note: the job file's {', '.join(unused)} "
              f"{'applies' if len(unused) == 1 else 'apply'} to --method "
              f"{'line' if lsq else 'lsq'} only: not used by this --method {'lsq' if lsq else 'line'} run",
              file=sys.stderr)
    if given:
        if not lsq and "--pings" in given:
            raise UsageError("--pings needs --method lsq (the line method uses fixes only)")
        raise UsageError(f"{', '.join(given)}: only for --method {'line' if lsq else 'lsq'} "
                         f"(this run is --method {'lsq' if lsq else 'line'})")


def add_ping_args(p):
    """calibrate --method lsq --pings: travel times in the joint fit (docs/box-in.md); returns the group."""
    g = p.add_argument_group("travel times in the least squares (--pings; docs/box-in.md)")
    g.add_argument("--pings", type=input_file, metavar="PINGS", help="lsq: the transponder's pings (needs --svp)")
    add_ping_columns_arg(g)
    add_sound_args(g)
    return g


def ping_options(args, profile) -> dict:
    """JointCalibrator settings and data from the parsed options (empty without --pings);
    ``profile``: the one profile of --svp (None: none)."""
    if not getattr(args, "pings", None):
        return {}
    from ..read.pings import read_pings
    pings = read_table(read_pings, str(args.pings), args.pings, **ping_reading(args, main=False))
    return dict(pings=pings, svp=profile, surface_height=args.surface_height,
                transponder_id=args.transponder_id, sound_model=args.model, speed_mps=args.sound_speed,
                solve_travel_time_bias=args.solve_turnaround, bias_s=args.delay,
                solve_sound_speed_scale=args.solve_sound_speed_scale,
                sigma_travel_time_s=args.sigma_travel_time)


def resolve_transponder(args) -> tuple[float, float, float]:
    """--transponder E,N,U, or the position from --transponder-from BOXIN.json [--transponder-id]."""
    if getattr(args, "transponder_id", None) and not (getattr(args, "transponder_from", None)
                                                      or getattr(args, "pings", None)):
        raise UsageError("--transponder-id goes with --transponder-from or --pings")
    if getattr(args, "transponder_from", None):
        from ..estimate.boxin import load_boxin_fix
        args.transponder, args.transponder_given_sigma = load_boxin_fix(args.transponder_from, args.transponder_id)
        print(f"transponder {', '.join(f'{v:.3f}' for v in args.transponder)} from the box-in {args.transponder_from}")
    return args.transponder


def add_lsq_args(p):
    """Options of the joint least squares (``usblcal plan`` takes its model options); returns the group."""
    g = p.add_argument_group("joint least squares (--method lsq; docs/least-squares.md)")
    add_lsq_model_args(g)
    g.add_argument("--no-ship-motion", action="store_true",
                   help="lsq: range from the reception pose only")
    add_fit_args(g, loss_scale_default="3", reject_aliases=("--reject",),
                 what="lsq: ")
    return g


def _read_profile(args):
    """The one profile of --svp (thinned with --svp-thin), None without it (and without --pings)."""
    if not (args.svp or getattr(args, "pings", None)):
        return None
    profile = read_profile(args, casts=True)
    if getattr(args, "svp_timed", None) is not None and getattr(args, "pings", None):
        raise UsageError("--pings with several casts in time: the pings' travel times take one profile; give one")
    return profile


def _profile_words(args, profile) -> str:
    """What the fixes went through, for the run's first line: the profile, or the casts in time."""
    timed = getattr(args, "svp_timed", None)
    if timed is not None:
        return f"; fixes through {len(timed)} casts in time (--svp)"
    return f"; fixes through the profile {args.svp} ({len(profile)} samples)"


def _read_tide(args):
    """The tide table of --tide (None without it)."""
    if getattr(args, "tide", None) is None:
        return None
    from ..read.tide import read_tide
    return read_table(read_tide, str(args.tide), args.tide)


def _run_lsq(args, survey) -> int:
    from ..api import calibrate
    from ..estimate.lsq import LsqCalibrator, LsqResult
    from ..report.lsq import correlation_table, parameter_table, residual_table
    profile = _read_profile(args)
    model = fix_model(args, profile)
    if args.solve_array_sound_speed and model is None:
        raise UsageError("--solve-array-sound-speed needs --svp SVP.csv (the profile the fixes were formed through)")
    cal = calibrate(survey, args.transponder, args.lever_arm, method="lsq", max_iter=args.max_iter, refraction=model,
                    solve_array_sound_speed=args.solve_array_sound_speed, **lsq_options(args),
                    **ping_options(args, profile), provenance=provenance(args), current_alignment=args.current,
                    crs=getattr(args, "crs", None))
    args.sanity = _result_findings(cal, args)
    r, est = cal.result, cal.estimator
    assert isinstance(r, LsqResult) and isinstance(est, LsqCalibrator)     # method="lsq"
    print(f"usblcal calibrate: {shown_input(args.survey)}: {len(survey)} fixes in {len(r.lines)} line(s), "
          f"method {r.method}"
          + (_profile_words(args, profile) if model is not None else ""))
    print()
    print(parameter_table(r.parameters, r.sigma))
    print(f"a-posteriori variance factor {r.variance_factor:.3f}, {r.iterations} iterations")
    print(est.solution_.variance_test.summary())
    print()
    print(correlation_table(r.correlation_names, r.correlation))
    print()
    print(residual_table(r.residuals, r.rejected, r.lines))
    if "pings" in r.residuals:
        rp, jp = r.residuals["pings"], r.rejected["pings"]
        print(f"travel times of {rp['transponder_id']}: {rp['n_used']} pings used, {jp['total']} rejected"
              + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(jp["by_reason"].items())) + ")" if jp["total"] else "")
              + f", residual RMS {rp['rms_s'] * 1e6:.1f} us")
    _print_geometry(cal.estimator.geometry_check_, model is not None)
    return _finish(args, cal, survey, "Calibration")


def _print_geometry(check, profile_given: bool) -> None:
    print()
    print("Refraction geometry (docs/sound-speed.md): where ray bending can bias the result"
          + (" (modelled here: the fixes went through the profile)" if profile_given else ""))
    print(check.table())


def _finish(args, cal, survey, title: str) -> int:
    """The calibration line, the alignment (current, residual, new), the values to enter,
    positioning before/after, warnings, --json and --report (both carry this run's id: the
    report shows the result the JSON holds), and the one verdict line. Exit status 3 when the
    result is not a calibration; a failed calibration QC check is said on the verdict line (the
    result is a calibration that failed an acceptance criterion: the exit status stays 0)."""
    from .._io import current_run_id
    from ..report.alignment import alignment_block, alignment_text, mounting_view, verdict_line
    from ..report.export import REQUIRE_DEG
    from ..report.tables import positioning_table
    r = cal.result
    from ..verify.sanity import NOT_A_CALIBRATION_EXIT, errors
    found = getattr(args, "sanity", [])
    bad = errors(found)
    current = getattr(args, "current", None)
    require = REQUIRE_DEG if getattr(args, "require_deg", None) is None else float(args.require_deg)
    _print_fixes_form(args)
    from ..verify import survey_fingerprint
    result = {**cal.to_dict(), "job": job_of(args),
              "sanity": {"verdict": "not a calibration" if bad else "calibration",
                         "findings": [f.to_dict() for f in found]},
              "survey_reading": {"source": survey.source, **survey.meta.get("reading", {})},
              "survey_fingerprint": survey_fingerprint(survey), "thresholds": run_thresholds(args),
              "transponder_given": [float(v) for v in args.transponder],
              **({"fixes_form": args.fixes_form.to_dict()} if getattr(args, "fixes_form", None) else {}),
              **({"transponder_given_sigma": list(sg)} if (sg := getattr(args, "transponder_given_sigma", None))
                 else {}),
              "run_id": getattr(args, "run_id", None) or current_run_id(),
              "alignment": alignment_block(cal.calibration, require)}
    local = getattr(args, "local_conventions", None) or {}
    if local:
        result["local_conventions"] = conventions_block(local)
    if getattr(args, "system", None):
        result["export_systems"] = list(args.system)
    print()
    print(f"{title}: alpha = {r.alpha_deg:.4f} deg, beta = {r.beta_deg:.4f} deg, gamma = {r.gamma_deg:.4f} deg"
          f"   [{r.convention.split(':')[0]}: see docs/conventions.md]"
          + ("" if current is not None else " (a residual: the current alignment is not given)"))
    print()
    print(alignment_text(result["alignment"]))
    print()
    from ..report.export import export_table, export_text
    rows = export_table(result, keys=systems_of(args))
    print(export_text(rows, compact=True))
    print()
    if cal.grid is not None:
        print(cal.grid.summary())
    print(positioning_table(cal.before, cal.after))
    from ..verify import CalibrationThresholds, calibration_checks
    after = cal.after.to_dict()
    qc = [c.to_dict() for c in calibration_checks(mounting_view(result), after["sd_enu_m"],
                                                  thresholds_of(args, CalibrationThresholds, prefix="qc_"),
                                                  after.get("mean_slant_range_m"))]
    diag = _diagnostics(args, cal, survey)
    if diag is not None:
        print()
        print(diag.table())
        result["diagnostics"] = diag.to_dict()
        qc += [c.to_dict() for c in diag.checks]
    line, qc_failed = verdict_line(qc, [f.code for f in bad], rows, current)
    result["verdict"] = {"line": line, "qc": qc, "qc_failed": qc_failed,
                         "exit_status": NOT_A_CALIBRATION_EXIT if bad else 0}
    print_warnings_and_write_json(args, r.warnings, result)
    _write_report(args, result, survey)
    if bad:
        print(f"\nNOT A CALIBRATION (exit status {NOT_A_CALIBRATION_EXIT}): "
              + "; ".join(f.code for f in bad) + " (above)")
    print()
    print(line)
    return NOT_A_CALIBRATION_EXIT if bad else 0


def _diagnostics(args, cal, survey):
    """The diagnostics of the calibration on its survey (usblcal.verify.diagnostics): with
    --tide the GNSS height against it; None without a transponder."""
    from ..verify import CalibrationThresholds
    from ..verify.diagnostics import diagnostics, given_values
    if cal.calibration.transponder_n is None:
        return None
    face = getattr(cal.estimator, "face_speed_start", None)
    given = given_values(args.lever_arm, face(survey, args.lever_arm) if callable(face) else None)
    return diagnostics(survey, cal.calibration, thresholds_of(args, CalibrationThresholds, prefix="qc_"),
                       given=given, tide=getattr(args, "tide_table", None))


def run_thresholds(args) -> dict:
    """The thresholds of this run as the result JSON's ``thresholds`` (docs/json-result.md):
    ``calibration`` (QC), ``verify`` (spin, transit) and ``sanity``, every value, and
    ``set_by``: where each one this run set came from (the job file, the command line)."""
    from ._args import threshold_origins
    return {"calibration": thresholds_of(args, CalibrationThresholds, prefix="qc_").to_dict(),
            "verify": thresholds_of(args, VerifyThresholds, prefix="th_").to_dict(),
            "sanity": thresholds_of(args, SanityThresholds, prefix="san_").to_dict(),
            "set_by": {**threshold_origins(args, CalibrationThresholds, prefix="qc_", group="calibration"),
                       **threshold_origins(args, VerifyThresholds, prefix="th_", group="verify")}}


def _write_report(args, result: dict, survey) -> None:
    """--report OUT.html, --pdf OUT.pdf: the calibration report (docs/report.md)."""
    if getattr(args, "report", None) or getattr(args, "pdf", None):
        from ..report.html import write_report
        write_report(args.report, result, survey, source=shown(args.json) if args.json else None, pdf=args.pdf,
                     command=getattr(args, "command_line", None))
        print("wrote " + ", ".join(str(p) for p in (args.report, args.pdf) if p))


def provenance(args):
    """Where this run's calibration comes from: the command line and its input files."""
    from ..calibration import Provenance
    inputs = {k: str(v) for k in ("survey", "svp", "pings", "transponder_from")
              if (v := getattr(args, k, None)) is not None}
    if getattr(args, "fixes_said", None):
        inputs["fixes_form"] = args.fixes_said      # how the fixes were read, when not raw
    return Provenance.now(command=getattr(args, "command_line", None), inputs=inputs)


def _checked_inputs(args, survey):
    """The input sanity checks (usblcal.verify.sanity): errors refuse the run naming the
    option to fix; warnings are printed. --heading-reference true with --crs turns the
    headings to grid first."""
    from ..verify.sanity import check_inputs, errors
    if args.lever_arm is None:
        raise UsageError("give the lever arm: --lever-arm X,Y,Z, the GNSS antenna to the transceiver in the body frame "
                         "(x starboard, y forward, z up; m), or --lever-arm 0,0,0 when the positions are already the "
                         "transceiver's (a lever arm left out biases roll, pitch and the transponder height)")
    conv = None
    if args.crs is not None:
        survey, conv = _grid_headings(args, survey)
    elif args.heading_reference == "true":
        raise UsageError("--heading-reference true needs --crs EPSG (the projection whose convergence turns true "
                         "headings into grid headings)")
    found = check_inputs(survey, args.transponder, args.lever_arm, convergence_deg=conv,
                         heading_reference=args.heading_reference,
                         thresholds=thresholds_of(args, SanityThresholds, prefix="san_"))
    bad = errors(found)
    if bad:
        raise UsageError("the inputs cannot be right: " + "; ".join(f"[{f.code}] {f.message}" for f in bad))
    for f in found:
        print(f"warning: [{f.code}] {f.message}")
    _check_fixes_form(args, survey)
    info = (survey.meta.get("reading") or {}).get("fixes") or {}
    if info.get("form", "raw") != "raw":
        from ..read.survey import describe_fixes
        args.fixes_said = f"{info['form']}: {describe_fixes(info)}"
    return survey


def _check_fixes_form(args, survey) -> None:
    """Fit the survey as each form its table could be (usblcal.verify.fixes_form): kept in
    ``args.fixes_form`` for the result's findings, the JSON and :func:`_print_fixes_form`."""
    from ..verify.fixes_form import FormThresholds, check_fixes_form
    transponder = args.transponder
    if getattr(args, "crs", None) is not None and transponder is not None:   # in true metres, as the fit
        from ..align.grid import SurveyGrid
        g = SurveyGrid.about(args.crs, survey.p_n[:, 0], survey.p_n[:, 1])
        survey, transponder = g.survey_to_plane(survey), tuple(g.to_plane(transponder))
    args.fixes_form = check_fixes_form(survey, transponder, args.lever_arm,
                                       thresholds=thresholds_of(args, FormThresholds, prefix="ff_"))


def _print_fixes_form(args) -> None:
    """The form check's lines (after the run's first line, which says what the run is)."""
    chk = getattr(args, "fixes_form", None)
    if chk is None:
        return
    print()
    print(f"fixes form: declared {chk.declared}, {chk.verdict}" + (f" ({chk.n_fixes} fixes fitted as "
          f"{', '.join(chk.checked)} in {chk.seconds:.2f} s)" if chk.checked else ""))
    if chk.fits:
        print(chk.table())
    if chk.verdict in ("wrong form", "cannot tell apart"):
        print(("warning: " if chk.verdict != "wrong form" else "") + chk.message)


def _grid_headings(args, survey):
    """(survey with grid headings, convergence in deg at the survey's centre) for --crs."""
    import dataclasses

    import numpy as np

    from ..align.project import ProjectionSpec, make_projector
    try:
        proj = make_projector(ProjectionSpec("epsg", epsg=args.crs), np.array([0.0]), np.array([0.0]))
        lat, lon = proj.inverse(survey.p_n[:, 0], survey.p_n[:, 1])
        conv = proj.convergence(lat, lon)
    except Exception as exc:     # pyproj's errors are many kinds; say which option
        raise UsageError(f"--crs {args.crs}: cannot project the survey's positions ({exc})") from None
    if not np.all(np.isfinite(conv)):
        raise UsageError(f"--crs {args.crs}: the survey's eastings and northings are not in that projection")
    c = float(np.mean(conv))
    if args.heading_reference == "true":
        survey = dataclasses.replace(survey, heading=proj.grid_heading(survey.heading, lat, lon))
        print(f"headings turned from true to grid with the convergence of EPSG:{args.crs} (mean {c:+.3f} deg)")
    return survey, c


def _result_findings(cal, args) -> list:
    """The result sanity checks; when one fails, say so first: the output is not a calibration."""
    from ..verify.sanity import check_result, errors
    found = check_result(cal, thresholds=thresholds_of(args, SanityThresholds, prefix="san_"))
    form = getattr(args, "fixes_form", None)
    if form is not None and form.finding() is not None:
        found.append(form.finding())
    bad = errors(found)
    if bad:
        print("NOT A CALIBRATION: " + "; ".join(f"[{f.code}] {f.message}" for f in bad))
        print()
    return found


def run(args) -> int:
    from ..api import calibrate
    from ..report.tables import iteration_table, lines_table
    check_method_options(args)
    args.local_conventions = local_conventions(args)
    args.current = alignment_of(args, args.local_conventions)
    resolve_transponder(args)
    survey = _checked_inputs(args, read_survey_of(args, keep_columns=bool(getattr(args, "report", None))))
    args.tide_table = _read_tide(args)
    if getattr(args, "method", "line") == "lsq":
        return _run_lsq(args, survey)
    profile = _read_profile(args)
    cal = calibrate(survey, args.transponder, args.lever_arm, roll_from=args.roll_from, tol_deg=args.tol,
                    max_iter=args.max_iter, refraction=fix_model(args, profile), provenance=provenance(args),
                    current_alignment=args.current, crs=getattr(args, "crs", None))
    args.sanity = _result_findings(cal, args)
    from ..estimate.line import LineMethodResult
    r = cal.result
    assert isinstance(r, LineMethodResult)        # the line method
    print(f"usblcal calibrate: {shown_input(args.survey)}: {len(survey)} fixes in {len(r.lines)} line(s), method "
          f"{r.method}"
          + (_profile_words(args, profile) if profile is not None else ""))
    print()
    if args.history:
        for ln in r.lines:
            print(iteration_table(ln))
            print()
    print(lines_table(r))
    if cal.grid is not None:
        print(cal.grid.lines_note())
    _print_geometry(cal.estimator.geometry_check_, profile is not None)
    return _finish(args, cal, survey, "Calibration (mean over lines)")
