"""Build hook for the one compiled part: the telegram reader's line splitter and number caster.

Everything else is in pyproject.toml. The extension is optional: where it cannot be built
(no C compiler), usblcal installs without it and the reader uses its numpy/polars path
(same results, slower; see docs/ingest.md).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "usblcal.read.telegrams._scan",
            ["src/usblcal/read/telegrams/_scan.c"],
            optional=True,
        )
    ]
)
