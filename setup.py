"""Build hook for the one compiled part: the telegram reader's line splitter and number caster.

Everything else is in pyproject.toml. The extension is optional: where it cannot be built
(no C compiler), usblcal installs without it and the reader uses its numpy/polars path
(same results, slower; see docs/ingest.md).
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
        )
    ]
)
