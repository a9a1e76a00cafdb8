"""CPU per vehicle-sample with the sonar off, MSIS and FLS (issue 20, item 7).

In-process Simulation 1 (4 vehicles, seed 1, the first T_SIM s), process CPU time (user + system of
this process: less sensitive to other jobs on the machine than wall time), after one warm-up run that
compiles the kernels. Also the world's share (the sonar simulator) and the tracker's share by profiling
nothing: the figures are whole-run CPU divided by vehicle-samples.

    python bench/bench_sonar.py [--t-sim 200] [--loss 1.0]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def run(kind: str, t_sim: float, loss: float) -> tuple[float, float]:
    from config.scenario import builtin_scenario, load_scenario
    from world.runtime.inprocess import run_inprocess
    sc = load_scenario(builtin_scenario("sim1"))
    sc = sc.replace_block("world", t_max_s=t_sim).replace_block("sonar", kind=kind)
    sc = sc.replace_block("channel", loss_prob=loss)
    with tempfile.TemporaryDirectory() as d:
        c0, w0 = time.process_time(), time.perf_counter()
        run_inprocess(sc, Path(d))
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    samples = len(sc.ids) * t_sim / sc.guidance.T
    return 1e3 * cpu / samples, 1e3 * wall / samples


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-sim", type=float, default=200.0)
    ap.add_argument("--loss", type=float, default=0.0, help="channel loss (1.0: no comms)")
    args = ap.parse_args()
    run("msis", 5.0, args.loss)      # warm-up: compile and load the kernels
    print(f"sim1, 4 vehicles, {args.t_sim:.0f} s simulated, loss {args.loss}, load average "
          f"{os.getloadavg()[0]:.1f}")
    print("| sonar | CPU ms per vehicle-sample | wall ms per vehicle-sample | CPU vs none |")
    print("|---|---|---|---|")
    base = None
    for kind in ("none", "msis", "fls"):
        cpu, wall = run(kind, args.t_sim, args.loss)
        base = base or cpu
        print(f"| {kind} | {cpu:.3f} | {wall:.3f} | {cpu / base:.2f}x |")


if __name__ == "__main__":
    main()
