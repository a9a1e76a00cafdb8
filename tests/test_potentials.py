"""Potentials of sec. 2.3: every analytic force equals minus the finite-difference gradient of its
potential, the saturations keep everything finite, and the corrected peaks and slopes hold."""
from __future__ import annotations

import numpy as np
import pytest

from config.seeding import rng
from guidance_params import unit_test_params
from vehicle.guidance.lattice import lattice_forces, lattice_potential
from vehicle.guidance.potentials import (obstacle_force, obstacle_magnitude, obstacle_potential,
                                         saturation_distance, vertex_force, vertex_magnitude,
                                         vertex_potential, waypoint_force, waypoint_magnitude,
                                         waypoint_potential)
from comms.obstacles import Circle, Ellipse, Rectangle

P = unit_test_params()  # explicit gains, see tests/guidance_params.py
H = 1e-5  # central-difference step (m)


def _fd_gradient(potential, pts, h=H):
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    gx = (potential(pts + ex) - potential(pts - ex)) / (2 * h)
    gy = (potential(pts + ey) - potential(pts - ey)) / (2 * h)
    return np.stack((gx, gy), -1)


def _assert_force_is_minus_gradient(force, potential, pts, rtol=1e-6, atol=1e-9):
    fd = -_fd_gradient(potential, pts)
    f = force(pts)
    err = np.linalg.norm(f - fd, axis=-1)
    scale = np.maximum(np.linalg.norm(f, axis=-1), 1.0)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(fd))
    worst = np.max(err / scale)
    assert worst < max(rtol, atol), f"worst |f + grad P| / max(|f|, 1) = {worst:.2e}"


def _medial(obs, pts, tol):
    """Points within tol of the set where d(x) has a kink (medial axis, corners' bisectors inside)."""
    p = pts - np.array(obs.center)
    h = getattr(obs, "heading", 0.0)
    lx = np.cos(h) * p[:, 0] + np.sin(h) * p[:, 1]
    ly = -np.sin(h) * p[:, 0] + np.cos(h) * p[:, 1]
    if isinstance(obs, Circle):
        return np.hypot(lx, ly) < tol
    if isinstance(obs, Ellipse):
        a, b = obs.semi_major, obs.semi_minor
        return (np.abs(ly) < tol) & (np.abs(lx) < (a * a - b * b) / a + tol)
    qx, qy = np.abs(lx) - obs.half_length, np.abs(ly) - obs.half_breadth
    inside = (qx < tol) & (qy < tol)
    return inside & ((np.abs(qx - qy) < tol) | (np.abs(lx) < tol) | (np.abs(ly) < tol))


@pytest.mark.parametrize("obs", [Circle((5.0, -3.0), 10.0), Rectangle((0.0, 0.0), 40.0, 6.0, 0.5),
                                 Ellipse((2.0, 1.0), 30.0, 8.0, -0.3)], ids=lambda o: type(o).__name__)
def test_obstacle_force_is_minus_gradient(obs):
    g = rng(21, "potentials-obstacle", type(obs).__name__)
    R = obs.bounding_radius
    far = np.array(obs.center) + g.uniform(-3 * R, 3 * R, size=(600, 2))
    # points near the boundary, on both sides, and across the saturation distance
    b_idx = g.integers(0, len(far), size=600)
    d0, n0 = obs.distance_normal(far[b_idx])
    shell = far[b_idx] - (d0 - g.uniform(-8.0, 12.0, size=600))[:, None] * n0
    pts = np.concatenate((far, shell))
    d, _ = obs.distance_normal(pts)
    d_s = saturation_distance(P.A_plus, P.obstacle_saturation)
    pts = pts[~_medial(obs, pts, 1e-3) & (np.abs(d - d_s) > 1e-3) & (np.abs(d) > 1e-3)]
    assert len(pts) > 800 and np.sum(obs.distance_normal(pts)[0] < 0) > 100

    def potential(x):
        return obstacle_potential(obs.distance_normal(x)[0], P.A_plus, P.obstacle_saturation)

    def force(x):
        dd, nn = obs.distance_normal(x)
        return obstacle_force(dd, nn, P.A_plus, P.obstacle_saturation)

    _assert_force_is_minus_gradient(force, potential, pts)


def test_obstacle_saturation_and_finiteness():
    A, a_max = P.A_plus, P.obstacle_saturation
    d_s = saturation_distance(A, a_max)
    assert A / d_s**2 * np.exp(A / d_s) == pytest.approx(a_max, rel=1e-12)
    d = np.concatenate(([-1e9, -50.0, -1e-300, 0.0, 1e-300, 1e-12, d_s], np.geomspace(1e-6, 1e9, 500)))
    p = obstacle_potential(d, A, a_max)
    a = obstacle_magnitude(d, A, a_max)
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(a))
    assert np.all(a <= a_max * (1 + 1e-12)) and np.all(a > 0)
    assert np.all(a[d <= d_s] == a_max)  # inside and close: pushed out with the cap
    # continuity of potential and force at d_s, and strict decrease of p with d
    eps = 1e-9 * d_s
    assert obstacle_potential(d_s + eps, A, a_max) == pytest.approx(obstacle_potential(d_s - eps, A, a_max), rel=1e-8)
    assert obstacle_magnitude(d_s + eps, A, a_max) == pytest.approx(a_max, rel=1e-6)
    order = np.argsort(d)
    assert np.all(np.diff(p[order]) <= 0)
    # eqs. 6-7 unchanged beyond d_s, and the far-field limit p -> 0
    x = np.array([2 * d_s, 10.0 * A, 1e3])
    assert np.allclose(obstacle_potential(x, A, a_max), np.exp(A / x) - 1, rtol=1e-12)
    assert np.allclose(obstacle_magnitude(x, A, a_max), A / x**2 * np.exp(A / x), rtol=1e-12)
    with pytest.raises(ValueError):
        saturation_distance(0.0, 1.0)


