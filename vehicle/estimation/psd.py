"""Symmetric positive (semi-)definite repair of covariance matrices.

- :func:`nearest_psd`: eigenvalue clipping of the symmetric part. For a symmetric matrix this is the
  nearest positive semi-definite matrix in the Frobenius norm (Higham 1988).
- :func:`nearest_psd_keep_diagonal`: Higham's (2002) alternating projections with Dykstra's
  correction on the correlation matrix: the nearest PSD matrix *with the same diagonal* (variances
  kept, only inconsistent correlations changed).
- :func:`ensure_pd`: symmetrize and, only if the Cholesky factorization fails, clip eigenvalues to a
  floor; tells whether it had to repair.
"""
from __future__ import annotations

import numpy as np


def symmetrize(A: np.ndarray) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def nearest_psd(A: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Symmetric part of ``A`` with eigenvalues clipped at ``floor`` (nearest PSD for ``floor = 0``)."""
    S = symmetrize(A)
    w, V = np.linalg.eigh(S)
    return symmetrize((V * np.maximum(w, floor)) @ V.T)


def nearest_psd_keep_diagonal(A: np.ndarray, *, floor: float = 0.0, tol: float = 1e-12,
                              max_iter: int = 10_000) -> np.ndarray:
    """Nearest PSD matrix to sym(``A``) with ``A``'s diagonal (Higham 2002, on the correlation matrix).

    ``floor`` is the smallest eigenvalue allowed for the correlation matrix during the PSD projection.
    """
    S = symmetrize(A)
    d = np.diag(S).copy()
    if np.any(d <= 0):
        raise ValueError("the diagonal must be positive to keep it")
    s = np.sqrt(d)
    C = S / np.outer(s, s)
    Y, dS = C.copy(), np.zeros_like(C)
    for _ in range(max_iter):
        R = Y - dS                                    # Dykstra's correction
        w, V = np.linalg.eigh(R)
        X = symmetrize((V * np.maximum(w, floor)) @ V.T)  # projection onto the PSD cone
        dS = X - R
        Y_new = X.copy()
        np.fill_diagonal(Y_new, 1.0)                  # projection onto unit diagonal
        if np.linalg.norm(Y_new - Y, "fro") <= tol * max(1.0, np.linalg.norm(Y, "fro")):  # type: ignore[operator]
            Y = Y_new
            break
        Y = Y_new
    # the last iterate has unit diagonal; a final clip guarantees PSD, a rescale restores the diagonal
    Y = nearest_psd(Y, floor)
    r = np.sqrt(np.diag(Y))
    Y = Y / np.outer(r, r)
    return symmetrize(Y * np.outer(s, s))


def ensure_pd(P: np.ndarray, floor: float = 1e-12) -> tuple[np.ndarray, bool]:
    """``(P', repaired)``: symmetric ``P`` if its Cholesky factorization succeeds, else eigenvalue-clipped.

    ``floor`` is relative to the largest eigenvalue (absolute if that is 0). Non-finite entries are an
    error for the caller to avoid; they give a repaired identity-scaled matrix here.
    """
    S = symmetrize(P)
    if not np.all(np.isfinite(S)):
        return np.eye(S.shape[0]), True
    try:
        np.linalg.cholesky(S)
        return S, False
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(S)
        top = float(np.max(np.abs(w))) or 1.0
        return symmetrize((V * np.maximum(w, floor * top)) @ V.T), True
