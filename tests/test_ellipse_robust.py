"""Ellipse signed distance and normal: finite and accurate everywhere (issue 11, defect 1).

Reference: the closest point from the secular equation in 50-digit decimal arithmetic (an
independent parametrization, v in (x_e, y_e) = (a^2 y0/(v + a^2 - b^2), b^2 y1/v)), so the float
code is checked to 1e-9 of the ellipse's size on the interior, the axes, the centre, the boundary
and far away, for axis ratios up to 1000:1.
"""
from __future__ import annotations

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest

from comms.obstacles import Ellipse, ellipse_distance_normal, pack_obstacles
from config.seeding import rng

pytestmark = pytest.mark.unit


def _ref_local(y0: float, y1: float, a: float, b: float) -> float:
    """Signed distance of the local point (y0, y1) to x^2/a^2 + y^2/b^2 = 1, a >= b, in Decimal."""
    getcontext().prec = 50
    A, B = Decimal(a), Decimal(b)
    Y0, Y1 = abs(Decimal(y0)), abs(Decimal(y1))
    g = (Y0 / A) ** 2 + (Y1 / B) ** 2 - 1
    if g == 0:
        return 0.0
    if Y1 == 0:  # on the major axis: medial segment or vertex
        if A * Y0 < A * A - B * B:
            x0 = A * A * Y0 / (A * A - B * B)
            x1 = B * (1 - (x0 / A) ** 2).sqrt()
        else:
            x0, x1 = A, Decimal(0)
    else:
        # v = t + b^2 in (0, inf) keeps full relative precision when y1 -> 0
        C = A * A - B * B
        lo = B * Y1  # F(lo) >= 0
        hi = A * Y0 + B * Y1 + B * B  # F(hi) <= 0
        for _ in range(600):
            v = (lo * hi).sqrt() if hi > 2 * lo else (lo + hi) / 2
            F = (A * Y0 / (v + C)) ** 2 + (B * Y1 / v) ** 2 - 1
            if F > 0:
                lo = v
            else:
                hi = v
            if hi - lo <= lo * Decimal("1e-40"):
                break
        v = (lo + hi) / 2
        x0 = A * A * Y0 / (v + C)
        x1 = B * B * Y1 / v
    dist = ((x0 - Y0) ** 2 + (x1 - Y1) ** 2).sqrt()
    return float(-dist if g < 0 else dist)


def _local(e: Ellipse, pts: np.ndarray) -> np.ndarray:
    c, s = math.cos(e.heading), math.sin(e.heading)
    dx, dy = pts[:, 0] - e.center[0], pts[:, 1] - e.center[1]
    return np.stack((c * dx + s * dy, -s * dx + c * dy), -1)


def _check(e: Ellipse, pts: np.ndarray, tol_rel: float = 1e-9):
    d, n = e.distance_normal(pts)
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(n)), "non-finite distance or normal"
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
    loc = _local(e, pts)
    ref = np.array([_ref_local(p[0], p[1], e.semi_major, e.semi_minor) for p in loc])
    err = np.abs(d - ref)
    assert err.max() <= tol_rel * e.semi_major, (err.max(), pts[err.argmax()], d[err.argmax()],
                                                 ref[err.argmax()])
    return d, n


def test_issue_interior_near_major_axis_is_finite():
    """Issue 11 numbers: (13.5, 1e-16) inside a 45 x 17 ellipse gave (-inf, [nan, nan])."""
    e = Ellipse(center=(0.0, 0.0), semi_major=45.0, semi_minor=17.0, heading=0.0)
    d, n = e.distance_normal(np.array([[13.5, 1e-16]]))
    assert np.isfinite(d[0]) and np.all(np.isfinite(n))
    # medial formula: x0 = a^2 y0/(a^2 - b^2), x1 = b sqrt(1 - (x0/a)^2)
    x0 = 45.0 ** 2 * 13.5 / (45.0 ** 2 - 17.0 ** 2)
    x1 = 17.0 * math.sqrt(1.0 - (x0 / 45.0) ** 2)
    assert d[0] == pytest.approx(-math.hypot(x0 - 13.5, x1), abs=1e-9 * 45.0)
    assert np.allclose(n[0], np.array([x0 / 45.0 ** 2, x1 / 17.0 ** 2]) /
                       np.hypot(x0 / 45.0 ** 2, x1 / 17.0 ** 2), atol=1e-9)


def test_issue_rotated_thin_ellipse_on_axis():
    """Issue 11 numbers: 30 m along the axis of a heading-0.3, 100 x 5 ellipse: -4.7691, not -4.0007."""
    e = Ellipse(center=(0.0, 0.0), semi_major=100.0, semi_minor=5.0, heading=0.3)
    p = np.array([[30.0 * math.cos(0.3), 30.0 * math.sin(0.3)]])
    d, _ = _check(e, p)
    assert d[0] == pytest.approx(-4.7691, abs=1e-4)


# a circle, a moderate and the most eccentric ellipse stay fast; the ratios between are slow
@pytest.mark.parametrize("ratio", [1.0, pytest.param(1.0 + 1e-9, marks=pytest.mark.slow),
                                   pytest.param(1.5, marks=pytest.mark.slow), 2.6,
                                   pytest.param(20.0, marks=pytest.mark.slow),
                                   pytest.param(100.0, marks=pytest.mark.slow), 1000.0])