def test_waypoint_force_is_minus_gradient_and_min_law():
    g = rng(22, "potentials-waypoint")
    w = np.array([12.0, -7.0])
    d_0 = P.d_0
    r = np.concatenate((g.uniform(0.01, 5 * d_0, 800), d_0 + g.uniform(-1, 1, 200)))
    r = r[np.abs(r - d_0) > 1e-3]
    th = g.uniform(0, 2 * np.pi, r.size)
    pts = w + np.stack((r * np.cos(th), r * np.sin(th)), -1)
    _assert_force_is_minus_gradient(
        lambda x: waypoint_force(x, w, P.A_p, P.A_0),
        lambda x: waypoint_potential(np.linalg.norm(x - w, axis=-1), P.A_p, P.A_0), pts)
    # |a_w| = min(A_p d, A_0) (eq. 10 corrected), continuous potential at d_0, zero at w
    f = waypoint_force(pts, w, P.A_p, P.A_0)
    assert np.allclose(np.linalg.norm(f, axis=-1), np.minimum(P.A_p * r, P.A_0), rtol=1e-12)
    assert np.allclose(waypoint_magnitude(r, P.A_p, P.A_0), np.minimum(P.A_p * r, P.A_0))
    assert np.allclose(np.sum(f * (w - pts), axis=-1), np.linalg.norm(f, axis=-1) * r)  # towards w
    assert waypoint_potential(d_0 * (1 + 1e-12), P.A_p, P.A_0) == pytest.approx(
        waypoint_potential(d_0, P.A_p, P.A_0), rel=1e-9)
    assert np.all(waypoint_force(w, w, P.A_p, P.A_0) == 0.0)
    assert np.all(np.isfinite(waypoint_force(w + 1e-300, w, P.A_p, P.A_0)))
    assert np.allclose(np.linalg.norm(waypoint_force(w + [1e6, 0], w, P.A_p, P.A_0)), P.A_0)


def test_vertex_force_is_minus_gradient_and_peak():
    g = rng(23, "potentials-vertex")
    v = np.array([-3.0, 4.0])
    pts = v + g.normal(scale=2 * P.d_c, size=(1000, 2))
    _assert_force_is_minus_gradient(
        lambda x: vertex_force(x, v, P.A_c, P.d_c),
        lambda x: vertex_potential(np.linalg.norm(x - v, axis=-1), P.A_c, P.d_c), pts)
    # the peak attraction is exactly A_c, at d = d_c (eqs. 14-16, renormalized)
    d = np.linspace(0, 6 * P.d_c, 600001)
    m = vertex_magnitude(d, P.A_c, P.d_c)
    assert d[np.argmax(m)] == pytest.approx(P.d_c, abs=1e-4 * P.d_c)
    assert m.max() == pytest.approx(P.A_c, rel=1e-9)
    assert vertex_magnitude(P.d_c, P.A_c, P.d_c) == pytest.approx(P.A_c, rel=1e-14)
    # attraction (towards v), zero at the vertex, local support
    f = vertex_force(pts, v, P.A_c, P.d_c)
    assert np.all(np.sum(f * (v - pts), axis=-1) >= 0)
    assert np.all(vertex_force(v, v, P.A_c, P.d_c) == 0.0)
    assert np.linalg.norm(vertex_force(v + [10 * P.d_c, 0], v, P.A_c, P.d_c)) < 1e-15


def test_lattice_force_is_minus_gradient_including_inside_safety_discs():
    g = rng(24, "potentials-lattice")
    peers = np.array([[0.0, 0.0], [P.f, 0.0], [0.3 * P.f, 1.2 * P.f]])
    pts = g.uniform(-2 * P.f, 3 * P.f, size=(1500, 2))
    # also points in and around the safety discs and close to the vertices
    k = g.integers(0, 3, 500)
    pts = np.concatenate((pts, peers[k] + g.normal(scale=P.safety_radius, size=(500, 2))))
    dist = np.linalg.norm(pts[:, None] - peers[None], axis=-1) - P.safety_radius
    d_s = saturation_distance(P.A_plus, P.obstacle_saturation)
    keep = np.all(np.abs(dist - d_s) > 1e-3, axis=1) & np.all(dist + P.safety_radius > 1e-3, axis=1)
    pts = pts[keep]
    assert np.sum(np.any(dist[keep] < 0, axis=1)) > 50
    peers_b = np.broadcast_to(peers, (len(pts), 3, 2))

    def force(x):
        a_c, a_o = lattice_forces(x, np.broadcast_to(peers, (len(x), 3, 2)), P)
        return a_c + a_o

    _assert_force_is_minus_gradient(force, lambda x: lattice_potential(x, peers_b, P), pts)


