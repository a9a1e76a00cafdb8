"""The ideal point of sec. 2.1: a holonomic 2-D double integrator driven by f, with a small lag.

State per point: position x, velocity v and the applied acceleration a, which follows the sampled
field f with a first-order lag:  a' = (f - a)/tau,  v' = a - c v,  x' = v.

Decision (sec. 2.1): the chapter says any lag makes the conservative system dissipative. For a pure
double integrator it does not: x'' = -k x(t - tau) ~ -k x + k tau x' is negatively damped (the
characteristic polynomial tau s^3 + s^2 + k has no s term, so Routh fails). The test vehicle therefore
also carries a linear drag c (the hydrodynamic damping of a real hull), which gives the dissipation.
Batched over points; f is held constant over each step of length dt (the guidance sample time).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from config.fields import param


@dataclass(frozen=True, kw_only=True)
class IdealPointParams:
    lag: float = param(1.0, "s", "ours (sec. 2.1 'small first-order lag')", "time constant of the applied acceleration")
    drag: float = param(0.07, "1/s", "ours", "linear velocity damping c; terminal speed A_0/c ~ 1.4 m/s")
    speed_max: float = param(float("inf"), "m/s", "ours", "optional speed cap (inf: none)")
    dt: float = param(0.2, "s", "ours (= guidance T)", "integration and field sampling step")

    def __post_init__(self) -> None:
        for name in ("lag", "dt", "speed_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"IdealPointParams.{name} must be positive")
        if not self.drag >= 0:
            raise ValueError("IdealPointParams.drag must be non-negative")


@dataclass(frozen=True)
class IdealPointState:
    x: np.ndarray  # (N, 2) m
    v: np.ndarray  # (N, 2) m/s
    a: np.ndarray  # (N, 2) m/s^2, lagged applied acceleration

    @classmethod
    def at_rest(cls, positions) -> "IdealPointState":
        x = np.array(positions, dtype=float).reshape(-1, 2)
        return cls(x=x, v=np.zeros_like(x), a=np.zeros_like(x))


def step(state: IdealPointState, f, params: IdealPointParams) -> IdealPointState:
    """Advance all points by dt under the sampled forces f (N, 2) (exact lag, semi-implicit Euler)."""
    f = np.asarray(f, dtype=float)
    alpha = -np.expm1(-params.dt / params.lag)
    a = state.a + alpha * (f - state.a)
    v = (state.v + params.dt * a) / (1.0 + params.dt * params.drag)
    if np.isfinite(params.speed_max):
        speed = np.linalg.norm(v, axis=-1, keepdims=True)
        v = v * np.minimum(1.0, params.speed_max / np.maximum(speed, 1e-300))
    x = state.x + params.dt * v
    return IdealPointState(x=x, v=v, a=a)


def simulate(state: IdealPointState, force: Callable[[np.ndarray, np.ndarray], np.ndarray],
             params: IdealPointParams, steps: int, record_every: int = 0):
    """Run ``steps`` steps with f = force(x, v) (both (N, 2)); returns (final state, trajectory).

    The trajectory is an array (n_records, N, 2) of positions, recorded every ``record_every``
    steps (empty when 0).
    """
    traj = []
    for k in range(steps):
        if record_every and k % record_every == 0:
            traj.append(state.x.copy())
        state = step(state, force(state.x, state.v), params)
    if record_every:
        traj.append(state.x.copy())
    return state, np.array(traj).reshape(-1, *state.x.shape)
