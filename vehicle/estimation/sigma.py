"""Angle-aware helpers for the scaled unscented transform, in filterpy's calling convention.

``residual(a, b)`` and ``mean(sigmas, Wm)`` are what filterpy's ``MerweScaledSigmaPoints(subtract=...)``
and ``unscented_transform(mean_fn=..., residual_fn=...)`` expect; :func:`unscented_transform` is the
same math as ``filterpy.kalman.unscented_transform`` with the residuals taken for all sigma points at
once (filterpy loops over them in Python when a residual function is given).
:class:`BatchedMerweSigmaPoints` is filterpy's ``MerweScaledSigmaPoints`` (same weights, same square
root, same points) written out here, so a vehicle process need not import filterpy (whose import
pulls in scipy.stats: about 1.8 s of the 2.8 s import of a vehicle process); ``tests/`` check it
against filterpy.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from config.angles import wrap_angle  # noqa: F401  (the one angle wrap; re-exported)


class AngleAware:
    """Residual and mean functions for vectors whose entries ``angles`` are angles (rad)."""

    def __init__(self, angles: Sequence[int]) -> None:
        self.angles = np.asarray(tuple(angles), dtype=int)

    def residual(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a - b`` with the angle entries wrapped; broadcasts over leading axes."""
        d = np.subtract(a, b, dtype=float)
        d[..., self.angles] = wrap_angle(d[..., self.angles])
        return d

    def add(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a + b`` with the angle entries wrapped."""
        s = np.add(a, b, dtype=float)
        s[..., self.angles] = wrap_angle(s[..., self.angles])
        return s

    def mean(self, sigmas: np.ndarray, Wm: np.ndarray) -> np.ndarray:
        """Weighted mean; angle entries by the circular mean ``atan2(sum w sin, sum w cos)``."""
        x = Wm @ sigmas
        a = sigmas[:, self.angles]
        x[self.angles] = np.arctan2(Wm @ np.sin(a), Wm @ np.cos(a))
        return x


def unscented_transform(sigmas: np.ndarray, Wm: np.ndarray, Wc: np.ndarray,
                        noise_cov: np.ndarray | None = None,
                        mean_fn: Callable | None = None,
                        residual_fn: Callable | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of ``sigmas`` (2n+1, n), filterpy's signature, vectorized residuals."""
    x = Wm @ sigmas if mean_fn is None else mean_fn(sigmas, Wm)
    d = sigmas - x[None, :] if residual_fn is None else residual_fn(sigmas, x[None, :])
    P = (d.T * Wc) @ d
    if noise_cov is not None:
        P = P + noise_cov
    return x, P


def cross_covariance(dx: np.ndarray, dz: np.ndarray, Wc: np.ndarray) -> np.ndarray:
    """``sum_i Wc_i dx_i dz_i^T`` for residual stacks dx (2n+1, n), dz (2n+1, m)."""
    return (dx.T * Wc) @ dz


class BatchedMerweSigmaPoints:
    """filterpy's van der Merwe scaled sigma points (same weights, same square root, same order),
    with the 2n points formed in one vectorized ``subtract`` call instead of a Python loop."""

    def __init__(self, n: int, alpha: float, beta: float, kappa: float, sqrt_method: Callable | None = None,
                 subtract: Callable | None = None) -> None:
        self.n, self.alpha, self.beta, self.kappa = int(n), alpha, beta, kappa
        self.sqrt = _upper_cholesky if sqrt_method is None else sqrt_method
        self.subtract = np.subtract if subtract is None else subtract
        lambda_ = alpha ** 2 * (n + kappa) - n                      # filterpy's _compute_weights
        c = .5 / (n + lambda_)
        self.Wc = np.full(2 * n + 1, c)
        self.Wm = np.full(2 * n + 1, c)
        self.Wc[0] = lambda_ / (n + lambda_) + (1 - alpha ** 2 + beta)
        self.Wm[0] = lambda_ / (n + lambda_)

    def num_sigmas(self) -> int:
        return 2 * self.n + 1

    def sigma_points(self, x, P):
        n = self.n
        x = np.asarray(x, dtype=float).reshape(n)
        lambda_ = self.alpha ** 2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * np.atleast_2d(P))
        sigmas = np.empty((2 * n + 1, n))
        sigmas[0] = x
        sigmas[1:n + 1] = self.subtract(x[None, :], -U)
        sigmas[n + 1:] = self.subtract(x[None, :], U)
        return sigmas


def _upper_cholesky(A: np.ndarray) -> np.ndarray:
    """``scipy.linalg.cholesky(A)`` (upper factor, filterpy's default square root), imported lazily."""
    from scipy.linalg import cholesky
    return cholesky(A)
