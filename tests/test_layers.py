"""The package layers: config <- comms <- vehicle <- world <- auvfleet (the Python API); every import
points left (or stays put).

Walks every module of the five packages with ``ast`` (module-level and function-local imports alike)
and fails on any import of a package to the right of the importer. ``config/scenario.py`` is the one
composition root: it may name every package's parameter classes. Only the process shells and the
zenoh plumbing may import zenoh.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"config": 0, "comms": 1, "vehicle": 2, "world": 3, "auvfleet": 4}
COMPOSITION_ROOTS = {"config/scenario.py"}
ZENOH_ALLOWED = {"comms/session.py", "comms/zenoh_config.py", "comms/shell.py", "vehicle/node.py",
                 "world/node.py", "world/interop/ros2_live.py", "world/runtime/hostrouter.py"}


def modules() -> list[Path]:
    out = []
    for pkg in LAYERS:
        out += sorted(p for p in (ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts)
    return out


def imported(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path`` (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = list(path.relative_to(root).parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append((node.lineno, name))
    return out


def violations() -> list[str]:
    bad = []
    for path in modules():
        rel = path.relative_to(ROOT).as_posix()
        own = LAYERS[rel.split("/", 1)[0]]
        for line, name in imported(path):
            top = name.split(".", 1)[0]
            if top == "zenoh" and rel not in ZENOH_ALLOWED:
                bad.append(f"{rel}:{line}: imports zenoh (only process shells may)")
            if top in LAYERS and LAYERS[top] > own and rel not in COMPOSITION_ROOTS:
                bad.append(f"{rel}:{line}: {top} (layer {LAYERS[top]}) imported from layer {own}: {name}")
    return bad


def test_every_import_points_left():
    assert modules(), "no modules found"
    assert violations() == []


def test_the_walker_sees_function_local_imports(tmp_path):
    # the walker must find imports inside functions, or the layer test could not fail on them
    p = tmp_path / "vehicle" / "m.py"
    p.parent.mkdir()
    p.write_text("def f():\n    from world.core import WorldCore\n    import zenoh\n    from . import x\n")
    assert sorted(n for _, n in imported(p, tmp_path)) == ["vehicle", "world.core", "zenoh"]
