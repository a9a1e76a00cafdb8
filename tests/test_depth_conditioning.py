"""Depth from the field (issue 19, item 3): the vertical conditioning's limits, and the real plant's
sliding-mode depth loop (eqs. 44-45) tracking it over a seamount with no strike and no broach."""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.ocean import seabed as sb
from comms.ocean.water_column import WaterColumn
from config.seeding import rng
from vehicle import state as S
from vehicle.control import Command, ControllerGains, ControllerState, autopilot
from vehicle.dynamics import AUVParams
from vehicle.guidance.depth import DepthParams, condition_depth, depth_band, rate_limit
from vehicle.guidance.potentials import obstacle_force
from vehicle.integrator import rk4_step

DP = DepthParams()
GAINS = ControllerGains()
K_PITCH = -GAINS.s_z / GAINS.s_theta


@pytest.mark.unit
def test_conditioned_rate_respects_every_limit_over_random_draws():
    g = rng(19, "test", "depth")
    T = 0.2
    for _ in range(3000):
        f_z = g.normal() * 10 ** g.uniform(-3, 1)
        z_lo, z_hi = 2.0, g.uniform(5.0, 80.0)
        z = g.uniform(z_lo, z_hi)
        u = g.uniform(0.0, 1.8)
        w_prev = g.uniform(-1, 1) * rate_limit(u, DP)
        c = condition_depth(f_z, z, w_prev, u, (z_lo, z_hi), T, DP, K_PITCH)
        assert z_lo <= c.z_c <= z_hi
        assert abs(c.w_c) <= rate_limit(u, DP) + 1e-12
        # never faster towards a bound than can still stop before it (priority 1) ...
        brake_down = math.sqrt(2 * DP.wdot_max * (z_hi - z))
        brake_up = math.sqrt(2 * DP.wdot_max * (z - z_lo))
        assert c.w_c <= brake_down + 1e-12 and -c.w_c <= brake_up + 1e-12
        # ... and the stern planes' rate limit (priority 2) holds unless that brake overrides it
        braking = math.isclose(c.w_c, brake_down) or math.isclose(-c.w_c, brake_up)
        assert abs(c.w_c - w_prev) <= T * DP.wdot_max + 1e-12 or braking or u < DP.min_speed
    # outside the band: sent back at the limit; non-finite input: a finite command in the band
    assert condition_depth(0.0, 90.0, 0.0, 1.5, (2.0, 50.0), T, DP, K_PITCH).w_c == -rate_limit(1.5, DP)
    assert condition_depth(0.0, 1.0, 0.0, 1.5, (2.0, 50.0), T, DP, K_PITCH).w_c == rate_limit(1.5, DP)
    c = condition_depth(math.nan, math.nan, math.nan, 1.5, (2.0, 50.0), T, DP, K_PITCH)
    assert 2.0 <= c.z_c <= 50.0 and math.isfinite(c.w_c)


@pytest.mark.unit
def test_depth_command_asks_the_rate_the_controller_flies():
    """On the sliding surface theta = k (z - z_c): the carrot's pitch gives -u sin(theta) = w."""
    c = condition_depth(1.0, 30.0, 0.0, 1.5, (2.0, 80.0), 0.2, DP, K_PITCH)
    theta = K_PITCH * (30.0 - c.z_c)
    assert -1.5 * math.sin(theta) == pytest.approx(c.w_c)


def _fly_over(seabed, z0=60.0, z_w=60.0, t_end=700.0, u_c=1.5):
    """One NPS AUV II heading north at u_c, its vertical force the way-point depth attraction, the
    water column's repulsion and damping; the depth part conditioned here, the autopilot flies it."""
    plant = AUVParams()
    wc = WaterColumn(seabed=seabed, min_depth_m=2.0, min_altitude_m=8.0)
    T = 0.2
    x = np.zeros(S.N_STATES)
    x[S.U], x[S.Z] = u_c, z0
    cmd = Command(udot_c=0.0, u_c=u_c, r_c=0.0, psi_c=0.0)
    ctrl = ControllerState()
    out = []
    w_c = 0.0
    for _ in range(int(t_end / T)):
        p = x[[S.X, S.Y, S.Z]]
        w_meas = -x[S.U] * math.sin(x[S.THETA]) + x[S.W] * math.cos(x[S.THETA])
        d, n = wc.boundaries(p)
        f_b = obstacle_force(d[0], n[0], 7.5, 1.0).sum(axis=0)       # eq. 21 on the boundaries
        f_z = float(np.clip(0.005 * (z_w - p[2]), -0.225, 0.225) + f_b[2] - 0.15 * w_meas)
        band = depth_band(wc, p[:2], (x[S.U], 0.0), DP)
        dc = condition_depth(f_z, p[2], w_c, x[S.U], band, T, DP, K_PITCH)
        w_c = dc.w_c
        u_act, ctrl = autopilot(x, cmd, dc.z_c, ctrl, GAINS, plant)
        x = rk4_step(plant.rhs, x, u_act, T, substeps=2)
        h, _ = seabed.depth_at(x[[S.X, S.Y]])
        out.append((x[S.X], x[S.Z], h, x[S.THETA]))
    return np.array(out)


@pytest.mark.integration
@pytest.mark.slow
def test_plant_crosses_a_seamount_without_strike_or_broach():
    mount = sb.seamount(100.0, 45.0, (500.0, 0.0), 80.0)      # peak 45 m under a 60 m cruise depth
    tr = _fly_over(mount)
    xs, z, h, theta = tr.T
    altitude = h - z
    assert altitude.min() > 4.0                      # margin 8 m: no strike, a few metres of overshoot at most
    assert z.min() > 2.0                             # no broach
    assert np.abs(theta).max() < DP.theta_max + 0.05
    over = np.abs(xs - 500.0) < 20.0
    assert z[over].max() < 45.0 - 4.0 and z[over].min() < 60.0 - 15.0   # it climbed over the peak
    assert abs(z[-1] - 60.0) < 2.0 and xs[-1] > 900  # and came back down to the way-point depth
