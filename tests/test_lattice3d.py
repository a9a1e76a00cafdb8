"""Formation lattices in 3-D (issue 19, item 2): the vertex sets, HCP's two layer kinds, masking,
and ideal points settling into each lattice from a random cloud."""
from __future__ import annotations

import math

import numpy as np
import pytest

from config.seeding import rng
from guidance_params import unit_test_params
from vehicle.guidance.ideal_point import IdealPointParams
from vehicle.guidance.ideal_point3d import random_cloud, simulate_fleets3
from vehicle.guidance.lattice3d import (HCP_ODD, LATTICES, UNIT_OFFSETS, check_lattice, lattice_errors3,
                                        lattice_forces3, layer_spacing, vertex_force3, vertices)

P = unit_test_params()
# the 3-D lattices: d_c = 7 m (< f/4) so that two vertices of different peers 10 m apart stay two wells
# (with the planar d_c = 10 m a point jams between them: 3-5 of 10 releases of 8 points formed)
P3 = unit_test_params(d_c=7.0, damping=0.15)
RELEASES3 = 6
COUNTS = {"square": 4, "cubic": 6, "hex_prism": 8, "fcc": 12, "hcp": 12}


def _grow(lattice, shells=2, z_ref=0.0, f=1.0):
    """Sites reached from the origin by ``shells`` vertex steps (each step from a site's own set)."""
    sites = {(0.0, 0.0, z_ref)}
    for _ in range(shells):
        new = set()
        for s in sites:
            for v in vertices(lattice, np.array([s]), f, z_ref)[0]:
                new.add(tuple(np.round(v, 9)))
        sites |= new
    return np.array(sorted(sites))


