"""Does the form check of the fixes decide right? Every declared form against every true one.

Run: .venv/bin/python benchmarks/fixes_form_study.py   (about a minute on one core)

Simulated surveys (usblcal.simulate.field_scenario): the five field patterns, three seeds at
100, 297.09 and 1000 m depth, field noise without outliers and Chen's (2013) noise with 5 %
gross outliers, the default vessel motion (pitch 1.5 deg, roll 3 deg amplitude). Each survey
is written in each vector form (raw, levelled, north-up) and read back as each form; the
check (usblcal.verify.fixes_form.check_fixes_form) gives a verdict. Printed: the verdicts of
the right declarations (none may be "wrong form") and of the wrong ones ("wrong form" naming
the true form, "named both" when the true form is named among two the data cannot tell apart,
"cannot tell apart"), each case that was not refused, and the median cost of one check.
"""

import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.read.survey import FIX_FORM_COLUMNS, survey_from_frame  # noqa: E402
from usblcal.simulate import simulate_survey  # noqa: E402
from usblcal.simulate.patterns import field_scenario  # noqa: E402
from usblcal.simulate.system import field_output  # noqa: E402
from usblcal.verify.fixes_form import FORM_CANDIDATES, check_fixes_form  # noqa: E402

DEPTHS = (100.0, 297.09, 1000.0)


def main() -> None:
    right, wrong = collections.Counter(), collections.Counter()
    cost = []
    for pattern in ("lines", "spin", "cardinal", "box", "star"):
        for seed, depth in enumerate(DEPTHS):
            for noise, outliers in (("field", 0.0), ("chen2013", 0.05)):
                sc = field_scenario(pattern, depth_m=depth, noise=noise, outlier_fraction=outliers)
                sim = simulate_survey(sc, np.random.default_rng(seed))
                for truth in FORM_CANDIDATES:
                    table = field_output(sim, fixes=truth).table.drop("fix_form", strict=False)
                    for declared in FORM_CANDIDATES:
                        cols = dict(zip(FIX_FORM_COLUMNS[truth], FIX_FORM_COLUMNS[declared]))
                        df = table.rename({k: v for k, v in cols.items() if k != v})
                        t0 = time.perf_counter()
                        chk = check_fixes_form(survey_from_frame(df, fixes=declared), sc.transponder_n,
                                               sc.lever_arm_b)
                        cost.append(time.perf_counter() - t0)
                        case = f"{pattern} {depth:g} m {noise}: {truth} declared {declared}"
                        if truth == declared:
                            right[chk.verdict] += 1
                            if chk.verdict != "consistent":
                                print(f"{case}: {chk.verdict}")
                        elif chk.verdict == "wrong form":
                            named = chk.fits_form == truth
                            wrong["wrong form, true form named" if named else
                                  "wrong form, named both" if f"--fixes {truth}" in chk.message else
                                  "wrong form, ANOTHER FORM NAMED"] += 1
                        else:
                            wrong[chk.verdict] += 1
                            print(f"{case}: {chk.verdict}")
    print("declared right:", dict(right))
    print("declared wrong:", dict(wrong))
    print(f"one check: median {np.median(cost):.3f} s, max {max(cost):.3f} s, over {len(cost)} checks")


if __name__ == "__main__":
    main()
