"""Rotor (sec. 2.4): where it acts, which way it turns, its curl, and the local-minimum test: an
ideal point dead behind a wide wall stalls without the rotor and arrives with it."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from guidance_params import unit_test_params
from vehicle.guidance.field import total_force_batch
from vehicle.guidance.ideal_point import IdealPointParams, simulate_fleets
from vehicle.guidance.potentials import obstacle_magnitude
from vehicle.guidance.rotor import rotor_force
from comms.obstacles import Circle, Ellipse, Rectangle, pack_obstacles

P = unit_test_params()  # explicit gains, see tests/guidance_params.py
NO_ROTOR = dataclasses.replace(P, A_r=0.0)
WP = np.array([100.0, 0.0])


def _rotor_at(points, velocity, obstacles, waypoint=WP, params=P):
    packed = pack_obstacles(obstacles)
    d, n = packed.distance_normal(points)
    v = np.broadcast_to(np.asarray(velocity, float), np.shape(points))
    return rotor_force(points, v, waypoint, d, n, packed, params), d, n


def test_rotor_circle_direction_and_support():
    circle = Circle((0.0, 0.0), 10.0)
    th = np.linspace(-np.pi, np.pi, 721)[1:]
    r = 25.0
    pts = np.stack((r * np.cos(th), r * np.sin(th)), -1)
    rot, d, n = _rotor_at(pts, [0.0, 0.0], [circle])
    to_wp = (WP - pts) / np.linalg.norm(WP - pts, axis=1, keepdims=True)
    between = np.sum(to_wp * n[:, 0], axis=1) < 0
    mag = np.linalg.norm(rot, axis=1)
    assert np.all(mag[~between] == 0.0)  # inactive where the obstacle is not in the way
    expected = obstacle_magnitude(d[:, 0], P.A_r, P.obstacle_saturation)  # eq. 26
    assert np.allclose(mag[between], expected[between])
    assert np.allclose(np.sum(rot * n[:, 0], axis=1), 0.0, atol=1e-15)  # tangential
    # it sends the point round on its own side of the obstacle-way-point line: clockwise over the
    # +y side (cross(n, a_r) < 0), anticlockwise under the -y side
    side = np.sign(pts[:, 1])
    act = between & (np.abs(pts[:, 1]) > 1e-9)
    cross = n[:, 0, 0] * rot[:, 1] - n[:, 0, 1] * rot[:, 0]
    assert act.sum() > 300
    assert np.all(np.sign(cross[act]) == -side[act])


def test_rotor_tie_break_on_a_flat_face():
    wall = Rectangle((0.0, 0.0), 5.0, 80.0)  # face x = -5 square to the way-point direction
    pts = np.array([[-20.0, 3.0], [-20.0, -3.0], [-20.0, 0.0]])
    rot, _, _ = _rotor_at(pts, [0.0, 0.0], [wall])
    assert rot[0, 1] > 0 and rot[1, 1] < 0  # position side first (default)
    assert rot[2, 1] != 0 and np.all(np.isfinite(rot))  # on the centre line at rest: fixed +1
    rot_v, _, _ = _rotor_at(pts[2:], [1.0, -0.2], [wall])
    assert rot_v[0, 1] < 0  # on the line: the velocity's tangential part decides
    vel = dataclasses.replace(P, rotor_tie_break="velocity")
    rot_v, _, _ = _rotor_at(pts, [1.0, -0.2], [wall], params=vel)
    assert np.all(rot_v[:, 1] < 0)  # velocity first, as printed
    # a way-point off the axis: the whole face pushes towards its side, no tie
    rot_o, _, _ = _rotor_at(pts, [0.0, 0.0], [wall], waypoint=np.array([100.0, 30.0]))
    assert np.all(rot_o[:, 1] > 0)
    # no way-point or A_r = 0: no rotor
    packed = pack_obstacles([wall])
    d, n = packed.distance_normal(pts)
    assert np.all(rotor_force(pts, np.zeros_like(pts), None, d, n, packed, P) == 0)
    assert np.all(rotor_force(pts, np.zeros_like(pts), WP, d, n, packed, NO_ROTOR) == 0)


def _curl(field, pts, h=1e-4):
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    dFy_dx = (field(pts + ex)[:, 1] - field(pts - ex)[:, 1]) / (2 * h)
    dFx_dy = (field(pts + ey)[:, 0] - field(pts - ey)[:, 0]) / (2 * h)
    return dFy_dx - dFx_dy


@pytest.mark.parametrize("obs", [Circle((0.0, 0.0), 15.0), Rectangle((0.0, 0.0), 5.0, 80.0),
                                 Ellipse((0.0, 0.0), 40.0, 12.0, 0.6)], ids=lambda o: type(o).__name__)
def test_rotor_field_has_curl_where_it_acts(obs):
    g = np.random.default_rng(5)
    pts = np.array(obs.center) + g.uniform(-100, 100, size=(3000, 2))
    packed = pack_obstacles([obs])
    d, n = packed.distance_normal(pts)
    to_wp = (WP - pts) / np.linalg.norm(WP - pts, axis=1, keepdims=True)
    dot = np.sum(to_wp * n[:, 0], axis=1)
    # inside the support, away from its edges and kinks, and outside the saturated zone
    keep = (dot < -0.05) & (d[:, 0] > 10.0) & (d[:, 0] < 60.0) & (np.abs(pts[:, 1]) > 1.0)
    pts = pts[keep]
    assert len(pts) > 200

    def rotor(x):
        return _rotor_at(x, [0.0, 0.0], [obs])[0]

    def stator(x):
        return total_force_batch(x, np.zeros_like(x), WP, [obs], np.zeros((len(x), 0, 2)), NO_ROTOR)[0]

    c_rot = _curl(rotor, pts)
    c_sta = _curl(stator, pts)
    assert np.all(np.abs(c_rot) > 1e-6), np.abs(c_rot).min()
    assert np.max(np.abs(c_sta)) < 1e-7  # the stator (a gradient) is irrotational: the test sees curl
    assert np.median(np.abs(c_rot)) > 1e3 * np.max(np.abs(c_sta))


def _standoff(params):
    lo, hi = 1e-3, 1e3  # a_o(d) = A_0 by bisection (a_o is decreasing)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if obstacle_magnitude(mid, params.A_plus, params.obstacle_saturation) > params.A_0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("tie_break", ["position", "velocity"])
def test_wide_wall_stalls_without_rotor_and_arrives_with_it(tie_break):
    standoff = _standoff(P)
    wall = Rectangle((0.0, 0.0), 5.0, 80.0)  # 160 m wide
    assert 2 * wall.half_breadth >= 10 * standoff
    start = np.array([[[-150.0, 2.0]]])  # slightly off the axis, way-point straight beyond
    results = {}
    for name, params in (("stator", NO_ROTOR), ("rotor", dataclasses.replace(P, rotor_tie_break=tie_break))):
        x, v, traj = simulate_fleets(start, params, IdealPointParams(), 3000, waypoint=WP,
                                     obstacles=[wall], record_every=1)
        path = traj[:, 0, 0]
        d_wp = np.linalg.norm(path - WP, axis=1)
        d_obs = wall.distance_normal(path)[0]
        results[name] = (d_wp, d_obs, path)
        assert d_obs.min() > 0.25 * standoff  # never inside (nor near) the wall
    d_wp, _, path = results["stator"]
    assert d_wp.min() > 10.0  # stalls: never within 10 m of the way-point
    assert path[-1, 0] == pytest.approx(wall.center[0] - wall.half_length - standoff, abs=0.5)
    d_wp, _, path = results["rotor"]
    assert d_wp.min() < 1.0 and d_wp[-1] < 2.0  # arrives and stays
    assert np.argmax(d_wp < 5.0) * 0.2 < 400.0  # within 400 s
