"""Olfati-Saber's flocking law (IEEE TAC 51(3):401-420, 2006, Algorithm 3; issue 24).

u_i = c1_a sum_j phi_alpha(||q_j - q_i||_s) n_ij + c2_a sum_j a_ij(q) (p_j - p_i)        (alpha)
    + c1_b sum_k phi_beta(||q_hat_k - q_i||_s) n_hat_k + c2_b sum_k b_k(q) (p_hat_k - p_i) (beta)
    - c1_g (q_i - q_r) g(|q_i - q_r|) - c2_g (p_i - p_r)                                  (gamma)   (eq. 59)

with the sigma-norm ||z||_s = (sqrt(1 + eps ||z||^2) - 1)/eps (eq. 8), n_ij = (q_j - q_i)/sqrt(1 +
eps ||q_j - q_i||^2) (eq. 9), the bump rho_h (eq. 10), a_ij = rho_h(||q_j - q_i||_s / r_a) (eq. 11),
phi(z) = ((a + b) sigma_1(z + c) + (a - b))/2, c = |a - b|/sqrt(4ab) (eq. 15), phi_alpha(z) =
rho_h(z/r_a) phi(z - d_a) (eq. 16), phi_beta(z) = rho_h(z/d_b) (sigma_1(z - d_b) - 1) (eq. 56),
b_k = rho_h(||q_hat_k - q_i||_s / d_b) (eq. 58); r_a, d_a, d_b the sigma-norms of r = kappa d, d and
d'. The gamma term's g = 1/sqrt(1 + |q - q_r|^2/L^2) bounds it at c1_g L (L = 0: linear, g = 1).

Beta-agents (Lemma 4) from the obstacles' signed distance d and outward normal n (comms/obstacles.py):
q_hat = q - d n, the closest boundary point, for every shape; p_hat = mu (I - n n^T) p, with
mu = R/(R + d) for a circle (the paper's sphere) and mu = 1 for rectangles, ellipses and walls (the
paper's hyperplane). Inside an obstacle (d <= 0) q_hat is taken at q (no gradient, the velocity
term still removes the normal velocity). Walls (point-mass only): rows [y, a], free side (q - y).a > 0.

This module holds the law's ``force`` (the fleet's entry, :mod:`vehicle.guidance.laws`) and the
numpy oracle :func:`accel_reference` of the compiled kernel ``vehicle.kernels.flocking``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from comms.obstacles import Circle, pack_obstacles
from vehicle import kernels
from vehicle.guidance.laws.base import LawInputs
from vehicle.guidance.laws.flocking_params import FlockingParams
from vehicle.kernels import flocking as kflock
from vehicle.kernels.obstacles import obstacle_array


def sigma_norm(z, eps: float):
    """||z||_s over the last axis (eq. 8)."""
    z = np.asarray(z, dtype=float)
    return (np.sqrt(1.0 + eps * np.sum(z * z, axis=-1)) - 1.0) / eps


def bump(z, h: float):
    """rho_h(z) (eq. 10), elementwise."""
    z = np.asarray(z, dtype=float)
    mid = 0.5 * (1.0 + np.cos(np.pi * (z - h) / (1.0 - h)))
    return np.where(z < 0.0, 0.0, np.where(z < h, 1.0, np.where(z <= 1.0, mid, 0.0)))


def sigma_1(z):
    z = np.asarray(z, dtype=float)
    return z / np.sqrt(1.0 + z * z)


def action(z, a: float, b: float):
    """phi(z) (eq. 15)."""
    c = abs(a - b) / np.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma_1(np.asarray(z, float) + c) + (a - b))


def _sig(length: float, eps: float) -> float:
    return kflock.sigma_norm_of(length, eps)


def _beta(q, p, zv, phat, params: FlockingParams, d: float):
    """c1_b phi_beta n_hat + c2_b b (p_hat - p) for beta-agents at q + zv (..., m)."""
    eps = params.eps
    d_b = _sig(params.obstacle_distance_ratio * d, eps)
    r_b = _sig(params.obstacle_range_ratio * params.obstacle_distance_ratio * d, eps)
    s = np.sqrt(1.0 + eps * np.sum(zv * zv, axis=-1))
    sig = (s - 1.0) / eps                                              # eq. 8
    rho = np.where(sig < r_b, bump(sig / d_b, params.h_beta), 0.0)     # b_k (eq. 58), r' (eq. 57)
    phi_b = rho * (sigma_1(sig - d_b) - 1.0)                           # eq. 56
    return (params.c1_beta * phi_b[..., None] * zv / s[..., None]
            + params.c2_beta * rho[..., None] * (phat - p))


def accel_reference(q, p, Q, P, valid, obstacles, walls, q_r, p_r, params: FlockingParams, d: float):
    """The readable numpy Algorithm 3 for N agents: q, p (N, m); their neighbours Q, P (N, M, m)
    where ``valid`` (N, M); obstacles (2-D shapes, m = 2 only); walls (W, 2m); q_r, p_r (m,) or None
    (no gamma term). Returns (u (N, m), parts (4, N, m): alpha gradient, alpha consensus, beta,
    gamma, each times its gain)."""
    q = np.asarray(q, float)
    p = np.asarray(p, float)
    Q = np.asarray(Q, float)
    P = np.asarray(P, float)
    n, m = q.shape
    eps = params.eps
    r_a = _sig(params.range_ratio * d, eps)
    d_a = _sig(d, eps)
    # alpha
    z = Q - q[:, None, :]                                              # q_j - q_i
    s = np.sqrt(1.0 + eps * np.sum(z * z, axis=-1))
    sig = (s - 1.0) / eps                                              # eq. 8
    near = np.asarray(valid, bool) & (sig / r_a < 1.0)
    rho = np.where(near, bump(sig / r_a, params.h_alpha), 0.0)         # a_ij (eq. 11)
    ph = rho * action(sig - d_a, params.a, params.b)                   # phi_alpha (eq. 16)
    grad = params.c1_alpha * np.sum(ph[..., None] * z / s[..., None], axis=1)
    cons = params.c2_alpha * np.sum(rho[..., None] * (P - p[:, None, :]), axis=1)
    # beta
    beta = np.zeros_like(q)
    obs = list(obstacles)
    if m == 2 and len(obs):
        dist, nrm = pack_obstacles(obs).distance_normal(q)             # (N, K), (N, K, 2)
        radius = np.array([o.radius if isinstance(o, Circle) else np.nan for o in obs])
        mu = np.where(np.isfinite(radius) & (dist > 0), radius / (np.nan_to_num(radius) + dist), 1.0)
        pn = np.sum(p[:, None, :] * nrm, axis=-1)
        phat = mu[..., None] * (p[:, None, :] - pn[..., None] * nrm)
        zv = -np.maximum(dist, 0.0)[..., None] * nrm
        beta = beta + np.sum(_beta(q[:, None, :], p[:, None, :], zv, phat, params, d), axis=1)
    walls = np.asarray(walls, float).reshape(-1, 2 * m)
    if walls.shape[0]:
        y, a = walls[:, :m], walls[:, m:]
        dist = np.sum((q[:, None, :] - y) * a, axis=-1)                # (N, W)
        pn = np.sum(p[:, None, :] * a, axis=-1)
        zv = -np.maximum(dist, 0.0)[..., None] * a
        phat = p[:, None, :] - pn[..., None] * a
        beta = beta + np.sum(_beta(q[:, None, :], p[:, None, :], zv, phat, params, d), axis=1)
    # gamma
    if q_r is None:
        gamma = np.zeros_like(q)
    else:
        e = q - np.asarray(q_r, float)
        L = params.gamma_saturation_m
        g = 1.0 / np.sqrt(1.0 + np.sum(e * e, axis=-1) / (L * L)) if L > 0 else np.ones(n)
        gamma = -params.c1_gamma * g[:, None] * e - params.c2_gamma * (p - np.asarray(p_r, float))
    parts = np.stack([grad, cons, beta, gamma])
    return parts[0] + parts[1] + parts[2] + parts[3], parts


# ----------------------------------------------------------------------------------------------
# the compiled entries

_PACK: dict = {}
_NO_WALLS = {m: np.zeros((0, 2 * m)) for m in (2, 3)}
_NO_OBS = np.zeros((0, 8))


def packed_params(params: FlockingParams, d: float) -> np.ndarray:
    key = (id(params), float(d))
    hit = _PACK.get(key)
    if hit is not None and hit[0] is params:
        return hit[1]
    if len(_PACK) > 64:
        _PACK.clear()
    arr = kflock.pack_params(params, d)
    _PACK[key] = (params, arr)
    return arr


def _obstacle_rows(obstacles) -> np.ndarray:
    """Packed obstacle rows (cached on the obstacles' identities by ``obstacle_array``)."""
    return obstacle_array(obstacles) if len(obstacles) else _NO_OBS


def accel_one(q, p, Q, P, obstacles, q_r, p_r, params: FlockingParams, d: float, walls=None):
    """(u (m,), parts (4, m)) at one agent among neighbours Q, P (M, m): the compiled kernel, or
    the oracle with AUVFLEET_KERNELS=numpy."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    p = np.ascontiguousarray(p, dtype=np.float64)
    m = q.shape[0]
    Q = np.ascontiguousarray(np.asarray(Q, dtype=np.float64).reshape(-1, m))
    P = np.ascontiguousarray(np.asarray(P, dtype=np.float64).reshape(-1, m))
    w = _NO_WALLS[m] if walls is None else np.ascontiguousarray(np.asarray(walls, np.float64).reshape(-1, 2 * m))
    has_g = q_r is not None
    qr = np.zeros(m) if q_r is None else np.ascontiguousarray(q_r, dtype=np.float64)
    pr = np.zeros(m) if p_r is None else np.ascontiguousarray(p_r, dtype=np.float64)
    if kernels.compiled():
        return kflock.agent_accel(q, p, Q, P, -1, _obstacle_rows(obstacles), w, qr, pr, has_g,
                                  packed_params(params, d))
    u, parts = accel_reference(q[None], p[None], Q[None], P[None], np.ones((1, Q.shape[0]), bool),
                               list(obstacles), w, qr if has_g else None, pr, params, d)
    return u[0], parts[:, 0]


def group_accel(Q, P, obstacles, q_r, p_r, params: FlockingParams, d: float, walls=None):
    """u (N, m) of N point-mass agents, each against all others (sec. VIII), through the same
    kernel as the fleet (or the oracle with AUVFLEET_KERNELS=numpy)."""
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    P = np.ascontiguousarray(P, dtype=np.float64)
    n, m = Q.shape
    w = _NO_WALLS[m] if walls is None else np.ascontiguousarray(np.asarray(walls, np.float64).reshape(-1, 2 * m))
    has_g = q_r is not None
    qr = np.zeros(m) if q_r is None else np.ascontiguousarray(q_r, dtype=np.float64)
    pr = np.zeros(m) if p_r is None else np.ascontiguousarray(p_r, dtype=np.float64)
    if kernels.compiled():
        return kflock.group_accel(Q, P, _obstacle_rows(obstacles), w, qr, pr, has_g,
                                  packed_params(params, d))
    valid = ~np.eye(n, dtype=bool)
    u, _ = accel_reference(Q, P, np.broadcast_to(Q, (n, n, m)), np.broadcast_to(P, (n, n, m)), valid,
                           list(obstacles), w, qr if has_g else None, pr, params, d)
    return u


def force(inputs: LawInputs, state: Any, blocks: Any) -> tuple[np.ndarray, Any]:
    """Algorithm 3 at the own estimate, from the believed peer positions and velocities, the sensed
    obstacles and the way-point as a static gamma-agent (p_r = 0). No state."""
    g = blocks.guidance
    u, _ = accel_one(inputs.position, inputs.velocity, inputs.peers.positions(),
                     inputs.peers.velocities(), inputs.obstacles, inputs.waypoint,
                     None if inputs.waypoint is None else _ZERO2, blocks.flocking, g.f)
    return u, None


_ZERO2 = np.zeros(2)
