"""Potential contour generators p(d) of sec. 2.3 and their forces (decentralized control functions).

Each feature contributes ``P_i(x) = p_i(d_i(x))`` and the force ``-grad P_i = -p_i'(d_i) n_i``
(eqs. 17-21). Forces are accelerations (m/s^2). All functions broadcast over arrays.

Decisions on the chapter's errata (one line each):
- Obstacle, eqs. 6-7: below the distance d_s where |p_o'| reaches ``a_max`` (and for d <= 0, inside
  the obstacle) the potential continues linearly with slope -a_max, so the force is a_max along n.
- Way-point, eqs. 8-10/21: |force| = min(A_p d, A_0) (``max`` in eq. 10 and ``A_c`` in eq. 21 are typos).
- Cell vertex, eqs. 11-16: p_c(d) = -A_c d_c exp(1/2 - d^2/(2 d_c^2)), so the peak attraction is
  exactly A_c at d = d_c (the printed exp(1 - ...) peaks at A_c e^(1/2)).
"""
from __future__ import annotations

import numpy as np
from scipy.special import lambertw


def saturation_distance(A: float, a_max: float) -> float:
    """Distance d_s > 0 with A/d_s^2 exp(A/d_s) = a_max (the magnitude of eq. 7 equals its cap).

    With s = A/d: s^2 e^s = A a_max, so s = 2 W(sqrt(A a_max)/2) (Lambert W, principal branch).
    """
    if not (A > 0.0 and a_max > 0.0):
        raise ValueError(f"saturation needs A > 0 and a_max > 0, got A={A!r}, a_max={a_max!r}")
    s = 2.0 * float(np.real(lambertw(0.5 * np.sqrt(A * a_max))))
    return A / s


def _saturated_branches(d, A: float, a_max: float):
    d = np.asarray(d, dtype=float)
    d_s = saturation_distance(A, a_max)
    far = d > d_s
    d_far = np.where(far, d, d_s)
    return d, d_s, far, d_far


def obstacle_potential(d, A: float, a_max: float):
    """p_o(d) = exp(A/d) - 1 (eq. 6) for d > d_s; linear continuation with slope -a_max below."""
    d, d_s, far, d_far = _saturated_branches(d, A, a_max)
    p_far = np.expm1(A / d_far)  # eq. 6
    p_sat = np.expm1(A / d_s) + a_max * (d_s - d)
    return np.where(far, p_far, p_sat)


def obstacle_magnitude(d, A: float, a_max: float):
    """a_o(d) = -p_o'(d) = A/d^2 exp(A/d) (eq. 7), capped at a_max (reached at d_s, kept inside)."""
    d, d_s, far, d_far = _saturated_branches(d, A, a_max)
    s = A / d_far
    return np.where(far, s / d_far * np.exp(s), a_max)  # eq. 7


def obstacle_force(d, n, A: float, a_max: float):
    """Repulsive force a_o(d) n (eq. 21, first sum); d (...,), n (..., 2) -> (..., 2)."""
    return obstacle_magnitude(d, A, a_max)[..., None] * np.asarray(n, dtype=float)


def waypoint_potential(d, A_p: float, A_0: float):
    """p_w(d) of eq. 8: A_p d^2/2 inside d_0 = A_0/A_p, A_0 (d - d_0) + A_0^2/(2 A_p) beyond."""
    d = np.asarray(d, dtype=float)
    d_0 = A_0 / A_p
    p_0 = A_0 * A_0 / (2.0 * A_p)  # eq. 8
    return np.where(d <= d_0, 0.5 * A_p * d * d, A_0 * (d - d_0) + p_0)


def waypoint_magnitude(d, A_p: float, A_0: float):
    """|force| = p_w'(d) = min(A_p d, A_0) (eq. 10 corrected)."""
    return np.minimum(A_p * np.asarray(d, dtype=float), A_0)


def waypoint_force(x, w, A_p: float, A_0: float):
    """Attraction towards the way-point w: min(A_p d, A_0) (w - x)/|w - x| (eq. 21, second term).

    Written as A_p (w - x) inside d_0 and A_0 (w - x)/d beyond, so it is exactly 0 at w.
    """
    delta = np.asarray(w, dtype=float) - np.asarray(x, dtype=float)
    d = np.hypot(delta[..., 0], delta[..., 1])
    proportional = A_p * d <= A_0
    scale = np.where(proportional, A_p, A_0 / np.where(proportional, 1.0, d))
    return scale[..., None] * delta


def vertex_potential(d, A_c: float, d_c: float):
    """p_c(d) = -A_c d_c exp(1/2 - d^2/(2 d_c^2)) (eq. 11 renormalized, peak slope A_c at d_c)."""
    d = np.asarray(d, dtype=float)
    return -A_c * d_c * np.exp(0.5 - d * d / (2.0 * d_c * d_c))


def vertex_magnitude(d, A_c: float, d_c: float):
    """p_c'(d) = (A_c/d_c) d exp(1/2 - d^2/(2 d_c^2)) (eq. 12 renormalized); equals A_c at d_c (eq. 16)."""
    d = np.asarray(d, dtype=float)
    return A_c / d_c * d * np.exp(0.5 - d * d / (2.0 * d_c * d_c))


def vertex_force(x, v, A_c: float, d_c: float):
    """Attraction towards vertex v: (A_c/d_c) exp(1/2 - d^2/(2 d_c^2)) (v - x) (eq. 21, third sum).

    No division by d, so it is exactly 0 at the vertex. x and v broadcast (..., 2).
    """
    delta = np.asarray(v, dtype=float) - np.asarray(x, dtype=float)
    d2 = delta[..., 0] ** 2 + delta[..., 1] ** 2
    gain = A_c / d_c * np.exp(0.5 - d2 / (2.0 * d_c * d_c))
    return gain[..., None] * delta
