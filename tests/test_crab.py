"""Conditioning in a current (issue 21): the heading command is the desired course over ground
minus the crab angle, and the course holds.

Kinematic loop (no plant): the guidance asks for 1.5 m/s due north over ground through a velocity
feedback ``f = k (V_want - V_ground)`` (the shape of the field's damping term), the vehicle takes
the conditioned command as its new velocity through the water, the water moves east at 0.3 m/s.
The ground velocity settles at the one asked for, so the water velocity is (1.5, -0.3): the heading
at ``-atan(0.3 / 1.5)`` (crab to port), the speed through the water ``hypot(1.5, 0.3)``, the course
over ground north; ``course_and_crab`` reports that angle.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.guidance.conditioning import condition
from vehicle.guidance.crab import course_and_crab
from vehicle.guidance.params import GuidanceParams

pytestmark = pytest.mark.unit


def test_heading_crabs_into_a_cross_current_and_the_course_holds():
    g = GuidanceParams()
    c = np.array([0.0, 0.3])
    want = np.array([1.5, 0.0])
    u, psi, r = 1.5, 0.0, 0.0
    for _ in range(600):                                    # 120 s at T = 0.2 s
        vg = u * np.array([math.cos(psi), math.sin(psi)]) + c
        cmd = condition(0.5 * (want - vg), u, psi, r, g)     # conditioned in the water frame
        u, r, psi = cmd.u_c, cmd.r_c, cmd.psi_c
    chi, beta = course_and_crab(cmd.u_c, cmd.psi_c, c)
    crab = math.atan2(0.3, 1.5)
    assert psi == pytest.approx(-crab, abs=2e-3)             # heading = course - crab
    assert chi == pytest.approx(0.0, abs=2e-3)               # the course over ground holds north
    assert beta == pytest.approx(crab, abs=2e-3)
    assert u == pytest.approx(math.hypot(1.5, 0.3), abs=2e-3)                     # through the water
    assert u * np.array([math.cos(psi), math.sin(psi)]) + c == pytest.approx([1.5, 0.0], abs=2e-3)


def test_course_and_crab_in_still_water_is_the_heading():
    assert course_and_crab(1.2, 0.7, (0.0, 0.0)) == (pytest.approx(0.7), pytest.approx(0.0))
    assert course_and_crab(0.0, 0.7, (0.0, 0.0)) == (0.7, 0.0)


def test_intent_block_goes_over_ground_in_a_current():
    """What a vehicle tells its peers' intent predictors is its course and speed over ground."""
    from types import SimpleNamespace

    from config.scenario import builtin_scenario, load_scenario
    from vehicle.control import Command
    from vehicle.currents import VehicleCurrents

    sc = load_scenario(builtin_scenario("sim1_current")).for_vehicle(0)
    water = VehicleCurrents(sc)
    assert water.estimating and water.field is not None
    cmd = Command(udot_c=0.0, u_c=math.hypot(1.5, 0.3), r_c=0.0, psi_c=-math.atan2(0.3, 1.5))
    speed, course = water.over_ground(cmd, SimpleNamespace(current=np.array([0.0, 0.3])))
    assert speed == pytest.approx(1.5) and course == pytest.approx(0.0, abs=1e-12)
    still = VehicleCurrents(load_scenario(builtin_scenario("sim1")).for_vehicle(0))
    assert not still.estimating and still.over_ground(cmd, None) == (cmd.u_c, cmd.psi_c)


def test_stem_current_turns_into_the_current_and_holds_station():
    """Parking against the current (``park_against_current``): the command turns the heading into
    the current at the rate limit and asks for the current's speed through the water."""
    from vehicle.currents import stem_current
    g = GuidanceParams()
    c = np.array([0.4, 0.0])                                  # flowing north
    psi, u = 0.0, 0.2                                         # heading north, slow
    for _ in range(400):
        cmd = stem_current(c, u, psi, g)
        assert abs(cmd.r_c) <= g.r_max + 1e-12 and abs(cmd.udot_c) <= g.udot_max + 1e-12
        psi, u = cmd.psi_c, cmd.u_c
    assert abs(abs(psi) - math.pi) < 1e-9 and u == pytest.approx(0.4)
    ground = u * np.array([math.cos(psi), math.sin(psi)]) + c
    assert np.hypot(*ground) < 1e-9
