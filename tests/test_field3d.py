"""The 3-D total force (issue 19): the conservative parts are minus the gradient of their potential
(finite differences), masked vertices attract nothing, a column prism acts as the planar obstacle."""
from __future__ import annotations

import numpy as np
import pytest

from comms.obstacles import Circle, Rectangle
from comms.ocean import seabed as sb
from comms.ocean.solids import Prism, Sphere
from comms.ocean.water_column import WaterColumn
from guidance_params import unit_test_params
from vehicle.guidance.field import total_force
from vehicle.guidance.field3d import total_force3, vertex_mask
from vehicle.guidance.lattice3d import vertices
from vehicle.guidance.potentials import obstacle_potential, vertex_potential

pytestmark = pytest.mark.unit

P = unit_test_params(d_c=7.0, A_r=0.0, waypoint_group_radius=0.0)
SOLIDS = [Sphere(center=(60.0, 10.0, 40.0), radius=12.0),
          Prism(Rectangle(center=(-50.0, 0.0), half_length=20.0, half_breadth=8.0, heading=0.3),
                top_m=None, bottom_m=25.0)]
WATER = WaterColumn(seabed=sb.seamount(110.0, 70.0, (0.0, 40.0), 60.0), min_depth_m=2.0, min_altitude_m=8.0)
PEERS = np.array([[5.0, -20.0, 45.0], [30.0, 25.0, 50.0], [-10.0, 10.0, 62.0]])


def _potential(x, lattice):
    """Sum of the obstacle (solids, A_plus), boundary (A_boundary = 7.5) and lattice potentials."""
    total = 0.0
    for s in SOLIDS:
        d, _ = s.distance_normal(x)
        total += float(obstacle_potential(d, P.A_plus, P.obstacle_saturation))
    d, _ = WATER.boundaries(x)
    total += float(np.sum(obstacle_potential(d[0], 7.5, P.obstacle_saturation)))
    verts = vertices(lattice, PEERS, P.f, 50.0).reshape(-1, 3)
    mask = vertex_mask(vertices(lattice, PEERS, P.f, 50.0), SOLIDS, WATER, P.safety_radius).reshape(-1)
    dv = np.linalg.norm(verts - x, axis=1)
    total += float(np.sum(np.where(mask, vertex_potential(dv, P.A_c, P.d_c), 0.0)))
    rho = np.linalg.norm(PEERS - x, axis=1)
    total += float(np.sum(obstacle_potential(rho - P.safety_radius, P.A_peer, P.obstacle_saturation)))
    return total


@pytest.mark.slow
@pytest.mark.parametrize("lattice", ["hcp", "fcc", "cubic"])
def test_conservative_force_is_minus_gradient(lattice):
    g = np.random.default_rng(7)
    for _ in range(15):
        x = np.array([g.uniform(-30, 40), g.uniform(-30, 40), g.uniform(30, 65)])
        f, parts = total_force3(x, np.zeros(3), None, SOLIDS, WATER, PEERS, P, lattice, z_ref=50.0)
        e = 1e-5
        grad = np.array([(_potential(x + e * u, lattice) - _potential(x - e * u, lattice)) / (2 * e)
                         for u in np.eye(3)])
        assert np.allclose(f, -grad, atol=1e-6), (x, f, -grad)
        assert np.all(parts.damping == 0) and np.all(parts.waypoint == 0)


def test_masks_vertices_in_solids_and_outside_the_water_column():
    peer = np.array([[0.0, 0.0, 4.0]])                     # near the surface: its upper vertex is in the air
    verts = vertices("cubic", peer, P.f)
    m = vertex_mask(verts, [], WaterColumn(min_depth_m=2.0), P.safety_radius)
    assert m.tolist() == [[True, True, True, True, True, False]]
    keel = Prism(Circle(center=(P.f, 0.0), radius=5.0), top_m=None, bottom_m=10.0)
    m = vertex_mask(verts, [keel], None, P.safety_radius)
    assert m.tolist() == [[False, True, True, True, True, True]]


