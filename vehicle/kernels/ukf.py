"""Compiled SP-UKF algebra (sec. 5.2, Table 2): sigma points, time update, measurement update.

The same numbers as the numpy reference in ``vehicle.estimation.ukf.SPUKF`` (the oracle, see
``tests/test_kernels_ukf.py``):

- sigma points: van der Merwe's scaled scheme as filterpy forms it, ``x``, ``x + U_k``, ``x - U_k``
  with ``U`` the upper Cholesky factor of ``(n + lambda) P`` (row ``k`` of ``U`` is column ``k`` of
  the lower factor), angle entries (phi, theta, psi = states 9-11) wrapped to (-pi, pi];
- time update: every point through the compiled RK4 of the plant, angles wrapped, weighted mean with
  the circular mean for the angles, covariance of the wrapped residuals ``+ Q``;
- measurement update: points re-drawn, ``H`` = identity, NaN channels dropped, the per-channel 4-sigma
  innovation gate with its release counter, the Kalman gain on the used channels by an LU solve
  with partial pivoting (as LAPACK's ``gesv``), ``P - K S K^T``.

Each entry point returns a status instead of raising: the rare repairs (eigenvalue clipping of a
covariance whose Cholesky factorization fails) stay in numpy in ``SPUKF``, exactly as before.
The covariance returned is already symmetrized (``0.5 (P + P^T)``) with a flag telling whether its
Cholesky factorization succeeded, which is the whole of ``ensure_pd`` on the common path.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from vehicle.kernels.plant import rk4_cols

N = 12                 # states
A0 = 9                 # first angle state (phi, theta, psi = 9, 10, 11)
_TWO_PI = 2.0 * math.pi

OK, SIGMA_FAILED, NOT_FINITE, SINGULAR = 0, 1, 2, 3


@njit(cache=True, nogil=True, inline="always")
def wrap(a):
    """``pi - mod(pi - a, 2 pi)`` (the reference ``wrap_angle``, bit for bit): numba's float ``%`` is
    CPython's (``fmod``, then shifted into the divisor's sign), the same algorithm as numpy's ``mod``;
    for ``0 <= pi - a < 2 pi`` that ``mod`` is ``pi - a`` exactly, so the slow ``fmod`` is skipped."""
    t = math.pi - a
    if not (t >= 0.0 and t < _TWO_PI):
        t = t % _TWO_PI
    return math.pi - t


@njit(cache=True, nogil=True)
def cholesky_lower(A, L):
    """``L L^T = A`` (lower ``L``, filled in place); False if ``A`` is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True, nogil=True)
def symmetrize_check(P):
    """``(0.5 (P + P^T), finite, cholesky_ok)``."""
    n = P.shape[0]
    S = np.empty((n, n))
    finite = True
    for i in range(n):
        for j in range(n):
            v = 0.5 * (P[i, j] + P[j, i])
            S[i, j] = v
            if not math.isfinite(v):
                finite = False
    if not finite:
        return S, False, False
    L = np.empty((n, n))
    return S, True, cholesky_lower(S, L)


@njit(cache=True, nogil=True)
def sigma_points(x, P, c):
    """``(sigmas (2n+1, n), ok)``: Merwe points of mean ``x``, covariance ``P``; ``c = n + lambda``."""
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
            up = x[j] - (-L[j, k])                 # filterpy: subtract(x, -U[k])
            dn = x[j] - L[j, k]                    # subtract(x, U[k])
            if j >= A0:
                up = wrap(up)
                dn = wrap(dn)
            sig[1 + k, j] = up
            sig[1 + n + k, j] = dn
    return sig, True


@njit(cache=True, nogil=True)
def _mean(sig, Wm):
    """Weighted mean of the rows of ``sig``; the angle entries by the circular mean."""
    m, n = sig.shape
    x = np.zeros(n)
    for i in range(m):
        w = Wm[i]
        for j in range(n):
            x[j] += w * sig[i, j]
    for j in range(A0, n):
        s = 0.0
        c = 0.0
        for i in range(m):
            s += Wm[i] * math.sin(sig[i, j])
            c += Wm[i] * math.cos(sig[i, j])
        x[j] = math.atan2(s, c)
    return x


@njit(cache=True, nogil=True)
def _residuals(sig, x):
    """``sig - x`` row by row, angle entries wrapped."""
    m, n = sig.shape
    d = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            v = sig[i, j] - x[j]
            d[i, j] = wrap(v) if j >= A0 else v
    return d


@njit(cache=True, nogil=True)
def _weighted_cov(da, db, Wc, out):
    """``out += sum_i Wc_i da_i db_i^T``."""
    m = da.shape[0]
    for i in range(m):
        w = Wc[i]
        for a in range(da.shape[1]):
            t = w * da[i, a]
            for b in range(db.shape[1]):
                out[a, b] += t * db[i, b]


@njit(cache=True, nogil=True)
def _all_finite(A):
    for v in A.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True, nogil=True)
