"""Types of the compiled pass over straight fixes (``_normal.c``): what estimate/lsq.py uses of it."""

from typing import Any

def straight(mode: int, sincos: Any, p: Any, r: Any, rows: Any, lo: int, n: int, params: Any, wparams: Any,
             consts: Any, cols: Any, w: Any, out1: Any, out2: Any, out3: Any) -> None: ...
