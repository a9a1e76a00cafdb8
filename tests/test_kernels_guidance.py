"""Compiled guidance kernels (issue 13 part B) == their numpy oracles, to 1e-12 relative.

Every kernel in vehicle/kernels/{obstacles,guidance}.py is compared on seeded random inputs with
the readable numpy implementation it replaces (comms/obstacles.py, vehicle/guidance/*). "Relative"
means |compiled - reference| <= 1e-12 * max(|reference|, scale), with scale the natural size of the
quantity (obstacle size for distances, 1 for unit normals, the force cap for forces).
"""
from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from comms.obstacles import (
    Circle,
    Ellipse,
    Rectangle,
    circle_distance_normal,
    ellipse_distance_normal,
    pack_obstacles,
    rectangle_distance_normal,
)
from config.seeding import rng
from vehicle import kernels
from vehicle.guidance import conditioning as cond
from vehicle.guidance import potentials as pot
from vehicle.guidance.field import (
    total_force,
    total_force_batch,
    total_force_batch_reference,
    waypoint_reference,
)
from vehicle.guidance.lattice import lattice_forces, lattice_potential
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.rotor import rotor_forces
from vehicle.kernels import guidance as kg
from vehicle.kernels import obstacles as ko

pytestmark = pytest.mark.unit

RTOL = 1e-12

PARAM_SETS = {
    "defaults": GuidanceParams(),
    "unit-test gains": GuidanceParams(A_plus=7.5, A_peer=7.5, A_0=0.1, A_c=0.2, A_r=10.0, damping=0.0,
                                      u_min=0.3, rdot_max=0.04, turn_speed=0.0, turn_force_min=0.03,
                                      waypoint_group_radius=0.0, park_force=0.0),
    "velocity tie-break": GuidanceParams(rotor_tie_break="velocity", A_r=20.0),
}


def assert_close(compiled, reference, scale=1.0, what=""):
    c = np.asarray(compiled, dtype=float)
    r = np.asarray(reference, dtype=float)
    assert c.shape == r.shape, f"{what}: shape {c.shape} != {r.shape}"
    assert np.array_equal(np.isfinite(c), np.isfinite(r)), f"{what}: finiteness differs"
    ok = np.isfinite(r)
    err = np.abs(c[ok] - r[ok])
    tol = RTOL * np.maximum(np.abs(r[ok]), scale)
    assert np.all(err <= tol), f"{what}: worst error {err.max():.3e} (tolerance {RTOL} x scale)"


def _random_obstacles(g, k):
    out = []
    for _ in range(k):
        kind = g.integers(3)
        c = tuple(g.uniform(-100, 100, 2))
        h = float(g.uniform(-4, 4))
        if kind == 0:
            out.append(Circle(c, float(g.uniform(1, 50))))
        elif kind == 1:
            out.append(Rectangle(c, float(g.uniform(1, 80)), float(g.uniform(1, 40)), h))
        else:
            a = float(g.uniform(2, 120))
            out.append(Ellipse(c, a, a * float(g.uniform(0.05, 1.0)), h))
    return out


def _points_around(g, obs, n=400):
    """Random points around the obstacle plus points near its axes and its centre."""
    R = obs.bounding_radius
    c = np.array(obs.center)
    h = getattr(obs, "heading", 0.0)
    ax = np.array([math.cos(h), math.sin(h)])
    ay = np.array([-math.sin(h), math.cos(h)])
    s = g.uniform(-2 * R, 2 * R, (80, 1))
    eps = g.choice([1e-6, 1e-3, 1e-1], (80, 1)) * R * g.choice([-1, 1], (80, 1))
    return np.concatenate([c + g.uniform(-2.5 * R, 2.5 * R, (n, 2)), c + s * ax + eps * ay,
                           c + s * ay + eps * ax, c + g.normal(scale=1e-2 * R, size=(20, 2))])


# ---------------------------------------------------------------------------------------------
# obstacle geometry

