"""Group rotor (sec. 2.4, issue 11 defect 2): one circulation side per blocking obstacle group,
decided once from the group's extent, kept with hysteresis, the same for every member.

Walls of 2, 3 and 5 overlapping circles, of overlapping rectangles and a mixed circle + ellipse
wall, square to the way-point, each from 10 starts: with the rotor every start reaches the
way-point (the per-obstacle rule of eq. 28 stalled the starts that meet a junction). A U-shaped
pocket open towards the vehicle is a trap for the field alone; the escape layer frees it.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from guidance_params import unit_test_params

from comms.obstacles import Circle, Ellipse, Rectangle, pack_obstacles
from vehicle.guidance.field import total_force, total_force_batch
from vehicle.guidance.ideal_point import IdealPointParams, simulate_fleets
from vehicle.guidance.params import GuidanceParams
from vehicle.guidance.rotor import obstacle_groups, rotor_forces

pytestmark = pytest.mark.unit

P = unit_test_params()
WP = np.array([100.0, 0.0])
WALLS = {
    "2 circles": [Circle((0, -12), 15), Circle((0, 12), 15)],
    "3 circles": [Circle((0, -24), 15), Circle((0, 0), 15), Circle((0, 24), 15)],
    "5 circles": [Circle((0, y), 15) for y in (-48, -24, 0, 24, 48)],
    "rectangles": [Rectangle((0, -25), 5, 30), Rectangle((0, 25), 5, 30, 0.2), Rectangle((0, 60), 5, 15)],
    "circle+ellipse": [Circle((0, -20), 18), Ellipse((0, 20), 30, 8, np.pi / 2)],
}
STARTS = np.array([[-150, y] for y in (-40, -15, -5, -0.5, 0.5, 5, 15, 40)] + [[-80, 70], [-80, -70]], float)


def _run(wall, params, steps=4000):
    _, _, traj = simulate_fleets(STARTS[:, None, :], params, IdealPointParams(), steps, waypoint=WP,
                                 obstacles=wall, record_every=5)
    path = traj[:, :, 0]  # (records, starts, 2)
    d_wp = np.linalg.norm(path - WP, axis=-1)
    d_obs, _ = pack_obstacles(wall).distance_normal(path.reshape(-1, 2))
    return d_wp, d_obs.min()


# one wall (the simplest) stays in the fast tier; the other four are slow (~1 s each alone)
@pytest.mark.parametrize("name", [n if n == "2 circles" else pytest.param(n, marks=pytest.mark.slow) for n in WALLS])
def test_composite_wall_every_start_reaches_the_waypoint(name):
    wall = WALLS[name]
    assert len(set(obstacle_groups(pack_obstacles(wall), P.rotor_group_gap))) == 1  # one group
    d_stator, _ = _run(wall, dataclasses.replace(P, A_r=0.0))
    assert (d_stator.min(axis=0) > 10.0).any()  # without the rotor some start stalls: not trivial
    d_wp, clearance = _run(wall, P)
    assert np.all(d_wp.min(axis=0) < 2.0), np.round(d_wp[-1], 1)  # every start arrives
    assert np.all(d_wp[-1] < 2.0)  # and stays
    assert clearance > 3.0  # never into (nor near) the wall: stand-off 11.9 m


@pytest.mark.slow
@pytest.mark.parametrize("name", list(WALLS))
def test_composite_wall_with_scenario_gains(name):
    """The scenario's gains (A+ = A_r = 35 m, damping) with the ideal point: every start gets within
    8 m (the wall's long-range repulsion shifts the rest point 2.5-5.5 m off the way-point)."""
    g = GuidanceParams(waypoint_group_radius=0.0, park_force=0.0, turn_speed=0.0)
    d_wp, clearance = _run(WALLS[name], g)
    assert np.all(d_wp.min(axis=0) < 8.0), np.round(d_wp[-1], 1)
    assert clearance > 10.0


def _sigmas(x, wall, params=P, v=(0.0, 0.0), state=None):
    packed = pack_obstacles(wall)
    x = np.atleast_2d(np.asarray(x, float))
    d, n = packed.distance_normal(x)
    vv = np.broadcast_to(np.asarray(v, float), x.shape)
    f, st = rotor_forces(x, vv, WP, d, n, packed, params, state)
    return f, st, d, n


def test_members_share_one_side_at_a_junction():
    """At the junction of two circles the old rule's two rotors pushed towards each other."""
    wall = WALLS["2 circles"]
    x = np.array([-25.0, 1.0])  # in front of the junction, slightly on the +y half
    f, st, _, n = _sigmas(x, wall)
    assert np.all(st.sides[0] == -1.0)  # both members: go round on +y (the shorter way)
    total = f[0].sum(axis=0)
    assert total[1] > 0.5 * np.abs(f[0, :, 1]).sum()  # the members' lateral pushes add up
    # eq. 28 per obstacle (side from each centre) would give opposite signs here
    def old_side(c, n_i):
        w = (WP - np.array(c.center)) / np.linalg.norm(WP - np.array(c.center))
        return -np.sign(w[0] * n_i[1] - w[1] * n_i[0])
    per_obstacle = [old_side(c, n[0, i]) for i, c in enumerate(wall)]
    assert per_obstacle[0] != per_obstacle[1]


def test_side_is_kept_with_hysteresis_and_forgotten_when_inactive():
    wall = [Rectangle((0.0, 0.0), 5.0, 80.0)]  # 160 m wide
    _, st, _, _ = _sigmas([-30.0, 10.0], wall)  # +y is shorter: sigma = -1
    assert st.sides[0, 0] == -1.0
    # moved to -20 m: the -y way (60 m) is now shorter than +y (100 m) but not by the ratio 2
    _, kept, _, _ = _sigmas([-30.0, -20.0], wall, state=st)
    assert kept.sides[0, 0] == -1.0
    _, fresh, _, _ = _sigmas([-30.0, -20.0], wall)  # without the state: decided afresh
    assert fresh.sides[0, 0] == 1.0
    # at -40 m: +y needs 120 m > 2 x 40 m: the side flips
    _, flipped, _, _ = _sigmas([-30.0, -40.0], wall, state=st)
    assert flipped.sides[0, 0] == 1.0
    # past the wall (no member between vehicle and way-point): the side is forgotten
    _, gone, _, _ = _sigmas([20.0, 0.0], wall, state=st)
    assert gone.sides[0, 0] == 0.0


def test_state_follows_obstacles_entering_and_leaving_range():
    a, b, c = Circle((0, -12), 15), Circle((0, 12), 15), Circle((-300, 500), 5)
    x = np.array([-25.0, 1.0])
    _, st, _, _ = _sigmas(x, [a, b])
    assert np.all(st.sides[0] == -1.0)
    # reordered, plus an unrelated obstacle behind (its own group, inactive: 0), and the point now
    # slightly on the -y half: the kept side wins over the fresh decision
    _, st2, _, _ = _sigmas([-25.0, -3.0], [c, b, a], state=st)
    assert st2.sides[0].tolist() == [0.0, -1.0, -1.0]
    _, fresh, _, _ = _sigmas([-25.0, -3.0], [c, b, a])
    assert fresh.sides[0].tolist() == [0.0, 1.0, 1.0]


def test_total_force_threads_the_state_and_stays_stateless_without_it():
    wall = WALLS["3 circles"]
    x, v = np.array([-40.0, 2.0]), np.array([1.0, 0.0])
    f0, parts0 = total_force(x, v, WP, wall, np.zeros((0, 2)), P)
    assert parts0.rotor_state.sides.shape == (3,) and np.all(parts0.rotor_state.sides == -1.0)
    f1, parts1 = total_force(np.array([-40.0, -2.0]), v, WP, wall, np.zeros((0, 2)), P,
                             rotor_state=parts0.rotor_state)
    assert np.all(parts1.rotor_state.sides == -1.0)  # kept
    _, pb = total_force_batch(np.array([[-40.0, -2.0]]), v[None], WP, wall, np.zeros((1, 0, 2)), P)
    assert np.all(pb.rotor_state.sides == 1.0)  # decided afresh
    assert np.all(np.isfinite(f0)) and np.all(np.isfinite(f1))


def test_separate_obstacles_are_separate_groups():
    far = [Circle((0, -100), 15), Circle((0, 100), 15)]  # 170 m gap: passable between
    assert len(set(obstacle_groups(pack_obstacles(far), P.rotor_group_gap).tolist())) == 2
    near = [Circle((0, -40), 15), Circle((0, 40), 15)]  # a 50 m gap
    assert len(set(obstacle_groups(pack_obstacles(near), 60.0).tolist())) == 1
    assert len(set(obstacle_groups(pack_obstacles(near), 40.0).tolist())) == 2


@pytest.mark.slow
def test_u_pocket_traps_the_field_alone_and_the_escape_layer_frees_it():
    """The U open towards the vehicle (the rotor removes the minimum of a convex union only) was a
    strict xfail; the escape layer (vehicle/guidance/escape.py) frees both starts. The 10-start
    sweeps of this and five more pockets are in tests/test_escape.py."""
    from vehicle.guidance.escape import EscapeParams
    bottom = Rectangle((0.0, 0.0), 5.0, 45.0)
    arms = [Rectangle((-40.0, 40.0), 40.0, 5.0), Rectangle((-40.0, -40.0), 40.0, 5.0)]
    for escape, arrives in ((None, False), (EscapeParams(), True)):
        _, _, traj = simulate_fleets(np.array([[[-40.0, 2.0]], [[-150.0, 2.0]]]), P, IdealPointParams(), 4000,
                                     waypoint=WP, obstacles=[bottom, *arms], record_every=10, escape=escape)
        d_wp = np.linalg.norm(traj[:, :, 0] - WP, axis=-1)
        assert np.all(d_wp.min(axis=0) < 5.0) == arrives
        assert np.any(d_wp.min(axis=0) < 5.0) == arrives


def test_support_half_widths_and_gaps_match_the_boundary():
    obs = [Circle((3.0, -2.0), 7.0), Rectangle((40.0, 5.0), 12.0, 3.0, 0.7),
           Ellipse((-30.0, 10.0), 20.0, 4.0, -1.1)]
    packed = pack_obstacles(obs)
    b = packed.boundary_samples(4096)  # (K, S, 2)
    th = np.linspace(-np.pi, np.pi, 37)
    e = np.stack((np.cos(th), np.sin(th)), -1)  # (37, 2)
    hw = packed.half_widths(e)  # (37, K)
    proj = np.einsum("ksj,dj->dks", b - packed.centers[:, None, :], e).max(axis=-1)  # (37, K)
    assert np.all(hw >= proj - 1e-9) and np.allclose(hw, proj, atol=0.02)
    two = pack_obstacles([Circle((0.0, 0.0), 5.0), Circle((20.0, 0.0), 5.0), Circle((26.0, 0.0), 3.0)])
    g = two.gaps()
    assert g[0, 1] == pytest.approx(10.0, abs=1e-3) and g[1, 2] == pytest.approx(-2.0, abs=1e-3)
    assert np.array_equal(g, g.T) and np.all(np.diag(g) == 0.0)
    assert pack_obstacles([Circle((0.0, 0.0), 5.0)]) is pack_obstacles((Circle((0.0, 0.0), 5.0),))  # cached
