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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from config.fields import param


@dataclass(frozen=True, kw_only=True)
class IdealPointParams:
    lag: float = param(0.3, "s", "ours (sec. 2.1 'small first-order lag')",
                       "time constant of the applied acceleration (kept small: a lag destabilizes)")
    drag: float = param(0.07, "1/s", "ours", "linear velocity damping c; terminal speed A_0/c ~ 1.4 m/s")
    speed_max: float = param(1.8, "m/s", "ours (= GuidanceParams.u_max)", "speed cap (inf: none)")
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
    def at_rest(cls, positions) -> IdealPointState:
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


def _peer_index(n: int) -> np.ndarray:
    """(n, n-1): for each member, the indices of the others."""
    return np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=int).reshape(n, n - 1)


def simulate_fleets(positions, guidance, point: IdealPointParams, steps: int, waypoint=None,
                    obstacles=(), record_every: int = 0, velocities=None, escape=None):
    """Fleets of ideal points, each member steered by total_force with the others as peers.

    ``escape``: an :class:`vehicle.guidance.escape.EscapeParams` puts the concave-trap escape layer
    between the field and the point (as the agent does before the conditioning); None: the field alone.

    positions (R, n, 2): R independent fleets of n points, all simulated as one batch (peers are
    known exactly). Returns (final positions (R, n, 2), final velocities (R, n, 2), trajectory
    (n_records, R, n, 2)).
    """
    from comms.obstacles import pack_obstacles
    from vehicle.guidance.field import (
        total_force_batch,  # local: keeps this module plant-free
    )

    x0 = np.asarray(positions, dtype=float)
    R, n, _ = x0.shape
    idx = _peer_index(n)
    packed = pack_obstacles(obstacles)
    state = IdealPointState.at_rest(x0.reshape(-1, 2))
    if velocities is not None:
        state = IdealPointState(x=state.x, v=np.asarray(velocities, float).reshape(-1, 2).copy(), a=state.a)

    rotor = [None]  # the rotor's hysteresis state, carried from sample to sample
    if escape is not None:
        from vehicle.guidance.escape import EscapeState
        from vehicle.guidance.escape import escape as escape_layer
        esc = [EscapeState.fresh(R * n)]
    k = [0]

    def force(x, v):
        xf = x.reshape(R, n, 2)
        peers = xf[:, idx, :].reshape(R * n, n - 1, 2)
        f, parts = total_force_batch(x, v, waypoint, packed, peers, guidance, rotor_state=rotor[0])
        rotor[0] = parts.rotor_state
        if escape is not None:
            f, esc[0] = escape_layer(esc[0], k[0] * point.dt, x, v, f, waypoint, packed, escape)
        k[0] += 1
        return f

    final, traj = simulate(state, force, point, steps, record_every)
    return final.x.reshape(R, n, 2), final.v.reshape(R, n, 2), traj.reshape(-1, R, n, 2)


def random_release(rng: np.random.Generator, fleets: int, n: int, diameter: float) -> np.ndarray:
    """(fleets, n, 2) points uniform in a disc of the given diameter (all within it of each other)."""
    r = 0.5 * diameter * np.sqrt(rng.random((fleets, n)))
    th = 2.0 * np.pi * rng.random((fleets, n))
    return np.stack((r * np.cos(th), r * np.sin(th)), axis=-1)
