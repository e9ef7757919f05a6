"""The API reference, generated from the package at each build.

A "room" is a top-level module or subpackage of usblcal (docs/architecture.md). Each room
gets one page, ``api/<room>.rst``: the names of the room's ``__all__``, then those of each
public submodule's ``__all__`` not documented already. A name exported in several places is
documented once, where the walk meets it first, and linked from the others. Nothing here
lists a module or a name by hand: a new public function appears at the next build.

The walk (:func:`public_modules`, :func:`exported`) has no Sphinx import, so the tests use it
too (tests/test_docs.py): every name it yields must have a docstring.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import pkgutil
from collections.abc import Iterator
from pathlib import Path

PACKAGE = "usblcal"


def _public(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def rooms() -> list[str]:
    """The rooms: usblcal's public top-level modules and subpackages, in name order."""
    pkg = importlib.import_module(PACKAGE)
    return sorted(f"{PACKAGE}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__) if _public(m.name))


def public_modules(room: str) -> list[str]:
    """The room and its public submodules that declare ``__all__``, the room first, then in
    name order (a module without ``__all__``, as the CLI's commands, exports nothing)."""
    mod = importlib.import_module(room)
    names = [room]
    if hasattr(mod, "__path__"):
        names += sorted(m.name for m in pkgutil.walk_packages(mod.__path__, room + ".") if _public(m.name))
    return [n for n in names if hasattr(importlib.import_module(n), "__all__")]


def exported(module: str) -> Iterator[tuple[str, object]]:
    """(name, object) of each name of ``module.__all__``, in its order."""
    mod = importlib.import_module(module)
    for name in mod.__all__:
        yield name, getattr(mod, name)


def is_data(obj: object) -> bool:
    """True for a constant (documented by a ``#:`` comment), False for a function, class or
    module (documented by its docstring)."""
    return not (callable(obj) or inspect.ismodule(obj))


def all_modules() -> list[str]:
    """Every module of usblcal written in Python (not ``__main__``, which runs the command), the
    private ones too, the package first."""
    pkg = importlib.import_module(PACKAGE)
    return [PACKAGE] + [m.name for m in pkgutil.walk_packages(pkg.__path__, PACKAGE + ".")
                        if not m.name.endswith(".__main__") and _is_python(m.name)]


def _is_python(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    return spec is not None and spec.origin is not None and spec.origin.endswith(".py")


def data_doc(name: str, obj: object) -> str:
    """The ``#:`` comment (or the string after the assignment) of the constant ``obj``,
    looked up in every module of usblcal that binds ``name`` to that very object; "" when
    none documents it."""
    from sphinx.pycode import ModuleAnalyzer

    for mod in map(importlib.import_module, all_modules()):
        if vars(mod).get(name, _MISSING) is not obj:
            continue
        docs = ModuleAnalyzer.for_module(mod.__name__).find_attr_docs()
        lines = docs.get(("", name))
        if lines:
            return "\n".join(lines).strip()
    return ""


_MISSING = object()


def plan() -> dict[str, list[tuple[str, list[tuple[str, object]], list[tuple[str, str]]]]]:
    """room -> [(module, names documented here, (name, where documented) seen before)]."""
    where: dict[int, str] = {}
    out = {}
    for room in rooms():
        sections = []
        for module in public_modules(room):
            new, seen = [], []
            for name, obj in exported(module):
                key = id(obj)
                if key in where and not is_data(obj):
                    seen.append((name, where[key]))
                else:
                    where.setdefault(key, f"{module}.{name}")
                    new.append((name, obj))
            sections.append((module, new, seen))
        out[room] = sections
    return out


def _indent(text: str, by: str = "   ") -> str:
    return "\n".join(by + line if line else "" for line in text.splitlines())


def _object_directive(module: str, name: str, obj: object) -> str:
    qual = f"{module}.{name}"
    if inspect.isclass(obj):
        return f".. autoclass:: {qual}\n   :members:\n"
    if callable(obj):
        return f".. autofunction:: {qual}\n"
    doc = data_doc(name, obj)
    return f".. py:data:: {qual}\n\n{_indent(doc)}\n"


def room_page(room: str, sections: list) -> str:
    """The reST of one room's page."""
    title = f"``{room}``"
    lines = [title, "=" * len(title), "", f".. automodule:: {room}", "   :no-members:", ""]
    for module, new, seen in sections:
        if module != room:
            head = f"``{module}``"
            lines += [head, "-" * len(head), "", f".. currentmodule:: {module}", ""]
        if new:
            lines += [".. autosummary::", "   :nosignatures:", ""]
            lines += [f"   {name}" for name, _ in new]
            lines.append("")
        if seen:
            links = ", ".join(f":py:obj:`{name} <{target}>`" for name, target in seen)
            lines += [f"Also exported here, documented where first exported: {links}.", ""]
        for name, obj in new:
            lines += [_object_directive(module, name, obj), ""]
    return "\n".join(lines)


def index_page(names: list[str]) -> str:
    """The reST of the reference's front page: one entry per room."""
    lines = ["API reference", "=============", "",
             "Generated from the package at each build: each room's ``__all__`` and those of its public",
             "modules (docs/architecture.md says what each room does). ``import usblcal`` gives the",
             "main names (:py:mod:`usblcal`).", "",
             ".. toctree::", "   :maxdepth: 1", ""]
    lines += [f"   {r}" for r in names]
    return "\n".join(lines) + "\n"


def top_page() -> str:
    """The reST of the package's own page: its names, linked to where they are documented."""
    where = {}
    for sections in plan().values():
        for module, new, _ in sections:
            for name, obj in new:
                where.setdefault(id(obj), f"{module}.{name}")
    lines = ["``usblcal``", "===========", "", f".. automodule:: {PACKAGE}", "   :no-members:", "",
             "The names ``import usblcal`` gives, each documented in its room:", ""]
    for name, obj in exported(PACKAGE):
        if name == "__version__":
            lines.append(f"- ``__version__``: the version, ``{obj}`` (CHANGELOG.md)")
        elif id(obj) in where:
            lines.append(f"- :py:obj:`{name} <{where[id(obj)]}>`")
        else:
            raise RuntimeError(f"usblcal.{name} is exported by no room")
    return "\n".join(lines) + "\n"


def write(outdir: Path) -> None:
    """Write the reference's pages into ``outdir`` (replaced whole)."""
    outdir.mkdir(parents=True, exist_ok=True)
    for old in outdir.glob("*.rst"):
        old.unlink()
    pages = plan()
    for room, sections in pages.items():
        (outdir / f"{room}.rst").write_text(room_page(room, sections), encoding="utf-8")
    (outdir / f"{PACKAGE}.rst").write_text(top_page(), encoding="utf-8")
    (outdir / "index.rst").write_text(index_page([PACKAGE] + list(pages)), encoding="utf-8")


def setup(app):  # noqa: ANN001, ANN201 - Sphinx's extension entry point
    """Generate the pages before Sphinx reads the sources."""
    app.connect("builder-inited", lambda app: write(Path(app.srcdir) / "api"))
    return {"parallel_read_safe": True, "parallel_write_safe": True}


def own_docstring(obj: object) -> str:
    """The docstring ``obj`` has of its own: not a class's inherited one, nor the signature a
    dataclass gets when it has none, nor that of a constant's type."""
    if is_data(obj):
        return ""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    doc = inspect.cleandoc(doc) if isinstance(doc, str) else ""
    if inspect.isclass(obj) and doc.startswith(obj.__name__ + "("):
        return ""
    return doc


def undocumented() -> list[str]:
    """``module.name`` of every name of any ``__all__`` of usblcal (its private modules too)
    with neither a docstring of its own nor a ``#:`` comment where it is bound."""
    out = []
    for module in all_modules():
        mod = importlib.import_module(module)
        for name, obj in exported(module) if hasattr(mod, "__all__") else ():
            if not (own_docstring(obj).strip() or data_doc(name, obj)):
                out.append(f"{module}.{name}")
    return out
