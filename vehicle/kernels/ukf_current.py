"""Compiled algebra of the 14-state current-estimating SP-UKF (issue 21).

The same steps as the numpy reference ``vehicle.estimation.current_ukf.CurrentSPUKF`` (the oracle,
``tests/test_kernels_ukf_current.py``): Merwe sigma points of ``[x12 | c_n, c_e]`` (angles 9-11
wrapped), every point through the plant in its own uniform current in the water frame
(``nu_r = nu - R^T c``, the compiled still-water RK4 in columns, ``position += c dt``, back over
ground), the circular mean for the angles, ``+ Q``; the update with ``h`` = the 12 channels
(water track: the DVL channels minus ``R^T c``), NaN channels dropped, the per-channel gate with
its release counter, the gain by LU. The shared pieces come from ``vehicle.kernels.ukf``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from vehicle.kernels.plant import _to_body, rk4_cols
from vehicle.kernels.ukf import (NOT_FINITE, OK, SIGMA_FAILED, SINGULAR, _all_finite, _weighted_cov,
                                 cholesky_lower, lu_solve, symmetrize_check, wrap)

NA = 14                # states
NY = 12                # channels
A0, A1 = 9, 12         # angle states [A0, A1)


@njit(cache=True, nogil=True)
def sigma_points(x, P, c):
    n = x.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = c * P[i, j]
    L = np.empty((n, n))
    sig = np.empty((2 * n + 1, n))
    if not cholesky_lower(A, L):
        return sig, False
    for j in range(n):
        sig[0, j] = x[j]
    for k in range(n):
        for j in range(n):
            up = x[j] - (-L[j, k])
            dn = x[j] - L[j, k]
            if A0 <= j < A1:
                up = wrap(up)
                dn = wrap(dn)
            sig[1 + k, j] = up
            sig[1 + n + k, j] = dn
    return sig, True


@njit(cache=True, nogil=True)
def _mean(sig, Wm):
    m, n = sig.shape
    x = np.zeros(n)
    for i in range(m):
        w = Wm[i]
        for j in range(n):
            x[j] += w * sig[i, j]
    for j in range(A0, A1):
        s = 0.0
        c = 0.0
        for i in range(m):
            s += Wm[i] * math.sin(sig[i, j])
            c += Wm[i] * math.cos(sig[i, j])
        x[j] = math.atan2(s, c)
    return x


@njit(cache=True, nogil=True)
def _residuals(sig, x):
    m, n = sig.shape
    d = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            v = sig[i, j] - x[j]
            d[i, j] = wrap(v) if A0 <= j < A1 else v
    return d


@njit(cache=True, nogil=True)
def propagate(X, u, dt, substeps, pk):
    """Rows of ``X`` (m, 14) advanced by ``dt``, each in its own uniform current ``X[:, 12:14]``."""
    m = X.shape[0]
    Xr = np.empty((m, NY))
    for i in range(m):
        for j in range(NY):
            Xr[i, j] = X[i, j]
        bu, bv, bw = _to_body(X[i, 9], X[i, 10], X[i, 11], X[i, 12], X[i, 13], 0.0)
        Xr[i, 0] -= bu
        Xr[i, 1] -= bv
        Xr[i, 2] -= bw
    Xn = rk4_cols(Xr, u, dt, substeps, pk)
    out = np.empty((m, NA))
    for i in range(m):
        for j in range(NY):
            out[i, j] = Xn[i, j]
        out[i, 6] += dt * X[i, 12]
        out[i, 7] += dt * X[i, 13]
        bu, bv, bw = _to_body(Xn[i, 9], Xn[i, 10], Xn[i, 11], X[i, 12], X[i, 13], 0.0)
        out[i, 0] += bu
        out[i, 1] += bv
        out[i, 2] += bw
        out[i, 12] = X[i, 12]
        out[i, 13] = X[i, 13]
    return out


@njit(cache=True, nogil=True)
def predict(x, P, u, Wm, Wc, Q, c, dt, substeps, pk):
    """Time update; returns ``(status, x, P_sym, pd_ok)`` (``vehicle.kernels.ukf.predict``'s statuses)."""
    n = x.shape[0]
    xm = np.zeros(n)
    Pm = np.zeros((n, n))
    X, ok = sigma_points(x, P, c)
    if not ok:
        return SIGMA_FAILED, xm, Pm, False
    Xf = propagate(X, u, dt, substeps, pk)
    if not _all_finite(Xf):
        return NOT_FINITE, xm, Pm, False
    for i in range(Xf.shape[0]):
        for j in range(A0, A1):
            Xf[i, j] = wrap(Xf[i, j] + 0.0)
    xm = _mean(Xf, Wm)
    d = _residuals(Xf, xm)
    _weighted_cov(d, d, Wc, Pm)
    for i in range(n):
        for j in range(n):
            Pm[i, j] += Q[i, j]
    if not (_all_finite(xm) and _all_finite(Pm)):
        return NOT_FINITE, xm, Pm, False
    S, _finite, pd = symmetrize_check(Pm)
    return OK, xm, S, pd


@njit(cache=True, nogil=True)
def measurement(X, water):
    """``h(X)`` (m, 12): the channels; water track subtracts the body-frame current from the DVL."""
    m = X.shape[0]
    Y = np.empty((m, NY))
    for i in range(m):
        for j in range(NY):
            Y[i, j] = X[i, j]
        if water:
            bu, bv, bw = _to_body(X[i, 9], X[i, 10], X[i, 11], X[i, 12], X[i, 13], 0.0)
            Y[i, 0] -= bu
            Y[i, 1] -= bv
            Y[i, 2] -= bw
    return Y


@njit(cache=True, nogil=True)
def update(x, P, y, R, Wm, Wc, c, gate2, consecutive, release, water):
    """Measurement update; returns ``(status, x_new, P_sym, pd_ok, used, nan_dropped, gated, nu, S_diag)``."""
    n = x.shape[0]
    finite = np.empty(NY, dtype=np.bool_)
    for i in range(NY):
        finite[i] = math.isfinite(y[i])
    used = np.zeros(NY, dtype=np.bool_)
    gated = np.zeros(NY, dtype=np.bool_)
    nu = np.full(NY, np.nan)
    S_diag = np.zeros(NY)
    X, ok = sigma_points(x, P, c)
    if not ok:
        return SIGMA_FAILED, x, P, False, used, ~finite, gated, nu, S_diag
    Y = measurement(X, water)
    y_hat = _mean(Y, Wm)
    dY = _residuals(Y, y_hat)
    S = R.copy()
    _weighted_cov(dY, dY, Wc, S)
    dX = _residuals(X, x)
    Pxy = np.zeros((n, NY))
    _weighted_cov(dX, dY, Wc, Pxy)
    for i in range(NY):
        S_diag[i] = S[i, i]
        if finite[i]:
            v = y[i] - y_hat[i]
            nu[i] = wrap(v) if A0 <= i < A1 else v
            gated[i] = not (nu[i] * nu[i] <= gate2 * S_diag[i])
    for i in range(NY):
        if release > 0 and consecutive[i] >= release:
            gated[i] = False
        if gated[i]:
            consecutive[i] += 1
        elif finite[i]:
            consecutive[i] = 0
        used[i] = finite[i] and not gated[i]
    idx = np.flatnonzero(used)
    k = idx.size
    if k == 0:
        return OK, x, P, False, used, ~finite, gated, nu, S_diag
    Smm = np.empty((k, k))
    for a in range(k):
        for b in range(k):
            Smm[a, b] = 0.5 * (S[idx[a], idx[b]] + S[idx[b], idx[a]])
    B = np.empty((k, n))
    for a in range(k):
        for j in range(n):
            B[a, j] = Pxy[j, idx[a]]
    KT, ok = lu_solve(Smm, B)
    if not ok:
        return SINGULAR, x, P, False, used, ~finite, gated, nu, S_diag
    xn = np.empty(n)
    for j in range(n):
        s = 0.0
        for a in range(k):
            s += KT[a, j] * nu[idx[a]]
        v = x[j] + s
        xn[j] = wrap(v) if A0 <= j < A1 else v
    KS = np.zeros((n, k))
    for i in range(n):
        for b in range(k):
            s = 0.0
            for a in range(k):
                s += KT[a, i] * Smm[a, b]
            KS[i, b] = s
    Pn = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for b in range(k):
                s += KS[i, b] * KT[b, j]
            Pn[i, j] = P[i, j] - s
    if not (_all_finite(xn) and _all_finite(Pn)):
        return NOT_FINITE, x, P, False, used, ~finite, gated, nu, S_diag
    Ps, _fin, pd = symmetrize_check(Pn)
    return OK, xn, Ps, pd, used, ~finite, gated, nu, S_diag


__all__ = ["predict", "update", "propagate", "measurement", "sigma_points", "OK", "SIGMA_FAILED"]
