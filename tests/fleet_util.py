"""Helpers for the fleet tests: load trajectories of a run, compare runs."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from world.analysis.rundata import load_run


def trajectories(run_dir: Path) -> dict[int, dict[str, np.ndarray]]:
    """vehicle id -> {"t", "x", "xhat"} arrays from the step records of a run."""
    logs = load_run(run_dir)
    out = {}
    for vid, log in logs.vehicles.items():
        tab = log.table("step")
        out[vid] = {"t": tab["t"], "x": tab["x"], "xhat": tab["xhat"]}
    return out


def max_difference(a: dict, b: dict) -> float:
    assert sorted(a) == sorted(b), (sorted(a), sorted(b))
    worst = 0.0
    for vid in a:
        assert a[vid]["x"].shape == b[vid]["x"].shape, (vid, a[vid]["x"].shape, b[vid]["x"].shape)
        for k in ("t", "x", "xhat"):
            worst = max(worst, float(np.max(np.abs(a[vid][k] - b[vid][k]))))
    return worst
