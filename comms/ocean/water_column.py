"""The water column's two boundaries, the surface and the seabed, with their margins (issue 19, item 1).

A vehicle must stay ``min_depth_m`` below the surface (else it broaches) and ``min_altitude_m``
above the seabed (else it strikes). :meth:`WaterColumn.boundaries` gives, for points (N, 3), the
distance to each boundary beyond its margin and the normal pointing into the water:

- surface (the half-space z < 0 of air): d = z - min_depth, n = (0, 0, +1) (down);
- seabed (:class:`comms.ocean.seabed.Seabed`): d = (Euclidean distance) - min_altitude, n its
  outward normal (up, into the water).

They enter the potentials as two more obstacles (the obstacle term of eq. 21 on these distances).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.ocean.seabed import Seabed


@dataclass(frozen=True)
class WaterColumn:
    """The surface at z = 0, the ``seabed`` (None: no seabed in reach), and the two margins (m)."""

    seabed: Seabed | None = None
    min_depth_m: float = 2.0
    min_altitude_m: float = 5.0

    def __post_init__(self) -> None:
        for name in ("min_depth_m", "min_altitude_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {v!r}")

    def boundaries(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(d (N, B), n (N, B, 3)): distance beyond the margin and normal into the water of the
        surface (column 0) and the seabed (column 1, absent without a seabed)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        d_s = p[:, 2] - self.min_depth_m
        n_s = np.broadcast_to(np.array([0.0, 0.0, 1.0]), p.shape)
        if self.seabed is None:
            return d_s[:, None], n_s[:, None, :].copy()
        d_b, n_b = self.seabed.distance_normal(p)
        return (np.stack((d_s, np.asarray(d_b) - self.min_altitude_m), axis=1),
                np.stack((n_s, n_b), axis=1))

    def depth_limits(self, xy) -> tuple[float, float]:
        """(shallowest, deepest) allowed depth on the vertical through the point ``xy`` (2,):
        the surface margin and the seabed's vertical altitude margin (a conservative depth band)."""
        lo = self.min_depth_m
        if self.seabed is None:
            return lo, math.inf
        h, _ = self.seabed.depth_at(np.asarray(xy, float).reshape(2))
        return lo, float(h) - self.min_altitude_m
