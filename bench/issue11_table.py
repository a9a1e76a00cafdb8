"""Issue 11 tables: Simulation 1 and 2 over seeds 1-20 from run folders made by bench/issue11_runs.sh.

  python bench/issue11_table.py OUT_ROOT [--json FILE]

Per scenario: success (the scenario's criteria), collisions, final formation error (fraction of f),
and, over the parking samples (potential force below the park threshold, recomputed from the
logged force and estimate with the parking rule of docs/guidance.md), how many command |r_c| at or
beyond its limit r_max, beyond it, and full astern (n <= -0.99 n_max), also near rest (estimated u < 0.1 m/s). Sim 2 also: how many
vehicles pass the first obstacle (the circle) on its east (+y) side.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

try:
    from world.analysis.rundata import load_run
    from world.analysis.metrics import compute_metrics  # after the house move
except ImportError:  # pragma: no cover - before it
    from world.metrics import compute_metrics
    from world.runlog import load_run

from vehicle.guidance.params import GuidanceParams

G = GuidanceParams()
N_MAX = 157.0
IU, IR, IX, IY, IPSI = 0, 5, 6, 7, 11


def parking_stats(run_dir: Path) -> dict:
    logs = load_run(run_dir)
    out = dict(park=0, at_limit=0, beyond=0, astern=0, astern_rest=0, max_abs_rc=0.0)
    for vid, pl in logs.vehicles.items():
        rows = pl.by_kind.get("step", [])
        if not rows:
            continue
        f = np.array([r["force"] for r in rows], float)
        xh = np.array([r["xhat"] for r in rows], float)
        cmd = np.array([r["cmd"] for r in rows], float)
        n = np.array([r["u"][2] for r in rows], float)
        u = np.maximum(xh[:, IU], 0.0)
        psi = xh[:, IPSI]
        f_par = f[:, 0] * np.cos(psi) + f[:, 1] * np.sin(psi)
        f_perp = -f[:, 0] * np.sin(psi) + f[:, 1] * np.cos(psi)
        thr = np.where(u < G.rest_speed, G.park_force * G.unpark_factor, G.park_force)
        park = np.hypot(f_par + G.damping * u, f_perp) < thr
        rc = np.abs(cmd[:, 2])
        out["park"] += int(park.sum())
        out["at_limit"] += int((park & (rc >= G.r_max * (1 - 1e-6))).sum())
        out["beyond"] += int((park & (rc > G.r_max * (1 + 1e-6))).sum())
        out["astern"] += int((park & (n <= -0.99 * N_MAX)).sum())
        out["astern_rest"] += int((park & (n <= -0.99 * N_MAX) & (xh[:, IU] < 0.1)).sum())
        if park.any():
            out["max_abs_rc"] = max(out["max_abs_rc"], float(rc[park].max()))
    return out


def circle_sides(run_dir: Path, center=(130.0, 20.0)) -> int | None:
    """Vehicles passing the first obstacle (sim2's circle) on its east (+y) side."""
    logs = load_run(run_dir)
    east = 0
    for vid, pl in logs.vehicles.items():
        x = np.array([r["x"] for r in pl.by_kind.get("step", [])], float)
        if not len(x):
            return None
        k = np.argmax(x[:, IX] >= center[0])
        if x[k, IX] < center[0]:
            return None
        east += int(x[k, IY] > center[1])
    return east


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    root = Path(a.root)
    table = {}
    for sc in ("sim1", "sim2"):
        rows = []
        for seed in range(1, 21):
            d = root / f"{sc}-{seed}"
            if not (d / "summary.json").exists():
                continue
            full = compute_metrics(d)
            m = full["scalars"]
            # the chapter scenario's own criteria (README, issue 7), whatever the run folder's
            # scenario.toml says (runs from before the [criteria] table default to sim1's)
            crit = full["success"].get(sc)
            ok = all(crit.values()) if isinstance(crit, dict) else bool(m["success"])
            row = dict(seed=seed, success=ok,
                       collisions=int(m["collisions"]) + int(m["collisions_world"]),
                       fe=m["formation_error_final"], clearance=m["min_clearance_m"],
                       separation=m["min_separation_m"], last_arrival=m["arrival_time_max_s"],
                       **parking_stats(d))
            if sc == "sim2":
                row["east"] = circle_sides(d)
            rows.append(row)
        table[sc] = rows
        if not rows:
            continue
        fe = np.array([r["fe"] if r["fe"] is not None else np.nan for r in rows], float)
        s = [f"{sc}: {len(rows)} runs, success {sum(r['success'] for r in rows)}/{len(rows)}, "
             f"collisions {sum(r['collisions'] for r in rows)} (in {sum(r['collisions'] > 0 for r in rows)} runs), "
             f"final formation error mean {np.nanmean(fe):.3f} median {np.nanmedian(fe):.3f} max {np.nanmax(fe):.3f} (x f)",
             f"  parking samples {sum(r['park'] for r in rows)}; |r_c| at limit {sum(r['at_limit'] for r in rows)} "
             f"(in {sum(r['at_limit'] > 0 for r in rows)} runs), beyond limit {sum(r['beyond'] for r in rows)} "
             f"(max |r_c| {max(r['max_abs_rc'] for r in rows):.3g} rad/s); full astern {sum(r['astern'] for r in rows)} "
             f"(in {sum(r['astern'] > 0 for r in rows)} runs), of which at u < 0.1 m/s {sum(r['astern_rest'] for r in rows)} "
             f"(in {sum(r['astern_rest'] > 0 for r in rows)} runs)"]
        if sc == "sim2":
            from collections import Counter
            c = Counter(r["east"] for r in rows)
            s.append("  first obstacle, vehicles east of it (runs): " +
                     ", ".join(f"{k}: {v}" for k, v in sorted(c.items(), key=lambda kv: (kv[0] is None, kv[0] or 0))))
        s.append("  | seed | success | final formation error (f) | min obstacle clearance (m) | min separation (m) "
                 "| collisions | last arrival (s) | parking |r_c| at limit |")
        s.append("  |---|---|---|---|---|---|---|---|")
        for r in rows:
            def f1(v, fmt):
                return "-" if v is None else format(v, fmt)
            s.append(f"  | {r['seed']} | {'yes' if r['success'] else 'no'} | {f1(r['fe'], '.3f')} | "
                     f"{f1(r['clearance'], '.1f')} | {f1(r['separation'], '.1f')} | {r['collisions']} | "
                     f"{f1(r['last_arrival'], '.0f')} | {r['at_limit']} |")
        s.append("  per seed: " + " ".join(
            f"{r['seed']}:{'ok' if r['success'] else 'FAIL'}/{r['fe'] if r['fe'] is None else round(r['fe'], 3)}"
            f"/c{r['collisions']}/L{r['at_limit']}" + (f"/e{r['east']}" if sc == "sim2" else "") for r in rows))
        print("\n".join(s))
    if a.json:
        Path(a.json).write_text(json.dumps(table, indent=1, default=lambda o: None if isinstance(o, float) and not math.isfinite(o) else o))
    return 0


if __name__ == "__main__":
    sys.exit(main())
