"""Measurement model: every state is measured, ``y = x + noise`` (sec. 5.3, eq. 75).

Channels in the state order: DVL ``u v w``, rate gyros ``p q r``, USBL ``x y``, depth ``z``, AHRS
``phi theta psi``. ``noise12`` is the additive noise of :class:`vehicle.noise.GaussMarkovBank`
(already mixed by ``S_y``, NaN on faulted channels); NaN passes through. Angles are wrapped to
(-pi, pi].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from config.fields import param
from vehicle import kernels
from vehicle.estimation.sigma import wrap_angle
from vehicle.kernels import noise as knoise
from vehicle.state import ANGLE_STATES, N_STATES


DVL_MODES = ("bottom", "water")


@dataclass(frozen=True, kw_only=True)
class SensorParams:
    """The ``[sensors]`` block (issue 21): what the DVL's velocity is relative to."""

    dvl_mode: str = param("bottom", "-", "issue 21",
                          '"bottom": bottom lock, over-ground velocity (the chapter\'s model); '
                          '"water": water track, velocity relative to the water (nu - nu_c)')
    bottom_lock_max_altitude_m: float = param(200.0, "m", "design choice (a 300 kHz DVL's bottom range)",
                                              "above this altitude bottom lock is lost: the DVL tracks the water")
    altitude_m: float = param(40.0, "m", "design choice (no seabed in a planar scenario)",
                              "fixed altitude above the seabed used while a scenario has no seabed")

    def __post_init__(self) -> None:
        if self.dvl_mode not in DVL_MODES:
            raise ValueError(f"dvl_mode must be one of {list(DVL_MODES)}, got {self.dvl_mode!r}")
        for name in ("bottom_lock_max_altitude_m", "altitude_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0")

    def water_track(self, altitude_m: float | None = None) -> bool:
        """Whether the DVL measures water-relative velocity (chosen, or bottom lock lost)."""
        alt = self.altitude_m if altitude_m is None else altitude_m
        return self.dvl_mode == "water" or alt > self.bottom_lock_max_altitude_m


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


__all__ = ["DVL_MODES", "SensorParams", "measure"]
