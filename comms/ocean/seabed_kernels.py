"""Compiled (numba) seabed kernels: the height field h(x, y) with its gradient, and the exact
Euclidean distance of a point to the surface z = h(x, y) (issue 19, item 1).

A seabed is packed into ``kind`` (int) and ``par`` (float64 array), plus the grid arrays (unused,
length-1, for the analytic kinds):

====  ========  ==========================================================================
kind  name      par
====  ========  ==========================================================================
0     flat      [depth]
1     slope     [depth at origin, dh/dx, dh/dy]
2     seamount  [base depth, peak depth, cx, cy, sigma]  h = base - (base - peak) exp(-r^2/(2 sigma^2))
3     ridge     [base depth, crest depth, px, py, cos(heading), sin(heading), sigma]
                 (s = the signed distance across the ridge axis; same Gaussian profile in s)
4     grid      [x0, dx, nx, y0, dy, ny]  Catmull-Rom bicubic of depth[i, j] at (x0 + i dx, y0 + j dy)
====  ========  ==========================================================================

The distance iterates the foot point (qx, qy): project p onto the tangent plane of the surface at
(qx, qy, h(qx, qy)) and take the projection's horizontal part as the next foot (a Gauss-Newton step
on |p - S(q)|^2); every iterate is a point of the surface, so the smallest |p - S| seen is an upper
bound of the distance that converges to it (tests/test_ocean_seabed.py: against a brute-force
fine-grid minimum). The sign is the vertical one (a height field: the point is in the water iff
z < h(x, y)); the outward normal (into the water) is grad(h - z)/|grad(h - z)| at the foot.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_FLAT = 0
KIND_SLOPE = 1
KIND_SEAMOUNT = 2
KIND_RIDGE = 3
KIND_GRID = 4

FOOT_ITERATIONS = 40


@njit(cache=True)
def _cr_weights(t):
    """Catmull-Rom weights of the 4 samples around t in [0, 1) and their derivatives."""
    t2 = t * t
    t3 = t2 * t
    w0 = 0.5 * (-t3 + 2.0 * t2 - t)
    w1 = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    w2 = 0.5 * (-3.0 * t3 + 4.0 * t2 + t)
    w3 = 0.5 * (t3 - t2)
    d0 = 0.5 * (-3.0 * t2 + 4.0 * t - 1.0)
    d1 = 0.5 * (9.0 * t2 - 10.0 * t)
    d2 = 0.5 * (-9.0 * t2 + 8.0 * t + 1.0)
    d3 = 0.5 * (3.0 * t2 - 2.0 * t)
    return w0, w1, w2, w3, d0, d1, d2, d3


@njit(cache=True)
def _grid_h(par, depth, x, y):
    x0, dx, nx, y0, dy, ny = par[0], par[1], int(par[2]), par[3], par[4], int(par[5])
    # clamp to the grid (validate refuses a grid that does not cover the scenario's area)
    u = min(max((x - x0) / dx, 0.0), nx - 1.0)
    v = min(max((y - y0) / dy, 0.0), ny - 1.0)
    i = min(int(math.floor(u)), nx - 2)
    j = min(int(math.floor(v)), ny - 2)
    tu = u - i
    tv = v - j
    a0, a1, a2, a3, da0, da1, da2, da3 = _cr_weights(tu)
    b0, b1, b2, b3, db0, db1, db2, db3 = _cr_weights(tv)
    wa = (a0, a1, a2, a3)
    wda = (da0, da1, da2, da3)
    wb = (b0, b1, b2, b3)
    wdb = (db0, db1, db2, db3)
    h = 0.0
    hu = 0.0
    hv = 0.0
    for p in range(4):
        ii = min(max(i - 1 + p, 0), nx - 1)
        for q in range(4):
            jj = min(max(j - 1 + q, 0), ny - 1)
            val = depth[ii, jj]
            h += wa[p] * wb[q] * val
            hu += wda[p] * wb[q] * val
            hv += wa[p] * wdb[q] * val
    return h, hu / dx, hv / dy


@njit(cache=True)
def seabed_h(kind, par, depth, x, y):
    """(h, dh/dx, dh/dy): seabed depth (m, positive down) and its gradient at (x, y)."""
    if kind == KIND_FLAT:
        return par[0], 0.0, 0.0
    if kind == KIND_SLOPE:
        return par[0] + par[1] * x + par[2] * y, par[1], par[2]
    if kind == KIND_SEAMOUNT:
        base, peak, cx, cy, sig = par[0], par[1], par[2], par[3], par[4]
        ddx = x - cx
        ddy = y - cy
        g = math.exp(-(ddx * ddx + ddy * ddy) / (2.0 * sig * sig))
        amp = base - peak
        return base - amp * g, amp * g * ddx / (sig * sig), amp * g * ddy / (sig * sig)
    if kind == KIND_RIDGE:
        base, crest, px, py, c, s, sig = par[0], par[1], par[2], par[3], par[4], par[5], par[6]
        # across-axis coordinate: the axis points along (c, s); across is (-s, c)
        sd = -s * (x - px) + c * (y - py)
        g = math.exp(-sd * sd / (2.0 * sig * sig))
        amp = base - crest
        dh_ds = amp * g * sd / (sig * sig)
        return base - amp * g, dh_ds * (-s), dh_ds * c
    return _grid_h(par, depth, x, y)


@njit(cache=True)
def seabed_distance_normal(kind, par, depth, px, py, pz):
    """(d, nx, ny, nz, altitude): signed Euclidean distance of p to the seabed (> 0 in the water),
    the unit outward normal (into the water) and the vertical altitude h(px, py) - pz."""
    h0, hx0, hy0 = seabed_h(kind, par, depth, px, py)
    alt = h0 - pz
    best = abs(alt)
    bhx, bhy = hx0, hy0
    qx, qy, hq, hx, hy = px, py, h0, hx0, hy0
    for _ in range(FOOT_ITERATIONS):
        # surface point S = (qx, qy, hq); g = grad(h - z) = (hx, hy, -1)
        gg = hx * hx + hy * hy + 1.0
        t = ((px - qx) * hx + (py - qy) * hy - (pz - hq)) / gg
        nqx = px - t * hx
        nqy = py - t * hy
        step = abs(nqx - qx) + abs(nqy - qy)
        qx, qy = nqx, nqy
        hq, hx, hy = seabed_h(kind, par, depth, qx, qy)
        ex = px - qx
        ey = py - qy
        ez = pz - hq
        dist = math.sqrt(ex * ex + ey * ey + ez * ez)
        if dist < best:
            best, bhx, bhy = dist, hx, hy
        if step < 1e-12:
            break
    gn = math.sqrt(bhx * bhx + bhy * bhy + 1.0)
    sign = 1.0 if alt >= 0.0 else -1.0
    return sign * best, bhx / gn, bhy / gn, -1.0 / gn, alt


@njit(cache=True)
def seabed_distance_normal_many(kind, par, depth, points):
    """Rows of :func:`seabed_distance_normal` for points (N, 3): (d (N,), n (N, 3), altitude (N,))."""
    n = points.shape[0]
    d = np.empty(n)
    nn = np.empty((n, 3))
    alt = np.empty(n)
    for k in range(n):
        dk, nx, ny, nz, ak = seabed_distance_normal(kind, par, depth, points[k, 0], points[k, 1], points[k, 2])
        d[k] = dk
        nn[k, 0] = nx
        nn[k, 1] = ny
        nn[k, 2] = nz
        alt[k] = ak
    return d, nn, alt


@njit(cache=True)
def seabed_h_many(kind, par, depth, xy):
    """h, dh/dx, dh/dy at points xy (N, 2)."""
    n = xy.shape[0]
    out = np.empty((n, 3))
    for k in range(n):
        h, hx, hy = seabed_h(kind, par, depth, xy[k, 0], xy[k, 1])
        out[k, 0] = h
        out[k, 1] = hx
        out[k, 2] = hy
    return out
