"""The guidance additions used by the scenarios' defaults: the way-point term at the group's
centroid, turn-around decided on the potential force (not the viscous term), parking, and the
subnormal-speed regression of Table 3's radial scaling."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vehicle.guidance.conditioning import clamp_force, condition, envelope, is_admissible, turn_around
from vehicle.guidance.field import total_force_batch, waypoint_reference
from vehicle.guidance.params import GuidanceParams

P = GuidanceParams()
F = P.f
SQUARE = np.array([[0.0, 0.0], [0.0, F], [-F, 0.0], [-F, F]])
WP = SQUARE.mean(axis=0)


def _peers(points):
    n = len(points)
    return np.stack([np.delete(points, i, axis=0) for i in range(n)])


def test_waypoint_reference_is_the_group_centroid():
    ref = waypoint_reference(SQUARE, _peers(SQUARE), P)
    np.testing.assert_allclose(ref, np.broadcast_to(WP, (4, 2)), atol=1e-12)  # all four agree
    # radius 0 is the chapter: the vehicle's own position
    np.testing.assert_array_equal(waypoint_reference(SQUARE, _peers(SQUARE),
                                                     dataclasses.replace(P, waypoint_group_radius=0.0)), SQUARE)
    # a peer beyond the radius, an unknown (NaN) peer and a masked peer do not count
    x = np.array([[0.0, 0.0]])
    peers = np.array([[[10.0, 0.0], [P.waypoint_group_radius + 1.0, 0.0], [np.nan, np.nan], [0.0, 20.0]]])
    ref = waypoint_reference(x, peers, P, peer_valid=np.array([[True, True, True, False]]))
    np.testing.assert_allclose(ref, [[5.0, 0.0]])


def test_square_centred_on_waypoint_feels_no_squeeze():
    _, parts = total_force_batch(SQUARE, np.zeros_like(SQUARE), WP, [], _peers(SQUARE), P)
    assert np.abs(parts.waypoint).max() < 1e-12
    own = dataclasses.replace(P, waypoint_group_radius=0.0)
    _, parts0 = total_force_batch(SQUARE, np.zeros_like(SQUARE), WP, [], _peers(SQUARE), own)
    inward = np.einsum("ik,ik->i", parts0.waypoint, WP - SQUARE)
    assert np.all(inward > 0.5 * P.A_p * F)  # per-vehicle reference squeezes every member inwards


def test_damping_alone_does_not_turn_a_cruising_vehicle_round():
    u = 1.5
    fp, fq = turn_around(-P.damping * u, 0.0, u, P)  # the viscous term only: astern
    assert fp == pytest.approx(-P.damping * u) and fq == 0.0
    fp, fq = turn_around(-P.damping * u - 2 * P.turn_force_min, 0.01, u, P)  # a real pull astern
    assert fq > P.turn_force_min and fp <= 0.0


def test_turn_side_kept_for_a_pull_dead_astern():
    for r in (0.03, -0.03):
        _, fq = turn_around(-1.0, 1e-3, 0.3, P, r_prev=r)
        assert math.copysign(1.0, fq) == math.copysign(1.0, r)
    _, fq = turn_around(-1.0, 0.8, 0.3, P, r_prev=-0.03)  # clearly to starboard: starboard
    assert fq > 0


def test_park_brakes_under_weak_force_and_drives_under_strong():
    u, psi = 0.4, 0.3
    e_par = np.array([math.cos(psi), math.sin(psi)])
    e_perp = np.array([-math.sin(psi), math.cos(psi)])
    weak = 0.5 * P.park_force * (e_par + e_perp) / math.sqrt(2) - P.damping * u * e_par
    cmd = condition(weak, u, psi, 0.0, P)
    assert cmd.u_c == pytest.approx(u - P.T * P.udot_max) and cmd.r_c == 0.0
    strong = 2.0 * P.park_force * e_perp - P.damping * u * e_par
    cmd = condition(strong, u, psi, 0.0, P)
    assert cmd.r_c > 0.0
    rest = condition(np.zeros(2), 0.0, psi, 0.0, P)  # parked stays parked
    assert rest.u_c == 0.0 and rest.r_c == 0.0


def test_subnormal_speed_is_clamped_to_finite_admissible_values():
    # found by hypothesis: |V| = 5e-324 overflowed the radial scale onto the inner circle
    p = dataclasses.replace(P, u_min=0.3)
    fp, fq = clamp_force(5e-324, 0.0, 5e-324, 0.0, p)
    assert np.isfinite(fp) and np.isfinite(fq)
    vp, vq = 5e-324 + p.T * fp, p.T * fq
    assert is_admissible(vp, vq, envelope(5e-324, 0.0, p))
