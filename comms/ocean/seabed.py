"""The seabed as a bathymetry height field z = h(x, y) (m, positive down; issue 19, item 1).

Analytic seabeds (:func:`flat`, :func:`slope`, :func:`seamount`, :func:`ridge`) and a grid
(:func:`grid`, or a file through ``comms/ocean/bathymetry_file.py``) are one :class:`Seabed`:
``depth_at`` (h and its gradient) and ``distance_normal`` (the exact Euclidean signed distance of
points to the surface, > 0 in the water, with the outward normal pointing into the water). The
arithmetic is in ``comms/ocean/seabed_kernels.py`` (numba).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comms.ocean import seabed_kernels as K

_EMPTY = np.zeros((1, 1))


def _finite(value: Any, name: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _positive(value: Any, name: str) -> float:
    v = _finite(value, name)
    if not v > 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class Seabed:
    """A packed seabed: ``kind`` (seabed_kernels.KIND_*), ``par``, ``depth`` (grid samples or a
    dummy), ``spec`` (the config form) and, for a grid, its extent ``((x0, x1), (y0, y1))``."""

    kind: int
    par: np.ndarray
    depth: np.ndarray = field(default_factory=lambda: _EMPTY)
    spec: dict = field(default_factory=dict)
    extent: tuple[tuple[float, float], tuple[float, float]] | None = None

    def depth_at(self, xy) -> tuple[Any, np.ndarray]:
        """(h (N,), grad h (N, 2)) at horizontal points (N, 2); (2,) in -> (float, (2,))."""
        arr = np.asarray(xy, dtype=float)
        pts = np.ascontiguousarray(arr.reshape(-1, 2))
        out = K.seabed_h_many(self.kind, self.par, self.depth, pts)
        if arr.ndim == 1:
            return float(out[0, 0]), out[0, 1:]
        return out[:, 0], out[:, 1:]

    def distance_normal(self, points):
        """(d, n): signed distance (> 0 in the water) (N,) and unit outward normal (N, 3)."""
        arr = np.asarray(points, dtype=float)
        if arr.shape[-1:] != (3,) or arr.ndim not in (1, 2):
            raise ValueError(f"points must have shape (3,) or (N, 3), got {arr.shape}")
        d, n, _ = K.seabed_distance_normal_many(self.kind, self.par, self.depth,
                                                np.ascontiguousarray(arr.reshape(-1, 3)))
        if arr.ndim == 1:
            return float(d[0]), n[0]
        return d, n

    def altitude(self, points) -> np.ndarray:
        """Vertical altitude h(x, y) - z (m) of points (N, 3)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        h, _ = self.depth_at(p[:, :2])
        return np.asarray(h) - p[:, 2]

    def covers(self, x_range: tuple[float, float], y_range: tuple[float, float]) -> bool:
        """True if the seabed is defined over the box (analytic seabeds everywhere)."""
        if self.extent is None:
            return True
        (x0, x1), (y0, y1) = self.extent
        return x0 <= x_range[0] and x_range[1] <= x1 and y0 <= y_range[0] and y_range[1] <= y1

    def shallowest(self, x_range: tuple[float, float], y_range: tuple[float, float], n: int = 101) -> float:
        """Smallest seabed depth on an n x n sample of the box (m)."""
        gx, gy = np.meshgrid(np.linspace(*x_range, n), np.linspace(*y_range, n), indexing="ij")
        h, _ = self.depth_at(np.stack((gx.ravel(), gy.ravel()), axis=1))
        return float(np.min(h))

    def to_dict(self) -> dict:
        return dict(self.spec)


def flat(depth_m: float) -> Seabed:
    h = _positive(depth_m, "depth_m")
    return Seabed(kind=K.KIND_FLAT, par=np.array([h]), spec={"kind": "flat", "depth_m": h})


def slope(depth_m: float, gradient=(0.0, 0.0)) -> Seabed:
    """h = depth_m + gradient . (x, y) (a plane; depth_m at the origin)."""
    h = _positive(depth_m, "depth_m")
    gx, gy = (_finite(g, "gradient") for g in gradient)
    return Seabed(kind=K.KIND_SLOPE, par=np.array([h, gx, gy]),
                  spec={"kind": "slope", "depth_m": h, "gradient": [gx, gy]})


def seamount(base_depth_m: float, peak_depth_m: float, center, sigma_m: float) -> Seabed:
    """A Gaussian seamount: h = base - (base - peak) exp(-r^2 / (2 sigma^2))."""
    base = _positive(base_depth_m, "base_depth_m")
    peak = _positive(peak_depth_m, "peak_depth_m")
    if peak > base:
        raise ValueError(f"peak_depth_m ({peak}) must not be deeper than base_depth_m ({base})")
    cx, cy = (_finite(c, "center") for c in center)
    sig = _positive(sigma_m, "sigma_m")
    return Seabed(kind=K.KIND_SEAMOUNT, par=np.array([base, peak, cx, cy, sig]),
                  spec={"kind": "seamount", "base_depth_m": base, "peak_depth_m": peak,
                        "center": [cx, cy], "sigma_m": sig})