def test_peak_of_printed_normalization_would_fail():
    """The printed eq. 11 (exp(1 - d^2/(2 d_c^2))) peaks at A_c e^(1/2); ours does not."""
    printed_peak = P.A_c / P.d_c * P.d_c * np.exp(1 - 0.5)
    assert printed_peak == pytest.approx(P.A_c * np.sqrt(np.e))
    assert abs(vertex_magnitude(P.d_c, P.A_c, P.d_c) - printed_peak) > 0.5 * P.A_c


# --- the total field (eq. 2, 20-21) ---

SCENE = [Circle((60.0, 10.0), 12.0), Rectangle((120.0, -30.0), 40.0, 8.0, 0.3),
         Ellipse((20.0, -60.0), 25.0, 3.0, -0.8)]
WAYPOINT = np.array([200.0, 0.0])
PEERS = np.array([[0.0, 0.0], [P.f, 0.0], [10.0, 40.0]])


def test_total_force_finite_everywhere():
    from vehicle.guidance.field import total_force, total_force_batch
    from vehicle.guidance.lattice import cell_vertices
    gx, gy = np.meshgrid(np.linspace(-60, 260, 161), np.linspace(-120, 120, 121))
    grid = np.stack((gx.ravel(), gy.ravel()), -1)
    special = np.concatenate((PEERS, cell_vertices(PEERS, P.f).reshape(-1, 2), WAYPOINT[None],
                              np.array([o.center for o in SCENE])))
    pts = np.concatenate((grid, special))
    for vel in ([0.0, 0.0], [1.0, -0.5]):
        v = np.broadcast_to(vel, pts.shape)
        f, parts = total_force_batch(pts, v, WAYPOINT, SCENE, np.broadcast_to(PEERS, (len(pts), 3, 2)), P)
        assert np.all(np.isfinite(f))
        bound = 2 * len(SCENE) * P.obstacle_saturation + P.A_0 + len(PEERS) * (P.obstacle_saturation + 4 * P.A_c)
        assert np.linalg.norm(f, axis=1).max() <= bound
        assert np.allclose(parts.total, f)
        inside = np.any(np.stack([o.distance_normal(pts)[0] < 0 for o in SCENE]), axis=0)
        assert inside.sum() > 50
        # inside an obstacle the field pushes out (outward normal of the obstacle it is in)
        for o in SCENE:
            d, n = o.distance_normal(pts)
            deep = d < -1.0
            assert np.all(np.sum(parts.obstacles[deep] * n[deep], axis=1) > 0)
    # the single-vehicle call is the batch call
    for p in special:
        f1, parts1 = total_force(p, [0.3, 0.1], WAYPOINT, SCENE, PEERS, P)
        fb, _ = total_force_batch(p[None], np.array([[0.3, 0.1]]), WAYPOINT, SCENE, PEERS[None], P)
        assert f1.shape == (2,) and np.allclose(f1, fb[0]) and np.all(np.isfinite(f1))
        assert set(parts1.as_dict()) == {"obstacles", "rotor", "waypoint", "vertices", "peers", "damping"}
    # no features at all: no force; no way-point: no way-point term and no rotor
    f0, _ = total_force([1.0, 2.0], [0, 0], None, [], np.zeros((0, 2)), P)
    assert np.all(f0 == 0)
    _, parts = total_force([40.0, 10.0], [1, 0], None, SCENE, PEERS, P)
    assert np.all(parts.waypoint == 0) and np.all(parts.rotor == 0)


def test_stator_field_is_minus_gradient_of_total_potential():
    import dataclasses
    from vehicle.guidance.field import total_force_batch
    stator = dataclasses.replace(P, A_r=0.0)
    g = rng(25, "potentials-total")
    pts = g.uniform([-60, -120], [260, 120], size=(1500, 2))
    d_s = saturation_distance(P.A_plus, P.obstacle_saturation)
    ok = np.ones(len(pts), bool)
    for o in SCENE:
        d, _ = o.distance_normal(pts)
        ok &= ~_medial(o, pts, 1e-3) & (np.abs(d - d_s) > 1e-3) & (np.abs(d) > 1e-3)
    pts = pts[ok]

    def potential(x):
        total = waypoint_potential(np.linalg.norm(x - WAYPOINT, axis=-1), P.A_p, P.A_0)
        for o in SCENE:
            total = total + obstacle_potential(o.distance_normal(x)[0], P.A_plus, P.obstacle_saturation)
        return total + lattice_potential(x, np.broadcast_to(PEERS, (len(x), 3, 2)), P)

    def force(x):
        return total_force_batch(x, np.zeros_like(x), WAYPOINT, SCENE,
                                 np.broadcast_to(PEERS, (len(x), 3, 2)), stator)[0]

    _assert_force_is_minus_gradient(force, potential, pts)
