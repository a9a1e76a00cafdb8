"""The sweep package's shape: one module per job, no import cycle with world.runtime.cluster (the
cycle the old single module had: sweep imported cluster, which imported sweep back), and the
public names of the old module still importable from the package."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "world" / "runtime" / "sweep"


def _modules() -> dict[str, Path]:
    mods = {f"world.runtime.sweep.{p.stem}": p for p in PKG.glob("*.py") if p.stem != "__init__"}
    mods["world.runtime.cluster"] = ROOT / "world" / "runtime" / "cluster.py"
    return mods


def _imports(path: Path, known: set[str]) -> set[str]:
    """Every module of ``known`` that ``path`` imports, at module level or inside a function."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out |= {n for n in names if n in known}
        if "world.runtime.sweep" in names:        # the package itself: its __init__ imports the driver
            out.add("world.runtime.sweep.driver")
    return out


@pytest.mark.unit
def test_no_import_cycle_between_the_sweep_modules_and_cluster():
    mods = _modules()
    graph = {m: _imports(p, set(mods)) - {m} for m, p in mods.items()}
    assert "world.runtime.sweep.task" in graph["world.runtime.cluster"]        # the check sees edges
    assert "world.runtime.cluster" in graph["world.runtime.sweep.driver"]
    # depth-first search for a cycle
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(graph[m]):
            assert state.get(n) != 1, f"import cycle: {' -> '.join(path + [m, n])}"
            if n not in state:
                visit(n, path + [m])
        state[m] = 2
    for m in sorted(graph):
        if m not in state:
            visit(m, [])


@pytest.mark.unit
def test_the_old_public_names_are_exported_by_the_package():
    import world.runtime.sweep as sweep
    for name in ("run_sweep", "run_task", "load_experiment", "plan", "grid_points", "slug_of", "run_key",
                 "scenario_from_text", "interval", "SweepProgress", "SweepBusy", "RunResult", "RunSpec",
                 "RunTask", "Outcome", "run_here", "run_processes", "pack_folder", "unpack_folder",
                 "failed_outcome", "finalize", "finished_result", "task_of", "summarize", "result_rows",
                 "write_outputs", "LocalExecutor", "_lock"):
        assert hasattr(sweep, name), name
    assert sorted(sweep.__all__) == sorted(set(sweep.__all__))
    assert all(hasattr(sweep, n) for n in sweep.__all__)