def ridge(base_depth_m: float, crest_depth_m: float, point, heading: float, sigma_m: float) -> Seabed:
    """A straight Gaussian ridge through ``point`` along ``heading`` (rad, from x towards y)."""
    base = _positive(base_depth_m, "base_depth_m")
    crest = _positive(crest_depth_m, "crest_depth_m")
    if crest > base:
        raise ValueError(f"crest_depth_m ({crest}) must not be deeper than base_depth_m ({base})")
    px, py = (_finite(c, "point") for c in point)
    hd = _finite(heading, "heading")
    sig = _positive(sigma_m, "sigma_m")
    return Seabed(kind=K.KIND_RIDGE, par=np.array([base, crest, px, py, math.cos(hd), math.sin(hd), sig]),
                  spec={"kind": "ridge", "base_depth_m": base, "crest_depth_m": crest,
                        "point": [px, py], "heading": hd, "sigma_m": sig})


def grid(x, y, depth, spec: dict | None = None) -> Seabed:
    """A regular grid: depth[i, j] (m, positive down) at (x[i], y[j]); x, y increasing, evenly
    spaced (1e-6 relative), at least 2 samples each, every depth finite."""
    xs = np.asarray(x, dtype=float).ravel()
    ys = np.asarray(y, dtype=float).ravel()
    h = np.asarray(depth, dtype=float)
    if xs.size < 2 or ys.size < 2:
        raise ValueError("the grid needs at least 2 samples along x and y")
    if h.shape != (xs.size, ys.size):
        raise ValueError(f"depth has shape {h.shape}, expected (len(x), len(y)) = {(xs.size, ys.size)}")
    for name, c in (("x", xs), ("y", ys)):
        if not np.all(np.isfinite(c)):
            raise ValueError(f"grid coordinate {name} has non-finite values")
        step = np.diff(c)
        if not np.all(step > 0) or np.ptp(step) > 1e-6 * abs(step[0]):
            raise ValueError(f"grid coordinate {name} must be increasing and evenly spaced")
    if not np.all(np.isfinite(h)):
        raise ValueError(f"depth has {int(np.sum(~np.isfinite(h)))} NaN or infinite value(s)")
    dx, dy = float(xs[1] - xs[0]), float(ys[1] - ys[0])
    par = np.array([xs[0], dx, float(xs.size), ys[0], dy, float(ys.size)])
    return Seabed(kind=K.KIND_GRID, par=par, depth=np.ascontiguousarray(h),
                  spec=dict(spec or {"kind": "grid"}),
                  extent=((float(xs[0]), float(xs[-1])), (float(ys[0]), float(ys[-1]))))


_ANALYTIC = {
    "flat": (flat, ("depth_m",), ()),
    "slope": (slope, ("depth_m",), ("gradient",)),
    "seamount": (seamount, ("base_depth_m", "peak_depth_m", "center", "sigma_m"), ()),
    "ridge": (ridge, ("base_depth_m", "crest_depth_m", "point", "heading", "sigma_m"), ()),
}


def seabed_from_dict(d: Mapping[str, Any], base_dir=None) -> Seabed:
    """``{"kind": "flat"|"slope"|"seamount"|"ridge", ...}`` or ``{"kind": "file", "path": ...,
    "variable": optional}`` (a path relative to ``base_dir``). ValueError names the problem."""
    if not isinstance(d, Mapping):
        raise ValueError("seabed must be a table with a 'kind' key")
    kind = d.get("kind")
    if kind == "file":
        from comms.ocean.bathymetry_file import load_bathymetry
        unknown = sorted(set(d) - {"kind", "path", "variable"})
        if unknown:
            raise ValueError(f"file seabed has unknown key(s) {unknown}; allowed: ['path', 'variable']")
        if "path" not in d:
            raise ValueError("file seabed needs path")
        return load_bathymetry(d["path"], variable=d.get("variable"), base_dir=base_dir)
    if kind not in _ANALYTIC:
        raise ValueError(f"seabed kind must be one of {sorted(_ANALYTIC) + ['file']}, got {kind!r}")
    fn, required, optional = _ANALYTIC[kind]
    keys = set(d) - {"kind"}
    missing = [k for k in required if k not in keys]
    if missing:
        raise ValueError(f"{kind} seabed is missing key(s) {missing}")
    unknown = sorted(keys - set(required) - set(optional))
    if unknown:
        raise ValueError(f"{kind} seabed has unknown key(s) {unknown}; allowed: {list(required) + list(optional)}")
    return fn(**{k: d[k] for k in keys})  # type: ignore[operator]
