"""Concave-trap escape (issue 24, item 4): a wall-following layer between a guidance law's force and
the conditioning, switched by a stalled-progress test (a tangent-bug style switch).

Law-agnostic: it sees only the force ``f`` the law produced, the vehicle's own estimate (position,
velocity), the way-point and the sensed obstacles, and returns the force to condition. State is a
small record carried by the caller (the agent, or the ideal-point simulator), batched over points.

Modes (per point):

``track`` (the default)
    ``f`` passes through unchanged (the same array: bit for bit). The layer keeps the best distance
    to the way-point ``d_best`` and when it last improved by ``progress_m``. It switches to
    ``follow`` when all of these hold: no improvement for ``stall_s``; farther than ``arrive_m`` from
    the way-point; and the straight segment to the way-point crosses a sensed obstacle (line of
    sight blocked). A vehicle parked in formation at the way-point, or slowed behind a peer in open
    water, never meets the last two; a vehicle in a pocket whose bottom faces the way-point meets
    all three.
``follow``
    The force is replaced by a wall-following force: along the boundary of the sensed obstacle set
    on the side ``sigma`` chosen at the switch, at ``standoff_m`` from it,

        f_esc = A_e (sigma perp(n) + clip((d_s - d)/d_s, -1, 1) n) - c_e v,

    with ``d`` the distance to the nearest obstacle and ``n`` the blend of the outward normals of the
    obstacles within ``blend_m`` of the nearest (exp(-(d_k - d)/blend_m) weights: the union's
    corners are followed without a jump), ``perp(n) = (-n_y, n_x)``. ``sigma`` keeps the wall on
    one side; it is the side the velocity already leans to (``+1`` on a tie). It leaves ``follow``
    (back to ``track``, progress reset) when the line of sight to the way-point is clear and the
    vehicle is ``leave_margin_m`` closer to it than where it started following (the bug
    algorithms' leave rule), and it flips ``sigma`` after ``max_follow_s`` without leaving (the wall
    was the long way round).

Only the sample's cheap scalar test runs in ``track``; the line of sight is cast only once the
stall test holds and the vehicle is beyond ``arrive_m``; the obstacle distances only in ``follow``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.obstacles import Obstacle, PackedObstacles, pack_obstacles
from config.fields import param

MODES = ("wall_follow", "off")
TRACK, FOLLOW = 0, 1


@dataclass(frozen=True, kw_only=True)
class EscapeParams:
    """``[escape]``: the concave-trap escape layer (docs/guidance.md, "Concave pockets")."""

    mode: str = param("wall_follow", "-", "issue 24 (docs/guidance.md)",
                      '"wall_follow": the stalled-progress switch to wall following; "off": the law alone')
    stall_s: float = param(60.0, "s", "design (three times the ~20 s a vehicle needs to cross a 30 m cell)",
                           "no progress towards the way-point for this long counts as stalled")
    progress_m: float = param(5.0, "m", "design", "an improvement of the best distance to the "
                              "way-point smaller than this is not progress")
    arrive_m: float = param(60.0, "m", "design (2 f)", "closer than this to the way-point the layer never "
                            "switches (a formation parks around the way-point)")
    standoff_m: float = param(15.0, "m", "design (inside the obstacle term's ~25 m stand-off, outside "
                              "the AUV's ~20 m turning radius from a thin tip)",
                              "distance from the obstacle boundary kept while following it")
    blend_m: float = param(5.0, "m", "design", "obstacles within this of the nearest share the normal")
    force: float = param(0.225, "m/s^2", "design (= GuidanceParams.A_0)", "magnitude A_e of the "
                         "wall-following force")
    damping: float = param(0.15, "1/s", "design (= GuidanceParams.damping: cruise A_e/c_e = 1.5 m/s)",
                           "viscous term c_e of the wall-following force")
    leave_margin_m: float = param(2.0, "m", "design", "leave following only this much closer to the "
                                  "way-point than where following began")
    max_follow_s: float = param(900.0, "s", "design", "flip the side after following this long")
    los_step_m: float = param(2.0, "m", "design", "spacing of the line-of-sight samples")

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        for name in ("stall_s", "standoff_m", "blend_m", "force", "max_follow_s", "los_step_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < float("inf")):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        for name in ("progress_m", "arrive_m", "damping", "leave_margin_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v < float("inf")):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")


@dataclass(frozen=True)
class EscapeState:
    """Per point (N,): mode (TRACK / FOLLOW), best distance to the way-point and when it was last
    improved, side sigma, distance at the switch and time of the switch."""

    mode: np.ndarray
    d_best: np.ndarray
    t_best: np.ndarray
    sigma: np.ndarray
    d_hit: np.ndarray
    t_hit: np.ndarray

    @classmethod
    def fresh(cls, n: int = 1) -> EscapeState:
        return cls(mode=np.zeros(n, int), d_best=np.full(n, np.inf), t_best=np.zeros(n),
                   sigma=np.ones(n), d_hit=np.full(n, np.inf), t_hit=np.zeros(n))

    @property
    def following(self) -> np.ndarray:
        return self.mode == FOLLOW


def line_of_sight_blocked(x: np.ndarray, w: np.ndarray, packed: PackedObstacles, step_m: float) -> np.ndarray:
    """(N,) True where the segment x -> w (x (N, 2), w (2,)) passes through an obstacle."""
    if not len(packed):
        return np.zeros(len(x), bool)
    length = float(np.max(np.linalg.norm(w - x, axis=-1)))
    s = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / step_m)) + 1))
    pts = x[:, None, :] + s[None, :, None] * (w - x)[:, None, :]          # (N, S, 2)
    d, _ = packed.distance_normal(pts)                                   # (N, S, K)
    return np.any(d <= 0.0, axis=(-1, -2))


def wall_normal(x: np.ndarray, packed: PackedObstacles, blend_m: float):
    """Distance to the nearest obstacle (N,) and the blended outward normal (N, 2) at x (N, 2)."""
    d, n = packed.distance_normal(x)                  # (N, K), (N, K, 2)
    d_min = d.min(axis=-1)
    w = np.exp(-(d - d_min[:, None]) / blend_m)
    m = np.einsum("nk,nkj->nj", w, n)
    norm = np.linalg.norm(m, axis=-1, keepdims=True)
    nearest = n[np.arange(len(x)), np.argmin(d, axis=-1)]
    m = np.where(norm > 1e-9, m / np.maximum(norm, 1e-300), nearest)   # opposite normals: the nearest
    return d_min, m


def escape(state: EscapeState, t: float, positions, velocities, f, waypoint,
           obstacles: list[Obstacle] | tuple[Obstacle, ...] | PackedObstacles, params: EscapeParams):
    """The layer for N points at sample time ``t``: (force (N, 2) to condition, new state).

    ``f`` is returned itself (not a copy) where every point tracks: the layer is then bit-for-bit
    transparent. ``waypoint`` None or ``mode = "off"``: pass-through, state unchanged."""
    if params.mode == "off" or waypoint is None:
        return f, state
    x = np.asarray(positions, float).reshape(-1, 2)
    w = np.asarray(waypoint, float)
    d_wp = np.hypot(w[0] - x[:, 0], w[1] - x[:, 1])     # as math.hypot in escape_one
    improved = d_wp < state.d_best - params.progress_m
    d_best = np.where(improved, d_wp, state.d_best)
    t_best = np.where(improved, t, state.t_best)
    mode, sigma, d_hit, t_hit = state.mode, state.sigma, state.d_hit, state.t_hit
    packed = pack_obstacles(obstacles)
    if not len(packed):                               # nothing sensed: nothing to follow
        if mode.any():
            d_best, t_best = np.where(mode == FOLLOW, d_wp, d_best), np.where(mode == FOLLOW, t, t_best)
        return f, EscapeState(np.zeros_like(mode), d_best, t_best, sigma, d_hit, t_hit)

    follow = mode == FOLLOW
    maybe = ~follow & (t - t_best > params.stall_s) & (d_wp > params.arrive_m)
    if maybe.any():
        blocked = np.zeros(len(x), bool)
        blocked[maybe] = line_of_sight_blocked(x[maybe], w, packed, params.los_step_m)
        start = maybe & blocked
        if start.any():
            v = np.asarray(velocities, float).reshape(-1, 2)
            _, n = wall_normal(x, packed, params.blend_m)
            lean = v[:, 0] * -n[:, 1] + v[:, 1] * n[:, 0]        # v . perp(n)
            sigma = np.where(start, np.where(lean < 0.0, -1.0, 1.0), sigma)
            d_hit = np.where(start, d_wp, d_hit)
            t_hit = np.where(start, t, t_hit)
            mode = np.where(start, FOLLOW, mode)
            follow = mode == FOLLOW
    if not follow.any():
        return f, EscapeState(mode, d_best, t_best, sigma, d_hit, t_hit)

    # leave: line of sight clear and closer than at the switch; flip after max_follow_s
    near = follow & (d_wp < d_hit - params.leave_margin_m)
    if near.any():
        clear = np.zeros(len(x), bool)
        clear[near] = ~line_of_sight_blocked(x[near], w, packed, params.los_step_m)
        leave = near & clear
        if leave.any():
            mode = np.where(leave, TRACK, mode)
            d_best = np.where(leave, d_wp, d_best)
            t_best = np.where(leave, t, t_best)
            follow = mode == FOLLOW
    flip = follow & (t - t_hit > params.max_follow_s)
    sigma = np.where(flip, -sigma, sigma)
    t_hit = np.where(flip, t, t_hit)
    new = EscapeState(mode, d_best, t_best, sigma, d_hit, t_hit)
    if not follow.any():
        return f, new

    v = np.asarray(velocities, float).reshape(-1, 2)
    d, n = wall_normal(x, packed, params.blend_m)
    perp = np.stack((-n[:, 1], n[:, 0]), axis=-1)
    radial = np.clip((params.standoff_m - d) / params.standoff_m, -1.0, 1.0)
    f_esc = params.force * (sigma[:, None] * perp + radial[:, None] * n) - params.damping * v
    out = np.where(follow[:, None], f_esc, np.asarray(f, float).reshape(-1, 2))
    return out.reshape(np.shape(f)), new


def escape_one(state: EscapeState | None, t: float, position, velocity, f, waypoint, obstacles,
               params: EscapeParams):
    """:func:`escape` for one vehicle: f (2,) in, f (2,) out (``f`` itself while tracking).

    Fast path (the agent's every sample): while tracking and not (stalled and beyond
    ``arrive_m``), only the scalar progress record is updated (the same numbers as :func:`escape`)."""
    st = state if state is not None else EscapeState.fresh(1)
    if params.mode == "off" or waypoint is None:
        return f, st
    if st.mode[0] == TRACK:
        d_wp = math.hypot(float(waypoint[0]) - float(position[0]), float(waypoint[1]) - float(position[1]))
        d_best, t_best = float(st.d_best[0]), float(st.t_best[0])
        improved = d_wp < d_best - params.progress_m
        if improved:
            d_best, t_best = d_wp, t
        if not (t - t_best > params.stall_s and d_wp > params.arrive_m):
            if not improved:
                return f, st
            return f, EscapeState(st.mode, np.array([d_best]), np.array([t_best]), st.sigma, st.d_hit, st.t_hit)
    out, new = escape(st, t, np.reshape(position, (1, 2)), np.reshape(velocity, (1, 2)),
                      np.reshape(f, (1, 2)), waypoint, obstacles, params)
    if new.mode[0] == FOLLOW:
        return np.asarray(out, float).reshape(2), new
    return f, new
