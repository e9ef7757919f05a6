"""``usblcal demo``: simulate the Chen 2013 sea trial, calibrate it, print the tables, write figures.

Eight lines L1-L8 pass a transponder at 297.09 m depth at Chen's (2013) Table 4 offsets d,
with the Table 3 mean misalignment as truth and the instrument accuracies of the Chen 2013 trial
(TrackLink 1500HA 0.25 deg and 0.20 m, Octans heading 0.1 deg and pitch/roll 0.01 deg,
RTK GNSS 1-2 cm). The survey is calibrated with roll from X (eq 12), from Z (eq 13) and
from both, as Chen's (2013) Tables 3 and 4 compare.
"""

from __future__ import annotations

from pathlib import Path

from .. import _check
from .._io import write_json_atomic, write_table_atomic
from ._args import integer, output_dir
from ._commands import add_command

#: The files of the demo folder (besides the figures).
FILES = ("survey.csv", "survey.csv.run.json", "truth.json", "result_roll_x.json", "result_roll_z.json",
         "result_roll_both.json", "report.html")


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--out", type=output_dir, default=output_dir("usblcal-demo"),
                   help="output folder (default: ./usblcal-demo)")
    p.add_argument("--seed", type=integer(_check.SEED), default=2013, help="random seed of the simulation")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    return p


def paths(args):
    """The demo folder's files are outputs too (checked before the run)."""
    return [], [(f"--out {name}", str(Path(args.out) / name)) for name in FILES]


def run(args) -> int:
    import numpy as np

    from ..api import calibrate
    from ..estimate.line import LineMethodResult
    from ..geometry import positioning_stats
    from ..report.alignment import alignment_block, alignment_text, current_alignment
    from ..report.figures import write_line_figures
    from ..report.tables import iteration_table, lines_table, positioning_table
    from ..simulate import chen2013_trial, simulate_survey
    out = Path(args.out)
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(args.seed))
    s, t = sim.survey, sim.truth
    T, lever = t["transponder_n"], t["lever_arm_b"]
    # the simulated system applies no alignment of its own: its fixes are uncorrected, so the
    # residual the fit finds is the value to enter (docs/export.md)
    held = current_alignment("usblcal", {"alpha": 0.0, "beta": 0.0, "gamma": 0.0},
                             source="the simulated system holds no alignment")
    cals = {rf: calibrate(s, T, lever, roll_from=rf, current_alignment=held) for rf in ("x", "z", "both")}
    lines: dict[str, LineMethodResult] = {}
    for rf, c in cals.items():
        assert isinstance(c.result, LineMethodResult)     # calibrate's default method is the line method
        lines[rf] = c.result
    print("usblcal demo: Chen 2013 sea trial, simulated (Chen 2013, Part II)")
    print(f"  {len(s)} fixes on {len(s.line_labels)} lines; transponder {T[0]:.2f} E, {T[1]:.2f} N, {T[2]:.2f} U; "
          f"lever arm {lever} m (body)")
    print(f"  truth: alpha = {t['alpha_deg']:.4f}, beta = {t['beta_deg']:.4f}, gamma = {t['gamma_deg']:.4f} deg "
          f"(Chen 2013, Table 3 means)")
    print()
    print(iteration_table(cals["x"].result.lines[0]) + "   (cf. Chen 2013, Table 2)")
    print()
    print(lines_table(lines["x"], "Per-line estimates, roll from X (eq 12)   (cf. Chen 2013, Table 3)"))
    print()
    print(lines_table(lines["z"], "Per-line estimates, roll from Z (eq 13)   (cf. Chen 2013, Table 4)"))
    print()
    print(lines_table(lines["both"], "Per-line estimates, roll from X and Z together"))
    print()
    after = {f"roll {k}": positioning_stats(s, T, lever, c.estimator.C_bt_) for k, c in cals.items()}
    print(positioning_table(cals["x"].before, {"after, " + k: v for k, v in after.items()}))
    print()
    for k, c in cals.items():
        err = np.subtract((c.result.alpha_deg, c.result.beta_deg, c.result.gamma_deg),
                          (t["alpha_deg"], t["beta_deg"], t["gamma_deg"]))
        print(f"  roll from {k:<4}: estimate - truth = {err[0]:+.4f}, {err[1]:+.4f}, {err[2]:+.4f} deg "
              f"({sum(len(ln.warnings) for ln in c.result.lines)} line warnings)")
    shown = alignment_block(cals["x"].calibration)      # the one the report shows too
    print()
    print(alignment_text(shown) + "   (roll from X)")
    n_z = sum(1 for ln in cals["z"].result.lines if ln.warnings)
    print(f"  roll from Z: {n_z} of {len(cals['z'].result.lines)} lines flagged ill-conditioned (|d| << |P_Tz|), "
          f"as Chen 2013 (Table 4) found")
    write_table_atomic(s.to_frame(), out / "survey.csv")
    write_json_atomic(out / "truth.json", t)
    for k, c in cals.items():
        write_json_atomic(out / f"result_roll_{k}.json", c.to_dict())
    written = [] if args.no_figures else write_line_figures(out, s, cals)
    print()
    print(f"wrote {out}/survey.csv, truth.json, result_roll_{{x,z,both}}.json" +
          (f" and {len(written)} figures:" if written else ""))
    for p in written:
        print(f"  {p}")
    from ..report.html import write_report
    write_report(out / "report.html", {**cals["x"].to_dict(), "alignment": shown,
                                       "run_id": getattr(args, "run_id", None),
                                       "job": getattr(args, "job", None) or {}}, s,
                 source=str(out / "result_roll_x.json"),
                 title="USBL calibration report: usblcal demo (Chen 2013 sea trial, simulated)")
    print(f"wrote {out}/report.html (the calibration report, roll from X)")
    return 0
