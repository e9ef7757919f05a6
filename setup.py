"""Build hook for the compiled parts: the telegram reader's line splitter and number caster,
and the least squares' pass over straight fixes.

Everything else is in pyproject.toml. The extensions are optional: where they cannot be built
(no C compiler), usblcal installs without them and the reader uses its numpy/polars path,
the least squares its numpy path (same results, slower; see docs/ingest.md and
docs/least-squares.md).
"""

import sys

from setuptools import Extension, setup

# no fused multiply-adds: the compiled reader must give the same doubles as numpy does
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
    ]
)
