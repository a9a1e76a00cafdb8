"""Compiled Olfati-Saber flocking (IEEE TAC 51(3) 2006, Algorithm 3; issue 24), any dimension m.

Oracle: ``vehicle.guidance.laws.flocking.accel_reference`` (vectorized numpy); the kernel repeats its
arithmetic one agent and one neighbour at a time (tests/test_flocking_kernel.py: 1e-12 relative).
The fleet (one vehicle, its believed peers, m = 2) and the point-mass double integrators of the
paper's sec. VIII (every agent against all others, m = 2 or 3) call the SAME function,
:func:`agent_accel_into`.

Parameters are packed once per (FlockingParams, d) into a float array (:func:`pack_params`, indices
``F_*``). Obstacles are the packed 2-D rows of ``vehicle.kernels.obstacles`` (used when m = 2);
walls are rows ``[y (m), a (m)]``: the hyperplane through y with unit normal a (the free side is
``(q - y) . a > 0``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from vehicle.kernels.obstacles import KIND_CIRCLE, obstacle_dn

F_EPS = 0
F_A = 1
F_B = 2
F_C = 3          # c = |a - b| / sqrt(4 a b) (eq. 15)
F_H_ALPHA = 4
F_H_BETA = 5
F_R_ALPHA = 6    # ||r||_sigma
F_D_ALPHA = 7    # ||d||_sigma
F_D_BETA = 8     # ||d'||_sigma
F_R_BETA = 9     # ||r'||_sigma
F_C1A = 10
F_C2A = 11
F_C1B = 12
F_C2B = 13
F_C1G = 14
F_C2G = 15
F_GAMMA_L = 16   # 0: linear gamma term
N_FPARAMS = 17

# rows of the parts array: the four terms of eq. (59), each already times its gain
PART_ALPHA_GRADIENT, PART_ALPHA_CONSENSUS, PART_BETA, PART_GAMMA = range(4)


def sigma_norm_of(length: float, eps: float) -> float:
    """||z||_sigma of a vector of Euclidean length ``length`` (eq. 8)."""
    return (math.sqrt(1.0 + eps * length * length) - 1.0) / eps


def pack_params(params, d: float) -> np.ndarray:
    """FlockingParams and the desired distance d (m) -> float array (N_FPARAMS,)."""
    p = np.zeros(N_FPARAMS)
    eps = params.eps
    p[F_EPS] = eps
    p[F_A], p[F_B] = params.a, params.b
    p[F_C] = abs(params.a - params.b) / math.sqrt(4.0 * params.a * params.b)
    p[F_H_ALPHA], p[F_H_BETA] = params.h_alpha, params.h_beta
    r = params.range_ratio * d
    d_prime = params.obstacle_distance_ratio * d
    p[F_R_ALPHA] = sigma_norm_of(r, eps)
    p[F_D_ALPHA] = sigma_norm_of(d, eps)
    p[F_D_BETA] = sigma_norm_of(d_prime, eps)
    p[F_R_BETA] = sigma_norm_of(params.obstacle_range_ratio * d_prime, eps)
    p[F_C1A], p[F_C2A] = params.c1_alpha, params.c2_alpha
    p[F_C1B], p[F_C2B] = params.c1_beta, params.c2_beta
    p[F_C1G], p[F_C2G] = params.c1_gamma, params.c2_gamma
    p[F_GAMMA_L] = params.gamma_saturation_m
    return p


@njit(cache=True)
def bump(z, h):
    """rho_h(z): 1 on [0, h), (1 + cos(pi (z - h)/(1 - h)))/2 on [h, 1], 0 beyond (eq. 10)."""
    if z < 0.0:
        return 0.0
    if z < h:
        return 1.0
    if z <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))
    return 0.0


@njit(cache=True)
def sigma_1(z):
    """sigma_1(z) = z / sqrt(1 + z^2) (eq. 15)."""
    return z / math.sqrt(1.0 + z * z)


@njit(cache=True)
def action(z, a, b, c):
    """phi(z) = ((a + b) sigma_1(z + c) + (a - b)) / 2 (eq. 15)."""
    return 0.5 * ((a + b) * sigma_1(z + c) + (a - b))


@njit(cache=True)
def _beta_into(q, p, zv, phat, prm, out):
    """One beta-agent at q + zv with velocity phat: adds c1 phi_beta n_hat + c2 b (phat - p) to out
    (eqs. 56-59). zv = q_hat - q; zero inside an obstacle (only the velocity term then acts)."""
    m = q.shape[0]
    eps = prm[F_EPS]
    sq = 0.0
    for k in range(m):
        sq += zv[k] * zv[k]
    s = math.sqrt(1.0 + eps * sq)
    sig = (s - 1.0) / eps                                   # eq. 8
    if sig >= prm[F_R_BETA]:                                # outside r' (eq. 57)
        return
    d_beta = prm[F_D_BETA]
    rho = bump(sig / d_beta, prm[F_H_BETA])                 # b_ik (eq. 58)
    if rho == 0.0:
        return
    phi_b = rho * (sigma_1(sig - d_beta) - 1.0)             # phi_beta (eq. 56)
    c1, c2 = prm[F_C1B], prm[F_C2B]
    for k in range(m):
        out[k] += c1 * phi_b * zv[k] / s + c2 * rho * (phat[k] - p[k])


@njit(cache=True)
def agent_accel_into(q, p, Q, P, skip, obs, walls, qr, pr, has_gamma, prm, parts):
    """u_i of Algorithm 3 at agent (q, p) (m,) among neighbours Q, P (M, m) (row ``skip`` ignored,
    -1 for none): fills ``parts`` (4, m) with the gradient and consensus alpha terms, the beta
    terms of the obstacles (m = 2) and walls, and the gamma term (if ``has_gamma``)."""
    m = q.shape[0]
    for r in range(4):
        for k in range(m):
            parts[r, k] = 0.0
    eps = prm[F_EPS]
    a, b, c = prm[F_A], prm[F_B], prm[F_C]
    h_a, r_a, d_a = prm[F_H_ALPHA], prm[F_R_ALPHA], prm[F_D_ALPHA]
    # --- alpha-agents: sum_j phi_alpha(||q_j - q_i||_s) n_ij and sum_j a_ij (p_j - p_i) (eq. 23)
    for j in range(Q.shape[0]):
        if j == skip:
            continue
        sq = 0.0
        for k in range(m):
            dz = Q[j, k] - q[k]
            sq += dz * dz
        s = math.sqrt(1.0 + eps * sq)
        sig = (s - 1.0) / eps                               # eq. 8
        x = sig / r_a
        if x >= 1.0:
            continue                                        # not a neighbour (|q_j - q_i| >= r)
        rho = bump(x, h_a)                                  # a_ij (eq. 11)
        ph = rho * action(sig - d_a, a, b, c)               # phi_alpha (eq. 16)
        for k in range(m):
            parts[0, k] += ph * (Q[j, k] - q[k]) / s        # n_ij = sigma_eps(q_j - q_i) (eq. 9)
            parts[1, k] += rho * (P[j, k] - p[k])
    for k in range(m):
        parts[0, k] *= prm[F_C1A]
        parts[1, k] *= prm[F_C2A]
    # --- beta-agents: projections of the agent onto each obstacle (Lemma 4)
    zv = np.empty(m)
    phat = np.empty(m)
    beta = np.zeros(m)
    if m == 2:
        for kk in range(obs.shape[0]):
            d, nx, ny = obstacle_dn(q[0], q[1], obs[kk])
            pn = p[0] * nx + p[1] * ny
            mu = 1.0                                        # a wall / flat face: p_hat = P p
            if int(obs[kk, 0]) == KIND_CIRCLE and d > 0.0:
                mu = obs[kk, 3] / (obs[kk, 3] + d)          # a sphere: mu = R / |q - y_k|
            dd = d if d > 0.0 else 0.0
            zv[0], zv[1] = -dd * nx, -dd * ny               # q_hat - q = -d n (closest boundary point)
            phat[0], phat[1] = mu * (p[0] - pn * nx), mu * (p[1] - pn * ny)
            _beta_into(q, p, zv, phat, prm, beta)
    for w in range(walls.shape[0]):
        d = 0.0
        pn = 0.0
        for k in range(m):
            d += (q[k] - walls[w, k]) * walls[w, m + k]
            pn += p[k] * walls[w, m + k]
        dd = d if d > 0.0 else 0.0
        for k in range(m):
            zv[k] = -dd * walls[w, m + k]                   # q_hat = P q + (I - P) y_k
            phat[k] = p[k] - pn * walls[w, m + k]           # p_hat = P p
        _beta_into(q, p, zv, phat, prm, beta)
    for k in range(m):
        parts[2, k] = beta[k]
    # --- gamma-agent: -c1 (q - q_r) (bounded beyond L) - c2 (p - p_r)
    if has_gamma:
        L = prm[F_GAMMA_L]
        sq = 0.0
        for k in range(m):
            sq += (q[k] - qr[k]) ** 2
        g = 1.0 / math.sqrt(1.0 + sq / (L * L)) if L > 0.0 else 1.0
        for k in range(m):
            parts[3, k] = -prm[F_C1G] * g * (q[k] - qr[k]) - prm[F_C2G] * (p[k] - pr[k])


@njit(cache=True)
def agent_accel(q, p, Q, P, skip, obs, walls, qr, pr, has_gamma, prm):
    """(u (m,), parts (4, m)) of one agent (see :func:`agent_accel_into`)."""
    m = q.shape[0]
    parts = np.empty((4, m))
    agent_accel_into(q, p, Q, P, skip, obs, walls, qr, pr, has_gamma, prm, parts)
    u = np.zeros(m)
    for r in range(4):
        for k in range(m):
            u[k] += parts[r, k]
    return u, parts


@njit(cache=True)
def group_accel(Q, P, obs, walls, qr, pr, has_gamma, prm):
    """u (N, m) of N agents, each against all the others (the point-mass setting of sec. VIII),
    through :func:`agent_accel_into` (the fleet's kernel)."""
    n, m = Q.shape
    U = np.zeros((n, m))
    parts = np.empty((4, m))
    for i in range(n):
        agent_accel_into(Q[i], P[i], Q, P, i, obs, walls, qr, pr, has_gamma, prm, parts)
        for r in range(4):
            for k in range(m):
                U[i, k] += parts[r, k]
    return U
