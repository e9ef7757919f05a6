"""Lazy package exports (PEP 562): a package's public names are imported on first use.

``import usblcal`` (and so ``usblcal --version``) then costs only the package itself, not
polars, matplotlib, pyproj or scipy; ``from usblcal import X`` and ``usblcal.X`` work as if
the names had been imported eagerly, and ``__all__`` lists them.
"""

from __future__ import annotations

import importlib
import sys
import types
import warnings
from collections.abc import Callable, Mapping

__all__ = ["lazy_exports", "lazy_module", "deprecated_names"]


class _Package(types.ModuleType):
    """A package with lazy exports: importing a submodule does not bind it over an export of
    the same name (``usblcal.align.ingest`` the function, as an eager import leaves it)."""

    _lazy_names: frozenset = frozenset()

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and name in type(self)._lazy_names:
            return
        super().__setattr__(name, value)


def deprecated_names(module: str, renamed: Mapping[str, str], fallback: Callable[[str], object] | None = None,
                     target: str | None = None) -> Callable[[str], object]:
    """A module ``__getattr__`` (PEP 562) for the old names of ``module``: ``renamed`` maps
    each old name to its new one in ``target`` (None: ``module`` itself; a module renamed
    keeps its old name as a module whose every name is ``target``'s). Reading an old name
    warns (DeprecationWarning, naming the new one) and gives the new name's value. Any other
    name goes to ``fallback`` (None: an AttributeError). Old names stay out of ``__all__``,
    so ``import *`` does not warn."""
    where = target or module

    def __getattr__(name: str) -> object:
        new = renamed.get(name)
        if new is None:
            if fallback is not None:
                return fallback(name)
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warnings.warn(f"{module}.{name} is deprecated: use {where}.{new}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(where), new)

    return __getattr__


def lazy_exports(package: str, where: Mapping[str, str], deprecated: Mapping[str, str] | None = None,
                 ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose public names ``where`` maps to the
    submodule defining each (relative, e.g. ``".api"``). A name is imported once, then kept
    in the package's namespace. ``deprecated``: old name -> new name, read with a
    DeprecationWarning (:func:`deprecated_names`)."""
    mod = sys.modules[package]
    mod.__class__ = type("_Package", (_Package,), {"_lazy_names": frozenset(where)})

    def exported(name: str) -> object:
        try:
            module = where[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)
        return value

    __getattr__ = deprecated_names(package, deprecated or {}, exported)

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__


class _LazyModule(types.ModuleType):
    """A stand-in for a module not imported yet: the first attribute looked up imports it,
    and every look-up reads the module's attribute as it is then."""

    def __getattr__(self, name: str) -> object:
        return getattr(importlib.import_module(self.__name__), name)


def lazy_module(name: str) -> types.ModuleType:
    """``name`` (polars), imported when one of its attributes is first used: a module can
    then name ``pl.DataFrame`` in code that runs only on some paths (a CSV table read without
    polars, usblcal.read._table) and not pay the import on the others."""
    module = sys.modules.get(name)
    return module if module is not None else _LazyModule(name)
