"""Merge the two slot-reuse sweeps into one folder that ``auvfleet compare`` pairs by seed, and print
the per-cell table (issue 24, item 5; README "Slot handover for event and poll").

    python bench/slot_reuse_report.py runs/sweep-slot_reuse runs/sweep-slot_reuse_event1 runs/slot_reuse_merged
    auvfleet compare runs/slot_reuse_merged --baseline channel.mac=tdma --baseline channel.event_threshold_m=2

The first sweep's cells (tdma, event, poll) get ``channel.event_threshold_m`` = 2 (their value: the
default; tdma and poll ignore it), the second's (event at 1.0 / 1.5 m) ``channel.mac`` = event.
Means: Student t over seeds; success: Wilson; borrowed-slot share: frames sent in a handed slot over
all frames (the vehicles' end records).
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from collections import defaultdict
from pathlib import Path

from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from comms.runlog import load_log, vehicle_log_path  # noqa: E402


def merge(first: Path, second: Path, out: Path) -> list[dict]:
    rows = []
    for path, mac in ((first, None), (second, "event")):
        with open(path / "results.csv", newline="") as fh:
            for r in csv.DictReader(fh):
                rest = {k: v for k, v in r.items() if k not in ("channel.mac", "channel.event_threshold_m")}
                rows.append({"channel.mac": mac or r["channel.mac"],
                             "channel.event_threshold_m": r.get("channel.event_threshold_m", "2") if mac else "2",
                             **rest, "_sweep": str(path)})
    out.mkdir(parents=True, exist_ok=True)
    cols = [c for c in rows[0] if c != "_sweep"]
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return rows


def _t(x: list[float]) -> tuple[float, float, float]:
    n, m = len(x), sum(x) / len(x)
    if n < 2:
        return m, math.nan, math.nan
    h = stats.t.ppf(0.975, n - 1) * math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1) / n)
    return m, m - h, m + h


def _wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    p, d = k / n, 1 + z * z / n
    c, h = (p + z * z / (2 * n)) / d, z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _borrowed(r: dict) -> tuple[int, int]:
    d = Path(r["_sweep"]) / r["run"]
    b = s = 0
    for vid in range(int(r["n_vehicles"])):
        e = load_log(vehicle_log_path(d, vid)).by_kind["end"][-1]
        b += int(e.get("mac_borrowed", 0))
        s += sum(e["mac_sent"].values())
    return b, s


def table(rows: list[dict]) -> str:
    cells: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        if r["status"] == "completed":
            cells[(r["channel.mac"], f'{float(r["channel.event_threshold_m"]):g}')].append(r)
    out = ["| mac | event_threshold_m | n (seeds) | success (Wilson 95 %) | final formation error (f), mean [t 95 %] "
           "| frames / vehicle-min, mean [t 95 %] | borrowed-slot share | age of information (s) |",
           "|---|---|---|---|---|---|---|---|"]
    for key in sorted(cells, key=lambda k: (("tdma", "event", "poll").index(k[0]), -float(k[1]))):
        rs = cells[key]
        n, k = len(rs), sum(int(r["success"]) for r in rs)
        fe = _t([float(r["formation_error_final"]) for r in rs])
        fr = _t([float(r["messages_per_vehicle_minute"]) for r in rs])
        bs = [_borrowed(r) for r in rs]
        share = sum(b for b, _ in bs) / max(1, sum(s for _, s in bs))
        lo, hi = _wilson(k, n)
        seeds = ",".join(sorted((r["seed"] for r in rs), key=int))
        out.append(f"| {key[0]} | {key[1] if key[0] == 'event' else '-'} | {n} ({seeds}) | {k}/{n} ({lo:.2f}-{hi:.2f}) "
                   f"| {fe[0]:.3f} [{fe[1]:.3f}, {fe[2]:.3f}] | {fr[0]:.2f} [{fr[1]:.2f}, {fr[2]:.2f}] "
                   f"| {share:.2f} | {sum(float(r['aoi_mean_s']) for r in rs) / n:.1f} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    ap.add_argument("out", type=Path)
    a = ap.parse_args()
    print(table(merge(a.first, a.second, a.out)))


if __name__ == "__main__":
    main()
