"""The current field at a point, compiled (numba): what the plant evaluates at every RK4 stage.

A field crosses into compiled code as one tuple ``cf = (p, ax_n, ax_e, ax_z, ax_t, grid)``
(:meth:`comms.ocean.currents.CurrentField.packed`): ``p`` holds the kind and its constants,
the four axes and ``grid`` (3, nt, nz, nn, ne) the tabulated fields (a Gauss-Markov path, an
ocean model's file); the analytic kinds carry length-1 placeholders. Velocities are inertial NED
(north, east, down), m/s. The numpy twin is ``CurrentField.velocity`` (the oracle of
``tests/test_currents.py``).

Kinds (``p[0]``):
  0 none; 1 uniform ``p[1:4] = (v_n, v_e, v_d)``;
  2 shear: speed ``max(0, s0 + k (z - z_ref))`` along ``(cos b, sin b)``, ``p[1:7] = (cos b, sin b, s0, k, z_ref, v_d)``;
  3 tidal: reversing ``s cos(w t + ph) (cos b, sin b)`` or rotating ``s (cos(b + w t + ph), sin(...))``,
    ``p[1:6] = (s, b, w, ph, rotating)``;
  4 series: uniform in space, linear in time over ``ax_t`` (a Gauss-Markov path);
  5 double gyre (Shadden, Lekien & Marsden 2005): ``psi = A sin(pi f(X, t)) sin(pi Y)``,
    ``f = a X^2 + b X``, ``a = eps sin(w t)``, ``b = 1 - 2 eps sin(w t)``, X east / L, Y north / L
    from the origin, ``p[1:8] = (A, eps, w, n0, e0, L, speed / (pi A))``;
  6 grid: trilinear in (north, east, depth), linear in time; outside the axes the edge value.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

NONE, UNIFORM, SHEAR, TIDAL, SERIES, DOUBLE_GYRE, GRID = range(7)


@njit(cache=True, nogil=True, inline="always")
def _bracket(ax, v):
    """(i, w): ``v`` between ``ax[i]`` and ``ax[i + 1]`` with weight ``w`` on ``i + 1``, clamped."""
    n = ax.shape[0]
    if n == 1 or v <= ax[0]:
        return 0, 0.0
    if v >= ax[n - 1]:
        return n - 2, 1.0
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ax[mid] <= v:
            lo = mid
        else:
            hi = mid
    return lo, (v - ax[lo]) / (ax[lo + 1] - ax[lo])


@njit(cache=True, nogil=True, inline="always")
def _grid_component(g, c, it, wt, iz, wz, i_n, wn, ie, we):
    """Linear in t, trilinear in (z, n, e) of component ``c``; a length-1 axis has weight 0 on its
    (clamped) second index."""
    nt1 = g.shape[1] - 1
    nz1 = g.shape[2] - 1
    nn1 = g.shape[3] - 1
    ne1 = g.shape[4] - 1
    acc = 0.0
    for a in range(2):
        fa = wt if a == 1 else 1.0 - wt
        ta = min(it + a, nt1)
        for b in range(2):
            fb = fa * (wz if b == 1 else 1.0 - wz)
            zb = min(iz + b, nz1)
            for cc in range(2):
                fc = fb * (wn if cc == 1 else 1.0 - wn)
                nc = min(i_n + cc, nn1)
                for d in range(2):
                    fd = fc * (we if d == 1 else 1.0 - we)
                    if fd != 0.0:
                        acc += fd * g[c, ta, zb, nc, min(ie + d, ne1)]
    return acc


@njit(cache=True, nogil=True)
def velocity(cf, x, y, z, t):
    """Inertial current ``(v_n, v_e, v_d)`` (m/s) of field ``cf`` at NED point (x, y, z), time t."""
    p = cf[0]
    kind = int(p[0])
    if kind == UNIFORM:
        return p[1], p[2], p[3]
    if kind == SHEAR:
        s = p[3] + p[4] * (z - p[5])
        if s < 0.0:
            s = 0.0
        return s * p[1], s * p[2], p[6]
    if kind == TIDAL:
        ph = p[3] * t + p[4]
        if p[5] > 0.5:
            return p[1] * math.cos(p[2] + ph), p[1] * math.sin(p[2] + ph), 0.0
        s = p[1] * math.cos(ph)
        return s * math.cos(p[2]), s * math.sin(p[2]), 0.0
    if kind == DOUBLE_GYRE:
        A = p[1]
        eps = p[2]
        st = math.sin(p[3] * t)
        X = (y - p[5]) / p[6]
        Y = (x - p[4]) / p[6]
        a = eps * st
        b = 1.0 - 2.0 * eps * st
        f = a * X * X + b * X
        dfdx = 2.0 * a * X + b
        u_nd = -math.pi * A * math.sin(math.pi * f) * math.cos(math.pi * Y)   # along X (east)
        v_nd = math.pi * A * math.cos(math.pi * f) * math.sin(math.pi * Y) * dfdx   # along Y (north)
        return p[7] * v_nd, p[7] * u_nd, 0.0
    if kind == SERIES or kind == GRID:
        g = cf[5]
        it, wt = _bracket(cf[4], t)
        iz, wz = _bracket(cf[3], z)
        i_n, wn = _bracket(cf[1], x)
        ie, we = _bracket(cf[2], y)
        vn = _grid_component(g, 0, it, wt, iz, wz, i_n, wn, ie, we)
        ve = _grid_component(g, 1, it, wt, iz, wz, i_n, wn, ie, we)
        vd = _grid_component(g, 2, it, wt, iz, wz, i_n, wn, ie, we)
        return vn, ve, vd
    return 0.0, 0.0, 0.0


@njit(cache=True, nogil=True)
def velocities(cf, X, t):
    """``(N, 3)`` currents at the NED points ``X`` (N, 3) at time ``t``."""
    N = X.shape[0]
    out = np.empty((N, 3))
    for i in range(N):
        vn, ve, vd = velocity(cf, X[i, 0], X[i, 1], X[i, 2], t)
        out[i, 0] = vn
        out[i, 1] = ve
        out[i, 2] = vd
    return out


__all__ = ["velocity", "velocities", "NONE", "UNIFORM", "SHEAR", "TIDAL", "SERIES", "DOUBLE_GYRE", "GRID"]
