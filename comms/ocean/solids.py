"""Obstacles as solids of the water column (issue 19, item 1): signed distance and outward normal in 3-D.

Coordinates are NED: ``x`` north, ``y`` east, ``z`` down (depth, m). Two kinds of solid:

- :class:`Sphere` (centre ``(x, y, z)``, radius);
- :class:`Prism`: a vertical extrusion of one of today's planar shapes (circle = vertical cylinder,
  rectangle, ellipse; ``comms/obstacles.py``) between the depths ``top_m`` and ``bottom_m``. Either may
  be ``None``: the prism then reaches through the surface or into the seabed, so without both it
  spans the whole water column and is exactly the planar obstacle (every 2-D scenario is the
  special case). A surface obstruction (a ship's hull, an ice keel) is ``top_m = None`` with a keel
  depth ``bottom_m``.

The prism's distance is the exact Euclidean signed distance of an extrusion: with the planar signed
distance ``d2`` (exact for the three shapes) and the slab distance ``dz = max(top - z, z - bottom)``,
``d = |(max(d2, 0), max(dz, 0))|`` outside both, else ``max(d2, dz)`` (negative inside); the normal
is the gradient of ``d``. Without a top or bottom ``dz = -inf``, so ``d = d2`` and the normal is
``(n2, 0)`` bit for bit.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Union

import numpy as np

from comms.obstacles import Circle, Ellipse, Obstacle, Rectangle, obstacle_from_dict


def _check_points3(points) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.shape[-1:] != (3,) or arr.ndim not in (1, 2):
        raise ValueError(f"points must have shape (3,) or (N, 3), got {arr.shape}")
    return arr


def _public(d: np.ndarray, n: np.ndarray, points: np.ndarray):
    if points.ndim == 1:
        return float(d[0]), n.reshape(-1, 3)[0]
    return d, n


def _finite_depth(value: Any, name: str) -> float | None:
    if value is None:
        return None
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite depth (m) or absent, got {value!r}")
    return v


@dataclass(frozen=True)
class Sphere:
    """A sphere: ``center`` (x, y, z) m (z = depth), ``radius`` m."""

    center: tuple[float, float, float]
    radius: float

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in self.center)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"sphere center must be 3 finite numbers [x, y, z], got {self.center!r}")
        r = float(self.radius)
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"sphere radius must be a positive finite number, got {self.radius!r}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", r)

    @property
    def bounding_radius(self) -> float:
        """Horizontal radius of the smallest centre-based disc containing the solid (m)."""
        return self.radius

    @property
    def center_xy(self) -> tuple[float, float]:
        return (self.center[0], self.center[1])

    @property
    def depth_range(self) -> tuple[float, float]:
        return (self.center[2] - self.radius, self.center[2] + self.radius)

    def distance_normal(self, points):
        """(d, n): signed distance (N,) and unit outward normal (N, 3); (3,) in -> (float, (3,)).
        At the exact centre the normal is (1, 0, 0)."""
        pts = _check_points3(points)
        p = pts.reshape(-1, 3)
        delta = p - np.asarray(self.center)
        rho = np.sqrt(np.sum(delta * delta, axis=-1))
        safe = rho > 0.0
        n = np.where(safe[:, None], delta / np.where(safe, rho, 1.0)[:, None], np.array([1.0, 0.0, 0.0]))
        return _public(rho - self.radius, n, pts)

    def to_dict(self) -> dict:
        return {"kind": "sphere", "center": list(self.center), "radius": self.radius}


@dataclass(frozen=True)
class Prism:
    """A vertical prism: a planar ``shape`` extruded between depths ``top_m`` and ``bottom_m``
    (m, z down; ``None`` = through the surface / into the seabed)."""

    shape: Obstacle
    top_m: float | None = None
    bottom_m: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.shape, (Circle, Rectangle, Ellipse)):
            raise ValueError(f"prism shape must be a circle, rectangle or ellipse, got {self.shape!r}")
        top = _finite_depth(self.top_m, "top_m")
        bottom = _finite_depth(self.bottom_m, "bottom_m")
        if top is not None and bottom is not None and not bottom > top:
            raise ValueError(f"top_m ({top}) must be above (less than) bottom_m ({bottom})")
        object.__setattr__(self, "top_m", top)
        object.__setattr__(self, "bottom_m", bottom)

    @property
    def planar(self) -> bool:
        """True when the prism spans the water column (the planar obstacle)."""
        return self.top_m is None and self.bottom_m is None

    @property
    def bounding_radius(self) -> float:
        return self.shape.bounding_radius

    @property
    def center_xy(self) -> tuple[float, float]:
        return self.shape.center

    @property
    def depth_range(self) -> tuple[float, float]:
        return (-math.inf if self.top_m is None else self.top_m,
                math.inf if self.bottom_m is None else self.bottom_m)

    def distance_normal(self, points):
        """(d, n): exact signed distance (N,) and unit outward normal (N, 3) of the extrusion."""
        pts = _check_points3(points)
        p = pts.reshape(-1, 3)
        d2, n2 = self.shape.distance_normal(p[:, :2])
        d2 = np.asarray(d2, float).reshape(-1)
        n2 = np.asarray(n2, float).reshape(-1, 2)
        top, bottom = self.depth_range
        z = p[:, 2]
        above = top - z            # > 0 above the top face
        below = z - bottom         # > 0 below the bottom face
        dz = np.maximum(above, below)
        sz = np.where(above >= below, -1.0, 1.0)   # the nearer face's normal: up (-z) or down (+z)
        both = (d2 > 0.0) & (dz > 0.0)
        d = np.where(both, np.hypot(d2, np.where(both, dz, 0.0)), np.maximum(d2, dz))
        safe = np.where(both, d, 1.0)
        n_both = np.concatenate((n2 * (d2 / safe)[:, None], (sz * np.where(both, dz, 0.0) / safe)[:, None]), axis=1)
        side = d2 >= dz
        zeros = np.zeros_like(d2)
        n_side = np.concatenate((n2, zeros[:, None]), axis=1)
        n_face = np.stack((zeros, zeros, sz), axis=1)
        n = np.where(both[:, None], n_both, np.where(side[:, None], n_side, n_face))
        return _public(d, n, pts)

    def to_dict(self) -> dict:
        out = self.shape.to_dict()
        if self.top_m is not None:
            out["top_m"] = self.top_m
        if self.bottom_m is not None:
            out["bottom_m"] = self.bottom_m
        return out


Solid = Union[Sphere, Prism]


def vertical_cylinder(center, radius, top_m=None, bottom_m=None) -> Prism:
    """A vertical cylinder: the prism of a circle."""
    return Prism(Circle(center=center, radius=radius), top_m=top_m, bottom_m=bottom_m)


def solid_from_dict(d: Mapping[str, Any]) -> Solid:
    """``{"kind": "sphere", "center": [x, y, z], "radius": r}`` or a planar obstacle's dict
    (``comms.obstacles.obstacle_from_dict``) with optional ``top_m`` / ``bottom_m``. ValueError on
    bad input (the message names the problem)."""
    if not isinstance(d, Mapping):
        raise ValueError(f"obstacle must be a mapping with a 'kind' key, got {type(d).__name__}")
    if d.get("kind") == "sphere":
        unknown = sorted(set(d) - {"kind", "center", "radius"})
        if unknown:
            raise ValueError(f"sphere obstacle has unknown key(s) {unknown}; allowed: ['center', 'radius']")
        if "center" not in d or "radius" not in d:
            raise ValueError("sphere obstacle needs center = [x, y, z] and radius")
        return Sphere(center=tuple(d["center"]), radius=d["radius"])
    planar = {k: v for k, v in d.items() if k not in ("top_m", "bottom_m")}
    return Prism(obstacle_from_dict(planar), top_m=d.get("top_m"), bottom_m=d.get("bottom_m"))


def solids_distance_normal(solids: Iterable[Solid], points) -> tuple[np.ndarray, np.ndarray]:
    """Every solid at every point: d (N, K), n (N, K, 3) (K = 0 gives empty arrays)."""
    p = _check_points3(points).reshape(-1, 3)
    items = list(solids)
    if not items:
        return np.zeros((len(p), 0)), np.zeros((len(p), 0, 3))
    ds, ns = zip(*(s.distance_normal(p) for s in items))
    return np.stack(ds, axis=1), np.stack(ns, axis=1)