def _oracle_dn(o, pts):
    if isinstance(o, Circle):
        return circle_distance_normal(pts, np.array(o.center), o.radius)
    if isinstance(o, Rectangle):
        return rectangle_distance_normal(pts, np.array(o.center), o.half_length, o.half_breadth, o.heading)
    return ellipse_distance_normal(pts, np.array(o.center), o.semi_major, o.semi_minor, o.heading)


@pytest.mark.parametrize("kind", ["circle", "rectangle", "ellipse"])
def test_distance_normal_kernel_matches_oracle(kind):
    g = rng(13, "kernels", "dn", kind)
    n_checked = 0
    for _ in range(30):
        o = next(o for o in iter(lambda: _random_obstacles(g, 1)[0], None) if type(o).__name__.lower() == kind)
        pts = _points_around(g, o)
        d_ref, n_ref = _oracle_dn(o, pts)
        d, n = ko.distance_normal_points(pts, ko.pack_obstacle_array([o]))
        assert_close(d[:, 0], d_ref, scale=o.bounding_radius, what=f"{o} distance")
        assert_close(n[:, 0], n_ref, scale=1.0, what=f"{o} normal")
        n_checked += len(pts)
    assert n_checked > 10000


def test_ellipse_kernel_robust_like_the_oracle():
    """Issue 11's hard cases: next to the major axis, on the axes, the centre, up to 1000:1."""
    import comms.obstacles as oracle

    assert ko.ELLIPSE_BISECTIONS == oracle._ELLIPSE_BISECTIONS
    g = rng(13, "kernels", "ellipse-hard")
    for a, b, h in ((45.0, 17.0, 0.0), (100.0, 5.0, 0.3), (1000.0, 1.0, -1.2), (50.0, 50.0, 0.4),
                    (7.0, 6.999999, 2.0)):
        o = Ellipse((3.0, -2.0), a, b, h)
        t = g.uniform(-1.5 * a, 1.5 * a, 300)
        off = np.concatenate([[0.0, 1e-300, 5e-324, 1e-16, -1e-16], g.choice([1e-12, 1e-9, 1e-6], 295)]) * b
        local = np.concatenate([np.stack((t, off), -1), np.stack((off, t * b / a), -1),
                                [[0.0, 0.0], [13.5, 1e-16], [30.0, 0.0], [a, 0.0], [0.0, b]]])
        c, s_ = math.cos(h), math.sin(h)
        pts = np.array(o.center) + np.stack((c * local[:, 0] - s_ * local[:, 1],
                                             s_ * local[:, 0] + c * local[:, 1]), -1)
        d_ref, n_ref = _oracle_dn(o, pts)
        d, n = ko.distance_normal_points(pts, ko.pack_obstacle_array([o]))
        assert np.all(np.isfinite(d)) and np.all(np.isfinite(n))
        assert_close(d[:, 0], d_ref, scale=a, what=f"{o} distance")
        assert_close(n[:, 0], n_ref, what=f"{o} normal")
        assert np.allclose(np.linalg.norm(n[:, 0], axis=-1), 1.0, atol=1e-12)
    # the reproduction: finite, inside
    d, nx, ny = ko.ellipse_dn(13.5, 1e-16, 0.0, 0.0, 45.0, 17.0, 1.0, 0.0)
    assert math.isfinite(d) and d < 0.0 and math.isfinite(nx) and math.isfinite(ny)


def test_packed_obstacles_kernel_matches_packed_oracle():
    g = rng(13, "kernels", "packed")
    obs = _random_obstacles(g, 9)
    pts = g.uniform(-250, 250, (500, 2))
    d_ref, n_ref = pack_obstacles(obs).distance_normal(pts)
    for arr in (ko.obstacle_array(obs), ko.obstacle_array(pack_obstacles(obs))):
        d, n = ko.distance_normal_points(pts, arr)
        assert_close(d, d_ref, scale=100.0, what="distance")
        assert_close(n, n_ref, what="normal")


def test_obstacle_cache_follows_contents():
    a, b = Circle((0.0, 0.0), 5.0), Circle((50.0, 0.0), 5.0)
    items = [a]
    first = ko.obstacle_array(items)
    items.append(b)  # mutated in place: must be re-packed
    assert ko.obstacle_array(items).shape == (2, ko.NCOL)
    assert ko.obstacle_array([a]) is first  # a new list of the same obstacles: packed once


