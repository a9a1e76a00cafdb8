"""Obstacle geometry (sec. 5.1): signed distance and outward normal against brute force."""
from __future__ import annotations

import math

import numpy as np
import pytest

from config.seeding import rng
from comms.obstacles import (Circle, Ellipse, PackedObstacles, Rectangle, obstacle_from_dict,
                             pack_obstacles)


def _boundary(obs, t):
    """Boundary points for parameters t in [0, 1) (global frame)."""
    if isinstance(obs, Circle):
        ang = 2 * np.pi * t
        local = np.stack((obs.radius * np.cos(ang), obs.radius * np.sin(ang)), -1)
        h = 0.0
    elif isinstance(obs, Ellipse):
        ang = 2 * np.pi * t
        local = np.stack((obs.semi_major * np.cos(ang), obs.semi_minor * np.sin(ang)), -1)
        h = obs.heading
    else:
        a, b = obs.half_length, obs.half_breadth
        s = np.mod(t, 1.0) * 4 * (a + b)  # arc length along the perimeter, counter-clockwise from (a, -b)
        x = np.select([s < 2 * b, s < 2 * b + 2 * a, s < 4 * b + 2 * a],
                      [np.full_like(s, a), a - (s - 2 * b), np.full_like(s, -a)],
                      -a + (s - 4 * b - 2 * a))
        y = np.select([s < 2 * b, s < 2 * b + 2 * a, s < 4 * b + 2 * a],
                      [-b + s, np.full_like(s, b), b - (s - 2 * b - 2 * a)], np.full_like(s, -b))
        local = np.stack((x, y), -1)
        h = obs.heading
    c, s_ = math.cos(h), math.sin(h)
    rot = np.stack((c * local[..., 0] - s_ * local[..., 1], s_ * local[..., 0] + c * local[..., 1]), -1)
    return rot + np.array(obs.center)


def _reference_distance(obs, pts, n0=20000, zooms=4):
    """Unsigned distance to the boundary by dense sampling, refined by repeated local zooming."""
    t = np.arange(n0) / n0
    best_t = np.empty(len(pts))
    best_d = np.empty(len(pts))
    for i0 in range(0, len(pts), 50):
        chunk = pts[i0:i0 + 50]
        b = _boundary(obs, t)
        dist = np.linalg.norm(chunk[:, None, :] - b[None], axis=-1)
        k = dist.argmin(axis=1)
        best_t[i0:i0 + 50] = t[k]
        best_d[i0:i0 + 50] = dist[np.arange(len(chunk)), k]
    width = 2.0 / n0
    for _ in range(zooms):
        tt = best_t[:, None] + np.linspace(-width, width, 801)[None, :]
        b = _boundary(obs, tt)
        dist = np.linalg.norm(pts[:, None, :] - b, axis=-1)
        k = dist.argmin(axis=1)
        best_t = tt[np.arange(len(pts)), k]
        best_d = np.minimum(best_d, dist[np.arange(len(pts)), k])
        width *= 4.0 / 800.0
    return best_d, _boundary(obs, best_t)


def _query_points(obs, g, n=300):
    """Random points around the obstacle, plus points near its axes and its centre."""
    R = obs.bounding_radius
    c = np.array(obs.center)
    pts = [c + g.uniform(-2.5 * R, 2.5 * R, size=(n, 2))]
    h = getattr(obs, "heading", 0.0)
    ax = np.array([math.cos(h), math.sin(h)])
    ay = np.array([-math.sin(h), math.cos(h)])
    s = g.uniform(-2 * R, 2 * R, size=(60, 1))
    eps = g.choice([1e-9, 1e-6, 1e-3], size=(60, 1)) * R * g.choice([-1, 1], size=(60, 1))
    pts.append(c + s * ax + eps * ay)  # near the major / length axis
    pts.append(c + s * ay + eps * ax)  # near the minor / breadth axis
    pts.append(c + g.normal(scale=1e-3 * R, size=(20, 2)))  # near the centre
    return np.concatenate(pts)


OBSTACLES = [
    Circle((3.0, -4.0), 7.5),
    Rectangle((10.0, 5.0), 20.0, 4.0, 0.4),
    Rectangle((-5.0, 2.0), 3.0, 9.0, -2.0),
    Ellipse((1.0, 2.0), 30.0, 12.0, 0.7),
    Ellipse((-3.0, 8.0), 40.0, 2.0, -1.1),  # thin: b/a = 0.05
    Ellipse((0.0, 0.0), 10.0, 9.999, 0.0),  # nearly circular
    Ellipse((5.0, 5.0), 6.0, 6.0, 0.3),  # exactly circular
]


