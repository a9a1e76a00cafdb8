"""Astern command near rest (issue 11, defect 3): a parked AUV idles or creeps, it does not thrash.

The speed law (eq. 41) has no low-speed provision: any braking demand at u ~ 0.03 m/s saturates
the propeller full astern (n = -157 rad/s), which on this plant (eq. 38, thrust ~ n|n| - u|u|) backs
the vehicle up. The autopilot bounds the astern rate in proportion to the forward speed:
n >= -n_max min(1, max(u, 0)/u_astern).
"""
from __future__ import annotations

import numpy as np
import pytest

from vehicle.control import (
    Command,
    ControllerGains,
    ControllerState,
    autopilot,
    speed_control,
)
from vehicle.dynamics import AUVParams, derivative
from vehicle.integrator import rk4_step
from vehicle.state import U, Z

pytestmark = pytest.mark.unit

P = AUVParams()
G = ControllerGains()


def _x(u):
    x = np.zeros(12)
    x[U], x[Z] = u, 10.0
    return x


def test_issue_parked_speed_loop_full_astern_is_bounded():
    """Issue 11: parked at u ~ 0.03 m/s the speed loop asked for n = -157 rad/s (full astern)."""
    brake = Command(udot_c=-0.15, u_c=0.0, r_c=0.0, psi_c=0.0)
    assert speed_control(0.03, brake.udot_c, brake.u_c, G, P) < -P.n_max  # the law alone saturates
    act, _ = autopilot(_x(0.03), brake, 10.0, ControllerState(), G, P)
    assert -P.n_max * 0.03 / G.u_astern - 1e-12 <= act[2] < 0.0  # bounded, still braking
    # at rest or drifting astern: no astern at all
    for u in (0.0, -0.02):
        act, _ = autopilot(_x(u), brake, 10.0, ControllerState(), G, P)
        assert act[2] >= 0.0
    # at speed the full astern authority is kept (braking before an obstacle is unchanged)
    act, _ = autopilot(_x(1.2), Command(udot_c=-0.15, u_c=0.0, r_c=0.0, psi_c=0.0), 10.0,
                       ControllerState(), G, P)
    assert act[2] == -P.n_max


@pytest.mark.slow
def test_parked_vehicle_idles_instead_of_thrashing():
    """Closed loop from 0.3 m/s with the parking command (brake to rest, then hold u_c = 0).

    Unbounded (the chapter's eq. 41 with the actuator clamp only): 46 samples at full astern and 11
    propeller reversals in 120 s. Bounded: no full astern once below 0.1 m/s, no reversal; the
    vehicle creeps at ~0.02 m/s, where the bounded astern balances the restoring force's surge part.
    """
    x = _x(0.3)
    speeds, revs = [], []
    for _ in range(int(120 / 0.2)):
        u = x[U]
        cmd = Command(udot_c=-min(max(u, 0.0) / 0.2, 0.15), u_c=0.0, r_c=0.0, psi_c=0.0)
        act, _ = autopilot(x, cmd, 10.0, ControllerState(), G, P)
        speeds.append(u)
        revs.append(act[2])
        x = rk4_step(lambda s, a: derivative(s, a, P), x, act, 0.2, substeps=2)
    speeds, revs = np.array(speeds), np.array(revs)
    slow = speeds < 0.1
    assert slow[-100:].all()
    assert np.all(revs[slow] > -0.5 * P.n_max)  # no full astern near rest
    assert np.sum(np.diff(np.sign(revs)) != 0) == 0  # no propeller reversals
    assert speeds.min() > -0.02 and np.abs(speeds[-50:]).max() < 0.05  # idles or creeps
