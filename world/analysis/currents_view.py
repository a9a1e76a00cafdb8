"""The current field of a run, for the report and the replay page (issue 21).

``run_field(run_dir)`` rebuilds the true field from the run's resolved ``scenario.toml`` (a
function of the scenario and seed, like everything else); ``arrow_grid`` samples it on a coarse
grid over the map at the mission depth; ``current_series`` reads each vehicle's true and
estimated current from its step records (``cur``, ``cur_hat`` of ``vehicle/currents.py``).
Still-water runs give ``None`` / empty results and draw nothing.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def run_field(run_dir: Path):
    """``(field, scenario)`` of a run with moving water, else ``(None, scenario or None)``."""
    try:
        from config.scenario import load_scenario
        sc = load_scenario(Path(run_dir) / "scenario.toml")
    except Exception:  # noqa: BLE001 - an unreadable scenario: no field to draw
        return None, None
    if not sc.ocean.active:
        return None, sc
    from comms.ocean.currents import build_field
    try:
        return build_field(sc.ocean, sc.field_context()), sc
    except ValueError:
        return None, sc


def arrow_grid(field, bounds: tuple[float, float, float, float], depth: float, t: float,
               n: int = 14) -> np.ndarray:
    """``(k, 4)`` rows ``[x, y, v_n, v_e]`` on an ``n``-across grid over ``bounds`` (x0, x1, y0, y1)."""
    x0, x1, y0, y1 = bounds
    span = max(x1 - x0, y1 - y0, 1.0)
    step = span / n
    xs = np.arange(x0, x1 + 0.5 * step, step)
    ys = np.arange(y0, y1 + 0.5 * step, step)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, depth)])
    V = field.velocity(P, t)
    return np.column_stack([P[:, 0], P[:, 1], V[:, 0], V[:, 1]])


def current_series(rows: list[dict]) -> dict[str, np.ndarray] | None:
    """``{"t", "cur" (k, 2), "cur_hat" (k, 2), "cur_sd" (k, 2)}`` of a vehicle's step records, or
    None when it logged no current."""
    keep = [r for r in rows if r.get("cur") is not None]
    if not keep:
        return None
    nan2 = [np.nan, np.nan]
    hat = np.asarray([r.get("cur_hat", nan2) for r in keep], float)
    var = np.asarray([r.get("cur_var", nan2) for r in keep], float)
    return {"t": np.asarray([r["t"] for r in keep], float), "cur": np.asarray([r["cur"] for r in keep], float),
            "cur_hat": hat, "cur_sd": np.sqrt(np.maximum(var, 0.0))}


__all__ = ["run_field", "arrow_grid", "current_series"]
