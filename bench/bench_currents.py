"""CPU cost of currents (issue 21): per vehicle-sample, still water beside ``uniform`` and ``file``.

A vehicle agent of Simulation 1 (plant RK4 at 0.1 s, the SP-UKF, guidance, autopilot; the
compiled kernels, warmed up first) runs ``--samples`` samples of T = 0.2 s in each water; the
CPU time (``time.process_time``) per sample is printed, and its ratio to still water (target:
within 1.3x). In a current the vehicle runs the 14-state filter and the field is evaluated at
every RK4 stage of the plant; ``file`` is a CF NetCDF grid (61 x 41 points, 4 depths, 13 times)
written to a temporary folder. Also printed: the plant step alone and the filter alone.

    PYTHONPATH=. python bench/bench_currents.py [--samples 3000] [--repeat 3]

On a shared machine the absolute numbers are noisy: the ratios are the result (the three waters are
measured in turn, --repeat rounds, and each keeps its best round).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from comms.ocean.current_file import write_test_file
from comms.ocean.currents import OceanParams
from config.scenario import builtin_scenario, load_scenario
from vehicle import kernels
from vehicle.agent import VehicleAgent
from vehicle.integrator import rk4_step


def _file(folder: Path) -> Path:
    north, east = np.linspace(-300.0, 900.0, 61), np.linspace(-300.0, 300.0, 41)
    depth, times = np.array([0.0, 10.0, 20.0, 50.0]), np.linspace(0.0, 1800.0, 13)
    T, Z, N, E = np.meshgrid(times, depth, north, east, indexing="ij")
    u = 0.2 + 0.1 * np.sin(N / 200.0) * np.cos(T / 600.0)
    v = 0.1 * np.cos(E / 150.0) + 0.0 * Z
    path = folder / "bench_current.nc"
    write_test_file(path, north, east, u, v, depth=depth, times=times)
    return path


def scenarios(folder: Path) -> dict:
    base = load_scenario(builtin_scenario("sim1"))
    return {
        "none": base,
        "uniform": dataclasses.replace(base, ocean=OceanParams(current="uniform", speed_m_s=0.3, direction_deg=90.0)),
        "file": dataclasses.replace(base, ocean=OceanParams(current="file", file=str(_file(folder)))),
    }


def per_sample(sc, samples: int) -> float:
    agent = VehicleAgent(sc, 0)
    agent.start_tick(list(sc.obstacles), sc.ids)
    agent.advance(50)                                  # warm path, caches
    t0 = time.process_time()
    agent.advance(samples)
    return (time.process_time() - t0) / samples


def plant_step(sc, n: int = 3000) -> float:
    agent = VehicleAgent(sc, 0)
    x, u = agent.x.copy(), np.array([0.05, 0.0, 125.0])
    field = agent.water.field
    rk4_step(sc.plant.rhs, x, u, 0.2, 2, field=field, t=0.0)
    t0 = time.process_time()
    for k in range(n):
        rk4_step(sc.plant.rhs, x, u, 0.2, 2, field=field, t=0.2 * k)
    return (time.process_time() - t0) / n


def filter_step(sc, n: int = 2000) -> float:
    agent = VehicleAgent(sc, 0)
    ukf, u, y = agent.ukf, np.array([0.05, 0.0, 125.0]), agent.x.copy()
    ukf.predict(u)
    ukf.update(y)
    t0 = time.process_time()
    for _ in range(n):
        ukf.predict(u)
        ukf.update(y)
    return (time.process_time() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args()
    print(f"kernels: {kernels.backend()}; warm-up {kernels.warm_up():.1f} s")
    with tempfile.TemporaryDirectory() as d:
        scs = scenarios(Path(d))
        for sc in scs.values():                          # compile / load every path once
            per_sample(sc, 20)
        best: dict[str, list[float]] = {name: [math.inf] * 3 for name in scs}
        for _ in range(a.repeat):                        # interleaved, so a load change hits all three
            for name, sc in scs.items():
                got = (per_sample(sc, a.samples), plant_step(sc), filter_step(sc))
                best[name] = [min(b, g) for b, g in zip(best[name], got)]
        rows = {name: tuple(v) for name, v in best.items()}
    base = rows["none"]
    print("| water | CPU per vehicle-sample (us) | ratio | plant step (us) | ratio | filter step (us) | ratio |")
    print("|---|---|---|---|---|---|---|")
    for name, (s, p, f) in rows.items():
        print(f"| {name} | {s * 1e6:.0f} | {s / base[0]:.2f} | {p * 1e6:.1f} | {p / base[1]:.2f} | "
              f"{f * 1e6:.0f} | {f / base[2]:.2f} |")
    print(f"(best of {a.repeat}; {a.samples} samples of T = 0.2 s; one vehicle of sim1, no peers heard)")


if __name__ == "__main__":
    main()
