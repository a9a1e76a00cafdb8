"""Obstacle rotor of sec. 2.4 (eqs. 22-29): a tangential term that removes local minima.

Decision (eq. 29, SEED-NOTES): the rotor of obstacle i acts where the obstacle lies between the
vehicle and the way-point, i.e. where the direction to the way-point has a negative component along
the outward normal n_i; it pushes along the boundary, t = side * perp(n_i) with perp(n) = (-n_y, n_x)
and side = -sign((w - x_i)/|w - x_i| x n_i) (x_i the obstacle centre, eq. 28), which sends the
vehicle round on the side it is already on (the shorter way for a centred way-point). When that
cross product vanishes (way-point exactly behind the obstacle, which for a rectangle holds on a whole
face square to it) the tie is broken, by default, by the vehicle's side of the line from the
obstacle centre to the way-point, then by the velocity's tangential component (eq. 29, case r_i = 1),
then +1; ``rotor_tie_break = "velocity"`` puts the velocity first, as printed. The default is
position-first because, measured in a U-shaped trap, velocity-first makes the point shuttle between
the inner corners, gaining speed from the rotor and penetrating the walls (docs/guidance.md), and a
noisy velocity estimate flips the side of a vehicle approaching a face head-on.
Magnitude eq. 26, a_r = A_r/d^2 exp(A_r/d), saturated like the obstacle term. A_r = 0 turns it off.
"""
from __future__ import annotations

import numpy as np

from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import obstacle_magnitude


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _unit(v: np.ndarray):
    norm = np.hypot(v[..., 0], v[..., 1])
    ok = norm > 0.0
    return v / np.where(ok, norm, 1.0)[..., None], ok


def rotor_forces(position, velocity, waypoint, d, n, centers, params: GuidanceParams) -> np.ndarray:
    """Per-obstacle rotor forces (..., K, 2).

    position, velocity (..., 2); waypoint (2,) or None (then no rotor); d (..., K) and n (..., K, 2)
    from the obstacles' distance_normal at ``position``; centers (K, 2).
    """
    d = np.asarray(d, dtype=float)
    n = np.asarray(n, dtype=float)
    out_shape = n.shape
    if waypoint is None or params.A_r == 0.0 or out_shape[-2] == 0:
        return np.zeros(out_shape)
    x = np.asarray(position, dtype=float)[..., None, :]  # (..., 1, 2)
    v = np.asarray(velocity, dtype=float)[..., None, :]
    w = np.asarray(waypoint, dtype=float)
    c = np.asarray(centers, dtype=float)
    tol = params.rotor_align_tol

    to_wp, has_wp = _unit(w - x)  # vehicle -> way-point
    active = has_wp & (np.sum(to_wp * n, axis=-1) < 0.0)  # obstacle between vehicle and way-point

    perp = np.stack((-n[..., 1], n[..., 0]), axis=-1)
    c_to_wp, c_ok = _unit(w - c)  # eq. 28: direction from the obstacle centre to the way-point
    c_to_wp = np.where(c_ok[..., None], c_to_wp, to_wp)
    cr = _cross(c_to_wp, n)  # eq. 29, case 0 <= r_i < 1
    v_t = np.sum(v * perp, axis=-1)  # eq. 29, case r_i = 1: the velocity's tangential component
    speed = np.hypot(v[..., 0], v[..., 1])
    rel, _ = _unit(x - c)
    pos_side = _cross(c_to_wp, rel)
    by_velocity = np.abs(v_t) > tol * speed
    by_position = np.abs(pos_side) > tol
    if params.rotor_tie_break == "velocity":  # eq. 29 as printed: the velocity, then the position
        tie = np.where(by_velocity, np.sign(v_t), np.where(by_position, -np.sign(pos_side), 1.0))
    else:  # default: the vehicle's side of the centre line, then the velocity
        tie = np.where(by_position, -np.sign(pos_side), np.where(by_velocity, np.sign(v_t), 1.0))
    side = np.where(np.abs(cr) > tol, -np.sign(cr), tie)

    a_r = obstacle_magnitude(d, params.A_r, params.obstacle_saturation)  # eq. 26, saturated
    return np.where(active[..., None], (a_r * side)[..., None] * perp, 0.0)  # eq. 25


def rotor_force(position, velocity, waypoint, d, n, centers, params: GuidanceParams) -> np.ndarray:
    """Sum of the obstacles' rotor forces (..., 2)."""
    return rotor_forces(position, velocity, waypoint, d, n, centers, params).sum(axis=-2)
