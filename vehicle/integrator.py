"""Fixed-step classical Runge-Kutta (RK4) with sub-stepping; model-agnostic and batch-transparent."""
from __future__ import annotations

from typing import Callable

import numpy as np

from vehicle import kernels
from vehicle.kernels import plant as kplant

Derivative = Callable[[np.ndarray, np.ndarray], np.ndarray]


def rk4_step(f: Derivative, x, u, dt: float, substeps: int = 1) -> np.ndarray:
    """Advance ``x`` by ``dt`` with ``substeps`` RK4 steps of ``dt / substeps``, ``u`` held constant.

    ``f(x, u) -> xdot`` must accept whatever shape ``x`` has ((12,) or (N, 12) for the plant), so a
    batch of states is integrated with one ``f`` call per stage.

    If ``f`` is the plant's right-hand side (``AUVParams.rhs``, anything with ``plant_params``) and
    the compiled backend is active (``vehicle.kernels``), the whole step is one compiled call
    (``vehicle.kernels.plant.rk4`` / ``rk4_cols`` / ``rk4_batch``); :func:`rk4_step_reference` is the numpy oracle.
    """
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    plant = getattr(f, "plant_params", None)
    if plant is not None and kernels.compiled():
        x = np.asarray(x, dtype=np.float64)
        U = kplant.as_inputs(u)
        if x.ndim == 1 and U.shape[0] == 1:
            return kplant.rk4(x, U[0], float(dt), int(substeps), plant.packed)
        X2 = np.ascontiguousarray(x.reshape(-1, 12))
        if X2.shape[0] == 1 and U.shape[0] > 1:
            X2 = np.ascontiguousarray(np.broadcast_to(X2, (U.shape[0], 12)))
        if U.shape[0] == 1:                                          # one input held: SIMD over rows
            out = kplant.rk4_cols(X2, U[0], float(dt), int(substeps), plant.packed)
        else:
            out = kplant.rk4_batch(X2, U, float(dt), int(substeps), plant.packed)
        return out.reshape(x.shape) if x.ndim == 2 or U.shape[0] == 1 else out
    return rk4_step_reference(f, x, u, dt, substeps)


def rk4_step_reference(f: Derivative, x, u, dt: float, substeps: int = 1) -> np.ndarray:
    """The numpy RK4 of :func:`rk4_step`: one ``f`` call per stage, batch-transparent."""
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    x = np.asarray(x, dtype=float)
    h = dt / substeps
    h2, h6 = 0.5 * h, h / 6.0
    for _ in range(substeps):
        k1 = f(x, u)
        k2 = f(x + h2 * k1, u)
        k3 = f(x + h2 * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h6 * (k1 + 2.0 * (k2 + k3) + k4)
    return x


def simulate(f: Derivative, x0, u_fn: Callable[[float, np.ndarray], np.ndarray], dt: float,
             steps: int, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Integrate ``steps`` steps from ``x0``; ``u_fn(t, x)`` gives the input held over each step.

    Returns ``(t, xs)`` with ``t`` (steps+1,) and ``xs`` (steps+1, *x0.shape).
    """
    x = np.asarray(x0, dtype=float)
    xs = np.empty((steps + 1,) + x.shape)
    xs[0] = x
    for k in range(steps):
        x = rk4_step(f, x, u_fn(k * dt, x), dt, substeps)
        xs[k + 1] = x
    return dt * np.arange(steps + 1), xs
