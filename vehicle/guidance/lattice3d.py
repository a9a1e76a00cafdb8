"""Formation lattices in three dimensions (issue 19, item 2; the chapter's further work, sec. 7.1).

The chapter's square cell (sec. 3) puts four vertices around every peer j at ``x_j + f (+-1, 0)``
and ``x_j + f (0, +-1)``; a honeycomb (a tessellation of R^3) does the same with its nearest-
neighbour vectors. All offsets are in the global NED frame (x north, y east, z down) and have length
``f`` (the nearest-neighbour distance):

=========  ==  =============================================================================
lattice    k   vertex offsets around a peer
=========  ==  =============================================================================
square     4   (+-1, 0, 0) f, (0, +-1, 0) f                     (today's planar cell, z = 0)
cubic      6   (+-1, 0, 0) f, (0, +-1, 0) f, (0, 0, +-1) f      (cube honeycomb)
hex_prism  8   6 in the layer at 0, 60, ..., 300 deg, and (0, 0, +-1) f  (hexagonal prisms)
fcc        12  the 12 permutations of (+-1, +-1, 0) f / sqrt(2)  (rhombic dodecahedra)
hcp        12  6 in the layer; 3 above and 3 below at horizontal radius f / sqrt(3) and height
               +-f sqrt(2/3), directly above each other: at 30, 150, 270 deg for a peer in an
               even layer, at 90, 210, 330 deg for one in an odd layer (trapezo-rhombic dodecahedra)
=========  ==  =============================================================================

HCP is the one lattice here that is not a Bravais lattice: its two layer kinds (A, B) see their
neighbours above and below in opposite directions. The layer of a peer is counted from the
reference depth ``z_ref`` (the formation's reference layer) in steps of f sqrt(2/3):
``k = round((z_j - z_ref) / (f sqrt(2/3)))``, even -> A.

Masking of vertices, generalized from the chapter's (sec. 3, fig. 8):
- occupied: as in the chapter, each peer is a safety sphere (radius ``safety_radius``, the
  obstacle term with gain ``A_peer``) whose repulsion masks the vertex it sits on;
- behind an obstacle: a vertex inside a solid or within ``safety_radius`` of one (it cannot be
  reached or held) attracts nothing;
- outside the water column: a vertex shallower than the surface margin or closer to the seabed
  than its margin attracts nothing.
The two new masks are a boolean per vertex, computed by the caller's geometry (``vertex_mask``).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from vehicle.guidance.potentials import obstacle_force

LATTICES = ("square", "cubic", "hex_prism", "fcc", "hcp")

_HCP_H = math.sqrt(2.0 / 3.0)      # layer spacing over f
_HCP_R = 1.0 / math.sqrt(3.0)      # horizontal radius of the above/below triples over f


def _ring(angles_deg, radius=1.0, z=0.0) -> np.ndarray:
    a = np.radians(np.asarray(angles_deg, float))
    return np.stack((radius * np.cos(a), radius * np.sin(a), np.full_like(a, z)), axis=-1)


def _fcc() -> np.ndarray:
    out = set()
    for sa, sb in itertools.product((1.0, -1.0), repeat=2):
        for axes in ((0, 1), (0, 2), (1, 2)):
            v = [0.0, 0.0, 0.0]
            v[axes[0]], v[axes[1]] = sa, sb
            out.add(tuple(v))
    return np.array(sorted(out)) / math.sqrt(2.0)


UNIT_OFFSETS: dict[str, np.ndarray] = {
    "square": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
    "cubic": np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]]),
    "hex_prism": np.concatenate((_ring(range(0, 360, 60)), [[0, 0, 1.0], [0, 0, -1.0]])),
    "fcc": _fcc(),
    # HCP, peer in an even (A) layer; the odd (B) layer's triples are the negatives (HCP_ODD)
    "hcp": np.concatenate((_ring(range(0, 360, 60)), _ring((30, 150, 270), _HCP_R, _HCP_H),
                           _ring((30, 150, 270), _HCP_R, -_HCP_H))),
}
HCP_ODD = np.concatenate((_ring(range(0, 360, 60)), _ring((90, 210, 330), _HCP_R, _HCP_H),
                          _ring((90, 210, 330), _HCP_R, -_HCP_H)))


def check_lattice(name: str) -> str:
    if name not in LATTICES:
        raise ValueError(f"lattice must be one of {list(LATTICES)}, got {name!r}")
    return name


def layer_spacing(lattice: str, f: float) -> float:
    """Vertical distance between the lattice's horizontal layers (m; 0 for the planar square)."""
    check_lattice(lattice)
    return {"square": 0.0, "cubic": f, "hex_prism": f, "fcc": f / math.sqrt(2.0), "hcp": f * _HCP_H}[lattice]


