"""The total control function f_i in R^3 (issue 19, items 1-2): eq. 21 summed over 3-D features.

``f = sum_solids a_o(d) n + sum_boundaries a_b(d) n + a_w + sum_peers (sum_unmasked_vertices a_c
+ safety sphere a_o) - c v``, evaluated at the vehicle's (estimated) position in NED (z down):

- solids (``comms/ocean/solids.py``): the obstacle term (eqs. 6-7, gain ``A_plus``) on the exact
  3-D signed distance and outward normal; a column prism gives the planar obstacle's force;
- the water column (``comms/ocean/water_column.py``): the surface and the seabed, each the obstacle
  term on the distance beyond its margin (gain ``A_boundary``, shorter range than ``A_plus``: a
  seabed 30 m below must not lift a fleet off its way-point depth);
- the way-point in 3-D (eq. 8-10 form, magnitude min(A_p d, A_0)), evaluated at the centroid of the
  vehicle and the peers within ``waypoint_group_radius`` (as the planar field does);
- the lattice (``lattice3d``): vertex attraction with the generalized masks and the peers' safety
  spheres;
- damping ``-damping v``.
- the rotor in 3-D (issue 19, item 4, a first form): for each solid, the tangential term of eq. 26
  (magnitude a_r(d) = A_r/d^2 exp(A_r/d), saturated) along the part of the way-point direction that
  is tangent to the solid (w - (w . n) n, normalized): the vehicle slides along the surface
  towards the goal, so it goes under a hull or over a block instead of stopping against it. When
  the goal is dead behind the solid (that tangent vanishes) the ``rotor_prefer`` direction decides:
  ``"over"`` the vertical tangent (away from the solid's nearer end: under a surface hull, over a
  bottom block), ``"around"`` the horizontal one (to starboard of the normal). No hysteresis yet
  (issue 11's is planar) and no rotor on the water column's boundaries.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comms.ocean.solids import Solid, solids_distance_normal
from comms.ocean.water_column import WaterColumn
from vehicle import kernels
from vehicle.guidance.lattice3d import lattice_forces3, vertices
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import obstacle_force


@dataclass(frozen=True)
class Forces3:
    """Contributions to f (m/s^2, NED), each (3,)."""

    obstacles: np.ndarray
    rotor: np.ndarray
    boundaries: np.ndarray
    waypoint: np.ndarray
    vertices: np.ndarray
    peers: np.ndarray
    damping: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.obstacles + self.rotor + self.boundaries + self.waypoint + self.vertices + self.peers + self.damping


def waypoint_force3(x, w, A_p: float, A_0: float) -> np.ndarray:
    """Attraction towards w in R^3: A_p (w - x) inside d_0 = A_0/A_p, A_0 (w - x)/d beyond (eq. 21)."""
    delta = np.asarray(w, float) - np.asarray(x, float)
    d = float(np.sqrt(np.dot(delta, delta)))
    return A_p * delta if A_p * d <= A_0 else (A_0 / d) * delta


ROTOR_PREFER = ("over", "around")


def rotor_force3(d: np.ndarray, n: np.ndarray, goal_dir: np.ndarray, params: GuidanceParams,
                 prefer: str = "over", tie_tol: float = 1e-3) -> np.ndarray:
    """Sum over solids of the 3-D rotor term; d (K,), n (K, 3) at the vehicle, goal_dir (3,) unit."""
    if prefer not in ROTOR_PREFER:
        raise ValueError(f"rotor_prefer must be one of {list(ROTOR_PREFER)}, got {prefer!r}")
    if params.A_r <= 0 or not len(d):
        return np.zeros(3)
    t = goal_dir[None, :] - (n @ goal_dir)[:, None] * n                    # tangent part of the goal
    norm = np.linalg.norm(t, axis=1)
    if prefer == "over":
        up = np.array([0.0, 0.0, -1.0])
        alt = up[None, :] - (n @ up)[:, None] * n
        alt = np.where((n[:, 2] > 0)[:, None], -alt, alt)                   # below the solid: go down
    else:
        alt = np.column_stack((-n[:, 1], n[:, 0], np.zeros(len(n))))         # horizontal, starboard of n
    t = np.where((norm > tie_tol)[:, None], t, alt)
    tn = np.linalg.norm(t, axis=1)
    t = np.where((tn > 0)[:, None], t / np.where(tn > 0, tn, 1.0)[:, None], 0.0)
    return obstacle_force(d, t, params.A_r, params.obstacle_saturation).sum(axis=0)


def vertex_mask(verts: np.ndarray, solids: Sequence[Solid], water: WaterColumn | None,
                stand_off: float) -> np.ndarray:
    """(M, k) True where a vertex may attract: not inside a solid or within ``stand_off`` of one,
    not outside the water column's margins."""
    pts = verts.reshape(-1, 3)
    ok = np.all(np.isfinite(pts), axis=1)
    safe = np.where(ok[:, None], pts, 0.0)
    if solids:
        d, _ = solids_distance_normal(solids, safe)
        ok &= np.all(d > stand_off, axis=1)
    if water is not None:
        d, _ = water.boundaries(safe)
        ok &= np.all(d > 0.0, axis=1)
    return ok.reshape(verts.shape[:-1])


