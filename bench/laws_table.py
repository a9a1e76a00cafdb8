"""The guidance-laws table of the README (issue 24): potentials against flocking, paired by seed.

    python bench/laws_table.py SWEEP_DIR [SWEEP_DIR ...] [--out FILE.md]

Reads the sweep folders of ``config/experiments/laws*.toml`` (``results.csv`` and the copied
``experiment.toml``) and prints one row per scenario x comms condition x law with the number of
completed runs n: successes k/n, final formation error (f), minimum obstacle clearance (m), time
for every vehicle to arrive (s), frames per vehicle-minute -- each the mean over the seeds with
the smallest and largest value (a range, not an interval) -- and, on the flocking row, the paired
difference flocking - potentials of the final formation error over the seeds both laws completed.

Also a law-neutral shape measure read from the run logs: the lattice deviation, mean over the last
60 s and over the neighbour pairs (true distance below r = 1.2 f) of | |q_ij| - f | / f. The
formation error measures the chapter's axis-aligned square cell; an alpha-lattice of any
orientation or shape (a rhombus, two triangles) has a small lattice deviation but not a small
formation error.
"""
from __future__ import annotations

import argparse
import csv
import math
import tomllib
from pathlib import Path


def _f(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _comms(row: dict) -> str:
    if "channel.mac" in row:
        return f"fsk80 {row['channel.mac']} + intent"
    loss = _f(row.get("loss_prob")) or 0.0
    return "ideal" if loss == 0.0 else f"ideal, {loss:.0%} loss"


def _stat(rows: list[dict], key: str, digits: int) -> str:
    xs = [x for x in (_f(r.get(key)) for r in rows) if x is not None]
    if not xs:
        return "-"
    m = sum(xs) / len(xs)
    return f"{m:.{digits}f} ({min(xs):.{digits}f}-{max(xs):.{digits}f})"


def lattice_deviation(run_dir: Path, f: float = 30.0, window_s: float = 60.0) -> float | None:
    """Mean | |q_ij| - f | / f over neighbour pairs (|q_ij| < 1.2 f) in the last ``window_s``."""
    import numpy as np

    from world.analysis.rundata import load_run
    try:
        logs = load_run(run_dir)
    except Exception:
        return None
    tracks = []
    for _vid, log in sorted(logs.vehicles.items()):
        tab = log.table("step")
        tracks.append((np.asarray(tab["t"]), np.asarray(tab["x"])[:, 6:8]))
    if len(tracks) < 2:
        return None
    k = min(len(t) for t, _ in tracks)
    t = tracks[0][0][:k]
    xy = np.stack([x[:k] for _, x in tracks], axis=1)                  # (K, N, 2)
    last = t >= t[-1] - window_s
    d = np.linalg.norm(xy[last, :, None, :] - xy[last, None, :, :], axis=-1)
    iu = np.triu_indices(xy.shape[1], 1)
    dij = d[:, iu[0], iu[1]]
    near = dij < 1.2 * f
    return float(np.mean(np.abs(dij[near] - f)) / f) if near.any() else None


def table(dirs: list[Path]) -> str:
    cells: dict[tuple, list[dict]] = {}
    for d in dirs:
        scenario = tomllib.loads((d / "experiment.toml").read_text())["experiment"]["scenario"]
        with open(d / "results.csv", newline="") as fh:
            for r in csv.DictReader(fh):
                if r.get("status") == "completed":
                    r["lattice_deviation"] = lattice_deviation(d / r["run"])  # type: ignore[assignment]
                    cells.setdefault((scenario, _comms(r), r["guidance.law"]), []).append(r)
    head = ("| scenario | comms | law | n | success | final formation error (f) | min clearance (m) "
            "| all arrived by (s) | frames / vehicle-min | paired Δ formation error vs potentials (pairs) "
            "| lattice deviation (f) |")
    lines = [head, "|" + "---|" * 11]
    order = {"potentials": 0, "flocking": 1}
    comms_order = {"ideal": 0, "ideal, 60% loss": 1, "fsk80 tdma + intent": 2, "fsk80 event + intent": 3}
    for key in sorted(cells, key=lambda k: (k[0], comms_order.get(k[1], 9), k[1], order.get(k[2], 9))):
        scenario, comms, law = key
        rs = cells[key]
        ok = sum(1 for r in rs if _f(r.get("success")) == 1.0)
        arrived = [r for r in rs if _f(r.get("arrival_time_max_s")) is not None]
        paired = "-"
        base = cells.get((scenario, comms, "potentials"))
        if law != "potentials" and base:
            by_seed = {r["seed"]: _f(r.get("formation_error_final")) for r in base}
            diffs = [_f(r.get("formation_error_final")) - by_seed[r["seed"]] for r in rs  # type: ignore[operator]
                     if by_seed.get(r["seed"]) is not None and _f(r.get("formation_error_final")) is not None]
            if diffs:
                paired = f"{sum(diffs) / len(diffs):+.3f} ({min(diffs):+.3f} to {max(diffs):+.3f}; {len(diffs)})"
        lines.append(f"| {scenario} | {comms} | {law} | {len(rs)} | {ok}/{len(rs)} | "
                     f"{_stat(rs, 'formation_error_final', 3)} | {_stat(rs, 'min_clearance_m', 1)} | "
                     f"{_stat(arrived, 'arrival_time_max_s', 0)} ({len(arrived)}/{len(rs)} arrived) | "
                     f"{_stat(rs, 'messages_per_vehicle_minute', 2)} | {paired} | "
                     f"{_stat(rs, 'lattice_deviation', 3)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    text = table([d for d in a.sweeps if (d / "results.csv").exists()])
    print(text, end="")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
