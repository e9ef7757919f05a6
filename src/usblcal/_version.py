"""The version of usblcal, in this one place.

``pyproject.toml`` reads it at build time (``[tool.setuptools.dynamic]``), and
``usblcal.__version__`` and ``usblcal --version`` print it. CHANGELOG.md says what each
version changed for users.
"""

__all__ = ["__version__"]

#: the release this source tree is (CHANGELOG.md): major.minor.patch
__version__ = "0.1.0"