def total_force3(position, velocity, waypoint, solids: Sequence[Solid], water: WaterColumn | None,
                 peer_positions, params: GuidanceParams, lattice: str, z_ref: float = 0.0,
                 A_boundary: float = 7.5, mask_vertices: bool = True,
                 rotor_prefer: str | None = None) -> tuple[np.ndarray, Forces3]:
    """:func:`total_force3_reference` through the compiled kernel (vehicle/guidance/field3d_kernels.py)
    unless AUVFLEET_KERNELS=numpy; same arguments and result (1e-12 relative)."""
    if not kernels.compiled():
        return total_force3_reference(position, velocity, waypoint, solids, water, peer_positions, params,
                                      lattice, z_ref, A_boundary, mask_vertices, rotor_prefer)
    from vehicle.guidance.field3d_kernels import call_total_force3
    peers = np.asarray(peer_positions, float).reshape(-1, 3)
    peers = peers[np.all(np.isfinite(peers), axis=1)]
    out = call_total_force3(position, velocity, waypoint, solids, water, peers, params, lattice, z_ref,
                            A_boundary, mask_vertices, rotor_prefer)
    parts = Forces3(obstacles=out[0], rotor=out[1], boundaries=out[2], waypoint=out[3], vertices=out[4],
                    peers=out[5], damping=out[6])
    return parts.total, parts


def total_force3_reference(position, velocity, waypoint, solids: Sequence[Solid], water: WaterColumn | None,
                           peer_positions, params: GuidanceParams, lattice: str, z_ref: float = 0.0,
                           A_boundary: float = 7.5, mask_vertices: bool = True,
                           rotor_prefer: str | None = None) -> tuple[np.ndarray, Forces3]:
    """f (3,) at one vehicle and its parts; position, velocity (3,); waypoint (3,) or None;
    peer_positions (M, 3) (non-finite rows ignored). ``mask_vertices`` False keeps the chapter's
    masking only (the safety spheres): with column prisms, no water column and the square lattice
    on a level fleet the force is then the planar field's (rotor off). ``rotor_prefer`` None: no
    rotor; "over" / "around": the 3-D rotor on the solids (needs a way-point)."""
    x = np.asarray(position, float).reshape(3)
    v = np.asarray(velocity, float).reshape(3)
    zero = np.zeros(3)
    a_obs, a_rot = zero, zero
    if solids:
        d, n = solids_distance_normal(solids, x[None])
        a_obs = obstacle_force(d[0], n[0], params.A_plus, params.obstacle_saturation).sum(axis=0)
        if rotor_prefer is not None and waypoint is not None:
            g = np.asarray(waypoint, float) - x
            gn = float(np.linalg.norm(g))
            if gn > 0:
                a_rot = rotor_force3(d[0], n[0], g / gn, params, rotor_prefer)
    a_bnd = zero
    if water is not None:
        d, n = water.boundaries(x[None])
        a_bnd = obstacle_force(d[0], n[0], A_boundary, params.obstacle_saturation).sum(axis=0)
    peers = np.asarray(peer_positions, float).reshape(-1, 3)
    ok = np.all(np.isfinite(peers), axis=1)
    a_wp = zero
    if waypoint is not None:
        ref = x
        R = params.waypoint_group_radius
        if R > 0 and ok.any():
            near = peers[ok][np.linalg.norm(peers[ok] - x, axis=1) <= R]
            ref = (x + near.sum(axis=0)) / (1.0 + len(near))
        a_wp = waypoint_force3(ref, waypoint, params.A_p, params.A_0)
    a_vert, a_peer = zero, zero
    if ok.any():
        good = peers[ok]
        verts = vertices(lattice, good, params.f, z_ref)
        masked = mask_vertices and (bool(solids) or water is not None)
        mask = vertex_mask(verts, solids, water, params.safety_radius) if masked else None
        a_vert, a_peer = lattice_forces3(x, good, params, lattice, z_ref, vertex_mask=mask)
    a_damp = -params.damping * v if params.damping else zero
    parts = Forces3(obstacles=a_obs, rotor=a_rot, boundaries=a_bnd, waypoint=a_wp, vertices=a_vert, peers=a_peer,
                    damping=a_damp)
    return parts.total, parts