@pytest.mark.parametrize("obs", OBSTACLES, ids=lambda o: f"{type(o).__name__}")
def test_distance_matches_dense_sampling(obs):
    g = rng(11, "obstacles", repr(obs))
    pts = _query_points(obs, g)
    d, n = obs.distance_normal(pts)
    ref, closest = _reference_distance(obs, pts)
    scale = obs.bounding_radius
    big = ref > 1e-3 * scale
    rel = np.abs(np.abs(d[big]) - ref[big]) / ref[big]
    assert rel.max() < 1e-6, f"worst relative error {rel.max():.2e}"
    assert np.max(np.abs(np.abs(d) - ref)) < 1e-6 * scale
    # sign: negative exactly for points inside
    if isinstance(obs, Circle):
        inside = np.linalg.norm(pts - obs.center, axis=1) < obs.radius
    else:
        local = pts - np.array(obs.center)
        h = obs.heading
        lx = math.cos(h) * local[:, 0] + math.sin(h) * local[:, 1]
        ly = -math.sin(h) * local[:, 0] + math.cos(h) * local[:, 1]
        if isinstance(obs, Ellipse):
            inside = (lx / obs.semi_major) ** 2 + (ly / obs.semi_minor) ** 2 < 1
        else:
            inside = (np.abs(lx) < obs.half_length) & (np.abs(ly) < obs.half_breadth)
    clear = big  # the sign of a point within rounding of the boundary is immaterial
    assert np.all((d[clear] < 0) == inside[clear])
    # normal: unit, and along (x - closest) outside / -(x - closest) inside where the closest point
    # is unique (away from medial axes, where two closest points tie)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    u = (pts - closest) / np.maximum(ref, 1e-300)[:, None]
    u = np.where(inside[:, None], -u, u)
    cos_err = 1.0 - np.sum(u * n, axis=1)
    tied = _near_medial_axis(obs, pts, 1e-2 * scale)
    ok = big & ~tied
    assert ok.sum() > 100
    assert np.max(cos_err[ok]) < 1e-5


def _near_medial_axis(obs, pts, tol):
    if isinstance(obs, Circle):
        return np.linalg.norm(pts - obs.center, axis=1) < tol
    local = pts - np.array(obs.center)
    h = obs.heading
    lx = math.cos(h) * local[:, 0] + math.sin(h) * local[:, 1]
    ly = -math.sin(h) * local[:, 0] + math.cos(h) * local[:, 1]
    if isinstance(obs, Ellipse):
        a, b = obs.semi_major, obs.semi_minor
        return (np.abs(ly) < tol) & (np.abs(lx) <= (a * a - b * b) / a + tol) | (
            np.hypot(lx, ly) < tol)
    a, b = obs.half_length, obs.half_breadth
    qx, qy = np.abs(lx) - a, np.abs(ly) - b
    return (qx < tol) & (qy < tol) & (np.abs(qx - qy) < tol) | (
        (np.abs(lx) < tol) & (a <= b)) | ((np.abs(ly) < tol) & (b <= a))


@pytest.mark.parametrize("obs", OBSTACLES, ids=lambda o: f"{type(o).__name__}")
def test_normal_is_gradient_of_distance(obs):
    g = rng(12, "obstacles-grad", repr(obs))
    pts = _query_points(obs, g, n=400)
    scale = obs.bounding_radius
    h = 1e-6 * scale
    d, n = obs.distance_normal(pts)
    keep = ~_near_medial_axis(obs, pts, 1e-3 * scale) & (np.abs(d) > 10 * h)
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    gx = (obs.distance_normal(pts + ex)[0] - obs.distance_normal(pts - ex)[0]) / (2 * h)
    gy = (obs.distance_normal(pts + ey)[0] - obs.distance_normal(pts - ey)[0]) / (2 * h)
    grad = np.stack((gx, gy), -1)
    assert keep.sum() > 200
    assert np.max(np.abs(grad[keep] - n[keep])) < 1e-5


def test_known_values():
    c = Circle((0.0, 0.0), 2.0)
    assert c.distance_normal([5.0, 0.0]) == (3.0, pytest.approx([1.0, 0.0]))
    d, n = c.distance_normal([0.0, 0.0])
    assert d == -2.0 and np.allclose(np.linalg.norm(n), 1.0)
    r = Rectangle((0.0, 0.0), 5.0, 2.0, math.pi / 2)  # long side along global y
    d, n = r.distance_normal([0.0, 8.0])
    assert d == pytest.approx(3.0) and np.allclose(n, [0.0, 1.0], atol=1e-12)
    d, n = r.distance_normal([3.0, 0.0])
    assert d == pytest.approx(1.0) and np.allclose(n, [1.0, 0.0], atol=1e-12)
    d, n = r.distance_normal([1.0, 0.5])  # inside: 1 m from the face at x = 2
    assert d == pytest.approx(-1.0) and np.allclose(n, [1.0, 0.0], atol=1e-12)
    d, n = r.distance_normal([5.0, 9.0])  # outside a corner (2, 5)
    assert d == pytest.approx(5.0) and np.allclose(n, [0.6, 0.8])
    e = Ellipse((0.0, 0.0), 10.0, 0.5, 0.0)
    d, n = e.distance_normal([0.0, 0.0])
    assert d == pytest.approx(-0.5) and np.allclose(np.abs(n), [0.0, 1.0])
    d, n = e.distance_normal([12.0, 0.0])
    assert d == pytest.approx(2.0) and np.allclose(n, [1.0, 0.0])
    d, n = e.distance_normal([0.0, -3.0])
    assert d == pytest.approx(2.5) and np.allclose(n, [0.0, -1.0])


