"""Depth from the field (issue 19, item 3): the vertical part of the 3-D force becomes a depth command.

The horizontal part of f goes through Table 3 (``vehicle/guidance/conditioning.py``) unchanged; this
module is the vertical part, kept apart so that the heading conditioning can change independently.
In the frame of eqs. 81-83 the naive new depth rate is ``w = w_prev + T f_z`` (z down, f_z the
vertical component of f, ``w_prev`` the previous sample's conditioned rate: a guidance state, since
the measured rate follows the carrot below only as far as the pitch loop can). It is clamped, in
this priority:

1. the water column (highest): the depth band [z_lo, z_hi] (surface margin; seabed altitude margin
   on the vertical and ahead along the velocity, less what the vehicle can still climb by the time
   it gets there: :func:`depth_band`); the rate towards a bound is limited to what can still stop
   before it at ``wdot_max``: |w| <= sqrt(2 wdot_max gap);
2. the vehicle: |w| <= min(w_max, u sin(theta_max)) (pitch limit; a vehicle at speed u climbs or
   dives at most u sin theta_max) and |w - w_prev| <= T wdot_max (the stern planes' authority);
3. the field: what is left of w_prev + T f_z.

The sliding-mode depth controller (eqs. 44-45, ``vehicle/control.py``) holds, at rest on its
sliding surface (q = 0), the pitch theta = k (z - z_c) with k = -s_z / s_theta (0.021 rad/m for the
chapter's gains), and a vehicle at speed u and pitch theta changes depth at -u sin theta. The depth
command that asks for the rate w is therefore the carrot ``z_c = z + asin(w / u) / k`` (clamped to the
band, so even a controller that lags never aims beyond it). At rest (u below ``min_speed``) the
command holds the depth inside the band.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from config.fields import param


@dataclass(frozen=True, kw_only=True)
class DepthParams:
    """Vertical envelope of the 3-D guidance (sec. 5.4 extended to depth)."""

    w_max: float = param(0.4, "m/s", "ours (issue 19)", "largest commanded depth rate")
    wdot_max: float = param(0.03, "m/s^2", "ours (issue 19; stern-plane authority)",
                            "largest change of the commanded depth rate per second")
    theta_max: float = param(0.30, "rad", "ours (issue 19; ~17 deg, under the 20 deg fin limit)",
                             "pitch limit: |w| <= u sin(theta_max)")
    lookahead_s: float = param(90.0, "s", "ours (issue 19)",
                               "the seabed is also read this far ahead along the velocity")
    lookahead_points: int = param(12, "-", "ours (issue 19)", "samples of the seabed over lookahead_s")
    climb_fraction: float = param(0.5, "1", "ours (issue 19; the depth loop reaches ~70 % of the pitch it is asked for)",
                                  "the look-ahead counts on this fraction of the rate limit, after the "
                                  "spin-up w_lim^2 / (2 wdot_max)")
    min_speed: float = param(0.2, "m/s", "ours", "below this speed the depth is held (no pitch authority)")

    def __post_init__(self) -> None:
        if not 0 < self.climb_fraction <= 1:
            raise ValueError(f"DepthParams.climb_fraction must be in (0, 1], got {self.climb_fraction!r}")
        for name in ("w_max", "wdot_max", "theta_max", "min_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v < math.inf):
                raise ValueError(f"DepthParams.{name} must be a positive finite number, got {v!r}")
        if not (isinstance(self.lookahead_points, int) and self.lookahead_points >= 1):
            raise ValueError(f"DepthParams.lookahead_points must be a positive integer, got {self.lookahead_points!r}")
        if not 0 <= self.lookahead_s < math.inf:
            raise ValueError(f"DepthParams.lookahead_s must be non-negative, got {self.lookahead_s!r}")
        if self.theta_max >= math.pi / 2:
            raise ValueError("DepthParams.theta_max must be below pi/2")


@dataclass(frozen=True)
class DepthCommand:
    z_c: float     # depth command for eqs. 44-45 (m)
    w_c: float     # the conditioned depth rate it asks for (m/s, down positive)


def rate_limit(u: float, params: DepthParams) -> float:
    """Largest |w| (m/s) at speed u: min(w_max, u sin theta_max)."""
    return min(params.w_max, max(u, 0.0) * math.sin(params.theta_max))


def condition_depth(f_z: float, z: float, w_prev: float, u: float, band: tuple[float, float],
                    T: float, params: DepthParams, pitch_gain: float) -> DepthCommand:
    """(z_c, w_c) from the vertical force ``f_z`` (m/s^2, down positive) at depth ``z`` and speed
    ``u``, ``w_prev`` the previous sample's ``w_c``; ``band`` = (z_lo, z_hi) the allowed depths (the caller
    takes the water column at the vehicle and ahead of it); ``pitch_gain`` = -s_z / s_theta."""
    z_lo, z_hi = band
    if not (math.isfinite(z) and math.isfinite(w_prev)):
        z, w_prev = (z if math.isfinite(z) else 0.5 * (z_lo + z_hi)), 0.0
    f_z = f_z if math.isfinite(f_z) else 0.0
    if z_hi < z_lo:          # no admissible depth (a gap thinner than the two margins): aim for the middle
        z_lo = z_hi = 0.5 * (z_lo + z_hi)
    if u < params.min_speed:
        return DepthCommand(z_c=min(max(z, z_lo), z_hi), w_c=0.0)
    w = w_prev + T * f_z                                                  # eqs. 81-83, vertical
    # 3. -> 2. the vehicle's limits
    w = min(max(w, w_prev - T * params.wdot_max), w_prev + T * params.wdot_max)
    lim = rate_limit(u, params)
    w = min(max(w, -lim), lim)
    # 1. the water column: stop before a bound (a vehicle beyond one is sent back at the limit)
    if z >= z_hi and z > z_lo:
        w = -lim                                   # below the seabed margin: climb at the limit
    elif z <= z_lo and z < z_hi:
        w = lim                                    # above the surface margin: dive at the limit
    else:
        down = math.sqrt(2.0 * params.wdot_max * max(z_hi - z, 0.0))
        up = math.sqrt(2.0 * params.wdot_max * max(z - z_lo, 0.0))
        w = min(max(w, -up), down)
    s = min(max(w / max(u, 1e-9), -1.0), 1.0)
    z_c = z + math.asin(s) / pitch_gain
    return DepthCommand(z_c=min(max(z_c, z_lo), z_hi), w_c=w)


def depth_band(water_column, xy, velocity_xy, params: DepthParams) -> tuple[float, float]:
    """(z_lo, z_hi): the allowed depths on the vertical through ``xy``, with the seabed ahead folded
    in: a point s seconds ahead along the velocity, where the seabed margin is at z_s, bounds the
    depth now by z_s + c w_lim s - w_lim^2 / (2 wdot_max) (what the vehicle can still climb by then:
    a fraction c = ``climb_fraction`` of its rate limit, after spinning the rate up), sampled at
    ``lookahead_points`` times over ``lookahead_s``."""
    lo, hi = water_column.depth_limits(xy)
    vx, vy = float(velocity_xy[0]), float(velocity_xy[1])
    speed = math.hypot(vx, vy)
    if params.lookahead_s > 0 and speed > 0 and water_column.seabed is not None:
        w_lim = rate_limit(speed, params)
        n = params.lookahead_points
        s = params.lookahead_s * np.arange(1, n + 1) / n
        ahead = np.column_stack((xy[0] + s * vx, xy[1] + s * vy))
        h, _ = water_column.seabed.depth_at(ahead)
        spin_up = w_lim * w_lim / (2.0 * params.wdot_max)
        climb = params.climb_fraction * w_lim * s - spin_up
        hi = min(hi, float(np.min(np.asarray(h) - water_column.min_altitude_m + climb)))
    return lo, hi
