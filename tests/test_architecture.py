"""The package's rooms import each other in one direction only (docs/architecture.md): no
import cycle between rooms, counting imports inside functions too."""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "src" / "usblcal"


def _module(p: Path) -> str:
    parts = list(p.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and not parts[1].startswith("__") else None


def room_graph() -> dict[str, set[str]]:
    """{room: rooms it imports}, from every ``from ... import`` of every module (any depth)."""
    graph: dict[str, set[str]] = {}
    for p in ROOT.rglob("*.py"):
        mod = _module(p)
        pkg = mod if p.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
                names = [target + "." + a.name for a in node.names] if not node.module else [target]
            else:
                names = [node.module or ""]
            for t in names:
                a, b = _room(mod), _room(t) if t.startswith("usblcal.") else None
                if a and b and a != b:
                    graph.setdefault(a, set()).add(b)
    return graph


def test_no_import_cycle_between_rooms():
    graph = room_graph()
    try:
        list(TopologicalSorter(graph).static_order())
    except CycleError as exc:       # pragma: no cover - the failure message is the point
        raise AssertionError(f"import cycle between rooms: {exc.args[1]}") from None

    def reaches(a: str, b: str) -> bool:
        seen, todo = set(), [a]
        while todo:
            x = todo.pop()
            if x == b:
                return True
            if x not in seen:
                seen.add(x)
                todo += graph.get(x, ())
        return False
    # the pipeline reads bottom up: nothing below imports what is above it
    ladder = ("frames", "read", "geometry", "correct", "estimate", "verify", "report", "cli")
    for i, low in enumerate(ladder):
        for high in ladder[i + 1:]:
            assert not reaches(low, high), f"{low} imports {high} (directly or not)"
    assert not reaches("calibration", "estimate") and not reaches("geometry", "calibration")
