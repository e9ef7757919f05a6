"""The package's rooms import each other in one direction only (docs/architecture.md): no
import cycle between rooms, counting imports inside functions too; no import cycle between
the modules of a room either; no command of cli/ importing another; and no Python module
over MAX_MODULE_LINES lines."""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "src" / "usblcal"


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and not parts[1].startswith("__") else None


def room_graph() -> dict[str, set[str]]:
    """{room: rooms it imports}, from every import of every module (any depth, the lazy
    exports of a package's ``__init__`` included): :func:`module_graph` by room."""
    graph: dict[str, set[str]] = {}
    for mod, targets in module_graph(lazy_exports=True).items():
        for t in targets:
            a, b = _room(mod), _room(t)
            if a and b and a != b:
                graph.setdefault(a, set()).add(b)
    return graph


def _reaches(graph: dict[str, set[str]], a: str, b: str) -> bool:
    """Whether ``b`` is reached from ``a`` along the edges of ``graph``."""
    seen, todo = set(), [a]
    while todo:
        x = todo.pop()
        if x == b:
            return True
        if x not in seen:
            seen.add(x)
            todo += graph.get(x, ())
    return False


def test_no_import_cycle_between_rooms():
    graph = room_graph()
    try:
        list(TopologicalSorter(graph).static_order())
    except CycleError as exc:       # pragma: no cover - the failure message is the point
        raise AssertionError(f"import cycle between rooms: {exc.args[1]}") from None

    def reaches(a: str, b: str) -> bool:
        return _reaches(graph, a, b)
    # the pipeline reads bottom up: nothing below imports what is above it
    ladder = ("frames", "read", "geometry", "correct", "estimate", "verify", "report", "cli")
    for i, low in enumerate(ladder):
        for high in ladder[i + 1:]:
            assert not reaches(low, high), f"{low} imports {high} (directly or not)"
    assert not reaches("calibration", "estimate") and not reaches("geometry", "calibration")


# --------------------------------------------------------------------------- modules

#: The longest Python module of src/ (lines): beyond it a module does more than one job.
MAX_MODULE_LINES = 1100

def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")


def module_graph(root: Path = ROOT, *, lazy_exports: bool = False) -> dict[str, set[str]]:
    """{module: modules of the package it imports}, from every import of every module (any
    depth, inside functions and ``if TYPE_CHECKING:`` too). An imported name that is not a
    module stands for the module it comes from; a compiled module counts by its ``.pyi``.
    The ``if TYPE_CHECKING:`` block of a package's ``__init__`` is left out unless
    ``lazy_exports``: it lists the package's lazy exports (PEP 562, usblcal._lazy), which
    import nothing when it runs."""
    top = root.name
    files = {_module_of(p, root): p for p in root.rglob("*.py")}
    known = set(files) | {_module_of(p, root) for p in root.rglob("*.pyi")}
    graph: dict[str, set[str]] = {}
    for mod, p in files.items():
        pkg = mod if p.name == "__init__.py" else mod.rsplit(".", 1)[0]
        tree = ast.parse(p.read_text(encoding="utf-8"))
        skip: set[int] = set()
        if p.name == "__init__.py" and not lazy_exports:
            for n in ast.walk(tree):
                if _is_type_checking(n):
                    skip.update(id(x) for b in n.body for x in ast.walk(b))
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                names = [target + "." + a.name for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for t in names:
                while t and t not in known:
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if (t == top or t.startswith(top + ".")) and t != mod:
                    graph.setdefault(mod, set()).add(t)
    return graph


def _module_of(p: Path, root: Path) -> str:
    parts = list(p.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def cycle_edges(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """The edges (a, b) of ``graph`` that lie on a cycle: those where b reaches a."""
    return {(a, b) for a, bs in graph.items() for b in bs if _reaches(graph, b, a)}


def test_no_import_cycle_between_modules():
    found = sorted(cycle_edges(module_graph()))
    assert not found, f"import edges on a cycle between modules: {found}"


def command_modules() -> set[str]:
    """The modules of the commands (those of cli/_commands.py's TABLE)."""
    from usblcal.cli._commands import TABLE
    return {f"usblcal.cli.{m}" for m in TABLE}


def test_no_command_imports_another():
    """A command's module imports the shared modules of cli/ (their names start with '_'),
    never another command's: what two commands share lives in one of those."""
    graph = module_graph()
    commands = command_modules()
    assert len(commands) >= 10 and all((ROOT / "cli" / f"{m.rsplit('.', 1)[1]}.py").is_file() for m in commands)
    found = sorted((a, b) for a in commands for b in graph.get(a, ()) if b in commands)
    assert not found, f"command modules import other command modules: {found}"


def test_the_command_check_finds_a_command_importing_another(tmp_path):
    """The check's graph sees a command that imports another inside a function."""
    pkg = tmp_path / "pkg"
    (pkg / "cli").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "cli" / "__init__.py").write_text("")
    (pkg / "cli" / "one.py").write_text("def run():\n    from .two import helper\n    return helper\n")
    (pkg / "cli" / "two.py").write_text("from ._shared import x\ndef helper():\n    return x\n")
    (pkg / "cli" / "_shared.py").write_text("x = 1\n")
    g = module_graph(pkg)
    assert "pkg.cli.two" in g["pkg.cli.one"] and g["pkg.cli.two"] == {"pkg.cli._shared"}


def test_the_cycle_check_finds_a_cycle_inside_a_room(tmp_path):
    """The checker itself, on a package made for it: a cycle through a function's import and
    a type-only import is found, a package's lazy TYPE_CHECKING block and a module that only
    imports another are not cycles."""
    pkg = tmp_path / "pkg"
    (pkg / "room").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .room.a import f\n")
    (pkg / "room" / "__init__.py").write_text("")
    (pkg / "room" / "a.py").write_text("from .. import __version__\ndef f():\n    from .b import g\n    return g\n")
    (pkg / "room" / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n")
    (pkg / "room" / "c.py").write_text("from pkg.room import a\n")
    g = module_graph(pkg)
    assert g["pkg.room.c"] == {"pkg.room.a"} and "pkg" not in g
    assert cycle_edges(g) == {("pkg.room.a", "pkg.room.b"), ("pkg.room.b", "pkg.room.a")}
    (pkg / "room" / "b.py").write_text("X = 1\n")
    assert cycle_edges(module_graph(pkg)) == set()


def test_no_module_over_the_line_limit():
    long_ = {str(p.relative_to(ROOT)): n for p in ROOT.rglob("*.py")
             if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long_, f"modules over {MAX_MODULE_LINES} lines (split them along their jobs): {long_}"
