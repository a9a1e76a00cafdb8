"""Benchmark: real-time factor of full-fidelity fleets, over zenoh (one process per vehicle) and
in-process. Prints a table. Targets (issue 5, this 2-core machine): 4 vehicles over zenoh at least
20x real time; zenoh lockstep at most 1.5x slower than the in-process runner for the same fleet.

    python bench/bench_fleet.py [--sim-s 120] [--sizes 4,8,16]
"""
from __future__ import annotations

import argparse
import dataclasses
import resource
import tempfile
import time
from pathlib import Path

from config.scenario import VehicleSpec, builtin_scenario, load_scenario
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch


def fleet(n: int, sim_s: float):
    """Simulation 1 with ``n`` vehicles on a square grid of spacing f."""
    sc = load_scenario(builtin_scenario("sim1"))
    f = sc.guidance.f
    side = int(n ** 0.5 + 0.999)
    vehicles = tuple(VehicleSpec(id=i, position=(-f * (i // side), f * (i % side)), depth_m=10.0,
                                 heading_deg=0.0, speed=0.5) for i in range(n))
    sc = dataclasses.replace(sc, vehicles=vehicles)
    return sc.replace_block("world", t_max_s=sim_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sim-s", type=float, default=120.0, help="simulated seconds per run")
    ap.add_argument("--sizes", default="4,8,16", help="fleet sizes run over zenoh")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    rows, startup = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sc4 = fleet(4, args.sim_s)
        t0 = time.monotonic()
        run_inprocess(sc4, tmp / "inproc-4")
        wall = time.monotonic() - t0
        rows.append(("in-process", 4, args.sim_s, wall))
        for n in sizes:
            last = {}
            rec = launch(fleet(n, args.sim_s), tmp / f"zenoh-{n}", quiet=True, inherit_signals=False,
                         on_event=lambda ev, _sup: last.update(ev) if ev.get("event") == "progress" else None)
            if rec["status"] != "completed":
                raise SystemExit(f"{n}-vehicle run failed: {rec}")
            # the world's own wall time from tick 0 to the last tick (process start-up excluded,
            # it is reported separately)
            rows.append(("zenoh lockstep", n, args.sim_s, last["wall"]))
            startup.append((n, rec["wall_s"] - last["wall"]))
    print(f"{'runner':<16} {'vehicles':>8} {'sim s':>7} {'wall s':>8} {'x real time':>12}")
    for runner, n, sim, wall in rows:
        print(f"{runner:<16} {n:>8} {sim:>7.0f} {wall:>8.2f} {sim / wall:>12.1f}")
    for n, s_ in startup:
        print(f"(start-up and shut-down of the {n}-vehicle fleet: {s_:.1f} s wall)")
    inproc = rows[0][3]
    z4 = next(r[3] for r in rows if r[0] == "zenoh lockstep" and r[1] == 4)
    print(f"\nzenoh / in-process wall time, 4 vehicles: {z4 / inproc:.2f} (target <= 1.5)")
    print(f"4 vehicles over zenoh: {args.sim_s / z4:.1f}x real time (target >= 20)")
    print(f"launcher peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB; "
          f"largest child: {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