def predict(x, P, u, Wm, Wc, Q, c, dt, substeps, pk):
    """Time update (Table 2, 2.1-2.2.3). Returns ``(status, sigmas_f, x, P_sym, pd_ok)``.

    ``u`` (5,) actuators held, ``pk`` the packed plant. ``status``: ``OK``, ``SIGMA_FAILED`` (the
    Cholesky factorization of ``c P`` failed: repair and call again) or ``NOT_FINITE``."""
    n = x.shape[0]
    X, ok = sigma_points(x, P, c)
    xm = np.zeros(n)
    Pm = np.zeros((n, n))
    if not ok:
        return SIGMA_FAILED, X, xm, Pm, False
    m = X.shape[0]
    Xf = rk4_cols(X, u, dt, substeps, pk)                           # 2.2.1, every point
    if not _all_finite(Xf):
        return NOT_FINITE, Xf, xm, Pm, False
    for i in range(m):
        for j in range(A0, n):
            Xf[i, j] = wrap(Xf[i, j] + 0.0)
    xm = _mean(Xf, Wm)                                              # 2.2.2
    d = _residuals(Xf, xm)
    _weighted_cov(d, d, Wc, Pm)                                     # 2.2.3
    for i in range(n):
        for j in range(n):
            Pm[i, j] += Q[i, j]
    if not (_all_finite(xm) and _all_finite(Pm)):
        return NOT_FINITE, Xf, xm, Pm, False
    S, _finite, pd = symmetrize_check(Pm)
    return OK, Xf, xm, S, pd


@njit(cache=True, nogil=True)
def lu_solve(A, B):
    """``(X, ok)`` with ``A X = B`` by LU with partial pivoting (LAPACK ``gesv``'s algorithm);
    ``ok`` False on an exactly zero pivot."""
    n = A.shape[0]
    nr = B.shape[1]
    LU = A.copy()
    X = B.copy()
    for k in range(n):
        p = k
        big = abs(LU[k, k])
        for i in range(k + 1, n):
            if abs(LU[i, k]) > big:
                big = abs(LU[i, k])
                p = i
        if LU[p, k] == 0.0:
            return X, False
        if p != k:
            for j in range(n):
                t = LU[k, j]
                LU[k, j] = LU[p, j]
                LU[p, j] = t
            for j in range(nr):
                t = X[k, j]
                X[k, j] = X[p, j]
                X[p, j] = t
        piv = LU[k, k]
        for i in range(k + 1, n):
            f = LU[i, k] / piv
            LU[i, k] = f
            for j in range(k + 1, n):
                LU[i, j] -= f * LU[k, j]
            for j in range(nr):
                X[i, j] -= f * X[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(nr):
            s = X[k, j]
            for i in range(k + 1, n):
                s -= LU[k, i] * X[i, j]
            X[k, j] = s / LU[k, k]
    return X, True


@njit(cache=True, nogil=True)
def update(x, P, y, R, Wm, Wc, c, gate2, consecutive, release):
    """Measurement update (Table 2, 2.2.4-2.3.5) with ``H`` = identity.

    ``consecutive`` (int64, per channel) is the gate-release counter, updated in place.
    Returns ``(status, x_new, P_sym, pd_ok, used, nan_dropped, gated, nu, S_diag)``; ``status``
    ``OK`` (``x_new``/``P_sym`` valid when any channel is used), ``SIGMA_FAILED`` (repair and call
    again; nothing changed), ``NOT_FINITE`` or ``SINGULAR`` (keep the prior; count a rejected step)."""
    n = x.shape[0]
    finite = np.empty(n, dtype=np.bool_)
    for i in range(n):
        finite[i] = math.isfinite(y[i])
    used = np.zeros(n, dtype=np.bool_)
    gated = np.zeros(n, dtype=np.bool_)
    nu = np.full(n, np.nan)
    S_diag = np.zeros(n)
    X, ok = sigma_points(x, P, c)                                   # 2.2.4: re-draw
    if not ok:
        return SIGMA_FAILED, x, P, False, used, ~finite, gated, nu, S_diag
    y_hat = _mean(X, Wm)                                            # 2.2.5-2.2.6, H = identity
    dY = _residuals(X, y_hat)
    S = R.copy()
    _weighted_cov(dY, dY, Wc, S)                                    # 2.3.1 (+R)
    dX = _residuals(X, x)
    Pxy = np.zeros((n, n))
    _weighted_cov(dX, dY, Wc, Pxy)                                  # 2.3.2
    for i in range(n):
        S_diag[i] = S[i, i]
        if finite[i]:
            v = y[i] - y_hat[i]
            nu[i] = wrap(v) if i >= A0 else v
            gated[i] = not (nu[i] * nu[i] <= gate2 * S_diag[i])     # eqs. 76-78 as a gate
    for i in range(n):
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
    B = np.empty((k, n))                                            # Pxy[:, m].T
    for a in range(k):
        for j in range(n):
            B[a, j] = Pxy[j, idx[a]]
    KT, ok = lu_solve(Smm, B)                                       # 2.3.3: K = (Smm^-1 Pxy_m^T)^T
    if not ok:
        return SINGULAR, x, P, False, used, ~finite, gated, nu, S_diag
    xn = np.empty(n)
    for j in range(n):                                              # 2.3.4
        s = 0.0
        for a in range(k):
            s += KT[a, j] * nu[idx[a]]
        v = x[j] + s
        xn[j] = wrap(v) if j >= A0 else v
    KS = np.zeros((n, k))                                           # K Smm
    for i in range(n):
        for b in range(k):
            s = 0.0
            for a in range(k):
                s += KT[a, i] * Smm[a, b]
            KS[i, b] = s
    Pn = np.empty((n, n))                                           # 2.3.5: P - (K Smm) K^T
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


__all__ = [
    "NOT_FINITE",
    "OK",
    "SIGMA_FAILED",
    "SINGULAR",
    "cholesky_lower",
    "lu_solve",
    "predict",
    "sigma_points",
    "symmetrize_check",
    "update",
    "wrap",
]
