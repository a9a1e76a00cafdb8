"""Obstacle rotor of sec. 2.4 (eqs. 22-29): a tangential term that removes local minima.

Decisions (eqs. 28-29, SEED-NOTES; issue 11):
- Where: the rotor of obstacle i acts where the obstacle lies between the vehicle and the way-point,
  i.e. where the direction to the way-point has a negative component along the outward normal n_i.
  It pushes along the boundary, a_r sigma perp(n_i) with perp(n) = (-n_y, n_x) (eq. 25).
- Which way (sigma = +-1, the circulation): one side per blocking obstacle *group*, not per
  obstacle. Obstacles closer to each other than ``rotor_group_gap`` (a gap the vehicle cannot use)
  form a group (transitively). The group's extent seen along the way-point direction u = (w - x)/|w - x|
  is [s_lo, s_hi] on the lateral axis p = perp(u) (support functions of the members, relative to the
  vehicle); the vehicle goes round on the side that needs the smaller lateral excursion: +p when
  s_hi < -s_lo (sigma = -1), else -p (sigma = +1). Every member of the group uses that sigma, so
  neighbouring members of a wall no longer push towards each other (the per-obstacle rule of eq. 28,
  side = -sign((w - x_i) x n_i) from each centre x_i, stalls at the junction of two circles).
  For a single circle this is exactly eq. 28's side (the orientation of the triangle x_i, w, x).
- Tie (the extents are symmetric to ``rotor_align_tol``, eq. 29 case r_i = 1): the velocity's
  lateral component decides, then sigma = +1. ``rotor_tie_break = "velocity"`` puts the velocity
  first (as printed), before the extent.
- Hysteresis (state in, state out, like the autopilot's ControllerState): a group's sigma is decided
  once, when the group becomes active (some member's rotor acts), kept while it stays active, and
  flipped only when the current side needs more than ``rotor_switch_ratio`` times the other side's
  excursion. A group with no active member forgets its side. The state is per obstacle (every
  member of a group carries the group's sigma), keyed by the obstacle's centre and bounding
  radius, so that obstacles entering or leaving sonar range keep the sides of the others; when two
  groups merge, the side of the nearest member that has one wins.
Magnitude eq. 26, a_r = A_r/d^2 exp(A_r/d), saturated like the obstacle term. A_r = 0 turns it off.
Concave pockets (a U open towards the vehicle) remain traps for the field: the rotor removes the
minimum in front of a convex union, not inside a pocket; the escape layer after the law
(vehicle/guidance/escape.py) frees them (docs/guidance.md, "Concave pockets").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from comms.obstacles import PackedObstacles
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import obstacle_magnitude


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _unit(v: np.ndarray):
    norm = np.hypot(v[..., 0], v[..., 1])
    ok = norm > 0.0
    return v / np.where(ok, norm, 1.0)[..., None], ok


@dataclass(frozen=True)
class RotorState:
    """Circulation side per obstacle: ``keys`` (K tuples (cx, cy, bounding radius)) and ``sides``
    (..., K) in {-1, 0, +1} (0 = undecided). ``RotorState()`` is the empty (undecided) state."""

    keys: tuple = ()
    sides: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def sides_for(self, keys: tuple, lead: tuple) -> np.ndarray:
        """The stored sides re-indexed to ``keys`` (0 for obstacles not in the state), (*lead, K)."""
        out = np.zeros(lead + (len(keys),))
        if not self.keys:
            return out
        index = {k: i for i, k in enumerate(self.keys)}
        src = np.broadcast_to(np.asarray(self.sides, float), lead + (len(self.keys),))
        for j, k in enumerate(keys):
            i = index.get(k)
            if i is not None:
                out[..., j] = src[..., i]
        return out


def obstacle_keys(packed: PackedObstacles) -> tuple:
    """Stable identity of each obstacle of a packed set, for :class:`RotorState`."""
    return tuple((float(c[0]), float(c[1]), float(r)) for c, r in zip(packed.centers, packed.bounding_radii))


def obstacle_groups(packed: PackedObstacles, gap: float) -> np.ndarray:
    """Group label (K,) of each obstacle: connected components of "clearance < gap" (cached)."""
    key = ("groups", float(gap))
    if key not in packed._cache:
        K = len(packed)
        label = np.arange(K)
        if K > 1:
            close = packed.gaps() < gap
            for _ in range(K):  # label propagation to the component's smallest index
                new = np.min(np.where(close, label[None, :], K), axis=1)
                new = np.minimum(new, label)
                if np.array_equal(new, label):
                    break
                label = new
        label.flags.writeable = False
        packed._cache[key] = label
    return packed._cache[key]


def group_sides(position, velocity, waypoint, d, n, packed: PackedObstacles, params: GuidanceParams,
                prev_sides, active):
    """sigma (..., K) for every obstacle (its group's side; 0 where the group is inactive).

    position, velocity (..., 2); d (..., K), n (..., K, 2); prev_sides (..., K) from the state;
    active (..., K) bool: the member's rotor acts (obstacle between vehicle and way-point).
    """
    x = np.asarray(position, dtype=float)
    v = np.asarray(velocity, dtype=float)
    w = np.asarray(waypoint, dtype=float)
    labels = obstacle_groups(packed, params.rotor_group_gap)
    K = labels.shape[0]
    G = int(labels.max()) + 1 if K else 0
    member = labels[None, :] == np.arange(G)[:, None]  # (G, K)

    u, _ = _unit(w - x)  # (..., 2), vehicle -> way-point
    p = np.stack((-u[..., 1], u[..., 0]), axis=-1)  # lateral axis, +90 deg from u
    mid = np.einsum("...j,kj->...k", p, packed.centers) - np.sum(p * x, axis=-1)[..., None]  # (..., K)
    half = packed.half_widths(p)  # (..., K)
    big = np.inf
    s_hi = np.max(np.where(member, (mid + half)[..., None, :], -big), axis=-1)  # (..., G)
    s_lo = np.min(np.where(member, (mid - half)[..., None, :], big), axis=-1)
    dev_plus, dev_minus = s_hi, -s_lo  # lateral excursion to clear the group on +p / -p

    tol = params.rotor_align_tol
    asym = dev_minus - dev_plus  # > 0: +p is shorter -> sigma = -1
    by_extent = np.abs(asym) > tol * np.maximum(dev_plus + dev_minus, 1e-300)
    extent_side = np.where(asym > 0.0, -1.0, 1.0)
    v_lat = np.sum(v * p, axis=-1)[..., None]  # (..., 1)
    speed = np.hypot(v[..., 0], v[..., 1])[..., None]
    by_velocity = np.abs(v_lat) > tol * speed
    velocity_side = np.where(v_lat > 0.0, -1.0, 1.0)  # moving towards +p: go round on +p
    if params.rotor_tie_break == "velocity":  # eq. 29 as printed: the velocity, then the extent
        fresh = np.where(by_velocity, velocity_side, np.where(by_extent, extent_side, 1.0))
    else:  # default: the extent, then the velocity, then +1
        fresh = np.where(by_extent, extent_side, np.where(by_velocity, velocity_side, 1.0))

    # the group's previous side: that of its nearest member that has one
    prev = np.asarray(prev_sides, dtype=float)
    has = member & (prev[..., None, :] != 0.0)  # (..., G, K)
    nearest = np.argmin(np.where(has, d[..., None, :], np.finfo(float).max), axis=-1)  # (..., G)
    prev_g = np.where(has.any(axis=-1), np.take_along_axis(
        np.broadcast_to(prev[..., None, :], has.shape), nearest[..., None], axis=-1)[..., 0], 0.0)
    # keep it unless the current side needs rotor_switch_ratio times the other side's excursion
    dev_cur = np.where(prev_g < 0.0, dev_plus, dev_minus)
    dev_other = np.where(prev_g < 0.0, dev_minus, dev_plus)
    switch = dev_cur > params.rotor_switch_ratio * np.maximum(dev_other, 0.0)
    side_g = np.where(prev_g != 0.0, np.where(switch, -prev_g, prev_g), fresh)
    group_active = np.any(member & np.asarray(active)[..., None, :], axis=-1)  # (..., G)
    side_g = np.where(group_active, side_g, 0.0)
    return side_g[..., labels] if K else np.zeros(np.shape(d))


def rotor_forces(position, velocity, waypoint, d, n, packed, params: GuidanceParams,
                 state: RotorState | None = None):
    """Per-obstacle rotor forces (..., K, 2) and the new :class:`RotorState`.

    position, velocity (..., 2); waypoint (2,) or None (then no rotor); d (..., K) and n (..., K, 2)
    from the obstacles' distance_normal at ``position``; ``packed`` the PackedObstacles they came
    from; ``state`` the previous RotorState (None: undecided, i.e. no hysteresis).
    """
    d = np.asarray(d, dtype=float)
    n = np.asarray(n, dtype=float)
    out_shape = n.shape
    lead = d.shape[:-1]
    if waypoint is None or params.A_r == 0.0 or out_shape[-2] == 0:
        keys = obstacle_keys(packed) if out_shape[-2] else ()
        return np.zeros(out_shape), RotorState(keys=keys, sides=np.zeros(lead + (len(keys),)))
    x = np.asarray(position, dtype=float)
    v = np.asarray(velocity, dtype=float)
    w = np.asarray(waypoint, dtype=float)
    keys = obstacle_keys(packed)
    prev = (state or RotorState()).sides_for(keys, lead)

    to_wp, has_wp = _unit(w - x)  # vehicle -> way-point
    active = has_wp[..., None] & (np.sum(to_wp[..., None, :] * n, axis=-1) < 0.0)  # eq. 29 support
    sigma = group_sides(x, v, w, d, n, packed, params, prev, active)  # (..., K)

    perp = np.stack((-n[..., 1], n[..., 0]), axis=-1)
    a_r = obstacle_magnitude(d, params.A_r, params.obstacle_saturation)  # eq. 26, saturated
    forces = np.where(active[..., None], (a_r * sigma)[..., None] * perp, 0.0)  # eq. 25
    return forces, RotorState(keys=keys, sides=sigma)


def rotor_force(position, velocity, waypoint, d, n, packed, params: GuidanceParams,
                state: RotorState | None = None) -> np.ndarray:
    """Sum of the obstacles' rotor forces (..., 2) (stateless convenience: the new state is dropped)."""
    return rotor_forces(position, velocity, waypoint, d, n, packed, params, state)[0].sum(axis=-2)
