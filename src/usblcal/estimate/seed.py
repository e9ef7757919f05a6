"""Deprecated: the line method (Chen 2013) is :mod:`usblcal.estimate.line`.

Every name of that module is read here too, with a DeprecationWarning naming the new
spelling (``SeedEstimator`` is ``LineMethodEstimator``, ``SeedResult`` is
``LineMethodResult``). Kept for one release.
"""

from .. import _lazy
from . import line as _line

#: each old name -> its name in usblcal.estimate.line
RENAMED = {name: name for name in _line.__all__} | {"SeedEstimator": "LineMethodEstimator",
                                                    "SeedResult": "LineMethodResult"}

__getattr__ = _lazy.deprecated_names(__name__, RENAMED, target=_line.__name__)
