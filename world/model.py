"""The world's pure model: obstacle sensing, clearance, collisions and the end-of-run condition.

No clocks, no I/O: the world process shell and the in-process runner both call these functions with
the true vehicle states they were given, so both make identical decisions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from config.fields import param
from vehicle import kernels
from world import spatial


@dataclass(frozen=True, kw_only=True)
class WorldParams:
    sonar_range_m: float = param(200.0, "m", "design choice",
                                 "an obstacle is sensed when its boundary is within this distance")
    collision_distance_m: float = param(5.3, "m", "vehicle length L (Table 1)",
                                        "two vehicles closer than this have collided")
    arrival_radius_m: float = param(0.0, "m", "sec. 6 outcomes (3 f)",
                                    "radius around the way-point that counts as arrived; 0 = 3 x cell size f")
    settle_time_s: float = param(60.0, "s", "design choice",
                                 "the run ends once every vehicle has stayed arrived this long")
    settle_speed_mps: float = param(0.5, "m/s", "design choice",
                                    "arrived also means moving slower than this (parked, sec. 6.1)")
    t_max_s: float = param(1500.0, "s", "design choice", "time limit of a run")

    def __post_init__(self) -> None:
        for name in ("sonar_range_m", "collision_distance_m", "settle_time_s", "t_max_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if not self.settle_speed_mps > 0:
            raise ValueError("settle_speed_mps must be > 0")
        if not self.arrival_radius_m >= 0:
            raise ValueError("arrival_radius_m must be >= 0")


def clearances(obstacles, xy: np.ndarray) -> np.ndarray:
    """``(N, n_obs)`` signed distance of each point to each obstacle boundary (negative inside)."""
    xy = np.atleast_2d(np.asarray(xy, float))
    if not obstacles:
        return np.full((xy.shape[0], 0), np.inf)
    if kernels.compiled():  # the compiled geometry (vehicle/kernels/obstacles.py), same numbers to rounding
        from vehicle.kernels.obstacles import signed_distances
        return signed_distances(obstacles, xy)
    return np.stack([np.atleast_1d(ob.distance_normal(xy)[0]) for ob in obstacles], axis=1)


def sensed(obstacles, xy: np.ndarray, sonar_range_m: float) -> list[int]:
    """Indices of the obstacles within sonar range of the true position ``xy`` (2,)."""
    if not obstacles:
        return []
    d = clearances(obstacles, np.asarray(xy, float)[None, :])[0]
    return [int(i) for i in np.flatnonzero(d <= sonar_range_m)]


def pair_separations(xy: np.ndarray) -> np.ndarray:
    """``(N, N)`` pairwise horizontal distances (inf on the diagonal)."""
    xy = np.asarray(xy, float)
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d


@dataclass
class CollisionBook:
    """The one collision bookkeeping (the world's tracker and the metrics both use it): a collision
    is the first time a (vehicle, obstacle) pair has clearance <= 0, or a vehicle pair is closer
    than ``collision_distance``; it also keeps the smallest clearance and separation seen."""

    collisions: list[dict] = field(default_factory=list)
    min_clearance: float = float("inf")
    min_separation: float = float("inf")
    _in_contact: set = field(default_factory=set)

    def observe(self, t: float, ids: list[int], xy: np.ndarray, obstacles, collision_distance: float) -> None:
        """Positions ``xy`` (N, 2) of vehicles ``ids`` (sorted) at time ``t``."""
        if not len(ids):
            return
        c = clearances(obstacles, xy)
        if c.size:
            self.min_clearance = min(self.min_clearance, float(c.min()))
            for a, b in zip(*np.nonzero(c <= 0.0)):
                key = ("obstacle", ids[a], int(b))
                if key not in self._in_contact:
                    self._in_contact.add(key)
                    self.collisions.append({"t": t, "kind": "obstacle", "vehicle": ids[a],
                                            "obstacle": int(b)})
        if len(ids) > 1:
            if len(ids) >= spatial.INDEX_FROM:       # large fleets: a k-d tree, not the N x N matrix
                self.min_separation = min(self.min_separation, spatial.min_separation(xy))
                close = spatial.close_pairs(xy, collision_distance)
            else:
                s = pair_separations(xy)
                self.min_separation = min(self.min_separation, float(s.min()))
                ia, ib = np.nonzero(np.triu(s < collision_distance, 1))
                close = (ia, ib)
            for a, b in zip(*close):
                key = ("vehicle", ids[a], ids[b])
                if key not in self._in_contact:
                    self._in_contact.add(key)
                    self.collisions.append({"t": t, "kind": "vehicle", "vehicle": ids[a],
                                            "other": ids[b]})


@dataclass
class WorldTracker:
    """Running record of what the world has seen: arrival streaks, collisions, extremes."""

    ids: list[int]
    arrival_radius: float
    settle_time: float
    settle_speed: float = float("inf")
    arrived_since: dict[int, float | None] = field(default_factory=dict)
    book: CollisionBook = field(default_factory=CollisionBook)

    @property
    def collisions(self) -> list[dict]:
        return self.book.collisions

    @property
    def min_clearance(self) -> float:
        return self.book.min_clearance

    @property
    def min_separation(self) -> float:
        return self.book.min_separation

    def observe(self, t: float, truth: dict[int, np.ndarray], obstacles, waypoint,
                collision_distance: float) -> None:
        ids = sorted(truth)
        xy = np.array([truth[i][6:8] for i in ids]) if ids else np.zeros((0, 2))
        if len(ids):
            self.book.observe(t, ids, xy, obstacles, collision_distance)
            if waypoint is not None:
                dist = np.linalg.norm(xy - np.asarray(waypoint, float)[None, :], axis=1)
                speed = np.array([np.hypot(truth[i][0], truth[i][1]) for i in ids])
                for i, d, sp in zip(ids, dist, speed):
                    if d <= self.arrival_radius and sp <= self.settle_speed:
                        if self.arrived_since.get(i) is None:
                            self.arrived_since[i] = t
                    else:
                        self.arrived_since[i] = None

    def settled(self, t: float, alive: list[int]) -> bool:
        """Every live vehicle has been inside the arrival radius for ``settle_time``."""
        if not alive:
            return False
        for i in alive:
            since = self.arrived_since.get(i)
            if since is None or t - since < self.settle_time:
                return False
        return True
