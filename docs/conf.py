"""Sphinx settings of the documentation site (CONTRIBUTING.md, "The documentation").

Build: ``sphinx-build -W --keep-going -b html docs OUTDIR``. The pages are the Markdown files of
docs/ (myst-parser); the API reference (docs/api/) is generated from the package at each build
by ``_ext/apiref.py``. Nothing is fetched from the network (no intersphinx).
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent / "src"))

from usblcal import __version__  # noqa: E402

project = "usblcal"
author = "the usblcal contributors"
copyright = "the usblcal contributors, MIT licence"
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "apiref",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "api/_*"]
templates_path: list[str] = []

# Markdown pages: headings get anchors (links like page.md#section), no network.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

# The reference: signatures as written, members in source order, no autosummary stub pages
# (apiref writes the pages itself).
autosummary_generate = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

html_theme = "furo"
html_title = f"usblcal {__version__}"
html_static_path: list[str] = []


def setup(app):
    """Roles that docstrings inherited from dependencies use: matplotlib writes a ``set``
    method for every Artist subclass (``report.figures.ReportFigure`` is one) whose text has
    matplotlib's own ``:mpltype:`` role; it is shown as literal text here."""
    from docutils import nodes

    def literal_role(name, rawtext, text, lineno, inliner, options=None, content=None):
        return [nodes.literal(rawtext, text)], []

    app.add_role("mpltype", literal_role)
