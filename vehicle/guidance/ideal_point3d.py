"""Ideal points of sec. 2.1 in three dimensions: fleets settling into a 3-D lattice (issue 19, item 2).

The same holonomic double integrator with lag and drag as ``vehicle/guidance/ideal_point.py``
(its ``step`` is dimension-free), driven by the 3-D lattice terms of ``lattice3d`` (vertex
attraction and safety spheres) plus the field's viscous damping. Used by the lattice tests and the lattice figure (bench/lattice3d_figure.py).
"""
from __future__ import annotations

import numpy as np

from vehicle.guidance.ideal_point import IdealPointParams, IdealPointState, step
from vehicle.guidance.lattice3d import lattice_forces3


def random_cloud(rng: np.random.Generator, fleets: int, n: int, diameter: float, center=(0.0, 0.0, 0.0)):
    """(fleets, n, 3) points uniform in a ball of the given diameter around ``center``."""
    u = rng.normal(size=(fleets, n, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    r = 0.5 * diameter * rng.random((fleets, n, 1)) ** (1.0 / 3.0)
    return u * r + np.asarray(center, float)


def simulate_fleets3(positions, guidance, point: IdealPointParams, steps: int, lattice: str,
                     z_ref: float = 0.0, record_every: int = 0):
    """R independent fleets of n ideal points (R, n, 3), peers known exactly, all one batch.
    Returns (final positions (R, n, 3), final velocities (R, n, 3), trajectory (records, R, n, 3))."""
    x0 = np.asarray(positions, dtype=float)
    R, n, _ = x0.shape
    idx = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=int).reshape(n, n - 1)
    state = IdealPointState(x=x0.reshape(-1, 3).copy(), v=np.zeros((R * n, 3)), a=np.zeros((R * n, 3)))
    traj = []
    for k in range(steps):
        if record_every and k % record_every == 0:
            traj.append(state.x.reshape(R, n, 3).copy())
        peers = state.x.reshape(R, n, 3)[:, idx, :].reshape(R * n, n - 1, 3)
        a_c, a_o = lattice_forces3(state.x, peers, guidance, lattice, z_ref)
        state = step(state, a_c + a_o - guidance.damping * state.v, point)
    if record_every:
        traj.append(state.x.reshape(R, n, 3).copy())
    return state.x.reshape(R, n, 3), state.v.reshape(R, n, 3), np.array(traj).reshape(-1, R, n, 3)
