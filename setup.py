"""Build hook for the compiled parts: the telegram reader's line splitter and number caster,
the least squares' pass over straight fixes and the line-method estimator's per-fix loops.

Everything else is in pyproject.toml. The extensions are optional: where they cannot be built
(no C compiler), usblcal installs without them and the reader, the least squares and Chen (2013)
estimator use their numpy/polars paths (same results, slower; see docs/ingest.md,
docs/least-squares.md and docs/method.md, Speed).
"""

import sys

from setuptools import Extension, setup

# no fused multiply-adds: the compiled loops must give the same doubles as numpy does
FLAGS = [] if sys.platform == "win32" else ["-ffp-contract=off"]

setup(
    ext_modules=[
        Extension(
            "usblcal.read.telegrams._scan",
            ["src/usblcal/read/telegrams/_scan.c"],
            extra_compile_args=FLAGS,
            optional=True,
        ),
        Extension(
            "usblcal.estimate._normal",
            ["src/usblcal/estimate/_normal.c"],
            extra_compile_args=FLAGS,
            optional=True,
        ),
        Extension(
            "usblcal.correct._linepass",
            ["src/usblcal/correct/_linepass.c"],
            # and no errno from sqrt (its argument is never negative there): it vectorises
            extra_compile_args=FLAGS + ([] if sys.platform == "win32" else ["-fno-math-errno"]),
            optional=True,
        ),
    ]
)
