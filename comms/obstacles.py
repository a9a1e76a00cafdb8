"""Obstacle primitives of sec. 5.1: circle, rectangle, ellipse.

Every obstacle gives, for points ``x`` of the guidance plane, the signed distance ``d`` to its
boundary (negative inside) and the unit outward normal ``n`` (the gradient of ``d``; it still points
out when the point is inside). These feed the potentials of sec. 2.3 (``P_i = p_i(d_i(x))``).

Decisions on the chapter's errata:
- Rectangles (eqs. 48-49): ``half_length`` (a) and ``half_breadth`` (b) are half-extents along the
  rectangle's own x and y axes; the box is rotated by ``heading`` (rad, from global x towards y).
- Ellipses (eqs. 50-62): closest point by Eberly's robust bisection on the 1-D root of eq. 55 (in
  the first quadrant of the ellipse's own frame, by symmetry), solved for u = s + 1 so that points
  next to the major axis keep their precision (issue 11); the normal is the normalized
  gradient of eq. 50 at the closest point (eq. 60), not the radial direction of eqs. 61-62.

All kernels broadcast over leading dimensions, so one obstacle can be evaluated at many points and
many obstacles (packed with :func:`pack_obstacles`) at one or many points.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

# Bisection steps for the root of the ellipse's secular equation (geometric while the bracket is
# wider than a factor 4, then halving): ~11 + ~55 reach the float's resolution from any bracket;
# tests/test_ellipse_robust.py checks 1e-9 of the size against a 50-digit reference.
_ELLIPSE_BISECTIONS = 80


def _rotate_to_local(points: np.ndarray, center: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Global points -> obstacle frame (T_i of sec. 5.1): translate, then rotate by -heading."""
    dx = points[..., 0] - center[..., 0]
    dy = points[..., 1] - center[..., 1]
    c, s = np.cos(heading), np.sin(heading)
    return np.stack((c * dx + s * dy, -s * dx + c * dy), axis=-1)