@pytest.mark.parametrize("obs", OBSTACLES, ids=lambda o: f"{type(o).__name__}")
def test_vectorized_matches_single_points(obs):
    g = rng(13, "obstacles-vec", repr(obs))
    pts = _query_points(obs, g, n=20)[:30]
    d, n = obs.distance_normal(pts)
    assert d.shape == (len(pts),) and n.shape == (len(pts), 2)
    for p, di, ni in zip(pts, d, n):
        ds, ns = obs.distance_normal(p)
        assert isinstance(ds, float) and ns.shape == (2,)
        assert ds == pytest.approx(di, abs=1e-12) and np.allclose(ns, ni, atol=1e-12)
    with pytest.raises(ValueError):
        obs.distance_normal(np.zeros((3, 3)))


def test_packed_obstacles_match_individual():
    g = rng(14, "obstacles-packed")
    obs = [OBSTACLES[3], OBSTACLES[0], OBSTACLES[1], OBSTACLES[4], OBSTACLES[2]]
    packed = pack_obstacles(obs)
    assert isinstance(packed, PackedObstacles) and len(packed) == 5
    assert pack_obstacles(packed) is packed
    pts = g.uniform(-60, 60, size=(40, 2))
    d, n = packed.distance_normal(pts)
    assert d.shape == (40, 5) and n.shape == (40, 5, 2)
    for k, o in enumerate(obs):
        dk, nk = o.distance_normal(pts)
        assert np.allclose(d[:, k], dk, atol=1e-12) and np.allclose(n[:, k], nk, atol=1e-12)
    assert np.allclose(packed.centers, [o.center for o in obs])
    d1, n1 = packed.distance_normal(pts[0])
    assert d1.shape == (5,) and n1.shape == (5, 2)
    d0, n0 = pack_obstacles([]).distance_normal(pts)
    assert d0.shape == (40, 0) and n0.shape == (40, 0, 2)


@pytest.mark.parametrize("obs", OBSTACLES, ids=lambda o: f"{type(o).__name__}")
def test_bounding_radius_contains_boundary(obs):
    b = _boundary(obs, np.linspace(0, 1, 4001))
    rb = np.linalg.norm(b - np.array(obs.center), axis=1)
    assert rb.max() <= obs.bounding_radius * (1 + 1e-12)
    assert rb.max() >= obs.bounding_radius * (1 - 1e-6)


@pytest.mark.parametrize("obs", OBSTACLES, ids=lambda o: f"{type(o).__name__}")
def test_dict_round_trip(obs):
    d = obs.to_dict()
    assert all(isinstance(v, (str, float, list)) for v in d.values())
    assert obstacle_from_dict(d) == obs
    import msgpack
    assert obstacle_from_dict(msgpack.unpackb(msgpack.packb(d))) == obs


@pytest.mark.parametrize("bad, match", [
    ({"kind": "square", "center": [0, 0]}, "kind"),
    ({"center": [0, 0], "radius": 1}, "kind"),
    ({"kind": "circle", "center": [0, 0]}, "missing"),
    ({"kind": "circle", "center": [0, 0], "radius": 1, "heading": 0}, "unknown"),
    ({"kind": "circle", "center": [0, 0], "radius": -1}, "positive"),
    ({"kind": "circle", "center": [0, float("nan")], "radius": 1}, "finite"),
    ({"kind": "circle", "center": [0, 0, 0], "radius": 1}, "two"),
    ({"kind": "circle", "center": "ab", "radius": 1}, "two"),
    ({"kind": "rectangle", "center": [0, 0], "half_length": 1, "half_breadth": 0}, "positive"),
    ({"kind": "rectangle", "center": [0, 0], "half_length": 1, "half_breadth": 1, "heading": "x"}, "heading"),
    ({"kind": "ellipse", "center": [0, 0], "semi_major": 1, "semi_minor": 2}, "semi_minor"),
    ({"kind": "ellipse", "center": [0, 0], "semi_major": True, "semi_minor": 0.5}, "positive"),
    ([1, 2, 3], "mapping"),
])
def test_bad_dicts_raise_value_error(bad, match):
    with pytest.raises(ValueError, match=match):
        obstacle_from_dict(bad)


def test_heading_defaults_to_zero():
    r = obstacle_from_dict({"kind": "rectangle", "center": [1, 2], "half_length": 3, "half_breadth": 1})
    assert r == Rectangle((1.0, 2.0), 3.0, 1.0, 0.0)
