"""Compiled obstacle geometry (sec. 5.1): signed distance and outward normal, one point at a time.

Oracle: ``comms/obstacles.py`` (``circle_distance_normal``, ``rectangle_distance_normal``,
``ellipse_distance_normal``); the kernels below repeat its arithmetic scalar by scalar, so they
agree to rounding (tests/test_kernels_guidance.py, 1e-12 relative).

Obstacles are packed once per tick into a float array (K, NCOL) by :func:`pack_obstacle_array`:
row ``[kind, cx, cy, p1, p2, heading, cos(heading), sin(heading)]`` with ``kind`` 0 circle
(p1 = radius), 1 rectangle (p1, p2 = half_length, half_breadth), 2 ellipse (p1, p2 = semi_major,
semi_minor).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_CIRCLE = 0
KIND_RECTANGLE = 1
KIND_ELLIPSE = 2
NCOL = 8

# bisection steps for the ellipse root (same count as the oracle, comms/obstacles.py)
ELLIPSE_BISECTIONS = 80


def pack_obstacle_array(obstacles) -> np.ndarray:
    """Obstacles (Circle / Rectangle / Ellipse, any order) -> float array (K, NCOL), same order."""
    rows = []
    for o in obstacles:
        kind = type(o).__name__
        if kind == "Circle":
            rows.append((KIND_CIRCLE, o.center[0], o.center[1], o.radius, 0.0, 0.0, 1.0, 0.0))
        elif kind == "Rectangle":
            h = o.heading
            rows.append((KIND_RECTANGLE, o.center[0], o.center[1], o.half_length, o.half_breadth, h,
                         math.cos(h), math.sin(h)))
        elif kind == "Ellipse":
            h = o.heading
            rows.append((KIND_ELLIPSE, o.center[0], o.center[1], o.semi_major, o.semi_minor, h,
                         math.cos(h), math.sin(h)))
        else:
            raise TypeError(f"not an obstacle: {o!r}")
    out = np.array(rows, dtype=np.float64).reshape(-1, NCOL)
    return np.ascontiguousarray(out)


@njit(cache=True)
def circle_dn(px, py, cx, cy, radius):
    """(d, nx, ny) of a circle (eqs. 46-47); the normal at the exact centre is (1, 0)."""
    dx = px - cx
    dy = py - cy
    rho = math.hypot(dx, dy)
    d = rho - radius  # eq. 46
    if rho > 0.0:
        return d, dx / rho, dy / rho  # eq. 47
    return d, 1.0, 0.0


@njit(cache=True)
def rectangle_dn(px, py, cx, cy, half_length, half_breadth, c, s):
    """(d, nx, ny) of a rotated rectangle (eqs. 48-49, the oracle's convention)."""
    dx = px - cx
    dy = py - cy
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    sx = -1.0 if lx < 0.0 else 1.0
    sy = -1.0 if ly < 0.0 else 1.0
    qx = abs(lx) - half_length
    qy = abs(ly) - half_breadth
    ox = max(qx, 0.0)
    oy = max(qy, 0.0)
    d_out = math.hypot(ox, oy)
    if d_out > 0.0:
        d = d_out
        nx = ox / d_out
        ny = oy / d_out
    else:
        d = max(qx, qy)
        if qx >= qy:
            nx, ny = 1.0, 0.0
        else:
            nx, ny = 0.0, 1.0
    nx *= sx
    ny *= sy
    return d, c * nx - s * ny, s * nx + c * ny


@njit(cache=True)
def _ellipse_root(n0, rm1, z1, g):
    """Root u of (n0/(u + rm1))^2 + (z1/u)^2 - 1 (eq. 55 rescaled, u = s + 1), fixed-count bisection.

    The oracle's bracket and steps: [z1, 1] inside, [z1, |(n0, z1)|] outside; geometric split while
    the bracket is wider than a factor 4, then halving; no early exit.
    """
    u0 = z1
    u1 = 1.0 if g < 0.0 else math.hypot(n0, z1)
    for _ in range(ELLIPSE_BISECTIONS):
        if u1 > 4.0 * u0:
            u = math.sqrt(u0) * math.sqrt(u1)
        else:
            u = 0.5 * (u0 + u1)
        ratio0 = n0 / (u + rm1)
        ratio1 = z1 / u
        gu = ratio0 * ratio0 + ratio1 * ratio1 - 1.0
        if gu > 0.0:
            u0 = u
        else:
            u1 = u
    return 0.5 * (u0 + u1)


@njit(cache=True)
def ellipse_dn(px, py, cx, cy, a, b, c, s):
    """(d, nx, ny) of a rotated ellipse (eqs. 50-60): closest point, normal = gradient there.

    Robust everywhere (inside, on the axes, at the centre, eccentricities to 1000:1): the oracle's
    algorithm (issue 11), solved for u = s + 1; the documented choice where the closest point is not
    unique (inside on the major axis: the +y one; the centre: the co-vertex (0, +b)).
    """
    dx = px - cx
    dy = py - cy
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    y0 = abs(lx)
    y1 = abs(ly)
    z0 = y0 / a
    z1 = y1 / b
    g = z0 * z0 + z1 * z1 - 1.0
    if y0 > 0.0 and z1 > 0.0:  # general case
        r0 = (a / b) * (a / b)
        rm1 = (a - b) * (a + b) / (b * b)  # r0 - 1 without cancellation
        if g == 0.0:
            x0 = y0
            x1 = y1
        else:
            u = _ellipse_root(r0 * z0, rm1, z1, g)
            x0 = r0 * y0 / (u + rm1)  # eq. 54, u = s + 1
            x1 = y1 / u
    elif y0 == 0.0 and z1 > 0.0:  # on the minor axis: the co-vertex
        x0 = 0.0
        x1 = b
    else:  # on the major axis (or z1 underflows): interior medial segment or the vertex
        numer0 = a * y0
        denom0 = (a - b) * (a + b)
        if numer0 < denom0:
            xde0 = numer0 / (denom0 if denom0 > 0.0 else 1.0)
            x0 = a * xde0
            x1 = b * math.sqrt(max(1.0 - xde0 * xde0, 0.0))
        else:
            x0 = a
            x1 = 0.0
    dist = math.hypot(x0 - y0, x1 - y1)
    d = -dist if g < 0.0 else dist
    q = b / a
    gx = x0 * (-1.0 if lx < 0.0 else 1.0) * (q * q)  # eq. 60, scaled by b^2
    gy = x1 * (-1.0 if ly < 0.0 else 1.0)
    norm = math.hypot(gx, gy)
    nx = gx / norm
    ny = gy / norm
    return d, c * nx - s * ny, s * nx + c * ny


@njit(cache=True)
def obstacle_dn(px, py, row):
    """(d, nx, ny) of one packed obstacle row."""
    kind = int(row[0])
    if kind == KIND_CIRCLE:
        return circle_dn(px, py, row[1], row[2], row[3])
    if kind == KIND_RECTANGLE:
        return rectangle_dn(px, py, row[1], row[2], row[3], row[4], row[6], row[7])
    return ellipse_dn(px, py, row[1], row[2], row[3], row[4], row[6], row[7])


@njit(cache=True)
def distance_normal_into(px, py, obs, d_out, n_out):
    """All K packed obstacles at one point: d_out (K,), n_out (K, 2) filled in place."""
    for k in range(obs.shape[0]):
        d, nx, ny = obstacle_dn(px, py, obs[k])
        d_out[k] = d
        n_out[k, 0] = nx
        n_out[k, 1] = ny


@njit(cache=True)
def distance_normal_points(points, obs):
    """All K packed obstacles at N points: d (N, K), n (N, K, 2)."""
    n_pts = points.shape[0]
    k_obs = obs.shape[0]
    d = np.empty((n_pts, k_obs))
    n = np.empty((n_pts, k_obs, 2))
    for i in range(n_pts):
        distance_normal_into(points[i, 0], points[i, 1], obs, d[i], n[i])
    return d, n


# ----------------------------------------------------------------------------------------------
# Python glue: pack once (cached), no math here

_OBS_CACHE: dict = {}
_CACHE_MAX = 256
_NO_OBSTACLES = np.zeros((0, NCOL))


def obstacle_array(obstacles) -> np.ndarray:
    """Packed obstacles (K, NCOL) for a sequence of obstacles or a PackedObstacles.

    Cached on the identities of the (frozen) obstacle objects, so a list re-built every tick from the
    same obstacles packs once, and a list mutated in place is re-packed.
    """
    if hasattr(obstacles, "circles") and hasattr(obstacles, "order"):  # PackedObstacles (frozen)
        hit = _OBS_CACHE.get(id(obstacles))
        if hit is not None and hit[0] is obstacles:
            return hit[1]
        arr = _from_packed(obstacles)
        _OBS_CACHE[id(obstacles)] = (obstacles, arr)
        return arr
    if isinstance(obstacles, np.ndarray):
        return np.ascontiguousarray(obstacles, dtype=np.float64)
    items = tuple(obstacles)
    if not items:
        return _NO_OBSTACLES
    key = tuple(id(o) for o in items)
    hit = _OBS_CACHE.get(key)
    if hit is not None:
        return hit[1]
    if len(_OBS_CACHE) >= _CACHE_MAX:
        _OBS_CACHE.clear()
    arr = pack_obstacle_array(items)
    _OBS_CACHE[key] = (items, arr)  # the objects are held, so their ids are not reused
    return arr


def _from_packed(packed) -> np.ndarray:
    rows = []
    c, r = packed.circles
    for i in range(c.shape[0]):
        rows.append((KIND_CIRCLE, c[i, 0], c[i, 1], r[i], 0.0, 0.0, 1.0, 0.0))
    for kind, block in ((KIND_RECTANGLE, packed.rectangles), (KIND_ELLIPSE, packed.ellipses)):
        c, a, b, h = block
        for i in range(c.shape[0]):
            rows.append((kind, c[i, 0], c[i, 1], a[i], b[i], h[i], math.cos(h[i]), math.sin(h[i])))
    arr = np.array(rows, dtype=np.float64).reshape(-1, NCOL)
    return np.ascontiguousarray(arr[np.asarray(packed.order, dtype=np.int64)])


def signed_distances(obstacles, points) -> np.ndarray:
    """Compiled ``world.model.clearances``: (N, K) signed distances of N points to K obstacles."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    return distance_normal_points(pts, obstacle_array(obstacles))[0]


__all__ = [
    "KIND_CIRCLE",
    "KIND_ELLIPSE",
    "KIND_RECTANGLE",
    "NCOL",
    "circle_dn",
    "distance_normal_into",
    "distance_normal_points",
    "ellipse_dn",
    "obstacle_array",
    "obstacle_dn",
    "pack_obstacle_array",
    "rectangle_dn",
    "signed_distances",
]
