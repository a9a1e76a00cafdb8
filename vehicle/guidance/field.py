"""The total decentralized control function f_i (eqs. 2, 20-22): the sum over all known features.

``f = sum_obstacles (a_o n + a_r t) + a_w + sum_peers (sum_vertices a_c + safety disc a_o)``,
evaluated at the vehicle's (estimated) position. Finite everywhere in the plane: obstacle and rotor
terms are saturated (also inside obstacles and safety discs), the way-point and vertex terms are
written without divisions that vanish at their centres.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from comms.obstacles import Obstacle, PackedObstacles, pack_obstacles
from vehicle import kernels
from vehicle.guidance.lattice import lattice_forces
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import obstacle_force, waypoint_force
from vehicle.guidance.rotor import RotorState, rotor_forces


@dataclass(frozen=True)
class ForceParts:
    """Contributions to f (m/s^2, global frame), each (2,) or (N, 2) for a batch."""

    obstacles: np.ndarray  # stator repulsion of obstacles, eq. 21 first sum
    rotor: np.ndarray  # tangential obstacle terms, eqs. 25-29
    waypoint: np.ndarray  # eq. 21 second term
    vertices: np.ndarray  # peers' cell vertices, eq. 21 third sum
    peers: np.ndarray  # peers' safety discs (obstacle term)
    damping: np.ndarray  # viscous dissipation -c v (our addition, see GuidanceParams.damping)
    # the rotor's circulation sides after this evaluation: pass it back in next time (hysteresis)
    rotor_state: RotorState = field(default_factory=RotorState, compare=False)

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
                      peer_positions, params: GuidanceParams, peer_valid=None,
                      rotor_state: RotorState | None = None):
    """f for N vehicles at once: positions, velocities (N, 2); peer_positions (N, M, 2).

    ``waypoint`` (2,) or None; ``obstacles`` a sequence of obstacles or a :class:`PackedObstacles`
    (``pack_obstacles`` caches equal sets). Non-finite peer rows, or rows where
    ``peer_valid`` (N, M) is False, are ignored. ``rotor_state``: the previous call's
    ``parts.rotor_state`` (sides (N, K)); None decides the rotor sides afresh (no hysteresis).
    Returns (f (N, 2), ForceParts of (N, 2) arrays, with the new ``rotor_state``).
    Runs the compiled kernel (vehicle.kernels.guidance) unless AUVFLEET_KERNELS=numpy.
    """
    if kernels.compiled():
        from vehicle.kernels.guidance import call_total_force_batch
        return call_total_force_batch(positions, velocities, waypoint, obstacles, peer_positions,
                                      params, peer_valid, rotor_state)
    return total_force_batch_reference(positions, velocities, waypoint, obstacles, peer_positions,
                                       params, peer_valid, rotor_state)


def total_force_batch_reference(positions, velocities, waypoint,
                                obstacles: Iterable[Obstacle] | PackedObstacles, peer_positions,
                                params: GuidanceParams, peer_valid=None,
                                rotor_state: RotorState | None = None):
    """The readable numpy implementation of :func:`total_force_batch` (the kernels' oracle)."""
    x = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    packed = pack_obstacles(obstacles)
    zeros = np.zeros_like(x)

    if len(packed):
        d, n = packed.distance_normal(x)  # (N, K), (N, K, 2), eqs. 46-62
        a_obs = obstacle_force(d, n, params.A_plus, params.obstacle_saturation).sum(axis=-2)
        rot, new_state = rotor_forces(x, v, waypoint, d, n, packed, params, rotor_state)
        a_rot = rot.sum(axis=-2)
    else:
        a_obs, a_rot = zeros, zeros
        new_state = RotorState(sides=np.zeros(x.shape[:-1] + (0,)))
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
                       damping=a_damp, rotor_state=new_state)
    return parts.total, parts


def total_force(position, velocity, waypoint: np.ndarray | None,
                obstacles: Iterable[Obstacle] | PackedObstacles, peer_positions, params: GuidanceParams,
                rotor_state: RotorState | None = None):
    """f_i (2,) at one vehicle and its ForceParts (each (2,)); see :func:`total_force_batch`.

    position, velocity (2,); waypoint (2,) or None; peer_positions (M, 2) (M may be 0);
    ``rotor_state`` the previous ``parts.rotor_state`` (sides (K,)) or None.
    Runs the compiled kernel (vehicle.kernels.guidance) unless AUVFLEET_KERNELS=numpy.
    """
    if kernels.compiled():
        from vehicle.kernels.guidance import call_total_force
        return call_total_force(position, velocity, waypoint, obstacles, peer_positions, params,
                                rotor_state)
    x = np.asarray(position, dtype=float).reshape(1, 2)
    v = np.asarray(velocity, dtype=float).reshape(1, 2)
    peers = np.asarray(peer_positions, dtype=float).reshape(1, -1, 2)
    if rotor_state is not None:
        rotor_state = RotorState(keys=rotor_state.keys,
                                 sides=np.asarray(rotor_state.sides, float).reshape(1, -1))
    f, parts = total_force_batch_reference(x, v, waypoint, obstacles, peers, params,
                                           rotor_state=rotor_state)
    rs = parts.rotor_state
    single = ForceParts(**{k: getattr(parts, k)[0] for k in
                           ("obstacles", "rotor", "waypoint", "vertices", "peers", "damping")},
                        rotor_state=RotorState(keys=rs.keys, sides=np.asarray(rs.sides)[0]))
    return f[0], single
