"""Fixed-step classical Runge-Kutta (RK4) with sub-stepping; model-agnostic and batch-transparent."""
from __future__ import annotations

from typing import Callable

import numpy as np

from vehicle import kernels
from vehicle.kernels import plant as kplant

Derivative = Callable[[np.ndarray, np.ndarray], np.ndarray]


def rk4_step(f: Derivative, x, u, dt: float, substeps: int = 1, *, field=None, t: float = 0.0) -> np.ndarray:
    """Advance ``x`` by ``dt`` with ``substeps`` RK4 steps of ``dt / substeps``, ``u`` held constant.

    ``f(x, u) -> xdot`` must accept whatever shape ``x`` has ((12,) or (N, 12) for the plant), so a
    batch of states is integrated with one ``f`` call per stage.

    If ``f`` is the plant's right-hand side (``AUVParams.rhs``, anything with ``plant_params``) and
    the compiled backend is active (``vehicle.kernels``), the whole step is one compiled call
    (``vehicle.kernels.plant.rk4`` / ``rk4_cols`` / ``rk4_batch``); :func:`rk4_step_reference` is the numpy oracle.

    ``field`` (a ``comms.ocean.currents.CurrentField`` that is not still water; issue 21): the step
    runs in that current from time ``t`` (``f`` must then be the plant's ``rhs``, ``x`` one state);
    see ``vehicle.dynamics.rk4_current_reference``.
    """
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    plant = getattr(f, "plant_params", None)
    if field is not None and field.active:
        return _rk4_in_current(plant, x, u, dt, substeps, field, t)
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


def _rk4_in_current(plant, x, u, dt: float, substeps: int, field, t: float) -> np.ndarray:
    if plant is None:
        raise ValueError("a current needs the plant's rhs (AUVParams.rhs)")
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (12,):
        raise ValueError("a step in a current takes one (12,) state")
    if kernels.compiled():
        return kplant.rk4_current(x, kplant.as_inputs(u)[0], float(dt), int(substeps), plant.packed,
                                  field.packed, float(t))
    from vehicle.dynamics import rk4_current_reference
    return rk4_current_reference(x, u, dt, substeps, plant, field, t)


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
