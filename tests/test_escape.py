"""The concave-trap escape layer (vehicle/guidance/escape.py, issue 24 item 4).

Fast: the state machine on hand-made situations (transparent while tracking, the stall switch
needs a blocked line of sight and distance, the wall-following force, the leave and flip rules,
parameter checks). Slow: every pocket of tests/pocket_shapes.py from 10 starts, with the unit-test
gains and the scenario gains: a trap for the field alone, 10/10 with the layer."""
from __future__ import annotations

import numpy as np
import pytest
from guidance_params import unit_test_params
from pocket_shapes import POCKETS, STARTS, WP

from comms.obstacles import Rectangle, pack_obstacles
from vehicle.guidance.escape import (
    FOLLOW,
    TRACK,
    EscapeParams,
    EscapeState,
    escape,
    escape_one,
    line_of_sight_blocked,
)
from vehicle.guidance.ideal_point import IdealPointParams, simulate_fleets
from vehicle.guidance.params import GuidanceParams

U = POCKETS["U (the old xfail)"]
EP = EscapeParams()


def _stalled(x, t=100.0, **params):
    """A state that last made progress at t = 0 at ``x`` (so stalled at ``t`` > stall_s)."""
    st = EscapeState.fresh(len(x))
    d = np.linalg.norm(WP - np.asarray(x, float), axis=-1)
    return EscapeState(st.mode, d, np.zeros(len(x)), st.sigma, st.d_hit, st.t_hit)


@pytest.mark.unit
def test_tracking_is_transparent_and_records_progress():
    f = np.array([[0.1, -0.2]])
    st = EscapeState.fresh(1)
    out, st = escape(st, 0.0, [[-150.0, 2.0]], [[1.0, 0.0]], f, WP, U, EP)
    assert out is f and st.mode[0] == TRACK and st.d_best[0] == pytest.approx(np.hypot(250.0, 2.0))
    out, st2 = escape(st, 10.0, [[-148.0, 2.0]], [[1.0, 0.0]], f, WP, U, EP)   # 2 m: not progress
    assert out is f and st2.t_best[0] == 0.0
    out, st3 = escape(st2, 20.0, [[-140.0, 2.0]], [[1.0, 0.0]], f, WP, U, EP)
    assert st3.t_best[0] == 20.0
    one = np.array([0.3, 0.4])
    assert escape_one(None, 0.0, [-150.0, 2.0], [1.0, 0.0], one, WP, U, EP)[0] is one
    off = EscapeParams(mode="off")
    st = _stalled([[-12.0, 2.0]])
    assert escape(st, 100.0, [[-12.0, 2.0]], [[0.0, 0.0]], f, WP, U, off) == (f, st)


@pytest.mark.unit
def test_the_switch_needs_a_stall_a_blocked_line_of_sight_and_distance():
    f = np.zeros((3, 2))
    x = np.array([[-12.0, 2.0],       # at the U's bottom: wall between it and the way-point
                  [-12.0, 80.0],      # above the U: clear line of sight
                  [60.0, 0.0]])       # 40 m from the way-point: inside arrive_m
    assert line_of_sight_blocked(x, WP, pack_obstacles(U), 2.0).tolist() == [True, False, False]
    out, st = escape(_stalled(x), 59.0, x, np.zeros((3, 2)), f, WP, U, EP)       # not yet stalled
    assert st.mode.tolist() == [TRACK] * 3 and out is f
    out, st = escape(_stalled(x), 61.0, x, np.zeros((3, 2)), f, WP, U, EP)
    assert st.mode.tolist() == [FOLLOW, TRACK, TRACK]
    assert np.array_equal(out[1:], f[1:]) and not np.allclose(out[0], 0.0)
    # the wall-following force at the U's bottom (wall at x = -5, normal -x): along the wall,
    # and pulled back towards the stand-off (7 m from the wall, 15 wanted: pushed out along -x)
    assert abs(out[0, 1]) == pytest.approx(EP.force, rel=0.01) and out[0, 0] < 0.0
    assert st.d_hit[0] == pytest.approx(np.hypot(112.0, 2.0)) and st.t_hit[0] == 61.0


