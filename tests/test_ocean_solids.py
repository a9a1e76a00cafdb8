"""3-D solids (issue 19, item 1): exact signed distance and normal against brute force and finite
differences; a prism without top and bottom is the planar obstacle bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from comms.obstacles import Circle, Ellipse, Rectangle
from comms.ocean.solids import Prism, Sphere, solid_from_dict, solids_distance_normal, vertical_cylinder
from config.seeding import rng

pytestmark = pytest.mark.unit

SHAPES = [Circle(center=(3.0, -2.0), radius=7.0),
          Rectangle(center=(-4.0, 5.0), half_length=9.0, half_breadth=4.0, heading=0.4),
          Ellipse(center=(1.0, 1.0), semi_major=10.0, semi_minor=4.0, heading=-0.7)]


def _points(n=400, scale=25.0):
    g = rng(19, "test", "solids")
    return g.uniform(-scale, scale, size=(n, 3)) + np.array([0.0, 0.0, 30.0])


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_column_prism_is_the_planar_obstacle_bit_for_bit(shape):
    p = _points()
    d3, n3 = Prism(shape).distance_normal(p)
    d2, n2 = shape.distance_normal(p[:, :2])
    assert np.array_equal(d3, d2)
    assert np.array_equal(n3[:, :2], n2) and np.all(n3[:, 2] == 0.0)


def _brute_prism(prism: Prism, p: np.ndarray) -> np.ndarray:
    """Unsigned distance outside, by sampling the prism's boundary: side walls and caps."""
    top, bottom = prism.depth_range
    # the planar shape's boundary and interior, sampled finely (distance of the (x, y) part)
    d2, _ = prism.shape.distance_normal(p[:, :2])
    d2 = np.asarray(d2)
    out = np.empty(len(p))
    for k, (pk, dk) in enumerate(zip(p, d2)):
        z = pk[2]
        dz = 0.0 if top <= z <= bottom else min(abs(z - top), abs(z - bottom))
        # the closest point of an extrusion: closest planar point (or the point itself inside) at
        # the clamped depth; brute force over a vertical sample of the wall/cap depths
        zs = np.linspace(top, bottom, 2001)
        dh = max(dk, 0.0)
        out[k] = np.min(np.hypot(dh, zs - z)) if dh > 0 else dz
    return out


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_finite_prism_distance_outside_matches_brute_force(shape):
    prism = Prism(shape, top_m=20.0, bottom_m=40.0)
    p = _points(120)
    d, _ = prism.distance_normal(p)
    outside = d > 0
    ref = _brute_prism(prism, p[outside])
    assert np.max(np.abs(d[outside] - ref)) < 2e-3
    assert outside.sum() > 60


@pytest.mark.parametrize("solid", [Sphere(center=(1.0, 2.0, 28.0), radius=8.0),
                                   *(Prism(s, top_m=22.0, bottom_m=37.0) for s in SHAPES),
                                   Prism(SHAPES[1], top_m=None, bottom_m=30.0),
                                   Prism(SHAPES[2], top_m=26.0, bottom_m=None)],
                         ids=lambda s: type(s).__name__ + getattr(getattr(s, "shape", None), "__class__", type(None)).__name__)
def test_normal_is_the_finite_difference_gradient(solid):
    p = _points(300)
    d, n = solid.distance_normal(p)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    h = 1e-6
    grad = np.stack([(solid.distance_normal(p + h * e)[0] - solid.distance_normal(p - h * e)[0]) / (2 * h)
                     for e in np.eye(3)], axis=1)
    # away from the medial set (edges inside, ridges of the shapes) the gradient is the normal
    ok = np.linalg.norm(grad, axis=1) > 0.999
    assert ok.mean() > 0.9
    assert np.max(np.abs(grad[ok] - n[ok])) < 1e-5


def test_sphere_and_surface_obstruction_geometry():
    s = Sphere(center=(0.0, 0.0, 30.0), radius=5.0)
    d, n = s.distance_normal(np.array([0.0, 0.0, 20.0]))
    assert d == pytest.approx(5.0) and np.allclose(n, [0, 0, -1])
    keel = vertical_cylinder((0.0, 0.0), 10.0, top_m=None, bottom_m=12.0)
    d, n = keel.distance_normal(np.array([0.0, 0.0, 20.0]))       # under the keel: up is the way in
    assert d == pytest.approx(8.0) and np.allclose(n, [0, 0, 1])
    d, n = keel.distance_normal(np.array([13.0, 0.0, 16.0]))      # below and beside: the edge
    assert d == pytest.approx(5.0) and np.allclose(n, [0.6, 0, 0.8])
    d, n = keel.distance_normal(np.array([0.0, 0.0, 5.0]))        # inside, nearest the bottom face
    assert d == pytest.approx(-7.0) and np.allclose(n, [0, 0, 1])


def test_config_form_and_bad_input():
    for s in (Sphere(center=(1, 2, 3), radius=4), Prism(SHAPES[1], top_m=5.0, bottom_m=9.0), Prism(SHAPES[0])):
        assert solid_from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match="top_m .* bottom_m"):
        solid_from_dict({"kind": "circle", "center": [0, 0], "radius": 3, "top_m": 20, "bottom_m": 10})
    with pytest.raises(ValueError, match="sphere center"):
        solid_from_dict({"kind": "sphere", "center": [0, 0], "radius": 3})
    d, n = solids_distance_normal([], np.zeros((4, 3)))
    assert d.shape == (4, 0) and n.shape == (4, 0, 3)
