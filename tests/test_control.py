"""Sliding-mode autopilot (eqs. 41-45) closed-loop on the plant: dt = 0.1 s RK4, autopilot at 5 Hz."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.control import (Command, ControllerGains, ControllerState, autopilot, depth_control,
                             heading_control, speed_control, wrap_angle)
from vehicle.demo import settling_time, simulate_autopilot
from vehicle.dynamics import AUVParams
from vehicle.state import PSI, R, U, Z

P = AUVParams()
G = ControllerGains()


def _x0(u=1.5, z=10.0, psi=0.0):
    x = np.zeros(12)
    x[U], x[Z], x[PSI] = u, z, psi
    return x


def test_wrap_angle_range():
    for a, w in ((0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
                 (1.5 * math.pi, -0.5 * math.pi), (-0.25, -0.25), (7.0, 7.0 - 2 * math.pi)):
        assert wrap_angle(a) == pytest.approx(w, abs=1e-12)
    assert all(-math.pi < wrap_angle(a) <= math.pi for a in np.linspace(-20, 20, 1001))


def test_speed_feed_forward_is_the_plant_equilibrium():
    for u in (0.8, 1.5, 1.8):
        assert speed_control(u, 0.0, u, G, P) == pytest.approx(P.n_for_speed(u), rel=1e-12)
    assert speed_control(1.0, 0.0, 1.5, G, P) > P.n_for_speed(1.5)   # too slow -> more thrust
    assert speed_control(1.5, 0.0, 1.0, G, P) < P.n_for_speed(1.5)


def test_loop_signs_match_the_plant():
    # heading to starboard of the command -> positive rudder -> turn to port (this plant's sign)
    assert heading_control(0.0, 0.0, 0.3, 0.0, 0.0, G) > 0
    assert heading_control(0.0, 0.0, -0.3, 0.0, 0.0, G) < 0
    # shallower than commanded -> positive stern planes -> nose down, dive
    assert depth_control(0.0, 0.0, 5.0, 10.0, G) > 0
    assert depth_control(0.0, 0.0, 15.0, 10.0, G) < 0


def test_outputs_are_saturated():
    x = _x0(u=0.2)
    x[Z], x[PSI] = 200.0, 3.0
    u_act, state = autopilot(x, Command(0.5, 2.5, 0.0, -3.0), 0.0, ControllerState(), G, P)
    assert isinstance(state, ControllerState)
    assert u_act.shape == (3,)
    assert abs(u_act[0]) <= P.delta_max and abs(u_act[1]) <= P.delta_max and abs(u_act[2]) <= P.n_max
    assert abs(u_act[1]) == pytest.approx(P.delta_max)   # eq. 45 asks for up to 4 rad: clamped


@pytest.mark.parametrize("psi_c_deg", [90.0, -90.0])
def test_heading_step_90_deg(psi_c_deg):
    psi_c = math.radians(psi_c_deg)
    run = simulate_autopilot(_x0(), lambda t: Command(0.0, 1.5, 0.0, psi_c), lambda t: 10.0, 120.0, P, G)
    t, xs = run["t"], run["x"]
    psi = np.degrees(np.unwrap(xs[:, PSI]))
    t_s = settling_time(t, psi, psi_c_deg, 5.0)
    overshoot = max(0.0, (psi * np.sign(psi_c_deg)).max() - abs(psi_c_deg))
    print(f"\nheading step {psi_c_deg:+.0f} deg: settles (5 deg) in {t_s:.1f} s, overshoot {overshoot:.2f} deg, "
          f"final error {psi[-1] - psi_c_deg:.2e} deg")
    assert t_s < 60.0
    assert overshoot < 15.0
    assert abs(psi[-1] - psi_c_deg) < 0.5
    assert np.sign(xs[50, R]) == np.sign(psi_c_deg), "turns the short way"


def test_speed_step_1_0_to_1_5():
    run = simulate_autopilot(_x0(u=1.0), lambda t: Command(0.0, 1.5, 0.0, 0.0), lambda t: 10.0, 150.0, P, G)
    t, u = run["t"], run["x"][:, U]
    t_s = settling_time(t, u, 1.5, 0.05)
    print(f"\nspeed step 1.0 -> 1.5 m/s: settles (0.05 m/s) in {t_s:.1f} s, peak {u.max():.4f} m/s, "
          f"final {u[-1]:.4f} m/s")
    assert t_s < 120.0
    assert u.max() < 1.55
    assert abs(u[-1] - 1.5) < 0.01
    assert np.all(run["u"][:, 2] <= P.n_max)


def test_depth_held_through_180_deg_turn():
    run = simulate_autopilot(_x0(), lambda t: Command(0.0, 1.5, 0.0, 0.0 if t < 5.0 else math.pi),
                             lambda t: 10.0, 120.0, P, G)
    xs = run["x"]
    err = np.abs(xs[:, Z] - 10.0).max()
    turned = abs(wrap_angle(xs[-1, PSI] - math.pi))
    print(f"\n180 deg turn at 10 m: max depth error {err:.3f} m, final heading error "
          f"{math.degrees(turned):.2e} deg")
    assert turned < math.radians(1.0)
    assert err < 0.5


def test_depth_step_converges_without_overshoot():
    run = simulate_autopilot(_x0(z=5.0), lambda t: Command(0.0, 1.5, 0.0, 0.0), lambda t: 10.0, 200.0, P, G)
    z = run["x"][:, Z]
    t_s = settling_time(run["t"], z, 10.0, 0.5)
    print(f"\ndepth step 5 -> 10 m: settles (0.5 m) in {t_s:.1f} s, max depth {z.max():.4f} m, "
          f"final {z[-1]:.4f} m")
    assert t_s < 200.0 and abs(z[-1] - 10.0) < 0.05          # converges (within 1 % of the step)
    # without overshoot: the depth never passes the command by more than 5 mm (0.1 % of the step;
    # the run is deterministic and approaches from one side: its deepest point is 9.96 m)
    assert z.max() <= 10.0 + 0.005


def test_closed_loop_also_holds_on_the_mss_parameter_set():
    mss = AUVParams.mss()
    run = simulate_autopilot(_x0(), lambda t: Command(0.0, 1.5, 0.0, math.pi / 2), lambda t: 10.0, 80.0,
                             mss, G)
    xs = run["x"]
    assert abs(math.degrees(xs[-1, PSI]) - 90.0) < 5.0
    assert np.abs(xs[:, Z] - 10.0).max() < 0.5
