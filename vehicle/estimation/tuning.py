"""Filter noise covariances consistent with the simulated noise (no hand-tuned magic numbers).

- ``R`` (per channel): the *long-run* variance of the Gauss-Markov bank's stationary output
  (variance of block means times the block length, NaN samples excluded). The bank's noise is
  time-correlated (rate limiter, sticky Markov states); a filter that averages many samples sees
  its low-frequency power, which is 1.2-1.5 times the sample variance. ``use="var"`` gives the plain
  sample variance instead.
- ``Q`` (velocity states): the white-noise covariance per sample whose spread over ``horizon_s``
  equals that of the real, correlated velocity increments ``w T`` of :func:`vehicle.noise.inject`.
- ``Q`` (positions, angles): the plant has no noise there; a small regularization keeps ``P``
  well conditioned.
Both are Monte-Carlo estimates with fixed seeds (deterministic).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from vehicle.state import N_STATES

REGULARIZATION = (1e-6, 1e-6, 1e-6, 1e-8, 1e-8, 1e-8)   # x y z (m^2), phi theta psi (rad^2) per sample


def noise_consistent_QR(meas_params=None, proc_params=None, T: float = 0.2, *, horizon_s: float = 2.0,
                        use: str = "long_run_var", full_velocity_block: bool = True,
                        seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, R)``: Q 12x12 (diagonal unless ``full_velocity_block``), R (12,) channel variances."""
    from vehicle.noise.measurement import MeasurementNoiseParams, stationary_noise_stats
    from vehicle.noise.process import ProcessNoiseParams, equivalent_velocity_noise
    meas_params = MeasurementNoiseParams() if meas_params is None else meas_params
    proc_params = ProcessNoiseParams() if proc_params is None else proc_params
    stats = stationary_noise_stats(meas_params, T, seed=seed)
    R = np.asarray(stats[use], dtype=float)
    Qv = equivalent_velocity_noise(proc_params, T, seed=seed, horizon_s=horizon_s)
    Q = np.zeros((N_STATES, N_STATES))
    Q[:6, :6] = Qv if full_velocity_block else np.diag(np.diag(Qv))
    Q[6:, 6:] = np.diag(REGULARIZATION)
    return Q, R


def noise_consistent_params(meas_params=None, proc_params=None, T: float = 0.2, base=None, **kwargs):
    """A :class:`UKFParams` (``base`` or the defaults) with ``Q`` and ``R`` from :func:`noise_consistent_QR`."""
    from vehicle.estimation.ukf import UKFParams
    Q, R = noise_consistent_QR(meas_params, proc_params, T, **kwargs)
    base = UKFParams() if base is None else base
    return dataclasses.replace(base, Q=tuple(map(tuple, Q)), R=tuple(R))
