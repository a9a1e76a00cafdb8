"""Compiled noise steps: one sample of the Gauss-Markov measurement bank (eqs. 63-75) and of the
rate-limited process noise (eqs. 79-80), with its dynamic-pressure scaling and injection.

The random draws stay in numpy (the same named streams, the same draws in the same order); only
the arithmetic after them is compiled. Oracles: ``GaussMarkovBank.sample`` and
``ProcessNoise.apply`` with the numpy backend (``tests/test_kernels_noise.py``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from vehicle.kernels.ukf import wrap

FAULT = 5
N_GEN = 5


@njit(cache=True, nogil=True, inline="always")
def _rate_limit(prev, prop, bound):
    """Eq. 64: ``prev + sign(d) min(|d|, bound)``, ``d = prop - prev`` (numpy's ``sign``)."""
    d = prop - prev
    s = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else (0.0 if d == 0.0 else d))
    return prev + s * min(abs(d), bound)


@njit(cache=True, nogil=True)
def bank_step(gen, chain, cumT, mu, sigma, bound, S_y, u, z, forced, switch):
    """One sample of the bank: ``gen`` (12, 5) generator outputs and ``chain`` (12,) Markov states
    are advanced in place; returns ``(noise (12,), modes (12,))``.

    ``u`` (12,) uniforms and ``z`` (12, 5) normals are the sample's draws, ``forced`` (12,) bool the
    forced-fault mask at this time, ``switch`` False on the first sample (no chain step)."""
    n = gen.shape[0]
    modes = np.empty(n, dtype=np.int64)
    raw = np.empty(n)
    for c in range(n):
        if switch:                                             # one Markov step per sample time T
            m = 0
            for s in range(cumT.shape[2]):
                if u[c] > cumT[c, chain[c], s]:
                    m += 1
            chain[c] = min(m, FAULT)
        for g in range(gen.shape[1]):
            gen[c, g] = _rate_limit(gen[c, g], mu[c, g] + sigma[c, g] * z[c, g], bound[c, g])   # eqs. 63-64
        md = FAULT if forced[c] else chain[c]
        modes[c] = md
        raw[c] = np.nan if md == FAULT else gen[c, min(md, N_GEN - 1)]                        # sec. 5.3.1
    out = np.empty(n)
    for i in range(n):                                          # eq. 75, NaN channels enter as 0
        s = 0.0
        for j in range(n):
            r = raw[j]
            s += S_y[i, j] * (0.0 if math.isnan(r) else r)
        out[i] = np.nan if math.isnan(raw[i]) else s
    return out, modes


@njit(cache=True, nogil=True)
def process_step(x, w, L, zn, bound, scale, speed_ref, rest_fraction, T):
    """Eqs. 79-80 and the injection: ``w`` (6,) is rate-limited towards ``L zn`` in place; returns
    ``x`` with ``scale * w * speed_factor(x) * T`` added to its velocities (a new array)."""
    for i in range(6):
        p = 0.0
        for j in range(6):
            p += L[i, j] * zn[j]
        w[i] = _rate_limit(w[i], p, bound[i])
    if speed_ref <= 0.0:
        f = 1.0
    else:
        q = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) / (speed_ref * speed_ref)
        f = min(1.0, rest_fraction + (1.0 - rest_fraction) * q)
    out = x.copy()
    for i in range(6):
        out[i] += ((scale * w[i]) * f) * T
    return out


@njit(cache=True, nogil=True)
def measure(x, noise):
    """``x + noise`` (12,), angles (9-11) wrapped to (-pi, pi] as ``wrap_angle``; NaN passes through."""
    y = x + noise
    for j in range(9, 12):
        y[j] = wrap(y[j])
    return y


__all__ = ["bank_step", "measure", "process_step"]