@pytest.mark.unit
def test_follow_keeps_its_side_leaves_when_clear_and_closer_and_flips_when_too_long():
    x = np.array([[-12.0, 2.0]])
    _, st = escape(_stalled(x), 61.0, x, np.array([[0.0, 0.5]]), np.zeros((1, 2)), WP, U, EP)
    assert st.sigma[0] == -1.0       # the velocity leans to +y: perp(n) = (0, -1) there, sigma = -1
    out, st = escape(st, 62.0, [[-12.0, 20.0]], [[0.0, 1.0]], np.zeros((1, 2)), WP, U, EP)
    assert st.mode[0] == FOLLOW and out[0, 1] > 0.0        # still going +y along the bottom
    # behind the corner, line of sight clear, closer than at the switch: back to tracking
    f = np.array([[0.2, 0.0]])
    out, st2 = escape(st, 300.0, [[12.0, 60.0]], [[1.0, 0.0]], f, WP, U, EP)
    assert st2.mode[0] == TRACK and out is f and st2.t_best[0] == 300.0
    # outside, but not closer than at the switch: keep following
    _, st3 = escape(st, 300.0, [[-100.0, 60.0]], [[1.0, 0.0]], f, WP, U, EP)
    assert st3.mode[0] == FOLLOW
    _, st4 = escape(st, 61.0 + EP.max_follow_s + 1.0, [[-100.0, 60.0]], [[1.0, 0.0]], f, WP, U, EP)
    assert st4.mode[0] == FOLLOW and st4.sigma[0] == 1.0      # the long way round: flipped
    # nothing sensed any more: back to tracking
    out, st5 = escape(st, 301.0, [[-100.0, 60.0]], [[1.0, 0.0]], f, WP, [], EP)
    assert st5.mode[0] == TRACK and out is f


@pytest.mark.unit
@pytest.mark.parametrize("bad", [{"mode": "bug2"}, {"stall_s": 0.0}, {"standoff_m": float("nan")},
                                 {"arrive_m": -1.0}, {"force": True}, {"max_follow_s": float("inf")}])
def test_bad_parameters_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        EscapeParams(**bad)


def _reach(shape, guidance, escape_params, steps=6000, radius=5.0):
    obs = POCKETS[shape]
    _, _, traj = simulate_fleets(STARTS[:, None, :], guidance, IdealPointParams(), steps, waypoint=WP,
                                 obstacles=obs, record_every=10, escape=escape_params)
    path = traj[:, :, 0]
    d_wp = np.linalg.norm(path - WP, axis=-1)
    d_obs, _ = pack_obstacles(obs).distance_normal(path.reshape(-1, 2))
    return d_wp.min(axis=0) < radius, d_wp[-1] < radius, d_obs.min()


UNIT = unit_test_params()
SCENARIO_GAINS = GuidanceParams(waypoint_group_radius=0.0, park_force=0.0, turn_speed=0.0)


@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize("shape", list(POCKETS))
def test_every_pocket_every_start_reaches_the_waypoint_with_the_layer(shape):
    alone, _, _ = _reach(shape, UNIT, None)
    assert alone.sum() <= 6           # a trap for the field alone (0-6 of the 10 starts arrive)
    reached, stays, clearance = _reach(shape, UNIT, EP)
    assert reached.all() and stays.all(), reached
    assert clearance > 3.0            # never into (nor near) the pocket's walls


@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize("shape", list(POCKETS))
def test_every_pocket_with_the_scenario_gains(shape):
    reached, _, clearance = _reach(shape, SCENARIO_GAINS, EP, radius=15.0)   # 13 circles: rest 11 m off
    assert reached.all(), reached
    assert clearance > 3.0


@pytest.mark.unit
def test_pocket_starts_are_outside_the_obstacles():
    for obs in POCKETS.values():
        d, _ = pack_obstacles(obs).distance_normal(STARTS)
        assert d.min() > 10.0
    assert isinstance(U[0], Rectangle)


@pytest.mark.unit
def test_the_single_vehicle_fast_path_gives_the_batched_numbers():
    rng = np.random.default_rng(3)
    st1, stb = None, EscapeState.fresh(1)
    x = np.array([-150.0, 2.0])
    for k in range(400):                       # walk into the U's bottom, then sit there
        t = k * 1.0
        x = np.minimum(x + [1.5, 0.0], [-12.0, 2.0]) + rng.normal(0.0, 0.1, 2)
        f = rng.normal(0.0, 0.1, 2)
        o1, st1 = escape_one(st1, t, x, [0.0, 0.3], f, WP, U, EP)
        ob, stb = escape(stb, t, x[None], np.array([[0.0, 0.3]]), f[None], WP, U, EP)
        assert np.array_equal(o1, ob[0])
        for name in ("mode", "d_best", "t_best", "sigma", "d_hit", "t_hit"):
            assert np.array_equal(getattr(st1, name), getattr(stb, name)), (k, name)
    assert st1.mode[0] == FOLLOW
