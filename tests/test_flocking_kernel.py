"""The compiled flocking kernel (vehicle/kernels/flocking.py) == its numpy oracle
(vehicle.guidance.laws.flocking.accel_reference), to 1e-12 relative, in 2-D (with circles,
rectangles, ellipses and walls) and 3-D (walls), for one agent and for a whole point-mass group;
and the law's building blocks against the paper's formulas (issue 24)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.obstacles import Circle, Ellipse, Rectangle
from config.seeding import rng
from vehicle import kernels
from vehicle.guidance.laws import flocking as fl
from vehicle.guidance.laws.flocking_params import FlockingParams
from vehicle.kernels import flocking as kf

pytestmark = pytest.mark.unit

OBSTACLES = [Circle(center=(6.0, 4.0), radius=3.0),
             Rectangle(center=(-9.0, 1.0), half_length=4.0, half_breadth=2.0, heading=0.4),
             Ellipse(center=(1.0, -11.0), semi_major=5.0, semi_minor=2.0, heading=1.1)]
WALLS_2D = np.array([[0.0, 16.0, 0.0, -1.0], [-20.0, 0.0, 1.0, 0.0]])
WALLS_3D = np.array([[0.0, 0.0, -12.0, 0.0, 0.0, 1.0]])


def _close(a, b, scale=1.0):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) <= 1e-12 * max(float(np.max(np.abs(b))), scale)


@pytest.mark.parametrize("m", [2, 3])
def test_group_kernel_equals_oracle(m):
    g = rng(7, "test", "flocking", m)
    n = 25
    Q = g.normal(scale=8.0, size=(n, m))
    P = g.normal(size=(n, m))
    params = FlockingParams.paper(c1_gamma=0.7, gamma_saturation_m=3.0)
    obs = OBSTACLES if m == 2 else []
    walls = WALLS_2D if m == 2 else WALLS_3D
    qr, pr = g.normal(size=m), g.normal(size=m)
    u_c = kf.group_accel(Q, P, np.ascontiguousarray(fl._obstacle_rows(obs)), walls, qr, pr, True,
                         kf.pack_params(params, 7.0))
    u_n, parts = fl.accel_reference(Q, P, np.broadcast_to(Q, (n, n, m)), np.broadcast_to(P, (n, n, m)),
                                    ~np.eye(n, dtype=bool), obs, walls, qr, pr, params, 7.0)
    assert _close(u_c, u_n)
    # every term is exercised (else the comparison proves little)
    assert all(np.max(np.abs(parts[i])) > 1e-3 for i in range(4))


def test_one_agent_kernel_equals_oracle_and_unequal_a_b():
    g = rng(8, "test", "flocking", "one")
    params = FlockingParams.paper(a=2.0, b=6.0)           # c = |a - b|/sqrt(4ab) != 0
    for trial in range(20):
        q, p = g.normal(scale=6.0, size=2), g.normal(size=2)
        Q, P = g.normal(scale=8.0, size=(7, 2)), g.normal(size=(7, 2))
        qr = g.normal(scale=20, size=2)
        prev = kernels.set_backend("numba")
        try:
            u_c, parts_c = fl.accel_one(q, p, Q, P, OBSTACLES, qr, np.zeros(2), params, 7.0, walls=WALLS_2D)
        finally:
            kernels.set_backend("numpy")
        try:
            u_n, parts_n = fl.accel_one(q, p, Q, P, OBSTACLES, qr, np.zeros(2), params, 7.0, walls=WALLS_2D)
        finally:
            kernels.set_backend(prev)
        assert _close(u_c, u_n) and _close(parts_c, parts_n)


def test_building_blocks_follow_the_paper():
    eps = 0.1
    assert fl.sigma_norm(np.array([3.0, 4.0]), eps) == pytest.approx((math.sqrt(1 + eps * 25) - 1) / eps)
    h = 0.2
    assert fl.bump(0.1, h) == 1.0 and fl.bump(1.0, h) == pytest.approx(0.0, abs=1e-15)
    assert fl.bump(0.6, h) == pytest.approx(0.5)            # midpoint of [h, 1]
    assert fl.bump(1.5, h) == 0.0
    assert kf.bump(0.6, h) == fl.bump(0.6, h)
    # a = b: phi = a sigma_1(z), odd, zero at the desired distance
    assert fl.action(0.0, 5.0, 5.0) == 0.0
    assert fl.action(1e6, 5.0, 5.0) == pytest.approx(5.0, rel=1e-9)
    # a < b: phi(0) = 0 still (c shifts the sigmoid so that the lattice distance is an equilibrium)
    assert fl.action(0.0, 2.0, 6.0) == pytest.approx(0.0, abs=1e-12)


def test_two_agents_attract_beyond_d_repel_inside_and_ignore_beyond_r():
    params = FlockingParams.paper()
    d = 7.0
    zero = np.zeros(2)

    def pull(dist):
        u, parts = fl.accel_one(zero, zero, np.array([[dist, 0.0]]), np.zeros((1, 2)), [], None, None,
                                params, d)
        return parts[0][0]      # alpha gradient along +x (towards the peer)

    assert pull(5.0) < 0.0 < pull(7.5)          # repulsion inside d, attraction just beyond
    assert abs(pull(7.0)) < 1e-12               # the lattice distance is an equilibrium
    assert pull(1.2 * d + 0.01) == 0.0          # beyond r: not a neighbour


def test_beta_agent_pushes_away_and_removes_the_normal_velocity():
    params = FlockingParams.paper()
    wall = Rectangle(center=(0.0, -10.0), half_length=50.0, half_breadth=5.0, heading=0.0)  # face at y = -5
    q = np.array([0.0, -2.0])                               # 3 m from the face, d' = 4.2 m
    p = np.array([1.0, -1.0])                               # moving towards it
    _, parts = fl.accel_one(q, p, np.zeros((0, 2)), np.zeros((0, 2)), [wall], None, None, params, 7.0)
    beta = parts[2]
    assert beta[1] > 0.0                                    # away from the face
    assert abs(beta[0]) < 1e-9 * abs(beta[1])               # the tangential velocity is kept
    far = np.array([0.0, 10.0])
    _, parts = fl.accel_one(far, p, np.zeros((0, 2)), np.zeros((0, 2)), [wall], None, None, params, 7.0)
    assert np.all(parts[2] == 0.0)                          # beyond d': no beta-agent


def test_bounded_gamma_term():
    params = FlockingParams.paper(c1_gamma=0.01, c2_gamma=0.0, gamma_saturation_m=45.0)
    for dist in (10.0, 1e3, 1e6):
        _, parts = fl.accel_one(np.array([dist, 0.0]), np.zeros(2), np.zeros((0, 2)), np.zeros((0, 2)), [],
                                np.zeros(2), np.zeros(2), params, 7.0)
        assert np.linalg.norm(parts[3]) <= 0.01 * 45.0 + 1e-12
        assert parts[3][0] < 0.0
    linear = FlockingParams.paper(c1_gamma=0.01, c2_gamma=0.0)
    _, parts = fl.accel_one(np.array([1e3, 0.0]), np.zeros(2), np.zeros((0, 2)), np.zeros((0, 2)), [],
                            np.zeros(2), np.zeros(2), linear, 7.0)
    assert parts[3][0] == pytest.approx(-10.0)
