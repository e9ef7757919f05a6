"""Old keyword spellings kept for one release: each works, with a ``DeprecationWarning``
naming the new one (docs/api.md, "Deprecated spellings").

:func:`renamed_keywords` decorates a function or a constructor; the old spelling is
mapped to the new before the call, so the function itself has only the new names (its
signature, its defaults and its checks are in one place). Giving both spellings of one
setting is a ``TypeError``, as is any keyword the function does not take.
"""

from __future__ import annotations

import functools
import sys
import warnings
from collections.abc import Callable, Mapping
from types import FrameType
from typing import Any, TypeVar

__all__ = ["renamed_keywords", "rename", "warn_deprecated"]

F = TypeVar("F", bound=Callable[..., Any])


def _in_usblcal(frame: FrameType) -> bool:
    name = frame.f_globals.get("__name__", "")
    return name == "usblcal" or name.startswith("usblcal.")


def warn_deprecated(old: str, new: str, where: str) -> None:
    """Warn (``DeprecationWarning``) that ``old`` given to ``where`` is now spelled ``new``,
    pointing at the caller's line: the first frame outside usblcal (an old spelling passed
    through ``calibrate(**options)`` or a subclass points at the code that gave it)."""
    frame, level = sys._getframe(1), 2
    while frame.f_back is not None and _in_usblcal(frame):
        frame, level = frame.f_back, level + 1
    warnings.warn(f"{where}: {old} is deprecated and will be removed in the next release; use {new}",
                  DeprecationWarning, stacklevel=level)


def rename(kwargs: Mapping[str, Any], renames: Mapping[str, str], where: str) -> dict[str, Any]:
    """``kwargs`` with every old key of ``renames`` (old -> new) under its new name, one
    ``DeprecationWarning`` per old key given. TypeError when both spellings are given."""
    out = dict(kwargs)
    for old, new in renames.items():
        if old in out:
            if new in out:
                raise TypeError(f"{where}: got both {old} (deprecated) and {new}; give {new} only")
            warn_deprecated(old, new, where)
            out[new] = out.pop(old)
    return out


def renamed_keywords(renames: Mapping[str, str]) -> Callable[[F], F]:
    """Decorate a function (or ``__init__``) to accept the old keyword spellings of
    ``renames`` (old -> new), with a ``DeprecationWarning`` naming the new one."""
    table = dict(renames)

    def decorate(func: F) -> F:
        where = func.__qualname__.removesuffix(".__init__")

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if not table.keys().isdisjoint(kwargs):
                kwargs = rename(kwargs, table, where)
            return func(*args, **kwargs)

        wrapper.__deprecated_keywords__ = dict(table)  # type: ignore[attr-defined]
        return wrapper  # type: ignore[return-value]
    return decorate
