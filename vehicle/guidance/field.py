"""The total decentralized control function f_i (eqs. 2, 20-22): the sum over all known features.

``f = sum_obstacles (a_o n + a_r t) + a_w + sum_peers (sum_vertices a_c + safety disc a_o)``,
evaluated at the vehicle's (estimated) position. Finite everywhere in the plane: obstacle and rotor
terms are saturated (also inside obstacles and safety discs), the way-point and vertex terms are
written without divisions that vanish at their centres.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Optional

import numpy as np

from vehicle.guidance.lattice import lattice_forces
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import obstacle_force, waypoint_force
from vehicle.guidance.rotor import rotor_forces
from comms.obstacles import Obstacle, PackedObstacles, pack_obstacles


@dataclass(frozen=True)
class ForceParts:
    """Contributions to f (m/s^2, global frame), each (2,) or (N, 2) for a batch."""

    obstacles: np.ndarray  # stator repulsion of obstacles, eq. 21 first sum
    rotor: np.ndarray  # tangential obstacle terms, eqs. 25-29
    waypoint: np.ndarray  # eq. 21 second term
    vertices: np.ndarray  # peers' cell vertices, eq. 21 third sum
    peers: np.ndarray  # peers' safety discs (obstacle term)
    damping: np.ndarray  # viscous dissipation -c v (our addition, see GuidanceParams.damping)

    @property
    def total(self) -> np.ndarray:
        return self.obstacles + self.rotor + self.waypoint + self.vertices + self.peers + self.damping

    def as_dict(self) -> dict[str, list]:
        """Plain lists for logging and messages."""
        return {k: np.asarray(getattr(self, k)).tolist()
                for k in ("obstacles", "rotor", "waypoint", "vertices", "peers", "damping")}


def waypoint_reference(positions, peer_positions, params: GuidanceParams, peer_valid=None):
    """Point at which the way-point term is evaluated (N, 2) (our change to eq. 21, second term).

    The centroid of the vehicle and of the peers it believes within ``waypoint_group_radius`` of
    itself; the vehicle's own position when that radius is 0 (the chapter) or no peer is that close.
    Evaluated per vehicle, the way-point attraction converges every member onto one point and
    squeezes the formation by about A_p f, which the lattice resists only by deforming; evaluated
    at the group's centroid it is a common force on the group, so the lattice keeps its shape while
    the group decelerates onto the way-point.
    """
    x = np.asarray(positions, dtype=float)
    R = params.waypoint_group_radius
    peers = np.asarray(peer_positions, dtype=float)
    if R <= 0.0 or peers.size == 0:
        return x
    ok = np.all(np.isfinite(peers), axis=-1)
    if peer_valid is not None:
        ok = ok & np.asarray(peer_valid, dtype=bool)
    safe = np.where(ok[..., None], peers, 0.0)
    near = ok & (np.linalg.norm(safe - x[..., None, :], axis=-1) <= R)
    w = near.astype(float)
    return (x + np.einsum("...m,...mk->...k", w, safe)) / (1.0 + w.sum(axis=-1))[..., None]


def total_force_batch(positions, velocities, waypoint, obstacles: Iterable[Obstacle] | PackedObstacles,
                      peer_positions, params: GuidanceParams, peer_valid=None):
    """f for N vehicles at once: positions, velocities (N, 2); peer_positions (N, M, 2).

    ``waypoint`` (2,) or None; ``obstacles`` a sequence of obstacles or a :class:`PackedObstacles`
    (pack once with ``pack_obstacles`` when calling often). Non-finite peer rows, or rows where
    ``peer_valid`` (N, M) is False, are ignored. Returns (f (N, 2), ForceParts of (N, 2) arrays).
    """
    x = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    packed = pack_obstacles(obstacles)
    zeros = np.zeros_like(x)

    if len(packed):
        d, n = packed.distance_normal(x)  # (N, K), (N, K, 2), eqs. 46-62
        a_obs = obstacle_force(d, n, params.A_plus, params.obstacle_saturation).sum(axis=-2)
        a_rot = rotor_forces(x, v, waypoint, d, n, packed.centers, params).sum(axis=-2)
    else:
        a_obs, a_rot = zeros, zeros
    peers = np.asarray(peer_positions, dtype=float)
    x_ref = waypoint_reference(x, peers, params, peer_valid)
    a_wp = zeros if waypoint is None else waypoint_force(x_ref, np.asarray(waypoint, dtype=float),
                                                         params.A_p, params.A_0)
    if peers.size:
        a_vert, a_peer = lattice_forces(x, peers, params, peer_valid)
    else:
        a_vert, a_peer = zeros, zeros
    a_damp = -params.damping * v if params.damping else zeros
    parts = ForceParts(obstacles=a_obs, rotor=a_rot, waypoint=a_wp, vertices=a_vert, peers=a_peer,
                       damping=a_damp)
    return parts.total, parts


def total_force(position, velocity, waypoint: Optional[np.ndarray],
                obstacles: Iterable[Obstacle] | PackedObstacles, peer_positions, params: GuidanceParams):
    """f_i (2,) at one vehicle and its ForceParts (each (2,)); see :func:`total_force_batch`.

    position, velocity (2,); waypoint (2,) or None; peer_positions (M, 2) (M may be 0).
    """
    x = np.asarray(position, dtype=float).reshape(1, 2)
    v = np.asarray(velocity, dtype=float).reshape(1, 2)
    peers = np.asarray(peer_positions, dtype=float).reshape(1, -1, 2)
    f, parts = total_force_batch(x, v, waypoint, obstacles, peers, params)
    single = ForceParts(**{k: getattr(parts, k)[0] for k in
                           ("obstacles", "rotor", "waypoint", "vertices", "peers", "damping")})
    return f[0], single