# ---------------------------------------------------------------------------------------------
# potentials

@pytest.mark.parametrize("name", list(PARAM_SETS))
def test_potential_kernels_match_oracle(name):
    p = PARAM_SETS[name]
    pa = kg.pack_params(p)
    g = rng(13, "kernels", "potentials", name)
    d = np.concatenate([g.uniform(-20, 5, 500), 10 ** g.uniform(-3, 3, 1500)])
    comp = np.array([kg.obstacle_magnitude(x, p.A_plus, p.obstacle_saturation, pa[kg.P_DS_PLUS]) for x in d])
    assert_close(comp, pot.obstacle_magnitude(d, p.A_plus, p.obstacle_saturation), 1.0, "obstacle magnitude")
    comp = np.array([kg.obstacle_potential(x, p.A_plus, p.obstacle_saturation, pa[kg.P_DS_PLUS]) for x in d])
    assert_close(comp, pot.obstacle_potential(d, p.A_plus, p.obstacle_saturation), 1.0, "obstacle potential")
    dd = np.abs(d)
    comp = np.array([kg.waypoint_potential(x, p.A_p, p.A_0) for x in dd])
    assert_close(comp, pot.waypoint_potential(dd, p.A_p, p.A_0), 1.0, "way-point potential")
    comp = np.array([kg.vertex_potential(x, p.A_c, p.d_c) for x in d])
    assert_close(comp, pot.vertex_potential(d, p.A_c, p.d_c), 1.0, "vertex potential")
    x = g.uniform(-500, 500, (2000, 2))
    w = g.uniform(-500, 500, (2000, 2))
    w[:10] = x[:10]  # exactly at the way-point / vertex
    comp = np.array([kg.waypoint_force(a[0], a[1], b[0], b[1], p.A_p, p.A_0) for a, b in zip(x, w)])
    assert_close(comp, pot.waypoint_force(x, w, p.A_p, p.A_0), p.A_0, "way-point force")
    v = x + g.normal(scale=3 * p.d_c, size=x.shape)
    comp = np.array([kg.vertex_force(a[0], a[1], b[0], b[1], p.A_c, p.d_c) for a, b in zip(x, v)])
    assert_close(comp, pot.vertex_force(x, v, p.A_c, p.d_c), p.A_c, "vertex force")


# ---------------------------------------------------------------------------------------------
# lattice, rotor, way-point reference

def _random_peers(g, n, m, spread=60.0):
    peers = g.normal(scale=spread, size=(n, m, 2))
    peers[g.random((n, m)) < 0.1] = np.nan  # unknown peers
    valid = g.random((n, m)) > 0.1
    return peers, valid


@pytest.mark.parametrize("name", list(PARAM_SETS))
def test_lattice_kernels_match_oracle(name):
    p = PARAM_SETS[name]
    pa = kg.pack_params(p)
    g = rng(13, "kernels", "lattice", name)
    for m in (1, 3, 8):
        x = g.normal(scale=40.0, size=(300, 2))
        peers, valid = _random_peers(g, 300, m)
        a_ref, o_ref = lattice_forces(x, peers, p, valid)
        pot_ref = lattice_potential(x, peers, p, valid)
        comp = np.array([kg.lattice_forces(x[i, 0], x[i, 1], peers[i], valid[i], pa) for i in range(300)])
        assert_close(comp[:, 0:2], a_ref, p.A_c * m, "vertex forces")
        assert_close(comp[:, 2:4], o_ref, p.obstacle_saturation * m, "safety-disc forces")
        comp = np.array([kg.lattice_potential(x[i, 0], x[i, 1], peers[i], valid[i], pa) for i in range(300)])
        assert_close(comp, pot_ref, p.A_c * p.d_c * m, "lattice potential")
        ref = waypoint_reference(x, peers, p, valid)
        comp = np.array([kg.waypoint_reference(x[i, 0], x[i, 1], peers[i], valid[i], pa) for i in range(300)])
        assert_close(comp, ref, 100.0, "way-point reference")


