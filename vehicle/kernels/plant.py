"""Compiled NPS AUV II plant: the 6-DOF derivative (eqs. 31-40) and RK4 with sub-steps.

The same arithmetic as the numpy reference ``vehicle.dynamics.derivative`` (the oracle, see
``tests/test_kernels_plant.py``), written as scalar loops over one state so that a batch of sigma
points costs no temporaries:

    F = C_e (e (x) e) + X_prop + F_crossflow + F_restoring,   nu_dot = M^-1 F,

with the bilinear terms of eqs. 31-36 as the non-zero entries of ``C_e`` (a list of
``(i, j, row, coefficient)``), the cross-flow integrals by the same Gauss-Legendre nodes, and the
Euler zyx kinematics. Every constant comes from one float64 array built once per ``AUVParams``
(:func:`pack`, cached as ``AUVParams.packed``); no Python object crosses into compiled code.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from comms.ocean import current_kernel as ck

# -- layout of the packed parameter array --------------------------------------------------------
_K = 0            # Gauss-Legendre nodes of the cross-flow integrals
_PROP = 1         # rho/2 L^2 C_d0 (eq. 38)
_K2 = 2           # k_prop^2
_EPS_A = 3        # C_t1 k_prop^2 (eq. 40)
_EPS_INV_D = 4    # 1 / (sqrt(C_t1 + 1) - 1) (eq. 39)
_CMIN = 5         # |cos theta| floor
_CDY = 6          # rho/2 C_dy h
_CDZ = 7          # rho/2 C_dz b
_NTERMS = 8       # number of non-zero bilinear terms (grouped by force row)
_OFF_XK = 9       # offsets of the node positions, weights and bilinear terms
_OFF_WK = 10
_OFF_TERMS = 11   # terms: (i, j, coefficient) with i, j stored as int64 bit patterns
_ROWS = 12        # 7 entries 12..18: start of each force row's terms (relative), then the end
_MINV = 20        # 6x6 inverse mass matrix, row-major
_G = 56           # 3x6 restoring-force matrix, row-major
_HEADER = 74


def pack(params) -> np.ndarray:
    """All constants of the derivative of ``params`` (an ``AUVParams``) in one read-only float64 array."""
    c = params.consts
    K = int(c.K)
    C = np.asarray(c.C_e)                                   # (144, 6)
    nz = np.argwhere(C.T != 0.0)                            # (force row, flat pair index), by row
    terms = np.empty((len(nz), 3))
    for t, (row, ij) in enumerate(nz):
        terms[t] = (ij // 12, ij % 12, C[ij, row])
    starts = np.searchsorted(nz[:, 0], np.arange(7))
    off_xk = _HEADER
    off_wk = off_xk + K
    off_terms = off_wk + K
    pk = np.zeros(off_terms + terms.size)
    pk[_K] = K
    pk[_PROP] = c.prop_gain
    pk[_K2] = c.k2
    pk[_EPS_A] = c.eps_a
    pk[_EPS_INV_D] = c.eps_inv_d
    pk[_CMIN] = c.cmin
    pk[_CDY] = c.num_cf[0, 0]
    pk[_CDZ] = c.num_cf[K, 0]
    pk[_NTERMS] = len(nz)
    pk[_ROWS:_ROWS + 7] = starts
    pk[_OFF_XK], pk[_OFF_WK], pk[_OFF_TERMS] = off_xk, off_wk, off_terms
    pk[_MINV:_MINV + 36] = np.ascontiguousarray(c.MinvT.T).ravel()
    pk[_G:_G + 18] = np.asarray(c.G).ravel()
    pk[off_xk:off_wk] = c.xk
    pk[off_wk:off_terms] = c.wk
    pk[off_terms:] = terms.ravel()
    idx = pk[off_terms:].view(np.int64).reshape(-1, 3)     # the pair indices as int64 bit patterns
    idx[:, 0] = terms[:, 0].astype(np.int64)
    idx[:, 1] = terms[:, 1].astype(np.int64)
    pk.setflags(write=False)
    return pk


@njit(cache=True, nogil=True)
def deriv_into(x, u, pk, out):
    """``out[:] = xdot(x, u)``: ``x`` (12,), ``u`` (5,) ``[d_r, d_s, n, d_bp, d_bs]``, ``pk`` from :func:`pack`."""
    e = np.empty(12)
    F = np.empty(6)
    _deriv(x, u, pk, out, e, F)


@njit(cache=True, nogil=True, inline="always")
def _deriv(x, u, pk, out, e, F):
    """:func:`deriv_into` with scratch ``e`` (12,) and ``F`` (6,) supplied."""
    uu = x[0]
    vv = x[1]
    ww = x[2]
    pp = x[3]
    q = x[4]
    r = x[5]
    ds = u[1]
    n = u[2]
    # feature vector e (vehicle.dynamics module docstring)
    for i in range(6):
        e[i] = x[i]
    e[6] = uu * u[0]
    e[7] = uu * u[1]
    e[8] = uu * u[3]
    e[9] = uu * u[4]
    au = abs(uu)
    sgn = 1.0 if n > 0.0 else (-1.0 if n < 0.0 else (0.0 if n == 0.0 else n))
    # u eps(n), eqs. 39-40, finite and continuous at u = 0
    eps_u = sgn * (math.sqrt(pk[_EPS_A] * n * n + uu * uu) - au) * pk[_EPS_INV_D] - uu
    e[10] = eps_u
    e[11] = eps_u * ds
    # bilinear terms of eqs. 31-36 and the rigid-body Coriolis terms
    o = int(pk[_OFF_TERMS])
    pki = pk.view(np.int64)              # term t: pair indices (int64 bits) at o + 3t, o + 3t + 1
    for row in range(6):
        acc = 0.0
        for t in range(int(pk[_ROWS + row]), int(pk[_ROWS + row + 1])):
            b = o + 3 * t
            acc += (e[pki[b]] * e[pki[b + 1]]) * pk[b + 2]
        F[row] = acc
    # eq. 38: rho/2 L^2 u^2 X_prop = rho/2 L^2 C_d0 (0.012^2 n|n| - u|u|)
    F[0] += pk[_PROP] * (pk[_K2] * n * abs(n) - uu * au)
    # cross-flow drag, eqs. 32-37 (Gauss-Legendre quadrature over the hull)
    K = int(pk[_K])
    oxk = int(pk[_OFF_XK])
    owk = int(pk[_OFF_WK])
    cdy = pk[_CDY]
    cdz = pk[_CDZ]
    fy = 0.0
    fz = 0.0
    fm = 0.0
    fn = 0.0
    for k in range(K):
        xk = pk[oxk + k]
        wk = pk[owk + k]
        vl = vv + xk * r                 # local cross-flow (eq. 37)
        wl = ww + (-xk) * q
        vl2 = vl * vl
        wl2 = wl * wl
        D = (vl2 * cdy + wl2 * cdz) / (math.sqrt(vl2 + wl2) + 1e-12)
        a = vl * D
        c = wl * D
        fy += a * (-wk)                  # Y = -int D (v + x r) dx
        fz += c * (-wk)                  # Z = -int D (w - x q) dx
        fm += c * (wk * xk)              # M = +int D (w - x q) x dx
        fn += a * (-wk * xk)             # N = -int D (v + x r) x dx
    F[1] += fy
    F[2] += fz
    F[4] += fm
    F[5] += fn
    # restoring forces and moments
    sphi = math.sin(x[9])
    sth = math.sin(x[10])
    spsi = math.sin(x[11])
    cphi = math.cos(x[9])
    cth = math.cos(x[10])
    cpsi = math.cos(x[11])
    g0 = sth
    g1 = cth * sphi
    g2 = cth * cphi
    for j in range(6):
        F[j] += g0 * pk[_G + j] + g1 * pk[_G + 6 + j] + g2 * pk[_G + 12 + j]
    # M nu_dot = F
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += F[j] * pk[_MINV + 6 * i + j]
        out[i] = s
    # kinematics, Euler zyx: position rates R(phi, theta, psi) [u v w] as three plane rotations
    a1 = vv * cphi - ww * sphi
    a2 = vv * sphi + ww * cphi
    b0 = uu * cth + a2 * sth
    out[6] = b0 * cpsi - a1 * spsi
    out[7] = b0 * spsi + a1 * cpsi
    out[8] = a2 * cth - uu * sth
    # Euler-angle rates, |cos theta| floored to keep them finite near theta = +-90 deg
    t1 = q * sphi + r * cphi
    cmin = pk[_CMIN]
    cth_g = max(cth, cmin) if cth >= 0.0 else min(cth, -cmin)
    out[9] = pp + t1 * (sth / cth_g)
    out[10] = q * cphi - r * sphi
    out[11] = t1 / cth_g


@njit(cache=True, nogil=True)
def derivative_batch(X, U, pk):
    """``xdot`` of every row of ``X`` (N, 12); ``U`` (N, 5) or (1, 5) (one input row for all)."""
    N = X.shape[0]
    out = np.empty((N, 12))
    one = U.shape[0] == 1
    for i in range(N):
        deriv_into(X[i], U[0] if one else U[i], pk, out[i])
    return out


@njit(cache=True, nogil=True)
def _rk4_row(x, u, h, substeps, pk, out, k1, k2, k3, k4, tmp):
    """RK4 of one state over ``substeps`` steps of ``h`` (the numpy reference's arithmetic)."""
    e = np.empty(12)
    F = np.empty(6)
    h2 = 0.5 * h
    h6 = h / 6.0
    for i in range(12):
        out[i] = x[i]
    for _ in range(substeps):
        _deriv(out, u, pk, k1, e, F)
        for i in range(12):
            tmp[i] = out[i] + h2 * k1[i]
        _deriv(tmp, u, pk, k2, e, F)
        for i in range(12):
            tmp[i] = out[i] + h2 * k2[i]
        _deriv(tmp, u, pk, k3, e, F)
        for i in range(12):
            tmp[i] = out[i] + h * k3[i]
        _deriv(tmp, u, pk, k4, e, F)
        for i in range(12):
            out[i] = out[i] + h6 * ((k1[i] + 2.0 * (k2[i] + k3[i])) + k4[i])


@njit(cache=True, nogil=True)
def rk4(x, u, dt, substeps, pk):
    """One state ``x`` (12,) advanced by ``dt`` in ``substeps`` RK4 steps, ``u`` (5,) held."""
    out = np.empty(12)
    w = np.empty((5, 12))
    _rk4_row(x, u, dt / substeps, substeps, pk, out, w[0], w[1], w[2], w[3], w[4])
    return out


@njit(cache=True, nogil=True)
def rk4_batch(X, U, dt, substeps, pk):
    """Every row of ``X`` (N, 12) advanced by ``dt`` in ``substeps`` RK4 steps; ``U`` (N, 5) or (1, 5)."""
    N = X.shape[0]
    out = np.empty((N, 12))
    w = np.empty((5, 12))
    one = U.shape[0] == 1
    h = dt / substeps
    for i in range(N):
        _rk4_row(X[i], U[0] if one else U[i], h, substeps, pk, out[i], w[0], w[1], w[2], w[3], w[4])
    return out


# -- a batch held in columns (12, N): the per-point arithmetic of ``_deriv``, vectorized across points
@njit(cache=True, nogil=True)
def _deriv_cols(S, u, pk, out, e, F, w4, trig):
    """``out[:, p] = xdot(S[:, p], u)`` for every column ``p`` of ``S`` (12, N), one input ``u`` (5,).

    Every point sees exactly the operations of :func:`_deriv` in the same order (so the results are
    the same bits); the loops over points are innermost, which lets LLVM use SIMD across them.
    Scratch: ``e`` (12, N), ``F`` (6, N), ``w4`` (4, N), ``trig`` (6, N)."""
    N = S.shape[1]
    ds = u[1]
    n = u[2]
    sgn = 1.0 if n > 0.0 else (-1.0 if n < 0.0 else (0.0 if n == 0.0 else n))
    eps_a = pk[_EPS_A]
    eps_d = pk[_EPS_INV_D]
    for i in range(6):
        for p in range(N):
            e[i, p] = S[i, p]
    for p in range(N):
        uu = S[0, p]
        e[6, p] = uu * u[0]
        e[7, p] = uu * u[1]
        e[8, p] = uu * u[3]
        e[9, p] = uu * u[4]
        eps_u = sgn * (math.sqrt(eps_a * n * n + uu * uu) - abs(uu)) * eps_d - uu
        e[10, p] = eps_u
        e[11, p] = eps_u * ds
    o = int(pk[_OFF_TERMS])
    pki = pk.view(np.int64)
    for row in range(6):
        for p in range(N):
            F[row, p] = 0.0
        for t in range(int(pk[_ROWS + row]), int(pk[_ROWS + row + 1])):
            b = o + 3 * t
            i = pki[b]
            j = pki[b + 1]
            c = pk[b + 2]
            for p in range(N):
                F[row, p] += (e[i, p] * e[j, p]) * c
    prop = pk[_PROP]
    k2nn = pk[_K2] * n * abs(n)
    for p in range(N):
        uu = S[0, p]
        F[0, p] += prop * (k2nn - uu * abs(uu))
    K = int(pk[_K])
    oxk = int(pk[_OFF_XK])
    owk = int(pk[_OFF_WK])
    cdy = pk[_CDY]
    cdz = pk[_CDZ]
    for p in range(N):
        for r in range(4):
            w4[r, p] = 0.0
    for k in range(K):
        xk = pk[oxk + k]
        wk = pk[owk + k]
        nxk = -xk
        nwk = -wk
        wkxk = wk * xk
        nwkxk = -wk * xk
        for p in range(N):
            vl = S[1, p] + xk * S[5, p]
            wl = S[2, p] + nxk * S[4, p]
            vl2 = vl * vl
            wl2 = wl * wl
            D = (vl2 * cdy + wl2 * cdz) / (math.sqrt(vl2 + wl2) + 1e-12)
            a = vl * D
            c = wl * D
            w4[0, p] += a * nwk
            w4[1, p] += c * nwk
            w4[2, p] += c * wkxk
            w4[3, p] += a * nwkxk
    for p in range(N):
        F[1, p] += w4[0, p]
        F[2, p] += w4[1, p]
        F[4, p] += w4[2, p]
        F[5, p] += w4[3, p]
    for p in range(N):
        trig[0, p] = math.sin(S[9, p])
        trig[1, p] = math.sin(S[10, p])
        trig[2, p] = math.sin(S[11, p])
        trig[3, p] = math.cos(S[9, p])
        trig[4, p] = math.cos(S[10, p])
        trig[5, p] = math.cos(S[11, p])
    for j in range(6):
        G0 = pk[_G + j]
        G1 = pk[_G + 6 + j]
        G2 = pk[_G + 12 + j]
        for p in range(N):
            sth = trig[1, p]
            cth = trig[4, p]
            F[j, p] += sth * G0 + (cth * trig[0, p]) * G1 + (cth * trig[3, p]) * G2
    for i in range(6):
        for p in range(N):
            out[i, p] = 0.0
        for j in range(6):
            m = pk[_MINV + 6 * i + j]
            for p in range(N):
                out[i, p] += F[j, p] * m
    cmin = pk[_CMIN]
    for p in range(N):
        uu = S[0, p]
        vv = S[1, p]
        ww = S[2, p]
        sphi = trig[0, p]
        sth = trig[1, p]
        spsi = trig[2, p]
        cphi = trig[3, p]
        cth = trig[4, p]
        cpsi = trig[5, p]
        a1 = vv * cphi - ww * sphi
        a2 = vv * sphi + ww * cphi
        b0 = uu * cth + a2 * sth
        out[6, p] = b0 * cpsi - a1 * spsi
        out[7, p] = b0 * spsi + a1 * cpsi
        out[8, p] = a2 * cth - uu * sth
        q = S[4, p]
        r = S[5, p]
        t1 = q * sphi + r * cphi
        cth_g = max(cth, cmin) if cth >= 0.0 else min(cth, -cmin)
        out[9, p] = S[3, p] + t1 * (sth / cth_g)
        out[10, p] = q * cphi - r * sphi
        out[11, p] = t1 / cth_g


@njit(cache=True, nogil=True)
def rk4_cols(X, u, dt, substeps, pk):
    """:func:`rk4_batch` for one held input ``u`` (5,), the batch worked in columns (SIMD across the
    points); the same bits as :func:`rk4_batch`. ``X`` (N, 12) -> (N, 12)."""
    N = X.shape[0]
    S = np.empty((12, N))
    for p in range(N):
        for i in range(12):
            S[i, p] = X[p, i]
    k1 = np.empty((12, N))
    k2 = np.empty((12, N))
    k3 = np.empty((12, N))
    k4 = np.empty((12, N))
    tmp = np.empty((12, N))
    e = np.empty((12, N))
    F = np.empty((6, N))
    w4 = np.empty((4, N))
    trig = np.empty((6, N))
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        _deriv_cols(S, u, pk, k1, e, F, w4, trig)
        for i in range(12):
            for p in range(N):
                tmp[i, p] = S[i, p] + h2 * k1[i, p]
        _deriv_cols(tmp, u, pk, k2, e, F, w4, trig)
        for i in range(12):
            for p in range(N):
                tmp[i, p] = S[i, p] + h2 * k2[i, p]
        _deriv_cols(tmp, u, pk, k3, e, F, w4, trig)
        for i in range(12):
            for p in range(N):
                tmp[i, p] = S[i, p] + h * k3[i, p]
        _deriv_cols(tmp, u, pk, k4, e, F, w4, trig)
        for i in range(12):
            for p in range(N):
                S[i, p] = S[i, p] + h6 * ((k1[i, p] + 2.0 * (k2[i, p] + k3[i, p])) + k4[i, p])
    out = np.empty((N, 12))
    for p in range(N):
        for i in range(12):
            out[p, i] = S[i, p]
    return out


# -- currents (issue 21): RK4 in the water-relative frame -------------------------------------
@njit(cache=True, nogil=True, inline="always")
def _to_body(phi, theta, psi, n, e, d):
    """``R(phi, theta, psi)^T (n, e, d)``: an inertial NED vector in body axes (zyx Euler)."""
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    cth = math.cos(theta)
    sth = math.sin(theta)
    cpsi = math.cos(psi)
    spsi = math.sin(psi)
    b0 = n * cpsi + e * spsi
    a1 = -n * spsi + e * cpsi
    a2 = b0 * sth + d * cth
    return b0 * cth - d * sth, a1 * cphi + a2 * sphi, -a1 * sphi + a2 * cphi


@njit(cache=True, nogil=True, inline="always")
def _water_stage(s, u, pk, cf, t, out, e, F):
    """Derivative in the water frame: ``s = [nu_r | eta | Theta]``; ``nu_r' = M^-1 F(nu_r)`` (the
    still-water dynamics of the relative velocity), ``eta' = R nu_r + V_c(eta, t)``."""
    _deriv(s, u, pk, out, e, F)
    vn, ve, vd = ck.velocity(cf, s[6], s[7], s[8], t)
    out[6] += vn
    out[7] += ve
    out[8] += vd


@njit(cache=True, nogil=True)
def _rk4_row_current(x, u, h, substeps, pk, cf, t0, out, k1, k2, k3, k4, tmp):
    """RK4 of one state in a current: each sub-step converts the over-ground ``nu`` to
    ``nu_r = nu - R^T V_c`` at its start, integrates the water frame, and converts back."""
    e = np.empty(12)
    F = np.empty(6)
    h2 = 0.5 * h
    h6 = h / 6.0
    for i in range(12):
        out[i] = x[i]
    for k in range(substeps):
        t = t0 + k * h
        vn, ve, vd = ck.velocity(cf, out[6], out[7], out[8], t)
        bu, bv, bw = _to_body(out[9], out[10], out[11], vn, ve, vd)
        out[0] -= bu
        out[1] -= bv
        out[2] -= bw
        _water_stage(out, u, pk, cf, t, k1, e, F)
        for i in range(12):
            tmp[i] = out[i] + h2 * k1[i]
        _water_stage(tmp, u, pk, cf, t + h2, k2, e, F)
        for i in range(12):
            tmp[i] = out[i] + h2 * k2[i]
        _water_stage(tmp, u, pk, cf, t + h2, k3, e, F)
        for i in range(12):
            tmp[i] = out[i] + h * k3[i]
        _water_stage(tmp, u, pk, cf, t + h, k4, e, F)
        for i in range(12):
            out[i] = out[i] + h6 * ((k1[i] + 2.0 * (k2[i] + k3[i])) + k4[i])
        vn, ve, vd = ck.velocity(cf, out[6], out[7], out[8], t + h)
        bu, bv, bw = _to_body(out[9], out[10], out[11], vn, ve, vd)
        out[0] += bu
        out[1] += bv
        out[2] += bw


@njit(cache=True, nogil=True)
def rk4_current(x, u, dt, substeps, pk, cf, t0):
    """:func:`rk4` in the current field ``cf`` (comms/ocean/current_kernel.py) from time ``t0``."""
    out = np.empty(12)
    w = np.empty((5, 12))
    _rk4_row_current(x, u, dt / substeps, substeps, pk, cf, t0, out, w[0], w[1], w[2], w[3], w[4])
    return out


def as_inputs(u) -> np.ndarray:
    """Actuators ``(3,)|(5,)|(N,3)|(N,5)`` as a C-contiguous float64 ``(M, 5)`` array (bow planes 0)."""
    u = np.asarray(u, dtype=np.float64)
    U2 = u.reshape(-1, u.shape[-1])
    if U2.shape[1] == 5:
        return np.ascontiguousarray(U2)
    if U2.shape[1] != 3:
        raise ValueError(f"u must have 3 or 5 inputs, got {U2.shape[1]}")
    out = np.zeros((U2.shape[0], 5))
    out[:, :3] = U2
    return out


__all__ = ["as_inputs", "deriv_into", "derivative_batch", "pack", "rk4", "rk4_batch", "rk4_cols",
           "rk4_current"]
