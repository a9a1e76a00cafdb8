"""Per-run results and the CSV files made of them: ``results.csv`` (a pure function of the
experiment and the code: sorted, no wall times or hosts) and ``timing.csv`` (what it leaves out)."""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from world.runtime.sweep.plan import RunSpec

NONDETERMINISTIC = ("wall_s",)         # scalars that depend on the machine, kept out of results.csv


@dataclass
class RunResult:
    spec: RunSpec
    status: str
    metrics: dict
    skipped: bool = False
    wall_s: float = 0.0
    error: str | None = None
    host: str = ""
    runner: str = ""


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    return v


def result_rows(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    """results.csv: a pure function of the experiment and the code (sorted; no wall times or hosts),
    so the same sweep run by any executor gives the same file byte for byte."""
    results = sorted(results, key=lambda r: (tuple(r.spec.point[a] for a in axes), r.spec.seed))
    scalar_keys: list[str] = []
    for r in results:
        for k in r.metrics.get("scalars", {}):
            if k not in scalar_keys and k not in NONDETERMINISTIC:
                scalar_keys.append(k)
    cols = [*axes, "seed", "status", "error", "run", "key", "stop_reason", *scalar_keys]
    rows = []
    for r in results:
        s = r.metrics.get("scalars", {})
        row: dict[str, Any] = {a: r.spec.point[a] for a in axes}
        err = r.error if r.error is not None else (r.metrics.get("run") or {}).get("error")
        row.update(seed=r.spec.seed, status=r.status, error="" if r.status == "completed" else (err or ""),
                   run=f"runs/{r.spec.name}", key=r.spec.key,
                   stop_reason=(r.metrics.get("run") or {}).get("stop_reason") or "")
        row.update({k: _cell(s.get(k)) for k in scalar_keys})
        rows.append(row)
    return cols, rows


def timing_rows(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    results = sorted(results, key=lambda r: (tuple(r.spec.point[a] for a in axes), r.spec.seed))
    cols = ["run", "status", "runner", "host", "wall_s", "skipped"]
    return cols, [{"run": f"runs/{r.spec.name}", "status": r.status, "runner": r.runner, "host": r.host,
                   "wall_s": f"{r.wall_s:.3f}", "skipped": int(r.skipped)} for r in results]


def write_csv(path: Path, cols: list[str], rows: list[dict]) -> Path:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow({c: row.get(c, "") for c in cols})
    tmp.replace(path)
    return path