def _rotate_to_global(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Obstacle-frame vectors -> global frame (T_i^-1 without translation)."""
    c, s = np.cos(heading), np.sin(heading)
    vx, vy = vectors[..., 0], vectors[..., 1]
    return np.stack((c * vx - s * vy, s * vx + c * vy), axis=-1)


def _sign_nonzero(x: np.ndarray) -> np.ndarray:
    """sign() that maps 0 to +1 (a point on a symmetry axis takes the positive side)."""
    return np.where(x < 0.0, -1.0, 1.0)


def circle_distance_normal(points, center, radius):
    """Signed distance and outward normal of circles (eqs. 46-47); broadcasting.

    At the exact centre the normal is undefined; (1, 0) is returned there.
    """
    points = np.asarray(points, dtype=float)
    center = np.asarray(center, dtype=float)
    radius = np.asarray(radius, dtype=float)
    delta = points - center
    rho = np.hypot(delta[..., 0], delta[..., 1])
    d = rho - radius  # eq. 46 (signed: negative inside)
    safe = rho > 0.0
    rho_safe = np.where(safe, rho, 1.0)
    nx = np.where(safe, delta[..., 0] / rho_safe, 1.0)  # eq. 47
    ny = np.where(safe, delta[..., 1] / rho_safe, 0.0)
    return d, np.stack((nx, ny), axis=-1)


def rectangle_distance_normal(points, center, half_length, half_breadth, heading):
    """Signed distance and outward normal of rotated rectangles (eqs. 48-49, one convention).

    Outside: Euclidean distance to the box, normal from the closest boundary point (a face normal,
    or the corner direction). Inside: minus the distance to the nearest face, normal of that face.
    """
    points = np.asarray(points, dtype=float)
    center = np.asarray(center, dtype=float)
    heading = np.asarray(heading, dtype=float)
    half = np.stack(np.broadcast_arrays(np.asarray(half_length, float), np.asarray(half_breadth, float)),
                    axis=-1)
    p = _rotate_to_local(points, center, heading)
    sgn = _sign_nonzero(p)
    q = np.abs(p) - half  # per-axis excess over the half extents
    q_out = np.maximum(q, 0.0)
    d_out = np.hypot(q_out[..., 0], q_out[..., 1])
    outside = d_out > 0.0
    q_max = np.maximum(q[..., 0], q[..., 1])
    d = np.where(outside, d_out, q_max)
    # outside: n = sign(p) * q_out / |q_out| ; inside or on the boundary: the face of largest q
    d_out_safe = np.where(outside, d_out, 1.0)
    face_x = q[..., 0] >= q[..., 1]
    n_in = np.stack((np.where(face_x, 1.0, 0.0), np.where(face_x, 0.0, 1.0)), axis=-1)
    n_loc = np.where(outside[..., None], q_out / d_out_safe[..., None], n_in) * sgn
    return d, _rotate_to_global(n_loc, heading)


def _ellipse_root(n0: np.ndarray, rm1: np.ndarray, z1: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Root u of G(u) = (n0/(u + rm1))^2 + (z1/u)^2 - 1 (eq. 55 rescaled), bisection.

    Eberly's secular equation in s, shifted to u = s + 1 so that it keeps full relative precision
    when the point is close to the major axis (there s -> -1 and s + 1 cancelled to 0 or to garbage:
    issue 11). ``z = y/e`` with y in the first quadrant and z1 > 0, ``n0 = r0 z0``,
    ``rm1 = r0 - 1 = (e0^2 - e1^2)/e1^2 >= 0``. G is strictly decreasing on u > 0; the root lies in
    [z1, 1] inside (g < 0) and [z1, |(n0, z1)|] outside. A bracket wider than a factor 4 is split
    at its geometric mean (z1 may be as small as the smallest subnormal: about 11 such steps take
    any bracket below a factor 4), a narrower one at its midpoint (about 55 steps reach the
    float's resolution). Fixed step count, no early exit, branch-free: ports to a compiled kernel.
    """
    u0 = z1
    u1 = np.where(g < 0.0, 1.0, np.hypot(n0, z1))
    for _ in range(_ELLIPSE_BISECTIONS):
        u = np.where(u1 > 4.0 * u0, np.sqrt(u0) * np.sqrt(u1), 0.5 * (u0 + u1))
        ratio0 = n0 / (u + rm1)
        ratio1 = z1 / u
        gu = ratio0 * ratio0 + ratio1 * ratio1 - 1.0
        pos = gu > 0.0
        u0 = np.where(pos, u, u0)
        u1 = np.where(pos, u1, u)
    return 0.5 * (u0 + u1)


def ellipse_closest_point(points_local, semi_major, semi_minor):
    """Closest boundary point of axis-aligned ellipses (x/a)^2 + (y/b)^2 = 1 (eq. 50), a >= b.

    Eberly, "Distance from a point to an ellipse, an ellipsoid, or a hyperellipsoid" (2013): work in
    the first quadrant (y0, y1) = (|x|, |y|) with (e0, e1) = (a, b), and

    - y1 > 0 with y0 > 0 (z1 = y1/e1 > 0, general case): bisect the secular equation for u = s + 1
      (:func:`_ellipse_root`), x0 = r0 y0/(u + r0 - 1), x1 = y1/u (eq. 54 with t = (u - 1) e1^2);
      on the boundary (g = 0) the point itself;
    - y0 = 0 (on the minor axis, or z1 underflowing is handled below): the co-vertex (0, e1);
    - y1 = 0 or z1 = 0 (on the major axis): inside the medial segment y0 < (e0^2 - e1^2)/e0 the
      closest points are (x0, +-x1) with x0 = e0^2 y0/(e0^2 - e1^2), x1 = e1 sqrt(1 - (x0/e0)^2),
      the +y one is returned (a documented choice: sign(0) = +1); beyond it the vertex (e0, 0).

    At the centre of a non-circular ellipse that is the co-vertex (0, +b); of a circle, (a, 0).
    Finite for every finite input whose squares (x/b)^2 do not overflow. Returns (closest point
    (..., 2) with the input's signs, distance >= 0, g = (x/a)^2 + (y/b)^2 - 1 (< 0 inside)).
    """
    p = np.asarray(points_local, dtype=float)
    e0 = np.asarray(semi_major, dtype=float)
    e1 = np.asarray(semi_minor, dtype=float)
    y0 = np.abs(p[..., 0])
    y1 = np.abs(p[..., 1])
    e0, e1, y0, y1 = np.broadcast_arrays(e0, e1, y0, y1)

    z0 = y0 / e0
    z1 = y1 / e1
    g = z0 * z0 + z1 * z1 - 1.0
    r0 = (e0 / e1) ** 2
    rm1 = (e0 - e1) * (e0 + e1) / (e1 * e1)  # r0 - 1 without cancellation
    general = (y0 > 0.0) & (z1 > 0.0)
    z1_safe = np.where(general, z1, 1.0)
    u = _ellipse_root(np.where(general, r0 * z0, 0.0), rm1, z1_safe, np.where(general, g, -1.0))
    x0_gen = r0 * y0 / (u + rm1)  # eq. 54, u = s + 1
    x1_gen = y1 / u
    on_boundary = general & (g == 0.0)
    x0_gen = np.where(on_boundary, y0, x0_gen)
    x1_gen = np.where(on_boundary, y1, x1_gen)

    # on the major axis (y1 == 0, or so close that z1 underflows): medial segment or the vertex
    numer0 = e0 * y0
    denom0 = (e0 - e1) * (e0 + e1)
    medial = numer0 < denom0
    xde0 = np.where(medial, numer0 / np.where(denom0 > 0.0, denom0, 1.0), 1.0)
    x0_ax = np.where(medial, e0 * xde0, e0)
    x1_ax = np.where(medial, e1 * np.sqrt(np.maximum(1.0 - xde0 * xde0, 0.0)), 0.0)

    minor_axis = (y0 == 0.0) & (z1 > 0.0)  # the co-vertex (0, e1)
    x0 = np.where(general, x0_gen, np.where(minor_axis, 0.0, x0_ax))
    x1 = np.where(general, x1_gen, np.where(minor_axis, e1, x1_ax))
    dist = np.hypot(x0 - y0, x1 - y1)
    closest = np.stack((x0 * _sign_nonzero(p[..., 0]), x1 * _sign_nonzero(p[..., 1])), axis=-1)
    return closest, dist, g


def ellipse_distance_normal(points, center, semi_major, semi_minor, heading):
    """Signed distance and outward normal of rotated ellipses (eqs. 50-60, robust closest point).

    The normal is the normalized gradient (x_e/a^2, y_e/b^2) at the closest point x_e (eq. 60),
    computed as (x_e (b/a)^2, y_e) (same direction, no a^2 overflow). Where the closest point is
    not unique (inside on the major axis, the centre) it is the documented choice of
    :func:`ellipse_closest_point`; always finite and of unit length.
    """
    points = np.asarray(points, dtype=float)
    heading = np.asarray(heading, dtype=float)
    a = np.asarray(semi_major, dtype=float)
    b = np.asarray(semi_minor, dtype=float)
    p = _rotate_to_local(points, np.asarray(center, dtype=float), heading)
    closest, dist, g = ellipse_closest_point(p, a, b)
    d = np.where(g < 0.0, -dist, dist)
    q = b / a
    gx = closest[..., 0] * (q * q)  # eq. 60, scaled by b^2
    gy = closest[..., 1]
    norm = np.hypot(gx, gy)  # > 0: the closest point is on the boundary, never the centre
    n_loc = np.stack((gx / norm, gy / norm), axis=-1)
    return d, _rotate_to_global(n_loc, heading)


def _as_point(value: Any, name: str) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be two finite numbers, got {value!r}") from exc
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be two finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]))