WALLS = [
    [Circle((0.0, -12.0), 15.0), Circle((0.0, 12.0), 15.0)],
    [Circle((0.0, y), 15.0) for y in (-48.0, -24.0, 0.0, 24.0, 48.0)],
    [Rectangle((0.0, -25.0), 5.0, 30.0), Rectangle((0.0, 25.0), 5.0, 30.0, 0.2), Rectangle((0.0, 60.0), 5.0, 15.0)],
    [Circle((0.0, -20.0), 18.0), Ellipse((0.0, 20.0), 30.0, 8.0, np.pi / 2), Rectangle((80.0, 90.0), 10.0, 4.0)],
    [Rectangle((0.0, 0.0), 5.0, 80.0)],
]


@pytest.mark.parametrize("name", list(PARAM_SETS))
@pytest.mark.parametrize("wall", range(len(WALLS) + 1))
def test_group_rotor_kernel_matches_oracle(name, wall):
    """Group sides (extent, velocity tie, hysteresis with random previous sides) and forces."""
    from vehicle.guidance.rotor import RotorState, obstacle_groups, obstacle_keys

    p = PARAM_SETS[name]
    pa = kg.pack_params(p)
    g = rng(13, "kernels", "rotor", name, wall)
    obs = WALLS[wall] if wall < len(WALLS) else _random_obstacles(g, 6)
    packed = pack_obstacles(obs)
    k = len(obs)
    x = g.uniform(-200, 200, (400, 2))
    x[:40, 1] = 0.0  # on the centre line (ties of a symmetric wall)
    x[:40, 0] = -g.uniform(10, 150, 40)
    v = g.normal(scale=1.0, size=x.shape)
    v[:20] = 0.0
    v[20:30, 1] = 0.0
    wp = np.array([100.0, 0.0])
    prev = g.choice([-1.0, 0.0, 1.0], size=(len(x), k))
    state = RotorState(keys=obstacle_keys(packed), sides=prev)
    d, n = packed.distance_normal(x)
    ref, ref_state = rotor_forces(x, v, wp, d, n, packed, p, state)
    labels = np.asarray(obstacle_groups(packed, p.rotor_group_gap), dtype=np.int64)
    arr = ko.obstacle_array(packed)
    forces = np.empty((len(x), k, 2))
    sides = np.empty((len(x), k))
    for i in range(len(x)):
        kg.rotor_group_into(x[i, 0], x[i, 1], v[i, 0], v[i, 1], wp[0], wp[1], np.ascontiguousarray(d[i]),
                            np.ascontiguousarray(n[i]), arr, labels, np.ascontiguousarray(prev[i]), pa,
                            forces[i], sides[i])
    assert np.array_equal(sides, ref_state.sides)
    assert_close(forces, ref, p.obstacle_saturation, "rotor forces")
    assert np.count_nonzero(ref) > 100  # the rotor acted
    # through the public entry points (state in, state out), both paths
    f_c, parts_c = kg.call_total_force_batch(x, v, wp, obs, np.zeros((len(x), 0, 2)), p, None, state)
    f_n, parts_n = total_force_batch_reference(x, v, wp, obs, np.zeros((len(x), 0, 2)), p, None, state)
    assert parts_c.rotor_state.keys == parts_n.rotor_state.keys
    assert np.array_equal(parts_c.rotor_state.sides, parts_n.rotor_state.sides)
    assert_close(f_c, f_n, 2.0 * k, "total force with rotor state")


def test_rotor_hysteresis_closed_loop_both_paths():
    """Ideal points round a 3-circle wall: the compiled field carries the same rotor state."""
    from vehicle.guidance.ideal_point import IdealPointParams, simulate_fleets

    p = PARAM_SETS["unit-test gains"]
    starts = np.array([[[-150.0, y]] for y in (-15.0, -0.5, 0.5, 15.0)])
    wall = [Circle((0.0, -24.0), 15.0), Circle((0.0, 0.0), 15.0), Circle((0.0, 24.0), 15.0)]
    out = {}
    for name in ("numba", "numpy"):
        prev = kernels.set_backend(name)
        try:
            out[name] = simulate_fleets(starts, p, IdealPointParams(), 300, waypoint=np.array([100.0, 0.0]),
                                        obstacles=wall, record_every=10)[2]
        finally:
            kernels.set_backend(prev)
    assert np.max(np.abs(out["numba"] - out["numpy"])) < 1e-6


