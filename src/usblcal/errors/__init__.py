"""Every exception usblcal raises for an input or an output that cannot be used, in one place
(docs/api.md, "Errors").

The input errors derive from :class:`InputError` (a ValueError), which names where the input
is wrong: ``path``, ``row``, ``column``, ``file_line``. Each reader raises the one named for
what it reads. The names are imported on first use (``usblcal._lazy``), so catching one
costs no import of polars or matplotlib until it is raised.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> the module defining it, imported on first use (usblcal._lazy)
_EXPORTS = {"InputError": ".._errors", "TableError": "..read._tablespec", "SurveyError": "..read._tablespec",
            "PingTableError": "..read.pings", "ProfileError": "..read.svp", "ProfileTableError": "..read.svp",
            "TideTableError": "..read.tide",
            "WindowsTableError": "..align.lines", "IngestError": "..align.ingest",
            "LogError": "..read.telegrams.errors", "ResultError": ".._result", "OutputError": ".._io",
            "PdfError": "..report.pdf", "ChromiumNotFound": "..report.pdf", "DaskUnavailable": ".._parallel"}

__all__ = ["InputError", "TableError", "SurveyError", "PingTableError", "ProfileError", "ProfileTableError",
           "TideTableError",
           "WindowsTableError", "IngestError", "LogError", "ResultError", "OutputError", "PdfError",
           "ChromiumNotFound", "DaskUnavailable"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from .._errors import InputError
    from .._io import OutputError
    from .._parallel import DaskUnavailable
    from .._result import ResultError
    from ..align.ingest import IngestError
    from ..align.lines import WindowsTableError
    from ..read._tablespec import SurveyError, TableError
    from ..read.pings import PingTableError
    from ..read.svp import ProfileError, ProfileTableError
    from ..read.telegrams.errors import LogError
    from ..read.tide import TideTableError
    from ..report.pdf import ChromiumNotFound, PdfError

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