def _as_positive(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from exc
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return x


def _as_angle(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a finite number (rad), got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a finite number (rad), got {value!r}") from exc
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number (rad), got {value!r}")
    return x


def _dn_public(kernel_out, points: np.ndarray):
    d, n = kernel_out
    if points.ndim == 1:
        return float(d), n.reshape(2)
    return d, n


def _check_points(points) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.shape[-1:] != (2,) or arr.ndim not in (1, 2):
        raise ValueError(f"points must have shape (2,) or (N, 2), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Circle:
    """Circle of sec. 5.1.1: ``center`` (m, global x y) and ``radius`` (m)."""

    center: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _as_point(self.center, "circle center"))
        object.__setattr__(self, "radius", _as_positive(self.radius, "circle radius"))

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest centre-based disc containing the obstacle (m)."""
        return self.radius

    def distance_normal(self, points):
        """(d, n): signed distance (N,) and unit outward normal (N, 2); (2,) in -> (float, (2,))."""
        pts = _check_points(points)
        return _dn_public(circle_distance_normal(pts, np.array(self.center), self.radius), pts)

    def to_dict(self) -> dict:
        return {"kind": "circle", "center": [self.center[0], self.center[1]], "radius": self.radius}


@dataclass(frozen=True)
class Rectangle:
    """Rectangle of sec. 5.1.2: half-extents along its own axes, rotated by ``heading`` (rad)."""

    center: tuple[float, float]
    half_length: float
    half_breadth: float
    heading: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _as_point(self.center, "rectangle center"))
        object.__setattr__(self, "half_length", _as_positive(self.half_length, "rectangle half_length"))
        object.__setattr__(self, "half_breadth", _as_positive(self.half_breadth, "rectangle half_breadth"))
        object.__setattr__(self, "heading", _as_angle(self.heading, "rectangle heading"))

    @property
    def bounding_radius(self) -> float:
        return math.hypot(self.half_length, self.half_breadth)

    def distance_normal(self, points):
        pts = _check_points(points)
        return _dn_public(rectangle_distance_normal(pts, np.array(self.center), self.half_length,
                                                    self.half_breadth, self.heading), pts)

    def to_dict(self) -> dict:
        return {"kind": "rectangle", "center": [self.center[0], self.center[1]],
                "half_length": self.half_length, "half_breadth": self.half_breadth,
                "heading": self.heading}


@dataclass(frozen=True)
class Ellipse:
    """Ellipse of sec. 5.1.3: ``semi_major >= semi_minor`` (m), major axis at ``heading`` (rad)."""

    center: tuple[float, float]
    semi_major: float
    semi_minor: float
    heading: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _as_point(self.center, "ellipse center"))
        a = _as_positive(self.semi_major, "ellipse semi_major")
        b = _as_positive(self.semi_minor, "ellipse semi_minor")
        if b > a:
            raise ValueError(f"ellipse semi_minor ({b}) must not exceed semi_major ({a}); "
                             "swap them and add pi/2 to heading")
        object.__setattr__(self, "semi_major", a)
        object.__setattr__(self, "semi_minor", b)
        object.__setattr__(self, "heading", _as_angle(self.heading, "ellipse heading"))

    @property
    def bounding_radius(self) -> float:
        return self.semi_major

    def distance_normal(self, points):
        pts = _check_points(points)
        return _dn_public(ellipse_distance_normal(pts, np.array(self.center), self.semi_major,
                                                  self.semi_minor, self.heading), pts)

    def to_dict(self) -> dict:
        return {"kind": "ellipse", "center": [self.center[0], self.center[1]],
                "semi_major": self.semi_major, "semi_minor": self.semi_minor, "heading": self.heading}


Obstacle = Union[Circle, Rectangle, Ellipse]

_KINDS: dict[str, tuple[type, tuple[str, ...], tuple[str, ...]]] = {
    # kind: (class, required keys, optional keys)
    "circle": (Circle, ("center", "radius"), ()),
    "rectangle": (Rectangle, ("center", "half_length", "half_breadth"), ("heading",)),
    "ellipse": (Ellipse, ("center", "semi_major", "semi_minor"), ("heading",)),
}


def obstacle_from_dict(d: Mapping[str, Any]) -> Obstacle:
    """Build an obstacle from ``{"kind": "circle"|"rectangle"|"ellipse", ...}`` (see ``to_dict``).

    Unknown kinds, missing or unknown keys and non-finite or non-positive sizes raise ValueError.
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"obstacle must be a mapping with a 'kind' key, got {type(d).__name__}")
    kind = d.get("kind")
    if kind not in _KINDS:
        raise ValueError(f"obstacle kind must be one of {sorted(_KINDS)}, got {kind!r}")
    cls, required, optional = _KINDS[kind]
    keys = set(d) - {"kind"}
    missing = [k for k in required if k not in keys]
    if missing:
        raise ValueError(f"{kind} obstacle is missing key(s) {missing}")
    unknown = sorted(keys - set(required) - set(optional))
    if unknown:
        raise ValueError(f"{kind} obstacle has unknown key(s) {unknown}; allowed: "
                         f"{list(required) + list(optional)}")
    return cls(**{k: d[k] for k in keys})


@dataclass(frozen=True)
class PackedObstacles:
    """Obstacles grouped by kind as arrays, for evaluating all of them at once (no Python loop).

    ``distance_normal(points)`` returns d (..., K) and n (..., K, 2) for K obstacles in the order
    given to :func:`pack_obstacles`; ``centers`` (K, 2) and ``bounding_radii`` (K,) in that order.
    """

    circles: tuple[np.ndarray, np.ndarray]
    rectangles: tuple[np.ndarray, ...]
    ellipses: tuple[np.ndarray, ...]
    order: np.ndarray  # permutation: packed (circles, rectangles, ellipses) -> given order
    centers: np.ndarray
    bounding_radii: np.ndarray
    _cache: dict = field(default_factory=dict, compare=False, repr=False)  # derived static geometry

    def __len__(self) -> int:
        return int(self.centers.shape[0])

    def half_widths(self, direction):
        """Support half-widths (..., K) along unit directions (..., 2): obstacle k spans
        [c_k . e - w_k, c_k . e + w_k] when projected on e (exact for every kind)."""
        e = np.asarray(direction, dtype=float)[..., None, :]  # (..., 1, 2)
        parts = []
        c, r = self.circles
        if c.shape[0]:
            parts.append(np.broadcast_to(r, e.shape[:-2] + r.shape))
        for (c, a, b, h), ellipse in ((self.rectangles, False), (self.ellipses, True)):
            if c.shape[0]:
                ch, sh = np.cos(h), np.sin(h)
                pa = e[..., 0] * ch + e[..., 1] * sh  # e along the obstacle's own x axis
                pb = -e[..., 0] * sh + e[..., 1] * ch
                parts.append(np.hypot(a * pa, b * pb) if ellipse else a * np.abs(pa) + b * np.abs(pb))
        if not parts:
            return np.zeros(e.shape[:-2] + (0,))
        return np.concatenate(parts, axis=-1)[..., self.order]

    def boundary_samples(self, per_obstacle: int = 256) -> np.ndarray:
        """(K, per_obstacle, 2) points on each obstacle's boundary (global frame), in the given order."""
        t = np.arange(per_obstacle) / per_obstacle
        th = 2.0 * np.pi * t
        out = []
        c, r = self.circles
        if c.shape[0]:
            out.append(c[:, None, :] + r[:, None, None] * np.stack((np.cos(th), np.sin(th)), -1)[None])
        for (c, a, b, h), ellipse in ((self.rectangles, False), (self.ellipses, True)):
            if not c.shape[0]:
                continue
            a_, b_ = a[:, None], b[:, None]
            if ellipse:
                lx, ly = a_ * np.cos(th)[None], b_ * np.sin(th)[None]
            else:  # perimeter by arc length, counter-clockwise from (a, -b)
                s = t[None] * 4.0 * (a_ + b_)
                lx = np.select([s < 2 * b_, s < 2 * b_ + 2 * a_, s < 4 * b_ + 2 * a_],
                               [np.broadcast_to(a_, s.shape), a_ - (s - 2 * b_),
                                np.broadcast_to(-a_, s.shape)], -a_ + (s - 4 * b_ - 2 * a_))
                ly = np.select([s < 2 * b_, s < 2 * b_ + 2 * a_, s < 4 * b_ + 2 * a_],
                               [-b_ + s, np.broadcast_to(b_, s.shape), b_ - (s - 2 * b_ - 2 * a_)],
                               np.broadcast_to(-b_, s.shape))
            ch, sh = np.cos(h)[:, None], np.sin(h)[:, None]
            out.append(np.stack((c[:, None, 0] + ch * lx - sh * ly, c[:, None, 1] + sh * lx + ch * ly), -1))
        if not out:
            return np.zeros((0, per_obstacle, 2))
        return np.concatenate(out, axis=0)[self.order]

    def gaps(self) -> np.ndarray:
        """(K, K) symmetric approximate clearance between obstacles (m; negative when they overlap,
        0 on the diagonal): the smallest signed distance from one's boundary samples (256 each) to
        the other, which overestimates a positive gap by at most the sampling's sagitta. Cached."""
        if "gaps" not in self._cache:
            K = len(self)
            if K == 0:
                g = np.zeros((0, 0))
            else:
                pts = self.boundary_samples()  # (K, S, 2)
                d, _ = self.distance_normal(pts.reshape(-1, 2))  # (K S, K)
                m = d.reshape(K, -1, K).min(axis=1)  # m[i, j]: from i's boundary to j
                g = np.minimum(m, m.T)
                np.fill_diagonal(g, 0.0)
            g.flags.writeable = False
            self._cache["gaps"] = g
        return self._cache["gaps"]

    def distance_normal(self, points):
        pts = np.asarray(points, dtype=float)[..., None, :]  # (..., 1, 2) broadcast against (K,)
        parts_d, parts_n = [], []
        c, r = self.circles
        if c.shape[0]:
            d, n = circle_distance_normal(pts, c, r)
            parts_d.append(d)
            parts_n.append(n)
        c, a, b, h = self.rectangles
        if c.shape[0]:
            d, n = rectangle_distance_normal(pts, c, a, b, h)
            parts_d.append(d)
            parts_n.append(n)
        c, a, b, h = self.ellipses
        if c.shape[0]:
            d, n = ellipse_distance_normal(pts, c, a, b, h)
            parts_d.append(d)
            parts_n.append(n)
        lead = pts.shape[:-2]
        if not parts_d:
            return np.zeros(lead + (0,)), np.zeros(lead + (0, 2))
        d = np.concatenate(parts_d, axis=-1)
        n = np.concatenate(parts_n, axis=-2)
        return d[..., self.order], n[..., self.order, :]


def pack_obstacles(obstacles: Iterable[Obstacle] | PackedObstacles) -> PackedObstacles:
    """Group obstacles by kind into arrays (idempotent on an already packed set).

    The same obstacles (equal values, same order) give the same cached, read-only object, so that
    derived static geometry (``gaps``) is computed once per obstacle set, not once per call.
    """
    if isinstance(obstacles, PackedObstacles):
        return obstacles
    obs = tuple(obstacles)
    try:
        return _pack_cached(obs)
    except TypeError:  # unhashable: not obstacles; _pack raises the clear error
        return _pack(obs)


@functools.lru_cache(maxsize=256)
def _pack_cached(obs: tuple) -> PackedObstacles:
    return _pack(obs)


def _pack(obs: tuple) -> PackedObstacles:
    circ = [o for o in obs if isinstance(o, Circle)]
    rect = [o for o in obs if isinstance(o, Rectangle)]
    ell = [o for o in obs if isinstance(o, Ellipse)]
    if len(circ) + len(rect) + len(ell) != len(obs):
        bad = next(o for o in obs if not isinstance(o, (Circle, Rectangle, Ellipse)))
        raise TypeError(f"not an obstacle: {bad!r}")
    packed_list = circ + rect + ell
    position = {id(o): i for i, o in enumerate(packed_list)}
    order = np.array([position[id(o)] for o in obs], dtype=int)

    def arr(items: Sequence[Any], attr: str) -> np.ndarray:
        return np.array([getattr(o, attr) for o in items], dtype=float)

    def centers(items: Sequence[Any]) -> np.ndarray:
        return np.array([o.center for o in items], dtype=float).reshape(-1, 2)

    packed = PackedObstacles(
        circles=(centers(circ), arr(circ, "radius")),
        rectangles=(centers(rect), arr(rect, "half_length"), arr(rect, "half_breadth"),
                    arr(rect, "heading")),
        ellipses=(centers(ell), arr(ell, "semi_major"), arr(ell, "semi_minor"), arr(ell, "heading")),
        order=order,
        centers=np.array([o.center for o in obs], dtype=float).reshape(-1, 2),
        bounding_radii=np.array([o.bounding_radius for o in obs], dtype=float),
    )
    for a in (*packed.circles, *packed.rectangles, *packed.ellipses, packed.order, packed.centers,
              packed.bounding_radii):
        a.flags.writeable = False  # shared through the cache
    return packed


# --- the one wire form (Sensing entries): flat floats, the centre split into cx, cy, plus an id ---
# kind -> ((field, must_be_positive), ...) in wire order; derived from _KINDS so the config form
# (to_dict / obstacle_from_dict) and the wire form cannot drift apart. comms.messages validates
# Sensing entries against it.
WIRE_FIELDS: dict[str, tuple[tuple[str, bool], ...]] = {
    kind: (("cx", False), ("cy", False)) + tuple((k, k != "heading") for k in required[1:] + optional)
    for kind, (_cls, required, optional) in _KINDS.items()
}


def to_wire(ob: Obstacle, ident: int) -> dict:
    """An obstacle as a :class:`comms.messages.Sensing` entry: flat floats and its ``id``."""
    d = ob.to_dict()
    cx, cy = d.pop("center")
    return {"kind": d.pop("kind"), "cx": float(cx), "cy": float(cy),
            **{k: float(v) for k, v in d.items()}, "id": ident}


def from_wire(entry: Mapping[str, Any]) -> Obstacle:
    """The obstacle of one Sensing entry (inverse of :func:`to_wire`, ``id`` dropped)."""
    d = {k: v for k, v in entry.items() if k not in ("id", "cx", "cy")}
    d["center"] = (entry["cx"], entry["cy"])
    return obstacle_from_dict(d)


_WIRE_CACHE: dict[tuple, Obstacle] = {}
_WIRE_CACHE_MAX = 4096


def obstacles_from_wire(entries: Iterable[Mapping[str, Any]]) -> list[Obstacle]:
    """Obstacle shapes from the entries of a Sensing message.

    The shapes are frozen values: an entry seen before (the same obstacle sensed again, tick after
    tick) gives back the same object, so it is neither rebuilt nor re-packed by guidance (whose
    set-up cache keys on the objects' identities)."""
    out = []
    for e in entries:
        key = tuple(sorted(e.items()))
        ob = _WIRE_CACHE.get(key)
        if ob is None:
            if len(_WIRE_CACHE) >= _WIRE_CACHE_MAX:
                _WIRE_CACHE.clear()
            ob = _WIRE_CACHE[key] = from_wire(e)
        out.append(ob)
    return out

__all__ = [
    "WIRE_FIELDS",
    "Circle",
    "Ellipse",
    "Obstacle",
    "PackedObstacles",
    "Rectangle",
    "circle_distance_normal",
    "ellipse_closest_point",
    "ellipse_distance_normal",
    "from_wire",
    "obstacle_from_dict",
    "obstacles_from_wire",
    "pack_obstacles",
    "rectangle_distance_normal",
    "to_wire",
]