def peer_offsets(lattice: str, f: float, peer_depths, z_ref: float = 0.0) -> np.ndarray:
    """Vertex offsets (..., M, k, 3) of peers at depths ``peer_depths`` (..., M)."""
    check_lattice(lattice)
    z = np.asarray(peer_depths, dtype=float)
    base = UNIT_OFFSETS[lattice] * f
    out = np.broadcast_to(base, z.shape + base.shape)
    if lattice != "hcp":
        return out
    k = np.rint((z - z_ref) / (f * _HCP_H))
    odd = (np.where(np.isfinite(k), k, 0.0) % 2.0) == 1.0
    return np.where(odd[..., None, None], HCP_ODD * f, out)


def vertices(lattice: str, peer_positions, f: float, z_ref: float = 0.0) -> np.ndarray:
    """Vertices of the peers' cells: (..., M, 3) -> (..., M, k, 3)."""
    p = np.asarray(peer_positions, dtype=float)
    return p[..., :, None, :] + peer_offsets(lattice, f, p[..., 2], z_ref)


def vertex_force3(x, v, A_c: float, d_c: float):
    """Attraction towards vertex v in R^3 (eq. 21, third sum, the renormalized eq. 11):
    (A_c/d_c) exp(1/2 - d^2/(2 d_c^2)) (v - x); x, v broadcast (..., 3)."""
    delta = np.asarray(v, dtype=float) - np.asarray(x, dtype=float)
    d2 = np.sum(delta * delta, axis=-1)
    gain = A_c / d_c * np.exp(0.5 - d2 / (2.0 * d_c * d_c))
    return gain[..., None] * delta


def lattice_forces3(position, peer_positions, params, lattice: str, z_ref: float = 0.0,
                    peer_valid=None, vertex_mask=None):
    """(vertex attraction, safety-sphere repulsion), each (..., 3), summed over the peers.

    position (..., 3); peer_positions (..., M, 3); ``vertex_mask`` (..., M, k) True where a vertex
    may attract (None: all; see the module docstring). Non-finite peers and ``peer_valid`` False
    rows are ignored. ``params``: a GuidanceParams (f, A_c, d_c, A_peer, safety_radius,
    obstacle_saturation)."""
    x = np.asarray(position, dtype=float)
    peers = np.asarray(peer_positions, dtype=float)
    ok = np.all(np.isfinite(peers), axis=-1)
    if peer_valid is not None:
        ok = ok & np.asarray(peer_valid, dtype=bool)
    safe = np.where(ok[..., None], peers, 0.0)
    verts = vertices(lattice, safe, params.f, z_ref)                      # (..., M, k, 3)
    a_c = vertex_force3(x[..., None, None, :], verts, params.A_c, params.d_c)
    keep = ok[..., None] if vertex_mask is None else ok[..., None] & np.asarray(vertex_mask, bool)
    a_c = np.where(keep[..., None], a_c, 0.0).sum(axis=(-3, -2))
    delta = x[..., None, :] - safe
    rho = np.sqrt(np.sum(delta * delta, axis=-1))
    n = np.where((rho > 0)[..., None], delta / np.where(rho > 0, rho, 1.0)[..., None], np.array([1.0, 0, 0]))
    a_o = obstacle_force(rho - params.safety_radius, n, params.A_peer, params.obstacle_saturation)
    a_o = np.where(ok[..., None], a_o, 0.0).sum(axis=-2)
    return a_c, a_o


def lattice_errors3(positions, lattice: str, f: float, z_ref: float = 0.0) -> np.ndarray:
    """For each point, the distance (m) to the nearest vertex of another point's cell: (..., n).
    Over f it is the formation error in lattice units."""
    x = np.asarray(positions, dtype=float)
    n = x.shape[-2]
    verts = vertices(lattice, x, f, z_ref)                                    # (..., j, k, 3)
    dist = np.linalg.norm(x[..., :, None, None, :] - verts[..., None, :, :, :], axis=-1)  # (..., i, j, k)
    dist = np.where(np.eye(n, dtype=bool)[..., None], np.inf, dist)
    return dist.min(axis=(-2, -1))


def neighbour_counts(positions, f: float, tol: float) -> np.ndarray:
    """How many other points lie within f +- tol of each point (..., n)."""
    x = np.asarray(positions, dtype=float)
    d = np.linalg.norm(x[..., :, None, :] - x[..., None, :, :], axis=-1)
    return np.sum(np.abs(d - f) < tol, axis=-1)
