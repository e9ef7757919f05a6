"""Type aliases shared by the annotations of the public API (no run-time behaviour).

A ``Vector`` is a small vector of floats given as a sequence or a numpy array, e.g. a
transponder position (E, N, U) in n or a lever arm in b (docs/conventions.md says which
frame each argument is in); ``Indices`` is a sequence or array of integer column or row
indices. A ``Progress`` is a callback ``progress(n)`` that a long function calls with the
number of steps just done (pings modelled, trials run, bytes read), for a progress bar;
what it returns is ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["Vector", "Indices", "Progress"]

#: a 3-vector, as a sequence of numbers or an array (its frame: the argument's name)
Vector = Sequence[float] | np.ndarray
#: integer column or row indices, as a sequence or an array
Indices = Sequence[int] | np.ndarray
#: a callback ``progress(n)`` told the number of steps just done; what it returns is ignored
Progress = Callable[[int], object]
