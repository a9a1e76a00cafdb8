"""A Markdown table of any sweep's cells (issue 12's side experiments: comms_layout, event_threshold).

    python bench/sweep_table.py runs/sweep-comms_layout [--out docs/results/comms_layout/table.md]

One row per grid cell of ``SWEEP/results.csv`` (its swept columns, as ``auvfleet compare`` reads them):
completed runs, successes with the Wilson 95 % interval, and mean [95 % interval, world.analysis.intervals] over
seeds of the final formation error, frames per vehicle-minute, age of information and peer error.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from comms_schemes_report import _f   # bench/ is on the path when this runs as a script
from world.analysis.compare import read_results
from world.runtime.sweep import interval

METRICS = (("formation_error_final", "final formation error (f)", 3),
           ("messages_per_vehicle_minute", "frames / vehicle-min", 2),
           ("aoi_mean_s", "age of information (s)", 1),
           ("peer_error_mean_m", "peer error (m)", 2))


def table(sweep: Path) -> str:
    keys, rows = read_results(sweep)
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("status") == "completed":
            cells.setdefault(tuple(r[k] for k in keys), []).append(r)
    head = "| " + " | ".join(keys) + " | runs | success | " + " | ".join(m[1] for m in METRICS) + " |"
    lines = [head, "|" + "---|" * (len(keys) + 2 + len(METRICS))]
    for cell, rs in cells.items():
        ok = sum(1 for r in rs if _f(r.get("success")) == 1.0)
        _, lo, hi, _ = interval([_f(r.get("success")) for r in rs], binary=True)
        out = [*cell, str(len(rs)), f"{ok}/{len(rs)} ({lo:.2f}-{hi:.2f})"]
        for key, _, d in METRICS:
            m, a, b, n = interval([_f(r.get(key)) for r in rs], bounded=True)
            out.append("-" if n == 0 else f"{m:.{d}f} [{a:.{d}f}, {b:.{d}f}]")
        lines.append("| " + " | ".join(out) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep", type=Path)
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    text = table(a.sweep)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
