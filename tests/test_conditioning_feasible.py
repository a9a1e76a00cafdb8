"""Every output of ``condition`` lies in the documented feasible set (issue 11, defect 3).

The feasible set (vehicle/guidance/conditioning.py, docs/guidance.md), with u+ = max(u_prev, 0):
  finite;  rho_lo <= u_c <= rho_hi;  udot_c = (u_c - u+)/T;  theta_lo <= T r_c <= theta_hi;
  psi_c = wrap(psi_prev + T r_c) in (-pi, pi]
with the envelope of (u_prev, r_prev), which for a state inside the envelope means
  0 <= u_c <= u_max, |udot_c| <= udot_max, |r_c| <= r_max, |r_c - r_prev| <= T rdot_max.
Checked for the issue's parking numbers and over 200 000 random draws (forces from exactly 0 and
1e-18 to 1e3 m/s^2, speeds from exactly 0 and 1e-12 m/s to beyond u_max, rates beyond r_max,
non-finite inputs), vectorized, plus a seeded scalar loop and hypothesis cases.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from guidance_params import unit_test_params
from hypothesis import given, settings
from hypothesis import strategies as st

from config.seeding import rng
from vehicle.guidance import GuidanceParams, condition
from vehicle.guidance.conditioning import condition_batch, envelope

pytestmark = pytest.mark.unit

TOL = 1e-9
PARAMS = {"default": GuidanceParams(), "unit": unit_test_params(),
          "chapter": dataclasses.replace(unit_test_params(), u_min=0.0)}


def _check_feasible(out, u_prev, psi_prev, r_prev, p):
    udot, uc, rc, psic = (np.asarray(a, float) for a in out)
    bad = {}
    for name, a in (("udot", udot), ("u_c", uc), ("r_c", rc), ("psi_c", psic)):
        bad[f"{name} finite"] = ~np.isfinite(a)
    u_in = np.where(np.isfinite(u_prev), u_prev, 0.0)
    r_in = np.where(np.isfinite(r_prev), r_prev, 0.0)
    psi_in = np.where(np.isfinite(psi_prev), psi_prev, 0.0)
    env = envelope(u_in, r_in, p)
    up = np.maximum(u_in, 0.0)
    T = p.T
    bad["u_c range"] = (uc < env.rho_lo - TOL) | (uc > env.rho_hi + TOL)
    bad["udot_c"] = np.abs(udot - (uc - up) / T) > TOL / T
    bad["r_c range"] = (T * rc < env.theta_lo - TOL) | (T * rc > env.theta_hi + TOL)
    d = np.mod(psic - (psi_in + T * rc) + np.pi, 2 * np.pi) - np.pi
    bad["psi_c"] = (np.abs(d) > 1e-9) | (psic <= -np.pi) | (psic > np.pi)
    inside = (up <= p.u_max + T * p.udot_max) & (np.abs(r_in) <= p.r_max + T * p.rdot_max)
    bad["envelope"] = inside & ((uc > p.u_max + TOL) | (uc < -TOL) | (np.abs(udot) > p.udot_max + TOL)
                                | (np.abs(rc) > p.r_max + TOL) | (np.abs(rc - r_in) > T * p.rdot_max + TOL))
    msgs = {k: int(np.sum(v)) for k, v in bad.items() if np.any(v)}
    return msgs


def _draws(seed, n):
    g = rng(seed, "conditioning-feasible")
    mag = 10.0 ** g.uniform(-20, 3, n)
    k = n // 10
    mag[:k] = 0.0
    mag[k:2 * k] = 10.0 ** g.uniform(-19, -16, k)  # round-off sized forces
    ang = g.uniform(-np.pi, np.pi, n)
    f = np.stack((mag * np.cos(ang), mag * np.sin(ang)), -1)
    u = g.uniform(-0.2, 2.2, n)
    u[:3 * k // 2] = 10.0 ** g.uniform(-12, -1, 3 * k // 2) * g.choice([-1.0, 1.0], 3 * k // 2)  # near rest
    u[3 * k // 2:2 * k] = 0.0
    u[2 * k:3 * k] = g.uniform(0.0, 0.06, k)  # below T udot_max: the parking regime of the issue
    psi = g.uniform(-4.0, 4.0, n)
    r = g.uniform(-0.2, 0.2, n)
    r[:k] = g.uniform(-0.08, 0.08, k)
    return f, u, psi, r


def test_issue_parking_reversal_numbers():
    """Issue 11: r_c = -15.66 rad/s and psi_c = -0.374 (a reversal) with these exact numbers."""
    p = GuidanceParams()
    f = np.array([0.00052192, -0.00128261])
    u, psi, r = 0.007703359138739252, 2.7583882198944334, -0.035994163935867275
    cmd = condition(f, u, psi, r, p)
    assert abs(cmd.r_c) <= p.r_max
    assert abs(cmd.r_c - r) <= p.T * p.rdot_max + 1e-12
    # below the hold speed the heading holds (here |r_prev| <= T rdot_max allows r_c = 0)
    assert cmd.r_c == 0.0 and cmd.psi_c == pytest.approx(psi)
    assert 0.0 <= cmd.u_c <= u and cmd.udot_c >= -p.udot_max - 1e-12
    assert not _check_feasible((cmd.udot_c, cmd.u_c, cmd.r_c, cmd.psi_c), np.array(u), np.array(psi),
                               np.array(r), p)


def test_hold_turns_within_the_rate_limit_when_it_cannot_hold():
    """Nearly at rest with a yaw rate beyond T rdot_max: the command unwinds at the rate limit."""
    p = GuidanceParams()
    r = 0.08
    cmd = condition(np.array([1e-18, 0.0]), 1e-9, 0.5, r, p)
    assert cmd.r_c == pytest.approx(r - p.T * p.rdot_max)
    assert cmd.psi_c == pytest.approx(0.5 + p.T * cmd.r_c)


@pytest.mark.parametrize("name", list(PARAMS))
def test_condition_feasible_on_100k_random_draws(name):
    p = PARAMS[name]
    f, u, psi, r = _draws(7, 100_000)
    out = condition_batch(f, u, psi, r, p)
    assert not _check_feasible(out, u, psi, r, p)


def test_condition_feasible_with_non_finite_inputs():
    p = GuidanceParams()
    f = np.array([[np.nan, 0.0], [np.inf, -np.inf], [0.1, 0.0], [0.1, 0.0], [0.1, 0.0], [1e308, 1e308]])
    u = np.array([0.5, 0.5, np.nan, 0.5, 0.5, 1e-300])
    psi = np.array([0.0, 0.0, 0.0, np.inf, 0.0, -np.pi])
    r = np.array([0.0, 0.0, 0.0, 0.0, np.nan, 0.0])
    out = condition_batch(f, u, psi, r, p)
    assert not _check_feasible(out, u, psi, r, p)


def test_scalar_condition_matches_batch_seeded_loop():
    p = GuidanceParams()
    f, u, psi, r = _draws(8, 3000)
    out = np.stack(condition_batch(f, u, psi, r, p), -1)
    for i in range(3000):
        c = condition(f[i], u[i], psi[i], r[i], p)
        assert (c.udot_c, c.u_c, c.r_c, c.psi_c) == tuple(out[i])


@settings(max_examples=400, deadline=None)
@given(fx=st.floats(-1e3, 1e3), fy=st.floats(-1e3, 1e3), u=st.floats(-0.5, 2.5),
       psi=st.floats(-10.0, 10.0), r=st.floats(-0.3, 0.3), which=st.sampled_from(sorted(PARAMS)))
def test_hypothesis_condition_feasible(fx, fy, u, psi, r, which):
    p = PARAMS[which]
    c = condition(np.array([fx, fy]), u, psi, r, p)
    assert not _check_feasible((c.udot_c, c.u_c, c.r_c, c.psi_c), np.array(u), np.array(psi), np.array(r), p)
    assert math.isfinite(c.psi_c)
