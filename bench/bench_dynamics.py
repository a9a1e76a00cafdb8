"""Wall time per plant call: ``derivative`` and ``rk4_step`` for N = 1 and N = 25 states, numpy
reference and compiled kernels (``vehicle.kernels``) side by side.

Run: ``python bench/bench_dynamics.py`` (or ``make bench``). Prints a Markdown table; best of
several repeats, so the figures are the machine's floor rather than its mean under load.
"""
from __future__ import annotations

import sys
import timeit

import numpy as np

from config.seeding import rng
from vehicle import kernels
from vehicle.dynamics import AUVParams, derivative
from vehicle.integrator import rk4_step


def _states(n: int) -> tuple[np.ndarray, np.ndarray]:
    g = rng(0, "bench_dynamics", n)
    x = np.zeros((n, 12))
    x[:, 0] = g.uniform(1.0, 1.8, n)
    x[:, 1:6] = g.normal(0.0, 0.05, (n, 5))
    x[:, 9:12] = g.uniform(-0.3, 0.3, (n, 3))
    u = np.column_stack([g.uniform(-0.3, 0.3, n), g.uniform(-0.3, 0.3, n), g.uniform(80, 150, n)])
    return x, u


def bench(number: int = 2000, repeat: int = 7) -> list[tuple[str, int, str, float]]:
    p = AUVParams()
    rows = []
    for backend in ("numpy", "numba"):
        prev = kernels.set_backend(backend)
        try:
            for n in (1, 25):
                x, u = _states(n)
                if n == 1:
                    x, u = x[0], u[0]
                else:
                    u = u[0]                       # the sigma-point case: one input held for the batch
                for name, fn in (("derivative", lambda: derivative(x, u, p)),
                                 ("rk4_step, 2 sub-steps", lambda: rk4_step(p.rhs, x, u, 0.2, 2))):
                    fn()                           # warm the cached constants / compiled code
                    k = number if name == "derivative" else number // 8
                    best = min(timeit.repeat(fn, number=k, repeat=repeat)) / k
                    rows.append((name, n, backend, best * 1e6))
        finally:
            kernels.set_backend(prev)
    return rows


def main() -> int:
    rows = bench()
    ref = {(name, n): us for name, n, b, us in rows if b == "numpy"}
    print("| call | N | backend | us per call | us per state | speed-up |")
    print("|---|---|---|---|---|---|")
    for name, n, b, us in rows:
        print(f"| {name} | {n} | {b} | {us:.1f} | {us / n:.2f} | {ref[(name, n)] / us:.1f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
