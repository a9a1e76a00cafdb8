"""Square formation lattice of sec. 3: peers' cell vertices attract, peers' safety discs repel.

Around every peer j (its position as estimated by this vehicle) the four vertices
``x_j + f (+-1, 0)`` and ``x_j + f (0, +-1)`` lie in the global frame; each attracts with the
cell-vertex term (eq. 11). Every peer is also a circle obstacle of radius ``safety_radius``
(repelling with the obstacle term, eq. 6, range scale ``A_peer``), which masks the vertices that are already occupied.
"""
from __future__ import annotations

import numpy as np

from comms.obstacles import circle_distance_normal
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.potentials import (
    obstacle_force,
    obstacle_potential,
    vertex_force,
    vertex_potential,
)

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
    a_o = obstacle_force(d, n, params.A_peer, params.obstacle_saturation)  # eq. 21, obstacles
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
    p_o = np.where(ok, obstacle_potential(d, params.A_peer, params.obstacle_saturation), 0.0).sum(axis=-1)
    return p_c + p_o


# --- measuring a formation (tests, reports) ---

def lattice_errors(positions, f: float) -> np.ndarray:
    """For each point, the distance (m) to the nearest vertex of another point's cell: (..., n)."""
    x = np.asarray(positions, dtype=float)
    n = x.shape[-2]
    verts = cell_vertices(x, f)  # (..., n_j, 4, 2)
    dist = np.linalg.norm(x[..., :, None, None, :] - verts[..., None, :, :, :], axis=-1)  # (..., i, j, 4)
    dist = np.where(np.eye(n, dtype=bool)[..., None], np.inf, dist)
    return dist.min(axis=(-2, -1))


def neighbour_graph(positions, f: float, tol: float) -> np.ndarray:
    """Adjacency (..., n, n): point i lies within tol of a vertex of point j's cell."""
    x = np.asarray(positions, dtype=float)
    n = x.shape[-2]
    verts = cell_vertices(x, f)
    dist = np.linalg.norm(x[..., :, None, None, :] - verts[..., None, :, :, :], axis=-1).min(axis=-1)
    return (dist < tol) & ~np.eye(n, dtype=bool)


def _connected(adj: np.ndarray) -> bool:
    n = adj.shape[0]
    seen = {0}
    frontier = [0]
    while frontier:
        i = frontier.pop()
        for j in np.nonzero(adj[i] | adj[:, i])[0]:
            if int(j) not in seen:
                seen.add(int(j))
                frontier.append(int(j))
    return len(seen) == n


_TETROMINOES = {
    "square": {(0, 0), (1, 0), (0, 1), (1, 1)},
    "line": {(0, 0), (1, 0), (2, 0), (3, 0)},
    "T": {(0, 0), (1, 0), (2, 0), (1, 1)},
    "L": {(0, 0), (1, 0), (2, 0), (2, 1)},
    "S": {(0, 0), (1, 0), (1, 1), (2, 1)},
}


def _canonical(cells) -> tuple:
    forms = []
    for sx in (1, -1):
        for sy in (1, -1):
            for swap in (False, True):
                pts = [((c[1], c[0]) if swap else c) for c in cells]
                pts = [(sx * a, sy * b) for a, b in pts]
                ax = min(p[0] for p in pts)
                ay = min(p[1] for p in pts)
                forms.append(tuple(sorted((a - ax, b - ay) for a, b in pts)))
    return min(forms)


_NAMES = {_canonical(cells): name for name, cells in _TETROMINOES.items()}


def classify_formation(positions, f: float, tol_fraction: float = 0.05,
                       capture_range: float | None = None) -> str:
    """Shape of a settled formation (n, 2) on the square lattice of spacing f.

    "not-lattice" if some point is farther than tol_fraction * f from every vertex of the others'
    cells ("separated" instead if every such point is farther than ``capture_range`` from them:
    out of reach of the vertex potential), "split" if the neighbour graph is not connected, else
    the free polyomino's name ("square", "line", "T", "L", "S" for four points; "polyomino-n").
    """
    x = np.asarray(positions, dtype=float)
    tol = tol_fraction * f
    err = lattice_errors(x, f)
    if np.any(err >= tol):
        stray = err >= tol
        if capture_range is not None and np.all(err[stray] > capture_range) and np.sum(~stray) >= 2:
            return "separated"
        return "not-lattice"
    if not _connected(neighbour_graph(x, f, tol)):
        return "split"
    cells = {tuple(int(v) for v in np.rint((p - x[0]) / f)) for p in x}
    if len(cells) != len(x):
        return "not-lattice"
    return _NAMES.get(_canonical(cells), f"polyomino-{len(x)}")
