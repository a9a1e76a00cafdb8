"""auvfleet from Python: run Simulation 1 in-process, read it as arrays and data frames, export it.

    PYTHONPATH=. python examples/python_api.py --t-max 120 --out /tmp/api-run

Needs the interop extra for the tables and exports (pip install 'auvfleet[interop]').
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import auvfleet


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-max", type=float, default=120.0, help="simulated seconds")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, help="run folder (default: a temporary one)")
    args = ap.parse_args(argv)

    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": args.t_max}})
    run = auvfleet.run(sc, seed=args.seed, inprocess=True, out=args.out)
    print(f"{run.run_dir}: {run.status}")

    m = run.metrics
    print("formation error at the end (units of f):", m["scalars"].get("formation_error_final"))
    for v in run.vehicles:
        err = np.hypot(*(v.xhat[:, 6:8] - v.x[:, 6:8]).T)
        print(f"vehicle {v.id}: {len(v.t)} samples, final position ({v.x[-1, 6]:.1f}, {v.x[-1, 7]:.1f}) m, "
              f"mean estimate error {err.mean():.2f} m")

    steps = run.to_pandas("step")
    print(steps.groupby("vehicle_id")["x_0"].mean().rename("mean surge speed, m/s"))
    print("log kinds:", ", ".join(run.kinds()))

    out = Path(run.run_dir)
    missing = run.export(mcap=out / "run.mcap", parquet=out / "tables", force=True)
    print("exported run.mcap and tables/", "(missing: " + "; ".join(missing) + ")" if missing else "")
    print("replay:", run.view())
    return 0 if run.status == "completed" else 1


if __name__ == "__main__":
    raise SystemExit(main())
