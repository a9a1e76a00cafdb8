"""Formation lattice (sec. 3): vertices, masking by safety discs, and free ideal points settling
into a square lattice of spacing f (20 seeded random releases, simulated as one batch)."""
from __future__ import annotations

import collections

import numpy as np
import pytest

from config.seeding import rng
from guidance_params import unit_test_params
from vehicle.guidance.field import total_force
from vehicle.guidance.ideal_point import IdealPointParams, random_release, simulate_fleets
from vehicle.guidance.lattice import (cell_vertices, classify_formation, lattice_errors,
                                      lattice_forces, lattice_potential, neighbour_graph)

P = unit_test_params()  # explicit gains, see tests/guidance_params.py
LATTICE_SHAPES = {"square", "line", "T", "L", "S"}
RELEASES = 20
RELEASE_SEED = 1


def test_cell_vertices_global_frame():
    peers = np.array([[10.0, -5.0], [0.0, 0.0]])
    v = cell_vertices(peers, 30.0)
    assert v.shape == (2, 4, 2)
    expected = {(40.0, -5.0), (-20.0, -5.0), (10.0, 25.0), (10.0, -35.0)}
    assert {tuple(p) for p in v[0]} == expected
    assert cell_vertices(np.zeros((3, 5, 2)), 1.0).shape == (3, 5, 4, 2)


def test_free_vertex_is_a_minimum_and_occupied_vertex_is_masked():
    f = P.f
    j = np.array([0.0, 0.0])
    k = np.array([f, 0.0])  # peer k occupies j's vertex (f, 0)
    peers = np.array([j, k])
    # a free vertex of j: (0, f); near it the force restores towards it
    free = np.array([0.0, f])
    for off in ([2.0, 0.0], [0.0, 2.0], [-1.5, -1.5]):
        a_c, a_o = lattice_forces(free + off, peers, P)
        force = a_c + a_o
        assert np.dot(force, -np.array(off)) > 0
    # at the occupied vertex the safety disc of k dominates: pushed away, high potential
    a_c, a_o = lattice_forces(k + [1.0, 0.5], peers, P)
    assert np.linalg.norm(a_o) > 3 * np.linalg.norm(a_c)
    assert lattice_potential(k + [1.0, 0.5], peers, P) > lattice_potential(free, peers, P) + 1.0
    # the free vertex is close to a stationary point: the residual push of the discs moves the
    # equilibrium by |F| / k (k = A_c e^(1/2) / d_c, the vertex spring) < 0.05 f
    a_c, a_o = lattice_forces(free, peers, P)
    k_spring = P.A_c * np.exp(0.5) / P.d_c
    assert np.linalg.norm(a_c + a_o) / k_spring < 0.05 * P.f


def test_total_force_safe_at_peers_and_vertices():
    peers = np.array([[0.0, 0.0], [P.f, 0.0], [0.0, P.f]])
    pts = np.concatenate((peers, cell_vertices(peers, P.f).reshape(-1, 2)))
    for p in pts:
        f, parts = total_force(p, np.zeros(2), p, [], peers, P)  # way-point exactly there too
        assert np.all(np.isfinite(f)) and np.linalg.norm(f) <= 3 * P.obstacle_saturation + 1
    # unknown (NaN) peers are ignored
    f1, _ = total_force([5.0, 5.0], [0, 0], None, [], np.array([[0.0, 0.0], [np.nan, np.nan]]), P)
    f2, _ = total_force([5.0, 5.0], [0, 0], None, [], np.array([[0.0, 0.0]]), P)
    assert np.allclose(f1, f2)


def test_pair_settles_at_spacing_f():
    x0 = np.array([[[0.0, 0.0], [0.8 * P.f, 0.3 * P.f]]])
    x, v, _ = simulate_fleets(x0, P, IdealPointParams(), 2500)
    sep = x[0, 1] - x[0, 0]
    assert abs(np.linalg.norm(sep) - P.f) < 0.05 * P.f
    assert min(abs(sep[0]), abs(sep[1])) < 0.01 * P.f  # axis-aligned: global-frame cell
    assert np.abs(v).max() < 1e-3


@pytest.fixture(scope="module")
def releases():
    x0 = random_release(rng(RELEASE_SEED, "lattice-release"), RELEASES, 4, 3 * P.f)
    x, v, _ = simulate_fleets(x0, P, IdealPointParams(), 4000)
    return x0, x, v


def test_random_releases_settle_into_square_lattice(releases):
    x0, x, v = releases
    pair = np.linalg.norm(x0[:, :, None] - x0[:, None], axis=-1)
    assert pair.max() <= 3 * P.f  # released within 3 f of each other
    capture = 3.0 * P.d_c  # beyond this the vertex attraction is weaker than the discs' repulsion
    shapes = [classify_formation(xi, P.f, capture_range=capture) for xi in x]
    counts = collections.Counter(shapes)
    print("\nshapes over", RELEASES, "releases:", dict(counts))
    ok = [s in LATTICE_SHAPES for s in shapes]
    # documented majority: 18 of 20 for this seed; the others leave a point out of reach
    assert sum(ok) >= 17, counts
    assert "not-lattice" not in counts  # no jams, no contracted cells
    err = lattice_errors(x, P.f)
    good = err[np.array(ok)]
    assert good.max() < 0.05 * P.f
    for i in np.nonzero(ok)[0]:
        adj = neighbour_graph(x[i], P.f, 0.05 * P.f)
        assert adj.any(axis=1).all()
    # the failures are far-away strays or separate lattice pieces, each piece a lattice
    for i in np.nonzero(~np.array(ok))[0]:
        assert shapes[i] in ("separated", "split"), shapes[i]
    assert np.abs(v).max() < 0.05  # settled


def test_classification():
    f = 10.0
    cases = {"square": [(0, 0), (1, 0), (0, 1), (1, 1)], "line": [(0, 0), (0, 1), (0, 2), (0, 3)],
             "T": [(0, 0), (1, 0), (2, 0), (1, -1)], "L": [(0, 0), (0, 1), (0, 2), (-1, 2)],
             "S": [(0, 0), (0, 1), (1, 1), (1, 2)]}
    for name, cells in cases.items():
        pts = np.array(cells, float) * f + 0.2
        assert classify_formation(pts, f) == name
    assert classify_formation(np.array([(0, 0), (1, 0), (3, 0), (4, 0)], float) * f, f) == "split"
    assert classify_formation(np.array([(0, 0), (1, 0), (2, 0), (2.4, 1)], float) * f, f) == "not-lattice"
    far = np.array([(0, 0), (1, 0), (2, 0), (9, 9)], float) * f
    assert classify_formation(far, f, capture_range=3 * f) == "separated"
    assert classify_formation(far, f) == "not-lattice"
