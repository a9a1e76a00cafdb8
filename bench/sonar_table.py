"""The README's sonar tables (issue 20) from one or more sweep folders' results.csv.

    python bench/sonar_table.py SWEEP_DIR [SWEEP_DIR ...] [--axis sonar.kind]

One row per cell (the swept columns), n = the completed runs behind it; intervals from
world/analysis/intervals.py (Wilson for success, the clipped skewness-corrected t for means).
"""
from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

from world.analysis.intervals import metric_interval, rate_interval

COLS = [("formation_error_final", "final formation error (f)", 3),
        ("ospa_mean_m", "OSPA mean (m)", 2),
        ("peer_assigned_error_mean_m", "peer error, assigned (m)", 2),
        ("identity_swaps", "identity swaps", 1),
        ("sonar_peer_detections_per_vehicle_min", "peer detections / vehicle-min", 1),
        ("sonar_false_alarms_per_vehicle_min", "false alarms / vehicle-min", 1)]


def _f(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sweeps", nargs="+")
    ap.add_argument("--axis", action="append", default=None)
    a = ap.parse_args()
    cells: dict[tuple, list[dict]] = defaultdict(list)
    for d in a.sweeps:
        rows = list(csv.DictReader(open(Path(d) / "results.csv")))
        axes = a.axis or [k for k in rows[0] if "." in k or k in ("loss_prob",)]
        for r in rows:
            if r["status"] == "completed":
                cells[(Path(d).name, *[f"{k}={r[k]}" for k in axes])].append(r)
    head = ["sweep", "cell", "n", "success [95 % Wilson]", "collision-free runs", "min separation (m)",
            *[c[1] + " [95 %]" for c in COLS]]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for key, rs in sorted(cells.items()):
        ok = [1.0 if r["success"] in ("True", "true", "1") else 0.0 for r in rs]
        s = rate_interval(ok)
        free = sum(1 for r in rs if (_f(r["collisions"]) or 0) == 0)
        sep = min(_f(r["min_separation_m"]) or float("inf") for r in rs)
        out = [key[0], ", ".join(key[1:]), str(len(rs)), f"{int(sum(ok))}/{len(rs)} [{s.lo:.2f}, {s.hi:.2f}]",
               f"{free}/{len(rs)}", f"{sep:.1f}"]
        for m, _, dg in COLS:
            iv = metric_interval(m, [_f(r[m]) for r in rs])
            out.append(f"{iv.mean:.{dg}f} [{iv.lo:.{dg}f}, {iv.hi:.{dg}f}]")
        print("| " + " | ".join(out) + " |")


if __name__ == "__main__":
    main()