# ---------------------------------------------------------------------------------------------
# the total field, wired behind total_force / total_force_batch

@pytest.mark.parametrize("name", list(PARAM_SETS))
def test_total_force_kernel_matches_oracle(name):
    p = PARAM_SETS[name]
    g = rng(13, "kernels", "field", name)
    for k_obs, m, wp in ((0, 0, None), (3, 0, (300.0, 20.0)), (4, 3, (600.0, 15.0)), (8, 7, None),
                         (2, 31, (-50.0, 400.0))):
        obs = _random_obstacles(g, k_obs)
        x = g.uniform(-250, 250, (200, 2))
        v = g.normal(scale=1.0, size=(200, 2))
        peers, valid = _random_peers(g, 200, m)
        peers = peers + x[:, None, :] * 0.5
        f_ref, parts_ref = total_force_batch_reference(x, v, wp, obs, peers, p, valid)
        f, parts = kg.call_total_force_batch(x, v, wp, obs, peers, p, valid)
        scale = p.obstacle_saturation * (2 * k_obs + m + 1) + p.A_0
        assert_close(f, f_ref, scale, "total force")
        for key in ("obstacles", "rotor", "waypoint", "vertices", "peers", "damping"):
            assert_close(getattr(parts, key), getattr(parts_ref, key), scale, key)
        # the single-vehicle entry point (what the agent calls), both paths
        for i in range(0, 200, 23):
            ok = np.all(np.isfinite(peers[i]), axis=-1) & valid[i]
            known = peers[i][ok]
            f1, parts1 = total_force(x[i], v[i], wp, obs, known, p)
            prev = kernels.set_backend("numpy")
            try:
                f0, parts0 = total_force(x[i], v[i], wp, obs, known, p)
            finally:
                kernels.set_backend(prev)
            assert_close(f1, f0, scale, "total_force")
            assert parts1.as_dict().keys() == parts0.as_dict().keys()
            assert_close(parts1.rotor, parts0.rotor, scale, "total_force rotor")


def test_total_force_batch_dispatches_on_the_switch():
    p = GuidanceParams()
    obs = [Ellipse((300.0, 100.0), 120.0, 25.0), Rectangle((300.0, -70.0), 120.0, 25.0)]
    x = np.array([[200.0, 10.0], [180.0, 40.0]])
    peers = np.array([[[180.0, 40.0]], [[200.0, 10.0]]])
    f_c, _ = total_force_batch(x, np.zeros_like(x), (600.0, 15.0), obs, peers, p)
    prev = kernels.set_backend("numpy")
    try:
        f_n, _ = total_force_batch(x, np.zeros_like(x), (600.0, 15.0), obs, peers, p)
    finally:
        kernels.set_backend(prev)
    assert_close(f_c, f_n, 1.0, "dispatch")
    assert np.all(f_c != 0.0)


# ---------------------------------------------------------------------------------------------
# conditioning: envelope, Table 3 clamp + final projection, parking, turn-around, command

