"""Command conditioning (sec. 5.4, eqs. 81-88, Table 3): the clamped force always lies in the
admissible annular sector, admissible forces pass unchanged, and the command follows eqs. 81-84."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from config.seeding import rng
from vehicle.control import Command
from guidance_params import unit_test_params
from vehicle.guidance.conditioning import (clamp_force, command_from_clamped, condition, envelope,
                                           heading_frame, wrap_angle)

P = unit_test_params()  # explicit gains, see tests/guidance_params.py
P0 = dataclasses.replace(P, u_min=0.0)  # exactly the chapter's set (85-88)
TOL = 1e-9
N = 20000


def _admissible(f_par, f_perp, u, r, p, tol=TOL):
    """Eqs. 85-88 (and u_min), checked directly from the definitions, independent of the module."""
    T = p.T
    vp, vq = u + T * f_par, T * f_perp
    speed = np.hypot(vp, vq)
    ang = np.arctan2(vq, vp)
    apex = speed <= tol  # angle undefined at V = 0
    ok85 = speed <= p.u_max + tol
    ok86 = np.abs(speed - u) <= T * p.udot_max + tol
    ok87 = apex | (np.abs(ang) <= T * p.r_max + tol)
    ok88 = apex | (np.abs(ang / T - r) <= T * p.rdot_max + tol / T)
    ok_min = speed >= np.minimum(p.u_min, np.minimum(p.u_max, u + T * p.udot_max)) - tol
    return ok85 & ok86 & ok87 & ok88 & ok_min


def _random_cases(seed, n=N, p=P):
    g = rng(seed, "conditioning")
    k = n // 20
    u = g.uniform(0.0, p.u_max, n)
    u[:k] = 0.0  # at rest
    u[k:2 * k] = g.uniform(0, 1e-6, k)  # nearly at rest
    u[2 * k:3 * k] = p.u_max  # at top speed
    r = g.uniform(-p.r_max, p.r_max, n)
    r[:k] = p.r_max * g.choice([-1, 1], k)
    mag = 10.0 ** g.uniform(-5, 2, n)  # tiny to huge accelerations
    ang = g.uniform(-np.pi, np.pi, n)
    ang[:2 * k] = g.choice([0.0, np.pi, np.pi / 2, -np.pi / 2], 2 * k)  # exactly aligned
    return mag * np.cos(ang), mag * np.sin(ang), u, r


@pytest.mark.parametrize("params", [P, P0], ids=["u_min", "chapter"])
def test_clamped_force_always_admissible(params):
    f_par, f_perp, u, r = _random_cases(31, p=params)
    fp, fq, info = clamp_force(f_par, f_perp, u, r, params, return_info=True)
    ok = _admissible(fp, fq, u, r, params)
    assert ok.all(), f"{np.sum(~ok)} of {N} clamped forces outside the admissible set"
    assert np.all(np.isfinite(fp)) and np.all(np.isfinite(fq))
    # the random forces are mostly inadmissible, so the clamp is exercised
    was_ok = _admissible(f_par, f_perp, u, r, params)
    assert np.sum(~was_ok) > N // 2
    # Table 3 acts on most, the final projection only finishes a part of them
    assert info.radial.sum() > N // 4 and info.angular.sum() > N // 10
    # idempotent: clamping an admissible result changes nothing
    fp2, fq2 = clamp_force(fp, fq, u, r, params)
    assert np.allclose(fp2, fp, atol=1e-9) and np.allclose(fq2, fq, atol=1e-9)


@pytest.mark.parametrize("params", [P, P0], ids=["u_min", "chapter"])
def test_admissible_force_unchanged(params):
    g = rng(32, "conditioning-inside")
    u = g.uniform(0.0, params.u_max, N)
    r = g.uniform(-params.r_max, params.r_max, N)
    env = envelope(u, r, params)
    rho = env.rho_lo + g.uniform(0, 1, N) * (env.rho_hi - env.rho_lo)
    th = env.theta_lo + g.uniform(0, 1, N) * (env.theta_hi - env.theta_lo)
    f_par = (rho * np.cos(th) - u) / params.T
    f_perp = rho * np.sin(th) / params.T
    assert _admissible(f_par, f_perp, u, r, params).all()
    fp, fq = clamp_force(f_par, f_perp, u, r, params)
    assert np.array_equal(fp, f_par) and np.array_equal(fq, f_perp)


def test_state_outside_envelope_uses_rate_limits():
    g = rng(33, "conditioning-outside")
    n = 5000
    u = g.uniform(P.u_max + P.T * P.udot_max + 1e-3, 3.0, n)
    r = g.choice([-1, 1], n) * g.uniform(P.r_max + P.T * P.rdot_max + 1e-3, 0.5, n)
    f_par, f_perp = g.normal(scale=2.0, size=(2, n))
    fp, fq = clamp_force(f_par, f_perp, u, r, P)
    vp, vq = u + P.T * fp, P.T * fq
    speed, ang = np.hypot(vp, vq), np.arctan2(vq, vp)
    assert np.allclose(speed, u - P.T * P.udot_max, atol=1e-9)  # slow down at the maximal rate
    assert np.allclose(ang / P.T, r - np.sign(r) * P.T * P.rdot_max, atol=1e-9)  # unwind likewise


def test_table3_priorities():
    u, r = 1.0, 0.0
    # accelerating hard with a lateral demand inside the sector: speed capped, lateral kept
    env = envelope(u, r, P)
    f_perp = 0.5 * env.theta_hi * u / P.T
    fp, fq = clamp_force(50.0, f_perp, u, r, P)
    assert fq == pytest.approx(f_perp, rel=1e-12)
    assert np.hypot(u + P.T * fp, P.T * fq) == pytest.approx(env.rho_hi, rel=1e-12)
    # braking hard: the deceleration is kept at its limit and the lateral part shrinks
    fp, fq = clamp_force(-50.0, 0.0, u, r, P)
    assert fp == pytest.approx(-P.udot_max, rel=1e-12) and fq == 0.0
    fp, fq = clamp_force(-50.0, 5.0, u, r, P)
    assert u + P.T * fp == pytest.approx(env.rho_lo, rel=1e-9)
    assert np.arctan2(P.T * fq, u + P.T * fp) <= env.theta_hi + 1e-12


def test_command_from_global_force_and_signs():
    p = P
    # psi = 90 deg (heading east): e_par = (0, 1), e_perp = (-1, 0); a force to the west is starboard
    psi = math.pi / 2
    fp, fq = heading_frame(np.array([-0.01, 0.0]), psi)
    assert fp == pytest.approx(0.0, abs=1e-15) and fq == pytest.approx(0.01)
    cmd = condition(np.array([-0.01, 0.0]), 1.2, psi, 0.0, p)
    assert isinstance(cmd, Command)
    assert cmd.r_c > 0 and cmd.psi_c > psi  # turn to starboard: heading increases
    # eqs. 81-83 with the clamped force
    f_par, f_perp = clamp_force(*heading_frame(np.array([-0.01, 0.0]), psi), 1.2, 0.0, p)
    vp, vq = 1.2 + p.T * f_par, p.T * f_perp
    assert cmd.u_c == pytest.approx(math.hypot(vp, vq))
    assert cmd.udot_c == pytest.approx((cmd.u_c - 1.2) / p.T)
    assert cmd.r_c == pytest.approx(math.atan2(vq, vp) / p.T)
    assert cmd.psi_c == pytest.approx(psi + math.atan2(vq, vp))
    # a modest admissible force: the command is exactly the naive eqs. 81-84
    cmd = condition(np.array([0.05, 0.0]), 1.0, 0.0, 0.0, p)
    assert cmd.u_c == pytest.approx(1.0 + p.T * 0.05) and cmd.r_c == 0.0 and cmd.psi_c == 0.0
    # heading wraps to (-pi, pi]
    cmd = condition(np.array([0.0, -1.0]), 1.0, math.pi - 1e-4, p.r_max, p)
    assert -math.pi < cmd.psi_c <= math.pi
    assert wrap_angle(math.pi) == pytest.approx(math.pi) and wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_vehicle_at_rest():
    # forward demand at rest: speed up at the rate limit, no turn
    cmd = condition(np.array([1.0, 0.0]), 0.0, 0.0, 0.0, P)
    assert cmd.u_c == pytest.approx(P.T * P.udot_max) and cmd.r_c == 0.0
    # demand behind at rest: still creeps forward towards u_min (can turn later), finite numbers
    for f in ([-1.0, 0.0], [-1.0, 1e-9], [0.0, 0.0], [-1e-300, 0.0]):
        cmd = condition(np.array(f), 0.0, 0.3, 0.0, P)
        assert all(math.isfinite(x) for x in (cmd.udot_c, cmd.u_c, cmd.r_c, cmd.psi_c))
        assert cmd.u_c == pytest.approx(min(P.u_min, P.T * P.udot_max))
    # with u_min = 0 the chapter's set lets a full stop stand: V = 0, heading held
    cmd = condition(np.array([-10.0, 0.0]), 0.0, 0.3, 0.0, P0)
    assert cmd.u_c == 0.0 and cmd.r_c == 0.0 and cmd.psi_c == pytest.approx(0.3)
    # reaching u_min: a vehicle at rest under a backward pull accelerates until it may turn
    u, psi, r = 0.0, 0.0, 0.0
    speeds = []
    for _ in range(600):
        c = condition(np.array([-0.2, 0.05]), u, psi, r, P)
        u, psi, r = c.u_c, c.psi_c, c.r_c
        speeds.append(u)
    assert abs(wrap_angle(psi - math.atan2(0.05, -0.2))) < 0.05  # turned round towards the pull
    assert max(speeds[:20]) <= 1.01 * P.u_min and u == pytest.approx(P.u_max)


def test_command_batch_matches_scalar():
    f_par, f_perp, u, r = _random_cases(34, n=50)
    psi = np.linspace(-3, 3, 50)
    fp, fq = clamp_force(f_par, f_perp, u, r, P)
    udot, uc, rc, psic = command_from_clamped(fp, fq, u, psi, r, P)
    for i in range(50):
        g = np.array([math.cos(psi[i]) * f_par[i] - math.sin(psi[i]) * f_perp[i],
                      math.sin(psi[i]) * f_par[i] + math.cos(psi[i]) * f_perp[i]])
        c = condition(g, u[i], psi[i], r[i], P)
        assert (c.udot_c, c.u_c, c.r_c) == pytest.approx((udot[i], uc[i], rc[i]), abs=1e-9)
        assert abs(wrap_angle(c.psi_c - psic[i])) < 1e-9




@settings(max_examples=300, deadline=None)
@given(f_par=st.floats(-1e3, 1e3), f_perp=st.floats(-1e3, 1e3),
       u=st.floats(0.0, P.u_max), r=st.floats(-P.r_max, P.r_max), use_min=st.booleans())
def test_hypothesis_clamp_admissible(f_par, f_perp, u, r, use_min):
    p = P if use_min else P0
    fp, fq = clamp_force(f_par, f_perp, u, r, p)
    assert _admissible(np.array(fp), np.array(fq), u, r, p)
