"""A short run for the viewer tests, made through the real command line (so it also checks that
``auvfleet run`` writes ``view.html`` beside the report)."""
from __future__ import annotations

from pathlib import Path

from world.analysis.rundata import load_run

IX, IY, IPSI = 6, 7, 11


def short_scenario(path: Path, *, t_max_s: float = 40.0, loss_prob: float = 0.3, **clock) -> Path:
    """Simulation 1 cut to ``t_max_s`` with a lossy channel (so there are lost frames to draw)."""
    from config.scenario import builtin_scenario, load_scenario
    sc = load_scenario(builtin_scenario("sim1")).replace_block("world", t_max_s=t_max_s)
    sc = sc.replace_block("channel", loss_prob=loss_prob)
    if clock:
        sc = sc.replace_block("clock", **clock)
    path.write_text(sc.to_toml())
    return path


def make_run(tmp: Path) -> Path:
    from world.runtime.cli import main
    scen = short_scenario(tmp / "short.toml")
    run_dir = tmp / "run"
    code = main(["run", str(scen), "--inprocess", "--out", str(run_dir), "--quiet"])
    assert code == 0
    return run_dir


def step_records(run_dir: Path) -> dict[int, dict[float, dict]]:
    """vehicle id -> {t (rounded to 1e-6): step record} straight from the logs."""
    logs = load_run(run_dir)
    return {vid: {round(float(r["t"]), 6): r for r in pl.by_kind.get("step", [])}
            for vid, pl in logs.vehicles.items()}
