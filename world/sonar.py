"""The world's sonar simulator: what each vehicle's imaging sonar returns, from the truth.

The world holds the truth, so it owns the sonar (issue 20). After every tick ``[t0, t1)`` it knows
each vehicle's true state at both ends; it plays the pings of that tick for every vehicle with the
states interpolated linearly in time, and hands each vehicle its contacts in the next tick's
:class:`comms.messages.Sensing` (causal: a contact is never from the future). A contact carries no
identity: ``(t, range, bearing, elevation, intensity)`` with the bearing relative to the bow and
elevation 0 (not resolved by either sonar kind). The world logs the truth label of every contact
(a peer's id, :data:`OBSTACLE` or :data:`CLUTTER`) for metrics and the viewer.

Per ping (physics in comms/ocean/sonar.py):
- peers: within range, inside the horizontal beam (msis: the beam on the head's angle, widened by
  the hull's angular extent; fls: inside the sector) and the vertical fan, and in line of sight
  (no obstacle on the segment); detected with ``P_d(SNR)``; range and bearing with Gaussian noise
  (msis: the bearing is the head's angle plus noise);
- obstacles: rays (msis: the beam's axis; fls: ``obstacle_rays`` across the sector) traced against
  the obstacles by sphere tracing; a hit within range is detected with ``P_d`` at the obstacle's TS;
- clutter: a Poisson number of false alarms, uniform over the beam's footprint.
Randomness: one stream per vehicle, ``rng(seed, "sonar", vid)``, so turning the sonar on moves no
other stream (the channel's draws stay common across cells).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.ocean.sonar import SonarParams, hull_ts_db, noise_level_db, p_detect, snr_db
from config.seeding import rng
from world.model import clearances

OBSTACLE = -1     # truth label of an obstacle return
CLUTTER = -2      # truth label of a false alarm
_LOS_STEP_M = 2.0        # line-of-sight samples along a peer's segment
_TRACE_STEPS = 48        # sphere-tracing iterations per ray
_TRACE_EPS_M = 0.1       # a ray has hit when it is this close to a boundary
_HULL_BEAM_M = 0.5       # the hull's width (its extent seen end-on)


@dataclass(frozen=True)
class Contact:
    t: float
    range: float
    bearing: float        # rad, relative to the bow, wrapped
    elevation: float      # rad (0: not resolved)
    intensity: float      # dB (the return's SNR)
    label: int            # truth: peer id, OBSTACLE or CLUTTER (never sent to the vehicle)

    def wire(self) -> tuple[float, float, float, float, float]:
        return (self.t, self.range, self.bearing, self.elevation, self.intensity)


def _wrap(a: float) -> float:
    """Scalar :func:`config.angles.wrap_angle` (the same formula, without numpy's overhead)."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def _lerp_state(x0: np.ndarray, x1: np.ndarray, a: float) -> tuple[float, float, float, float]:
    """(x, y, z, psi) at fraction ``a`` of the tick between the two true states (NED)."""
    psi = x0[11] + a * _wrap(x1[11] - x0[11])
    return (x0[6] + a * (x1[6] - x0[6]), x0[7] + a * (x1[7] - x0[7]), x0[8] + a * (x1[8] - x0[8]), psi)


class SonarWorld:
    """Every vehicle's sonar head and random stream; :meth:`scan` plays one tick of pings."""

    def __init__(self, params: SonarParams, seed: int, ids) -> None:
        self.p = params
        self.nl = noise_level_db(params) if params.enabled else 0.0
        self.ids = sorted(ids)
        self.rng = {vid: rng(seed, "sonar", vid) for vid in self.ids}
        half = math.radians(params.sector_deg) / 2 if params.enabled else 0.0
        full = params.enabled and params.sector_deg >= 360.0
        self.head = {vid: (0.0 if full else -half) for vid in self.ids}   # rad from the bow
        self.sweep = {vid: 1.0 for vid in self.ids}
        self.next_ping = {vid: 0.0 for vid in self.ids}
        self.pings = {vid: 0 for vid in self.ids}

    # -- one tick ---------------------------------------------------------------------------
    def scan(self, vid: int, t0: float, t1: float, start: dict, end: dict, obstacles) -> list[Contact]:
        """The contacts of vehicle ``vid``'s pings in ``[t0, t1)``; ``start``/``end``: true 12-states
        of the live vehicles at ``t0`` and ``t1``. Geometry first (every ping's rays traced and
        lines of sight checked in one batch), then the draws ping by ping in time order."""
        p = self.p
        dt = t1 - t0
        pings: list[tuple[float, float, tuple, dict]] = []     # (t, head, own, others)
        while self.next_ping[vid] < t1 - 1e-9:
            tp = self.next_ping[vid]
            a = 0.0 if dt <= 0 else min(max((tp - t0) / dt, 0.0), 1.0)
            own = _lerp_state(start[vid], end[vid], a)
            others = {j: _lerp_state(start[j], end[j], a) for j in sorted(start) if j != vid and j in end}
            pings.append((tp, self.head[vid], own, others))
            self.pings[vid] += 1
            self.next_ping[vid] = tp + p.interval_s
            if p.kind == "msis":
                self._step_head(vid)
        if not pings:
            return []
        R = p.range_m
        near = bool(obstacles) and float(clearances(obstacles, np.array([start[vid][6:8], end[vid][6:8]])).min()) <= R
        # candidate peer returns: in range, in the beam and the vertical fan
        cands: list[tuple[int, int, float, float, float]] = []     # (ping, peer, r, bearing, aspect)
        half_v = math.radians(p.beam_v_deg) / 2
        for i, (_, head, (x, y, z, psi), others) in enumerate(pings):
            for j, (xj, yj, zj, psij) in others.items():
                dx, dy, dz = xj - x, yj - y, zj - z
                rh = math.hypot(dx, dy)
                r = math.sqrt(rh * rh + dz * dz)
                if r > R or r <= 0.0 or abs(math.atan2(dz, rh)) > half_v:
                    continue
                los = math.atan2(dy, dx)
                bearing = _wrap(los - psi)
                aspect = _wrap(psij - los)
                extent = p.hull_length_m * abs(math.sin(aspect)) + _HULL_BEAM_M
                if self._in_beam(head, bearing, math.atan2(extent / 2, r)):
                    cands.append((i, j, r, bearing, aspect))
        visible = np.ones(len(cands), bool)
        if near and cands:
            segs = [(np.array(pings[i][2][:2]), np.array(pings[i][3][j][:2])) for i, j, *_ in cands]
            visible = self._lines_of_sight(segs, obstacles)
        ray_b: list[np.ndarray] = [self._rays(head) for _, head, _, _ in pings]
        hits: list[np.ndarray] = [np.full(len(b), np.inf) for b in ray_b]
        if near:
            origins = np.concatenate([np.repeat(np.array(own[:2])[None, :], len(b), axis=0)
                                      for (_, _, own, _), b in zip(pings, ray_b)])
            abs_b = np.concatenate([own[3] + b for (_, _, own, _), b in zip(pings, ray_b)])
            flat = self._trace(origins, abs_b, obstacles, R)
            hits = np.split(flat, np.cumsum([len(b) for b in ray_b])[:-1])
        out: list[Contact] = []
        by_ping: dict[int, list[int]] = {}
        for c, (i, *_rest) in enumerate(cands):
            by_ping.setdefault(i, []).append(c)
        for i, (tp, head, _own, _others) in enumerate(pings):
            out.extend(self._draw(vid, tp, head, [cands[c] for c in by_ping.get(i, []) if visible[c]],
                                  ray_b[i], hits[i]))
        return out

    def _draw(self, vid: int, t: float, head: float, peers: list, rays: np.ndarray, hits: np.ndarray) -> list[Contact]:
        """One ping's random part: detections of the visible peers and obstacle hits, clutter."""
        p, g = self.p, self.rng[vid]
        sb = math.radians(p.bearing_sigma_deg)
        out: list[Contact] = []
        for _i, j, r, bearing, aspect in peers:
            snr = snr_db(p, r, hull_ts_db(p, aspect), self.nl)
            if g.random() >= p_detect(p, snr):
                continue
            meas_b = head if p.kind == "msis" else bearing
            out.append(Contact(t=t, range=max(r + p.range_sigma_m * g.standard_normal(), 0.0),
                               bearing=float(_wrap(meas_b + sb * g.standard_normal())), elevation=0.0,
                               intensity=float(snr), label=int(j)))
        for rb, s in zip(rays, hits):
            if not np.isfinite(s):
                continue
            snr = snr_db(p, float(s), p.obstacle_ts_db, self.nl)
            if g.random() >= p_detect(p, snr):
                continue
            out.append(Contact(t=t, range=max(float(s) + p.range_sigma_m * g.standard_normal(), 0.0),
                               bearing=float(_wrap(rb + sb * g.standard_normal())), elevation=0.0,
                               intensity=float(snr), label=OBSTACLE))
        n = int(g.poisson(p.clutter_per_ping)) if p.clutter_per_ping > 0 else 0
        for _ in range(n):
            r = p.range_m * math.sqrt(g.random())
            if p.kind == "msis":
                b = head + math.radians(p.beam_h_deg) * (g.random() - 0.5)
            else:
                b = math.radians(p.sector_deg) * (g.random() - 0.5)
            out.append(Contact(t=t, range=float(r), bearing=float(_wrap(b)), elevation=0.0,
                               intensity=float(p.detect_threshold_db + p.detect_spread_db * g.exponential()),
                               label=CLUTTER))
        return out

    def _step_head(self, vid: int) -> None:
        p = self.p
        step = math.radians(p.step_deg)
        if p.sector_deg >= 360.0:
            self.head[vid] = _wrap(self.head[vid] + step)
            return
        half = math.radians(p.sector_deg) / 2
        h = self.head[vid] + self.sweep[vid] * step
        if abs(h) > half + 1e-12:     # bounce at the sector's edge
            self.sweep[vid] = -self.sweep[vid]
            h = self.head[vid] + self.sweep[vid] * step
        self.head[vid] = h

    def _in_beam(self, head: float, bearing: float, half_extent: float) -> bool:
        p = self.p
        if p.kind == "msis":
            return abs(_wrap(bearing - head)) <= math.radians(p.beam_h_deg) / 2 + half_extent
        return abs(bearing) <= math.radians(p.sector_deg) / 2

    def _rays(self, head: float) -> np.ndarray:
        """Ray bearings (rad from the bow) cast against obstacles on a ping with the head at ``head``."""
        p = self.p
        if p.kind == "msis":
            return np.array([head])
        half = math.radians(p.sector_deg) / 2
        return np.linspace(-half, half, p.obstacle_rays)

    @staticmethod
    def _lines_of_sight(segs: list, obstacles) -> np.ndarray:
        """For each segment (a, b): no obstacle on it (points every ``_LOS_STEP_M``, one batch)."""
        pts, owner = [], []
        for k, (a, b) in enumerate(segs):
            n = max(2, int(math.ceil(float(np.linalg.norm(b - a)) / _LOS_STEP_M)) + 1)
            pts.append(a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :])
            owner.append(np.full(n, k))
        d = clearances(obstacles, np.concatenate(pts)).min(axis=1)
        blocked = np.zeros(len(segs), bool)
        blocked[np.concatenate(owner)[d <= 0.0]] = True
        return ~blocked

    @staticmethod
    def _trace(origin: np.ndarray, bearings: np.ndarray, obstacles, R: float) -> np.ndarray:
        """Range to the first obstacle boundary along each ray from ``origin`` (K, 2) (inf: none
        within ``R``), by sphere tracing all rays at once."""
        origin = np.atleast_2d(origin)
        dirs = np.stack([np.cos(bearings), np.sin(bearings)], axis=1)
        s = np.zeros(len(bearings))
        hit = np.full(len(bearings), np.inf)
        live = np.ones(len(bearings), bool)
        for _ in range(_TRACE_STEPS):
            if not live.any():
                break
            idx = np.flatnonzero(live)
            pts = origin[idx] + s[idx, None] * dirs[idx]
            d = clearances(obstacles, pts).min(axis=1)
            done = d < _TRACE_EPS_M
            hit[idx[done]] = s[idx[done]]
            live[idx[done]] = False
            s[idx] += np.maximum(d, _TRACE_EPS_M)
            gone = s > R
            live &= ~gone
        return hit
