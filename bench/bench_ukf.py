"""Wall time per filter step (predict + update): the batched SP-UKF against filterpy's stock
``UnscentedKalmanFilter`` calling the same plant model one sigma point at a time.

Both filters use the same sigma-point scheme (``MerweScaledSigmaPoints``, same alpha/beta/kappa,
angle-aware subtract, circular mean, wrapped residuals), the same Q, R, time step and RK4 with the
same sub-steps; the stock filter's ``fx`` is one ``rk4_step`` on a single (12,) row, so it calls
``derivative`` 25 x 4 x substeps times per step where the SP-UKF calls it 4 x substeps times on a
(25, 12) batch. Measurements are finite (the stock filter has no NaN handling).

The SP-UKF is timed on both backends (``vehicle.kernels``: the numpy reference and the compiled
kernels); the stock filter runs the compiled ``derivative`` one row at a time.

Run: ``python bench/bench_ukf.py``. Prints a Markdown table; best of several repeats.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from config.seeding import rng
from vehicle import kernels
from vehicle.dynamics import AUVParams, derivative
from vehicle.estimation import SPUKF, UKFParams
from vehicle.estimation.sigma import AngleAware
from vehicle.integrator import rk4_step
from vehicle.state import ANGLE_STATES, U, Z

DT = 0.2


def _inputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = rng(0, "bench_ukf")
    plant = AUVParams()
    x0 = np.zeros(12)
    x0[U], x0[Z] = 1.5, 10.0
    us = np.column_stack([g.uniform(-0.1, 0.1, n), g.uniform(-0.1, 0.1, n),
                          np.full(n, plant.n_for_speed(1.5))])
    ys = x0 + g.normal(0.0, 0.01, (n, 12))
    return x0, us, ys


def _stock(params: UKFParams, plant: AUVParams, x0: np.ndarray) -> UnscentedKalmanFilter:
    aa = AngleAware(ANGLE_STATES)
    f = lambda x, u: derivative(x, u, plant)  # noqa: E731
    points = MerweScaledSigmaPoints(12, alpha=params.alpha, beta=params.beta, kappa=params.kappa,
                                    subtract=aa.residual)
    ukf = UnscentedKalmanFilter(dim_x=12, dim_z=12, dt=DT, points=points,
                                fx=lambda x, dt, u: rk4_step(f, x, u, dt, params.substeps),
                                hx=lambda x: x, x_mean_fn=aa.mean, z_mean_fn=aa.mean,
                                residual_x=aa.residual, residual_z=aa.residual)
    ukf.x = x0.copy()
    ukf.P = params.matrix("P0")
    ukf.Q = params.matrix("Q")
    ukf.R = params.matrix("R")
    return ukf


def bench(steps: int = 100, repeat: int = 5) -> list[tuple[str, float]]:
    plant, params = AUVParams(), UKFParams()
    x0, us, ys = _inputs(steps)
    rows = []

    def run_spukf() -> None:
        ukf = SPUKF(params, plant, x0, dt=DT)
        for u, y in zip(us, ys):
            ukf.predict(u)
            ukf.update(y)

    def run_spukf_numpy() -> None:
        prev = kernels.set_backend("numpy")
        try:
            run_spukf()
        finally:
            kernels.set_backend(prev)

    def run_stock() -> None:
        ukf = _stock(params, plant, x0)
        for u, y in zip(us, ys):
            ukf.predict(u=u)
            ukf.update(y)

    for name, fn in (("SPUKF, compiled kernels (vehicle.kernels.ukf)", run_spukf),
                     ("SPUKF, numpy reference, batched (25, 12) propagation", run_spukf_numpy),
                     ("filterpy UnscentedKalmanFilter, one point at a time", run_stock)):
        fn()                                             # warm-up
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        rows.append((name, best / steps * 1e3))
    return rows


def main() -> int:
    rows = bench()
    ref = rows[0][1]
    print(f"| filter step (predict + update), 12 states, 25 sigma points, RK4 x{UKFParams().substeps} | ms per step | ratio |")
    print("|---|---|---|")
    for name, ms in rows:
        print(f"| {name} | {ms:.3f} | {ms / ref:.1f}x |")
    print(f"\nspeed-up of the compiled filter over the numpy reference: {rows[1][1] / ref:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
