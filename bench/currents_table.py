"""The currents experiment's table (issue 21): where the formation holds and where it breaks.

    python bench/currents_table.py runs/sweep-currents runs/sweep-currents_sim2 [--out docs/results/currents/table.md]

One row per (scenario, direction, speed) cell of each sweep's ``results.csv`` with the completed
runs ``n``: successes (the scenario's own criteria) with the Wilson 95 % interval, mean [95 %
bootstrap interval] over seeds of the final formation error, the arrival time of the last vehicle,
the minimum obstacle clearance (the smallest over the cell's runs), collisions (runs with one), and
the current-estimate error (fleet mean of |c_hat - c| after 120 s, read from each run's step logs).
Paired by seed: the same seeds in every cell, so differences between cells are the current's.
"""
from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from world.analysis.currents_view import current_series
from world.analysis.rundata import load_run
from world.runtime.sweep import interval

CRUISE = 1.5        # m/s: A_0 / damping of GuidanceParams (u_max 1.8 m/s)


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def estimate_error(run_dir: Path, after_s: float = 120.0) -> float:
    """Fleet mean of |c_hat - c| over the samples after ``after_s`` (NaN if none logged)."""
    try:
        logs = load_run(run_dir)
    except Exception:  # noqa: BLE001
        return math.nan
    errs = []
    for plog in logs.vehicles.values():
        c = current_series(plog.by_kind.get("step", []))
        if c is None:
            continue
        w = c["t"] >= after_s
        if np.any(w):
            errs.append(np.hypot(*(c["cur_hat"][w] - c["cur"][w]).T).mean())
    return float(np.mean(errs)) if errs else math.nan


def rows_of(sweep: Path) -> tuple[str, list[dict]]:
    name = sweep.name.replace("sweep-", "")
    with open(sweep / "results.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("status") == "completed"]
    for r in rows:
        r["_est"] = estimate_error(sweep / r["run"])
    return name, rows


def table(sweeps: list[Path]) -> str:
    head = ("| scenario | direction | speed (m/s) | speed / cruise | n | success | final formation error (f) | "
            "last arrival (s) | min clearance (m) | collisions | current error after 120 s (m/s) |")
    lines = [head, "|" + "---|" * 11]
    for sweep in sweeps:
        name, rows = rows_of(sweep)
        scen = "sim1" if name == "currents" else "sim2"
        cells: dict[tuple[float, float], list[dict]] = {}
        for r in rows:
            cells.setdefault((_f(r["ocean.direction_deg"]), _f(r["ocean.speed_m_s"])), []).append(r)
        for (d, s), rs in sorted(cells.items()):
            succ = [_f(r["success"]) for r in rs]
            _, lo, hi, _ = interval(succ, binary=True)
            fe = interval([_f(r["formation_error_final"]) for r in rs], bounded=True)
            at = [_f(r["arrival_time_max_s"]) for r in rs]
            at = [v for v in at if math.isfinite(v)]
            clear = min(_f(r["min_clearance_m"]) for r in rs)
            coll = sum(1 for r in rs if _f(r["collisions"]) > 0)
            est = [r["_est"] for r in rs if math.isfinite(r["_est"])]
            direction = "along (0 deg)" if d == 0 else "cross (90 deg)"
            fe_txt = "-" if fe[3] == 0 else f"{fe[0]:.3f} [{fe[1]:.3f}, {fe[2]:.3f}]"
            lines.append(f"| {scen} | {direction} | {s:g} | {s / CRUISE:.2f} | {len(rs)} | "
                         f"{int(sum(succ))}/{len(rs)} ({lo:.2f}-{hi:.2f}) | {fe_txt} | "
                         f"{(f'{np.mean(at):.0f}' if at else 'never all')} | {clear:.1f} | {coll}/{len(rs)} | "
                         f"{(f'{np.mean(est):.3f}' if est else '-')} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    text = table(a.sweeps)
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)


if __name__ == "__main__":
    main()
