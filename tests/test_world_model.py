import numpy as np
import pytest

from world.model import WorldParams, WorldTracker, clearances, pair_separations, sensed
from comms.obstacles import Circle, Rectangle


def _x(x, y, u=0.0):
    s = np.zeros(12)
    s[0], s[6], s[7] = u, x, y
    return s


def test_sensing_is_by_boundary_distance_within_sonar_range():
    obs = [Circle(center=(100.0, 0.0), radius=10.0), Rectangle(center=(0.0, 300.0), half_length=5.0,
                                                              half_breadth=5.0)]
    assert sensed(obs, np.array([0.0, 0.0]), 95.0) == [0]       # boundary at 90 m
    assert sensed(obs, np.array([0.0, 0.0]), 85.0) == []
    assert sensed(obs, np.array([0.0, 0.0]), 400.0) == [0, 1]
    c = clearances(obs, np.array([[100.0, 0.0]]))
    assert c[0, 0] == pytest.approx(-10.0)                      # inside: negative


def test_collisions_are_recorded_once_per_contact_and_extremes_kept():
    obs = [Circle(center=(0.0, 0.0), radius=5.0)]
    tr = WorldTracker(ids=[0, 1], arrival_radius=20.0, settle_time=10.0)
    tr.observe(0.0, {0: _x(20, 0), 1: _x(-20, 0)}, obs, None, 5.3)
    tr.observe(1.0, {0: _x(3, 0), 1: _x(-20, 0)}, obs, None, 5.3)     # 0 enters the obstacle
    tr.observe(2.0, {0: _x(2, 0), 1: _x(-20, 0)}, obs, None, 5.3)     # still inside: same contact
    tr.observe(3.0, {0: _x(-16, 0), 1: _x(-20, 0)}, obs, None, 5.3)   # 4 m from vehicle 1
    kinds = [(c["kind"], c["vehicle"]) for c in tr.collisions]
    assert kinds == [("obstacle", 0), ("vehicle", 0)]
    assert tr.min_clearance == pytest.approx(-3.0)
    assert tr.min_separation == pytest.approx(4.0)
    assert np.isinf(pair_separations(np.zeros((1, 2)))[0, 0])


def test_settled_needs_every_live_vehicle_inside_and_slow_for_the_settle_time():
    tr = WorldTracker(ids=[0, 1], arrival_radius=20.0, settle_time=10.0, settle_speed=0.5)
    wp = (0.0, 0.0)
    for t in range(0, 12):
        tr.observe(float(t), {0: _x(5, 0, 0.1), 1: _x(0, 5, 1.5 if t < 5 else 0.2)}, [], wp, 5.3)
    assert not tr.settled(11.0, [0, 1])          # vehicle 1 slowed down only at t = 5
    assert tr.settled(11.0, [0])
    tr.observe(15.0, {0: _x(5, 0, 0.1), 1: _x(0, 5, 0.2)}, [], wp, 5.3)
    assert tr.settled(15.0, [0, 1])
    assert not tr.settled(15.0, [])


def test_world_params_validate():
    with pytest.raises(ValueError):
        WorldParams(t_max_s=0.0)
    with pytest.raises(ValueError):
        WorldParams(settle_speed_mps=-1.0)