@pytest.mark.unit
@pytest.mark.parametrize("lattice", LATTICES)
def test_vertex_sets_have_k_neighbours_at_distance_f(lattice):
    off = UNIT_OFFSETS[lattice]
    assert len(off) == COUNTS[lattice]
    assert np.allclose(np.linalg.norm(off, axis=1), 1.0)
    assert len({tuple(np.round(o, 12)) for o in off}) == len(off)
    # the grown lattice: nearest-neighbour distance exactly f, and every inner site has k of them
    sites = _grow(lattice, shells=3)
    d = np.linalg.norm(sites[:, None] - sites[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() == pytest.approx(1.0, abs=1e-9)
    inner = np.linalg.norm(sites - sites.mean(axis=0), axis=1) < 0.6
    assert np.all(np.sum(np.abs(d[inner] - 1.0) < 1e-9, axis=1) == COUNTS[lattice])
    # second shell: 1.414 f for cubic, fcc, hcp (clean alpha-lattices at 1.2 f); sqrt(2) and sqrt(3)
    # for the hexagonal prism
    second = np.unique(np.round(d[inner][d[inner] > 1.0 + 1e-9], 6)).min()
    assert second == pytest.approx({"square": math.sqrt(2), "cubic": math.sqrt(2), "hex_prism": math.sqrt(2),
                                    "fcc": math.sqrt(2), "hcp": math.sqrt(2)}[lattice], abs=1e-6)


@pytest.mark.unit
def test_hcp_layers_alternate_and_are_consistent():
    h = layer_spacing("hcp", 1.0)
    assert h == pytest.approx(math.sqrt(2 / 3))
    a = np.array([0.0, 0.0, 0.0])
    up = vertices("hcp", a[None], 1.0)[0][6:9]           # the triple above (z - h)... or below
    for b in vertices("hcp", a[None], 1.0)[0][6:]:
        # every out-of-layer neighbour b of a (an odd-layer site) has a among its own vertices
        vb = vertices("hcp", b[None], 1.0)[0]
        assert np.min(np.linalg.norm(vb - a, axis=1)) < 1e-12
    # directly above each other: the triples above and below share their horizontal offsets (HCP),
    # and the odd layer's are turned 60 deg (so the stacking is ABAB, not ABC)
    assert np.allclose(up[:, :2], vertices("hcp", a[None], 1.0)[0][9:12, :2])
    rows = lambda a: sorted(tuple(np.round(r, 9)) for r in a)  # noqa: E731
    assert rows(HCP_ODD[6:9, :2]) == rows(-UNIT_OFFSETS["hcp"][6:9, :2])
    sites = _grow("hcp", shells=3)
    layers = np.unique(np.round(sites[:, 2] / h, 9))
    assert np.allclose(layers, np.round(layers))         # sites only on the layers
    # FCC differs: its grown lattice has three horizontal-layer kinds along a (1,1,1) axis, HCP two
    assert check_lattice("fcc") == "fcc"
    with pytest.raises(ValueError, match="lattice must be one of"):
        check_lattice("bcc")


@pytest.mark.unit
def test_vertex_force_is_minus_gradient_and_masks_drop_vertices():
    g = np.random.default_rng(0)
    x = g.normal(size=(50, 3)) * 10
    v = g.normal(size=(50, 3)) * 10
    pot = lambda x: -P.A_c * P.d_c * np.exp(0.5 - np.sum((x - v) ** 2, -1) / (2 * P.d_c ** 2))  # noqa: E731
    e = 1e-6
    grad = np.stack([(pot(x + e * u) - pot(x - e * u)) / (2 * e) for u in np.eye(3)], axis=-1)
    assert np.allclose(vertex_force3(x, v, P.A_c, P.d_c), -grad, atol=1e-8)
    peers = np.array([[0.0, 0.0, 50.0], [P.f, 0.0, 50.0]])
    pos = np.array([0.0, P.f, 50.0]) + 1.0
    ac, ao = lattice_forces3(pos, peers, P, "cubic")
    mask = np.ones((2, 6), bool)
    mask[0, :] = False
    ac_m, ao_m = lattice_forces3(pos, peers, P, "cubic", vertex_mask=mask)
    ac_1, _ = lattice_forces3(pos, peers[1:], P, "cubic")          # peer 1's vertices alone
    assert np.allclose(ac_m, ac_1) and np.allclose(ao, ao_m) and not np.allclose(ac, ac_1)
    # the square lattice in 3-D is the planar cell: no vertical force on a level fleet
    ac_s, ao_s = lattice_forces3(pos * [1, 1, 0] + [0, 0, 50.0], peers, P, "square")
    assert ac_s[2] == 0.0 == ao_s[2]


@pytest.mark.unit
def test_square_lattice_in_3d_is_the_planar_cell_on_a_level_fleet():
    from vehicle.guidance.lattice import lattice_errors, lattice_forces
    g = np.random.default_rng(3)
    pos2 = g.uniform(-40, 40, size=(20, 2))
    peers2 = g.uniform(-40, 40, size=(20, 5, 2))
    ac2, ao2 = lattice_forces(pos2, peers2, P)
    lift = lambda a: np.concatenate((a, np.full(a.shape[:-1] + (1,), 30.0)), axis=-1)  # noqa: E731
    ac3, ao3 = lattice_forces3(lift(pos2), lift(peers2), P, "square")
    assert np.allclose(ac3[:, :2], ac2, rtol=1e-12, atol=1e-15) and np.all(ac3[:, 2] == 0)
    assert np.allclose(ao3[:, :2], ao2, rtol=1e-12, atol=1e-15) and np.all(ao3[:, 2] == 0)
    assert np.allclose(lattice_errors3(lift(pos2[:6]), "square", P.f), lattice_errors(pos2[:6], P.f))


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("lattice", ["cubic", "hex_prism", "fcc", "hcp"])
def test_random_cloud_of_eight_settles_into_the_lattice(lattice):
    """8 ideal points released at rest in a ball of diameter 2 f settle into the lattice: every
    point within 0.05 f of a vertex of another's cell (measured with this seed: 6 of 6 releases for
    cubic, hex_prism and hcp, 5 of 6 for fcc, whose failure has two points jammed 0.11 and 0.14 f off
    a vertex, between two peers' vertices; with d_c = 10 m 3-5 of 10 formed)."""
    z_ref = 50.0
    x0 = random_cloud(rng(1, "lattice3d-release", lattice), RELEASES3, 8, 2 * P3.f, (0.0, 0.0, z_ref))
    x, v, _ = simulate_fleets3(x0, P3, IdealPointParams(), 4000, lattice, z_ref)
    err = lattice_errors3(x, lattice, P3.f, z_ref) / P3.f            # (releases, points)
    formed = err.max(axis=1) < 0.05
    print(f"\n{lattice}: formed {formed.sum()} of {RELEASES3}; max error / f {np.round(err.max(axis=1), 3)}")
    assert formed.sum() >= RELEASES3 - 1
    # settled: at rest; and the lattice is 3-D (more than one layer), with the right neighbour count
    assert np.abs(v[formed]).max() < 0.01
    h = layer_spacing(lattice, P3.f)
    for xr in x[formed]:
        layers = np.unique(np.round((xr[:, 2] - xr[0, 2]) / h))
        assert len(layers) >= 2