def _random_states(g, n, p):
    u = g.uniform(-0.1, p.u_max * 1.3, n)
    u[: n // 10] = 0.0
    u[n // 10: n // 5] = 10.0 ** g.uniform(-12, -1, n // 10)  # near rest
    r = g.uniform(-1.5 * p.r_max, 1.5 * p.r_max, n)
    r[: n // 20] = 0.0
    mag = 10.0 ** g.uniform(-19, 2, n)  # down to round-off sized forces
    ang = g.uniform(-np.pi, np.pi, n)
    psi = g.uniform(-4.0, 4.0, n)
    return mag * np.cos(ang), mag * np.sin(ang), u, r, psi


@pytest.mark.parametrize("name", list(PARAM_SETS) + ["u_min 0"])
def test_conditioning_kernels_match_oracle(name):
    p = PARAM_SETS.get(name) or dataclasses.replace(PARAM_SETS["unit-test gains"], u_min=0.0)
    pa = kg.pack_params(p)
    g = rng(13, "kernels", "conditioning", name)
    n = 20000
    fp, fq, u, r, psi = _random_states(g, n, p)
    env = cond.envelope(u, r, p)
    comp = np.array([kg.envelope(u[i], r[i], pa) for i in range(n)])
    for j, key in enumerate(("rho_lo", "rho_hi", "theta_lo", "theta_hi")):
        assert_close(comp[:, j], getattr(env, key), 1.0, key)
    ref_p, ref_q, info = cond.clamp_force(fp, fq, u, r, p, return_info=True)
    out_p, out_q, flags = kg.clamp_force_many(fp, fq, u, r, pa)
    scale = p.u_max / p.T
    assert_close(out_p, ref_p, scale, "clamped f_par")
    assert_close(out_q, ref_q, scale, "clamped f_perp")
    assert np.array_equal(flags & 1 > 0, info.radial)
    assert np.array_equal(flags & 2 > 0, info.angular)
    assert np.array_equal(flags & 4 > 0, info.projected)
    assert info.projected.sum() > 0 and info.angular.sum() > 0 and info.radial.sum() > 0
    # parking, turn-around, command from a clamped force
    ref = cond.park(fp, fq, u, p)
    comp = np.array([kg.park(fp[i], fq[i], u[i], pa) for i in range(n)])
    assert_close(comp.T, np.stack(ref), scale, "park")
    ref = cond.turn_around(fp, fq, u, p, r)
    comp = np.array([kg.turn_around(fp[i], fq[i], u[i], r[i], pa) for i in range(n)])
    assert_close(comp.T, np.stack(ref), scale, "turn_around")
    ref = cond.command_from_clamped(ref_p, ref_q, u, psi, r, p)
    comp = np.array([kg.command_from_clamped(ref_p[i], ref_q[i], u[i], psi[i], r[i], pa) for i in range(n)])
    for j, key in enumerate(("udot_c", "u_c", "r_c", "psi_c")):
        assert_close(comp[:, j], ref[j], scale if j != 3 else math.pi, key)
    # the whole chain from a global force (condition_batch is condition's oracle), including
    # non-finite inputs and huge forces, which the oracle reads as 0 / scales down
    fx = fp * np.cos(psi) - fq * np.sin(psi)
    fy = fp * np.sin(psi) + fq * np.cos(psi)
    bad = g.random(n) < 0.02
    fx[bad] = g.choice([np.nan, np.inf, -np.inf, 1e300, -1e15], bad.sum())
    u_in, psi_in, r_in = u.copy(), psi.copy(), r.copy()
    u_in[g.random(n) < 0.01] = np.nan
    psi_in[g.random(n) < 0.01] = np.inf
    r_in[g.random(n) < 0.01] = np.nan
    ref = cond.condition_batch(np.stack((fx, fy), -1), u_in, psi_in, r_in, p)
    comp = np.array([kg.condition(fx[i], fy[i], u_in[i], psi_in[i], r_in[i], pa) for i in range(n)])
    assert np.all(np.isfinite(comp))
    for j, key in enumerate(("udot_c", "u_c", "r_c", "psi_c")):
        assert_close(comp[:, j], ref[j], scale if j != 3 else math.pi, f"condition {key}")
    # the public condition(), both paths
    for i in range(0, n, 97):
        c1 = cond.condition(np.array([fx[i], fy[i]]), u_in[i], psi_in[i], r_in[i], p)
        c0 = cond.condition_reference(np.array([fx[i], fy[i]]), u_in[i], psi_in[i], r_in[i], p)
        assert_close(dataclasses.astuple(c1), dataclasses.astuple(c0), scale, f"condition case {i}")


def test_condition_kernel_parking_reversal_case():
    """Issue 11, defect 3: the reproduction case holds its heading on both paths."""
    p = GuidanceParams()
    args = (np.array([0.00052192, -0.00128261]), 0.007703359138739252, 2.7583882198944334,
            -0.035994163935867275, p)
    c1 = cond.condition(*args)
    c0 = cond.condition_reference(*args)
    assert_close(dataclasses.astuple(c1), dataclasses.astuple(c0), 1.0, "reversal case")
    assert abs(c1.r_c) <= p.r_max + 1e-12


def test_wrap_angle_kernel_matches_oracle():
    a = rng(13, "kernels", "wrap").uniform(-50, 50, 5000)
    a[:4] = [math.pi, -math.pi, 0.0, 3 * math.pi]
    comp = np.array([kg.wrap_angle(x) for x in a])
    assert_close(comp, cond.wrap_angle(a), math.pi, "wrap_angle")


# ---------------------------------------------------------------------------------------------
# the switch

def test_backend_switch_rejects_unknown_values():
    env = {**os.environ, "AUVFLEET_KERNELS": "fortran"}
    out = subprocess.run([sys.executable, "-c", "import vehicle.kernels"], env=env, capture_output=True, check=False,
                         text=True)
    assert out.returncode != 0 and "AUVFLEET_KERNELS must be one of" in out.stderr
    env["AUVFLEET_KERNELS"] = "numpy"
    out = subprocess.run([sys.executable, "-c", "import vehicle.kernels as k; print(k.backend())"],
                         env=env, capture_output=True, text=True, check=False)
    assert out.stdout.strip() == "numpy"
    with pytest.raises(ValueError):
        kernels.set_backend("cuda")


def test_world_clearances_kernel_matches_oracle():
    from world.model import clearances

    g = rng(13, "kernels", "clearances")
    obs = _random_obstacles(g, 7)
    xy = g.uniform(-300, 300, (64, 2))
    d_c = clearances(obs, xy)
    prev = kernels.set_backend("numpy")
    try:
        d_n = clearances(obs, xy)
    finally:
        kernels.set_backend(prev)
    assert d_c.shape == d_n.shape == (64, 7)
    assert_close(d_c, d_n, 100.0, "clearances")


def test_total_force_carries_rotor_state_like_the_oracle():
    """A vehicle's sequence of calls with the state carried while obstacles enter and leave."""
    p = GuidanceParams()
    wall = [Circle((0.0, -24.0), 15.0), Circle((0.0, 0.0), 15.0), Circle((0.0, 24.0), 15.0),
            Rectangle((60.0, 80.0), 10.0, 5.0)]
    x = np.array([-120.0, 3.0])
    v = np.array([1.0, 0.0])
    states = {"numba": None, "numpy": None}
    for step in range(60):
        sensed = wall[: 2 + step % 3]  # the sensed set changes from call to call
        pos = x + step * np.array([2.0, 0.3])
        out = {}
        for name in ("numba", "numpy"):
            prev = kernels.set_backend(name)
            try:
                out[name] = total_force(pos, v, (100.0, 0.0), sensed, np.zeros((0, 2)), p,
                                        rotor_state=states[name])
            finally:
                kernels.set_backend(prev)
            states[name] = out[name][1].rotor_state
        assert_close(out["numba"][0], out["numpy"][0], 1.0, f"step {step}")
        assert states["numba"].keys == states["numpy"].keys
        assert np.array_equal(states["numba"].sides, states["numpy"].sides)
    assert np.any(states["numpy"].sides != 0)


def test_total_force_batch_keeps_leading_shape():
    p = PARAM_SETS["defaults"]
    g = rng(13, "kernels", "lead")
    obs = _random_obstacles(g, 3)
    x = g.uniform(-100, 100, (3, 5, 2))
    v = g.normal(size=(3, 5, 2))
    peers = g.uniform(-100, 100, (3, 5, 4, 2))
    f_c, parts_c = kg.call_total_force_batch(x, v, (80.0, 40.0), obs, peers, p)
    f_n, parts_n = total_force_batch_reference(x, v, (80.0, 40.0), obs, peers, p)
    assert f_c.shape == f_n.shape == (3, 5, 2)
    assert parts_c.rotor_state.sides.shape == np.shape(parts_n.rotor_state.sides)
    assert_close(f_c, f_n, 10.0, "batch with leading shape")
    assert_close(parts_c.vertices, parts_n.vertices, 10.0, "vertices")
