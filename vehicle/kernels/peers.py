"""Compiled constant-velocity prediction of peer beliefs (``vehicle.peers.predict``, cv model).

``state' = F(m) state``, ``cov' = sym(F(m) cov F(m)^T + Q(dt))`` with ``F(m) = I + m [e_02 + e_13]``
(the velocity extrapolated over ``m = moving`` s) and the white-noise-acceleration ``Q(dt)`` of
density ``q`` -- written out instead of two 4x4 matrix products (the structure of ``F`` makes most
terms vanish). Oracle: ``vehicle.peers._cv_predict_reference`` (``tests/test_kernels_peers.py``).
:func:`cv_advance_many` predicts a whole peer table to one time in one call, row by row with the
same arithmetic as :func:`cv_predict` (so the same bits).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def cv_predict(state, cov, m, dt, q):
    """``(state', cov')`` of a 4-state ``[x, y, vx, vy]`` belief (see the module docstring)."""
    s = state.copy()
    s[0] = state[0] + m * state[2]
    s[1] = state[1] + m * state[3]
    A = cov.copy()                                   # F cov: rows 0, 1 gain m * rows 2, 3
    for j in range(4):
        A[0, j] = cov[0, j] + m * cov[2, j]
        A[1, j] = cov[1, j] + m * cov[3, j]
    B = A.copy()                                     # (F cov) F^T: columns 0, 1 gain m * columns 2, 3
    for i in range(4):
        B[i, 0] = A[i, 0] + m * A[i, 2]
        B[i, 1] = A[i, 1] + m * A[i, 3]
    q11 = q * (dt ** 3 / 3.0)                        # white-noise acceleration, discretized
    q12 = q * (dt ** 2 / 2.0)
    q22 = q * dt
    B[0, 0] += q11
    B[1, 1] += q11
    B[2, 2] += q22
    B[3, 3] += q22
    B[0, 2] += q12
    B[2, 0] += q12
    B[1, 3] += q12
    B[3, 1] += q12
    out = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            out[i, j] = 0.5 * (B[i, j] + B[j, i])
    return s, out


@njit(cache=True, nogil=True)
def cv_advance_many(state, cov, t_row, t_source, rows, t, max_prediction_s, q):
    """Predict the beliefs ``rows`` of a table (``state`` (M, 4), ``cov`` (M, 4, 4), valid at
    ``t_row`` (M,)) forward to ``t``, in place; rows with ``t <= t_row`` are left as they are.

    Per row exactly ``vehicle.peers.predict`` (cv): ``moving = max(0, min(t, t_source +
    max_prediction_s) - t_row)``, ``dt = t - t_row``, then :func:`cv_predict`."""
    for i in rows:
        dt = t - t_row[i]
        if dt <= 0.0:
            continue
        moving = max(0.0, min(t, t_source[i] + max_prediction_s) - t_row[i])
        s, c = cv_predict(state[i], cov[i], moving, dt, q)
        state[i, :] = s
        cov[i, :, :] = c
        t_row[i] = t


__all__ = ["cv_advance_many", "cv_predict"]