def test_random_points_everywhere(ratio):
    """Interior, exterior, near-boundary, near-axis points of rotated ellipses up to 1000:1."""
    g = rng(111, "ellipse-robust", str(ratio))
    a = 50.0
    e = Ellipse((3.0, -7.0), a, a / ratio, heading=float(g.uniform(-math.pi, math.pi)))
    b = e.semi_minor
    n = 300
    # local points: uniform box around the ellipse, near-axis (|y| ~ 1e-300..1e-3 b), near-boundary
    box = np.stack((g.uniform(-2 * a, 2 * a, n), g.uniform(-2 * a, 2 * a, n) * (b / a + 0.05)), -1)
    tiny = 10.0 ** g.uniform(-300, -3, n) * b * g.choice([-1.0, 1.0], n)
    axis = np.stack((g.uniform(-1.2 * a, 1.2 * a, n), tiny), -1)
    minor = np.stack((10.0 ** g.uniform(-300, -3, n) * a * g.choice([-1.0, 1.0], n),
                      g.uniform(-1.5 * b, 1.5 * b, n)), -1)
    th = g.uniform(0, 2 * math.pi, n)
    scale = 1.0 + g.choice([-1.0, 1.0], n) * 10.0 ** g.uniform(-15, -1, n)
    rim = np.stack((a * np.cos(th) * scale, b * np.sin(th) * scale), -1)
    far = np.stack((g.uniform(-1e5, 1e5, 50), g.uniform(-1e5, 1e5, 50)), -1) * a
    loc = np.concatenate((box, axis, minor, rim, far))
    c, s = math.cos(e.heading), math.sin(e.heading)
    pts = np.stack((c * loc[:, 0] - s * loc[:, 1], s * loc[:, 0] + c * loc[:, 1]), -1) + e.center
    _check(e, pts)


@pytest.mark.parametrize("ratio", [1.0, 3.0, 1000.0])
def test_special_points_have_documented_finite_normals(ratio):
    """Centre, axes, vertices, exact boundary points: finite, unit, the documented choice."""
    a = 10.0
    e = Ellipse((0.0, 0.0), a, a / ratio, 0.0)
    b = e.semi_minor
    pts = np.array([[0.0, 0.0], [-0.0, -0.0], [a, 0.0], [-a, 0.0], [0.0, b], [0.0, -b],
                    [0.5 * a, 0.0], [-0.5 * a, 0.0], [0.0, 0.5 * b], [0.0, -0.5 * b],
                    [2 * a, 0.0], [0.0, -3 * b], [a * math.cos(1.0), b * math.sin(1.0)],
                    [5e-324, 5e-324], [-5e-324, 1e-310], [a * (1 - 1e-16), 1e-300]])
    d, n = _check(e, pts)
    # centre: on the minor axis towards +y (a circle: +x, the circle's choice)
    assert np.allclose(n[0], [1.0, 0.0] if ratio == 1.0 else [0.0, 1.0])
    assert d[0] == pytest.approx(-b, abs=1e-12 * a)
    # vertices and co-vertices: on the boundary, normal along the axis
    assert np.allclose(d[2:6], 0.0, atol=1e-12 * a)
    assert np.allclose(n[2], [1.0, 0.0]) and np.allclose(n[3], [-1.0, 0.0])
    assert np.allclose(n[4], [0.0, 1.0]) and np.allclose(n[5], [0.0, -1.0])
    # interior points on the major axis: two closest points, the +y one is taken (sign(0) = +1)
    if ratio > 1.0:
        assert n[6, 1] > 0.0 and n[7, 1] > 0.0 and n[7, 0] < 0.0


def test_packed_and_broadcast_paths_are_finite():
    """The packed evaluation (all obstacles at once) takes the same robust path."""
    obs = [Ellipse((0.0, 0.0), 45.0, 17.0, 0.0), Ellipse((0.0, 0.0), 100.0, 5.0, 0.3)]
    pts = np.array([[13.5, 1e-16], [30.0 * math.cos(0.3), 30.0 * math.sin(0.3)], [0.0, 0.0]])
    d, n = pack_obstacles(obs).distance_normal(pts)
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(n))
    d2, n2 = ellipse_distance_normal(pts[:, None, :], np.zeros((2, 2)), np.array([45.0, 100.0]),
                                     np.array([17.0, 5.0]), np.array([0.0, 0.3]))
    assert np.array_equal(d, d2) and np.array_equal(n, n2)


def test_field_and_conditioning_stay_finite_near_ellipse_axis():
    """The issue's chain: total_force then condition stayed NaN at the interior near-axis point."""
    from vehicle.guidance import GuidanceParams, condition, total_force
    p = GuidanceParams()
    e = Ellipse(center=(0.0, 0.0), semi_major=45.0, semi_minor=17.0, heading=0.0)
    f, _ = total_force(np.array([13.5, 1e-16]), np.array([0.5, 0.0]), np.array([200.0, 0.0]), [e],
                       np.zeros((0, 2)), p)
    assert np.all(np.isfinite(f))
    cmd = condition(f, 0.5, 0.0, 0.0, p)
    assert all(math.isfinite(x) for x in (cmd.udot_c, cmd.u_c, cmd.r_c, cmd.psi_c))