def test_column_prism_field_is_the_planar_field():
    """A fleet at one depth among column prisms, no water column, square lattice, no new masks: the
    horizontal force is the planar total_force (rotor off), the vertical force 0."""
    shapes = [Circle(center=(40.0, 5.0), radius=10.0), Rectangle(center=(-30.0, 20.0), half_length=12.0,
                                                                   half_breadth=5.0, heading=0.2)]
    peers2 = PEERS[:, :2]
    g = np.random.default_rng(2)
    for _ in range(10):
        x2 = g.uniform(-20, 20, 2)
        v2 = g.normal(size=2)
        w2 = np.array([300.0, -40.0])
        f2, _ = total_force(x2, v2, w2, shapes, peers2, P)
        lift = lambda a: np.concatenate((a, [30.0]))  # noqa: E731
        f3, _ = total_force3(lift(x2), np.concatenate((v2, [0.0])), lift(w2), [Prism(s) for s in shapes], None,
                             np.column_stack((peers2, np.full(len(peers2), 30.0))), P, "square",
                             mask_vertices=False)
        assert np.allclose(f3[:2], f2, rtol=1e-10, atol=1e-12) and f3[2] == 0.0


def test_rotor3_slides_under_a_hull_and_breaks_ties_by_preference():
    from vehicle.guidance.field3d import rotor_force3
    hull = Prism(Rectangle(center=(0.0, 0.0), half_length=20.0, half_breadth=150.0), top_m=None, bottom_m=30.0)
    x = np.array([-28.0, 0.0, 36.0])                  # in front of and below the hull's front-bottom edge
    d, n = hull.distance_normal(x[None])
    goal = np.array([1.0, 0.0, 0.0])
    PR = unit_test_params(d_c=7.0, A_r=10.0)
    r = rotor_force3(d, n, goal, PR, "over")
    assert r[0] > 0 and r[2] > 0                       # forward and down: under the hull
    assert abs(np.dot(r, n[0])) < 1e-12                # tangential
    wall = Prism(Circle(center=(30.0, 0.0), radius=10.0))   # a column, goal dead behind it
    d, n = wall.distance_normal(np.array([[0.0, 0.0, 40.0]]))
    around = rotor_force3(d, n, goal, PR, "around")
    assert around[2] == 0 and abs(around[1]) > 0 and around[0] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="rotor_prefer"):
        rotor_force3(d, n, goal, PR, "sideways")


@pytest.mark.slow
def test_compiled_kernel_matches_the_numpy_oracle():
    from vehicle.guidance.field3d import total_force3_reference
    from vehicle.guidance.field3d_kernels import call_total_force3
    from comms.obstacles import Ellipse
    solids = SOLIDS + [Prism(Ellipse(center=(10.0, -40.0), semi_major=15.0, semi_minor=6.0, heading=1.0),
                             top_m=40.0, bottom_m=70.0), Prism(Circle(center=(-20.0, 50.0), radius=9.0))]
    PR = unit_test_params(d_c=7.0, A_r=10.0, waypoint_group_radius=60.0, damping=0.15)
    g = np.random.default_rng(11)
    for lattice in ("hcp", "fcc", "hex_prism", "cubic", "square"):
        for k in range(12):
            x = np.array([g.uniform(-60, 60), g.uniform(-60, 60), g.uniform(5, 95)])
            v = g.normal(size=3)
            wp = None if k == 0 else np.array([g.uniform(-300, 300), g.uniform(-300, 300), g.uniform(10, 90)])
            peers = x + g.normal(size=(5, 3)) * 30
            water = None if k == 1 else WATER
            prefer = (None, "over", "around")[k % 3]
            ref, parts = total_force3_reference(x, v, wp, solids, water, peers, PR, lattice, 50.0,
                                                rotor_prefer=prefer)
            out = call_total_force3(x, v, wp, solids, water, peers, PR, lattice, 50.0, 7.5, True, prefer)
            want = np.stack([parts.obstacles, parts.rotor, parts.boundaries, parts.waypoint, parts.vertices,
                             parts.peers, parts.damping])
            assert np.allclose(out, want, rtol=1e-12, atol=1e-14), (lattice, k)
    # the tie case of the rotor (goal dead behind a column) in both preferences
    for prefer in ("over", "around"):
        x = np.array([-40.0, 50.0, 30.0])
        wp = np.array([200.0, 50.0, 30.0])
        ref, parts = total_force3_reference(x, np.zeros(3), wp, solids[-1:], None, np.zeros((0, 3)), PR, "cubic",
                                            rotor_prefer=prefer)
        out = call_total_force3(x, np.zeros(3), wp, solids[-1:], None, np.zeros((0, 3)), PR, "cubic", 0.0, 7.5,
                                True, prefer)
        assert np.allclose(out[1], parts.rotor, rtol=1e-12, atol=1e-14)
