"""Types of the compiled per-fix loops of the line-method estimator (``_linepass.c``): what
correct/course.py and estimate/line.py use of them."""

from typing import Any

#: doubles of a moments buffer: 29 feature sums, e and w times the 9 Y features, 3 x 6 x 6 pair sums
M_SIZE: int
#: the features of a fix (X block, Z block, e, w, Y block)
N_FEATURES: int

def attitude(heading: Any, pitch: Any, roll: Any, p_n: Any, time: Any, r_t: Any,
             lever: tuple[float, float, float], T: tuple[float, float, float], kstep: int,
             C9: Any, p3: Any, keep: Any = None) -> tuple[float, ...]: ...
def course(n: int, C9: Any, p3: Any, r_t: Any, scalars: tuple[float, ...], A9: Any, e: Any, w: Any,
           M: Any) -> tuple[float, ...]: ...
def moments(n: int, A9: Any, e: Any, w: Any, r_t: Any, M: Any) -> None: ...
def stats(Q: Any, alpha: float, beta: float, gamma: float) -> tuple[float, float, float, float, float]: ...
