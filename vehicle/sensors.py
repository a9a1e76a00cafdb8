"""Measurement model: every state is measured, ``y = x + noise`` (sec. 5.3, eq. 75).

Channels in the state order: DVL ``u v w``, rate gyros ``p q r``, USBL ``x y``, depth ``z``, AHRS
``phi theta psi``. ``noise12`` is the additive noise of :class:`vehicle.noise.GaussMarkovBank`
(already mixed by ``S_y``, NaN on faulted channels); NaN passes through. Angles are wrapped to
(-pi, pi].
"""
from __future__ import annotations

import numpy as np

from vehicle import kernels
from vehicle.estimation.sigma import wrap_angle
from vehicle.kernels import noise as knoise
from vehicle.state import ANGLE_STATES, N_STATES


def measure(x_true, noise12) -> np.ndarray:
    """The 12 measurements of the true state ``x_true`` (12,) or (N, 12) with additive ``noise12``."""
    x = np.asarray(x_true, dtype=float)
    n = np.asarray(noise12, dtype=float)
    if x.shape == (N_STATES,) and n.shape == (N_STATES,) and kernels.compiled():
        return knoise.measure(x, n)
    if x.shape[-1] != N_STATES or n.shape[-1] != N_STATES:
        raise ValueError("x_true and noise12 need 12 channels")
    y = x + n
    y[..., ANGLE_STATES] = wrap_angle(y[..., ANGLE_STATES])
    return y


__all__ = ["measure"]
