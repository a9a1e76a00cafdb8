"""Square formation lattice of sec. 3: peers' cell vertices attract, peers' safety discs repel.

Around every peer j (its position as estimated by this vehicle) the four vertices
``x_j + f (+-1, 0)`` and ``x_j + f (0, +-1)`` lie in the global frame; each attracts with the
cell-vertex term (eq. 11). Every peer is also a circle obstacle of radius ``safety_radius``
(repelling with the obstacle term, eq. 6), which masks the vertices that are already occupied.
"""
from __future__ import annotations

import numpy as np

from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import (obstacle_force, obstacle_potential, vertex_force,
                                         vertex_potential)
from world.obstacles import circle_distance_normal

# the four unit offsets of a square cell, global frame (sec. 3)
CELL_OFFSETS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def cell_vertices(peer_positions, f: float) -> np.ndarray:
    """Vertices of the peers' square cells: (..., M, 2) -> (..., M, 4, 2)."""
    peers = np.asarray(peer_positions, dtype=float)
    return peers[..., :, None, :] + f * CELL_OFFSETS


def _valid(peers: np.ndarray, peer_valid) -> np.ndarray:
    ok = np.all(np.isfinite(peers), axis=-1)
    if peer_valid is not None:
        ok = ok & np.asarray(peer_valid, dtype=bool)
    return ok


def lattice_forces(position, peer_positions, params: GuidanceParams, peer_valid=None):
    """(vertex attraction, safety-disc repulsion), each (..., 2), summed over the peers.

    position (..., 2); peer_positions (..., M, 2). Non-finite peer rows and rows with
    ``peer_valid`` False are ignored.
    """
    x = np.asarray(position, dtype=float)
    peers = np.asarray(peer_positions, dtype=float)
    ok = _valid(peers, peer_valid)
    peers_safe = np.where(ok[..., None], peers, 0.0)
    verts = cell_vertices(peers_safe, params.f)  # (..., M, 4, 2)
    a_c = vertex_force(x[..., None, None, :], verts, params.A_c, params.d_c)  # eq. 21, vertices
    a_c = np.where(ok[..., None, None], a_c, 0.0).sum(axis=(-3, -2))
    d, n = circle_distance_normal(x[..., None, :], peers_safe, params.safety_radius)  # eqs. 46-47
    a_o = obstacle_force(d, n, params.A_plus, params.obstacle_saturation)  # eq. 21, obstacles
    a_o = np.where(ok[..., None], a_o, 0.0).sum(axis=-2)
    return a_c, a_o


def lattice_potential(position, peer_positions, params: GuidanceParams, peer_valid=None):
    """Sum of the vertex (eq. 11) and safety-disc (eq. 6) potentials of all peers, (...,)."""
    x = np.asarray(position, dtype=float)
    peers = np.asarray(peer_positions, dtype=float)
    ok = _valid(peers, peer_valid)
    peers_safe = np.where(ok[..., None], peers, 0.0)
    verts = cell_vertices(peers_safe, params.f)
    dv = np.linalg.norm(x[..., None, None, :] - verts, axis=-1)
    p_c = np.where(ok[..., None], vertex_potential(dv, params.A_c, params.d_c), 0.0).sum(axis=(-2, -1))
    d, _ = circle_distance_normal(x[..., None, :], peers_safe, params.safety_radius)
    p_o = np.where(ok, obstacle_potential(d, params.A_plus, params.obstacle_saturation), 0.0).sum(axis=-1)
    return p_c + p_o
