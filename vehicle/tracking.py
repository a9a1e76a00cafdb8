"""On-board peer tracking from sonar contacts (issue 20): association, update, track life cycle.

The contacts a vehicle's sonar returns carry no identity (world/sonar.py). Per tick the tracker
takes them ping by ping (in time order) and, with Stone Soup's seams in one small module:

1. **measurement model**: a contact ``(range r, bearing b)`` seen at time ``t_c`` from the vehicle's
   own estimate (position p, heading psi at the last sample before ``t_c``) is the position
   ``z = p + r (cos(psi + b), sin(psi + b))`` with covariance
   ``R = J diag(s_r^2, s_b^2 + P_psi) J^T + P_pp`` (first order; the own estimate's uncertainty is
   part of the measurement's), brought to the tick's time with the belief's velocity;
2. **clutter map**: a contact within ``obstacle_margin_m`` of a mapped obstacle is an obstacle return
   (``[sonar] obstacles = "map"``) and is not taken for a peer;
3. **hypothesiser + associator** (GNN): the squared Mahalanobis distance
   ``d2 = nu^T (H P H^T + R)^-1 nu`` of every (belief, contact) pair, gated at ``gate_chi2``
   (chi2(2)); global nearest neighbour by ``scipy.optimize.linear_sum_assignment`` over the gated pairs;
4. **updater**: the Kalman update of the belief's ``[x, y, vx, vy]`` with ``H = [I 0]`` (Joseph form);
   the belief is then predicted with constant velocity until the next report (vehicle/peers.py);
5. **initiator** (M-of-N): an unassociated contact starts a tentative track; a tentative track that
   gathers ``confirm_hits`` contacts within ``confirm_window_s`` becomes a confirmed, anonymous
   belief in the peer table (ids from :data:`ANON_BASE` up);
6. **deleter**: an anonymous belief not updated for ``track_silence_s`` is dropped, and one within
   ``spawn_exclusion_m`` of another belief (or gating with it and within twice that) is merged into
   it: the labelled one (the same peer, now known by id from the modem), else the older one.
The beliefs are the peer table of issue 12 (vehicle/peers.py): sonar fixes and modem reports feed
the same rows, so the guidance sees one set of peers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from config.fields import param

ANON_BASE = 1024          # ids of anonymous (sonar-only) beliefs: above every vehicle id (0..1023)
_BIG = 1e12


@dataclass(frozen=True, kw_only=True)
class TrackerParams:
    """``[tracking]``: the on-board peer tracker fed by sonar contacts."""

    association: str = param("gnn", "-", "issue 20", '"gnn": global nearest neighbour (linear_sum_assignment)')
    gate_chi2: float = param(9.21, "-", "chi2(2) 0.99 quantile", "gate on the squared Mahalanobis distance")
    obstacle_margin_m: float = param(3.0, "m", "design choice",
                                     "a contact this close to a mapped obstacle is an obstacle return")
    tentative_gate_m: float = param(4.0, "m", "design choice (hull length + a tick of motion)",
                                    "a contact this close to a tentative track extends it")
    confirm_hits: int = param(3, "-", "design choice (M of M-of-N)", "contacts that confirm a tentative track")
    confirm_window_s: float = param(25.0, "s", "design choice (2.5 msis turns)",
                                    "a tentative track not confirmed within this is dropped")
    track_silence_s: float = param(30.0, "s", "design choice (3 msis turns)",
                                   "an anonymous belief not updated this long is dropped")
    spawn_exclusion_m: float = param(8.0, "m", "design choice (well inside the lattice's f = 30 m)",
                                     "an unassociated contact this close to a belief starts no new track")
    maneuver_noise: float = param(0.0, "m^2/s^3", "design choice (a braking or turning peer)",
                                  "white-noise acceleration density added to the peer table's for the "
                                  "beliefs the sonar keeps (peers manoeuvre between fixes)")
    new_track_speed_sigma: float = param(0.3, "m/s", "design choice (peers in formation move like the observer)",
                                         "velocity sigma of a newly confirmed track about the observer's velocity")

    def __post_init__(self) -> None:
        if self.association != "gnn":
            raise ValueError(f'association must be "gnn" (JPDA is not built), got {self.association!r}')
        for name in ("gate_chi2", "tentative_gate_m", "confirm_window_s", "track_silence_s",
                     "new_track_speed_sigma", "spawn_exclusion_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not v > 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not math.isfinite(self.maneuver_noise) or self.maneuver_noise < 0:
            raise ValueError(f"maneuver_noise must be >= 0, got {self.maneuver_noise!r}")
        if not math.isfinite(self.obstacle_margin_m) or self.obstacle_margin_m < 0:
            raise ValueError(f"obstacle_margin_m must be >= 0, got {self.obstacle_margin_m!r}")
        if isinstance(self.confirm_hits, bool) or not isinstance(self.confirm_hits, int) or self.confirm_hits < 1:
            raise ValueError(f"confirm_hits must be an int >= 1, got {self.confirm_hits!r}")


class OwnFix(tuple):
    """The vehicle's own estimate at one sample: (t, x, y, psi, Pxx, Pxy, Pyy, Ppsi, vx, vy)."""


def contact_position(r: float, b: float, own, s_r: float, s_b: float) -> tuple[np.ndarray, np.ndarray]:
    """Position (2,) and covariance (2, 2) of a range-bearing contact seen from ``own`` (an
    :class:`OwnFix`-shaped tuple). First-order propagation of range, bearing and own heading noise,
    plus the own position covariance."""
    _, x, y, psi, pxx, pxy, pyy, ppsi = own[:8]
    a = psi + b
    c, s = math.cos(a), math.sin(a)
    z = np.array([x + r * c, y + r * s])
    J = np.array([[c, -r * s], [s, r * c]])
    R = J @ np.diag([s_r * s_r, s_b * s_b + ppsi]) @ J.T + np.array([[pxx, pxy], [pxy, pyy]])
    return z, 0.5 * (R + R.T)


def contact_positions(r: np.ndarray, b: np.ndarray, own: np.ndarray, s_r: float,
                      s_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`contact_position` of K contacts at once: ``own`` (K, 10) rows of own fixes."""
    a = own[:, 3] + b
    c, s = np.cos(a), np.sin(a)
    Z = np.stack([own[:, 1] + r * c, own[:, 2] + r * s], axis=1)
    vr, vb = s_r * s_r, s_b * s_b + own[:, 7]            # range and bearing (+ own heading) variances
    R = np.empty((len(r), 2, 2))
    R[:, 0, 0] = c * c * vr + (r * s) ** 2 * vb + own[:, 4]
    R[:, 1, 1] = s * s * vr + (r * c) ** 2 * vb + own[:, 6]
    R[:, 0, 1] = R[:, 1, 0] = c * s * vr - r * r * s * c * vb + own[:, 5]
    return Z, R


def mahalanobis2(states: np.ndarray, covs: np.ndarray, z: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``(M,)`` squared Mahalanobis distances of position measurement ``z`` to each belief."""
    nu = z[None, :] - states[:, :2]
    S = covs[:, :2, :2] + R[None, :, :]
    det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
    inv00, inv11, inv01 = S[:, 1, 1] / det, S[:, 0, 0] / det, -S[:, 0, 1] / det
    return nu[:, 0] ** 2 * inv00 + 2 * nu[:, 0] * nu[:, 1] * inv01 + nu[:, 1] ** 2 * inv11


def gnn(cost: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """Global nearest neighbour: (row, col) pairs minimising the total cost among pairs with
    cost < ``gate`` (``cost`` (M, K), rows = beliefs, cols = contacts)."""
    if cost.size == 0:
        return []
    c = np.where(cost < gate, cost, _BIG)
    rows, cols = linear_sum_assignment(c)
    return [(int(i), int(j)) for i, j in zip(rows, cols) if c[i, j] < gate]


def kf_update(state: np.ndarray, cov: np.ndarray, z: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update of ``[x, y, vx, vy]`` with a position measurement (Joseph form)."""
    H = np.zeros((2, 4))
    H[0, 0] = H[1, 1] = 1.0
    S = H @ cov @ H.T + R
    K = cov @ H.T @ np.linalg.inv(S)
    x = state + K @ (z - H @ state)
    IKH = np.eye(4) - K @ H
    P = IKH @ cov @ IKH.T + K @ R @ K.T
    return x, 0.5 * (P + P.T)


@dataclass(eq=False)     # identity: list.remove must not compare the arrays
class Tentative:
    """A track not yet confirmed: its last contact and a velocity prior (the own vehicle's: peers
    in formation move like it; a difference of two contacts a ping apart is mostly noise)."""
    t_first: float
    t_last: float
    pos: np.ndarray
    R: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(2))
    hits: int = 1


class PeerTracker:
    """Feeds sonar contacts into a :class:`vehicle.peers.PeerTable` (see the module docstring)."""

    def __init__(self, params: TrackerParams, range_sigma_m: float, bearing_sigma_rad: float,
                 beam_rad: float = 0.0, hull_length_m: float = 0.0) -> None:
        self.p = params
        self.s_r, self.s_b = float(range_sigma_m), float(bearing_sigma_rad)
        # a scanning sonar reports the head's angle: the target lies anywhere in the beam widened
        # by the hull's extent, so the bearing error is uniform on that width (sigma = width / sqrt 12)
        self.beam, self.hull = float(beam_rad), float(hull_length_m)
        self.tentative: list[Tentative] = []
        self.next_id = ANON_BASE
        self.last_update: dict[int, float] = {}      # anonymous id -> time of its last update
        self.t_noise: dict[int, float] = {}          # sonar-kept belief -> time its extra noise is added to
        self.counts = {"contacts": 0, "obstacle_returns": 0, "associated": 0, "tentative": 0,
                       "confirmed": 0, "dropped": 0, "merged": 0}

    def process(self, t: float, contacts, history, peers, obstacles, clearance) -> None:
        """Take one tick's ``contacts`` ((t_c, r, b, e, intensity) tuples) at tick time ``t``.

        ``history``: the own estimates of the last samples (:class:`OwnFix` tuples, time order);
        ``peers``: the peer table (advanced to ``t``); ``clearance(points (K, 2)) -> (K,)``: distance
        to the nearest mapped obstacle (inf without obstacles)."""
        self._maneuver(t, peers)
        if len(contacts) and history:
            C = np.asarray(contacts, float).reshape(-1, 5)
            H = np.asarray(history, float)
            # the own estimate of the last sample at or before each contact (the first if none is)
            row = np.maximum(np.searchsorted(H[:, 0], C[:, 0] + 1e-9, side="right") - 1, 0)
            Z, R = contact_positions(C[:, 1], C[:, 2], H[row], self.s_r, self.bearing_sigmas(C[:, 1]))
            self.counts["contacts"] += len(C)
            keep = clearance(Z) > self.p.obstacle_margin_m if obstacles else np.ones(len(Z), bool)
            self.counts["obstacle_returns"] += int((~keep).sum())
            for tc in np.unique(C[keep, 0]):
                idx = np.flatnonzero(keep & (C[:, 0] == tc))
                own = H[row[idx[0]]]
                self._ping(t, float(tc), Z[idx], list(R[idx]), peers, own[8:10].copy())
        self._life_cycle(t, peers)

    def bearing_sigmas(self, r: np.ndarray) -> np.ndarray:
        """Bearing sigma (rad) of contacts at ranges ``r``."""
        if self.beam <= 0:
            return np.full(len(r), self.s_b)
        width = self.beam + 2.0 * np.arctan2(self.hull / 2.0, np.maximum(r, 1.0))
        return np.sqrt(self.s_b ** 2 + width ** 2 / 12.0)

    def _ping(self, t: float, tc: float, Z: np.ndarray, Rs: list, peers, v_own: np.ndarray) -> None:
        ids = peers.ids()
        free = list(range(len(Z)))
        if ids:
            states, covs = peers.arrays()
            dtb = t - tc                  # bring the contacts to the beliefs' time with their velocity
            Rm = np.asarray(Rs)                                                     # (K, 2, 2)
            zk = Z[None, :, :] + dtb * states[:, None, 2:4]                        # (M, K, 2)
            nu = zk - states[:, None, :2]
            Sm = covs[:, None, :2, :2] + Rm[None] + dtb * dtb * covs[:, None, 2:4, 2:4]
            det = Sm[..., 0, 0] * Sm[..., 1, 1] - Sm[..., 0, 1] * Sm[..., 1, 0]
            cost = (nu[..., 0] ** 2 * Sm[..., 1, 1] - 2 * nu[..., 0] * nu[..., 1] * Sm[..., 0, 1]
                    + nu[..., 1] ** 2 * Sm[..., 0, 0]) / det                         # (M, K) squared Mahalanobis
            pairs = gnn(cost, self.p.gate_chi2)
            for m, k in pairs:
                x, P = kf_update(states[m], covs[m], zk[m, k], Rm[k] + dtb * dtb * covs[m, 2:4, 2:4])
                peers.fuse(ids[m], x, P, t)
                self.t_noise[ids[m]] = t
                if ids[m] >= ANON_BASE:
                    self.last_update[ids[m]] = t
                self.counts["associated"] += 1
            taken = {k for _, k in pairs}
            # a contact next to a belief is that peer (association lost it to the gate), not a new one
            dist = np.hypot(nu[..., 0], nu[..., 1]).min(axis=0)                   # (K,)
            free = [k for k in free if k not in taken and dist[k] >= self.p.spawn_exclusion_m]
        for k in free:
            self._tentative(t, tc, Z[k], Rs[k], peers, v_own)

    def _tentative(self, t: float, tc: float, z: np.ndarray, R: np.ndarray, peers, v_own: np.ndarray) -> None:
        best, best_d = None, math.inf
        for tr in self.tentative:
            pred = tr.pos + tr.vel * (tc - tr.t_last)
            d = float(np.hypot(*(z - pred)))
            if d < best_d:
                best, best_d = tr, d
        if best is not None and best_d <= self.p.tentative_gate_m and tc > best.t_last:
            best.pos, best.R, best.t_last, best.vel = z, R, tc, v_own.copy()
            best.hits += 1
            if best.hits >= self.p.confirm_hits:
                self._confirm(t, best, peers)
            return
        if best is not None and best_d <= self.p.tentative_gate_m:
            return                        # a second return of the same ping: not a new track
        self.tentative.append(Tentative(t_first=tc, t_last=tc, pos=z, R=R, vel=v_own.copy()))
        self.counts["tentative"] += 1

    def _confirm(self, t: float, tr: Tentative, peers) -> None:
        self.tentative.remove(tr)
        dt = t - tr.t_last
        state = np.array([tr.pos[0] + tr.vel[0] * dt, tr.pos[1] + tr.vel[1] * dt, tr.vel[0], tr.vel[1]])
        cov = np.zeros((4, 4))
        cov[:2, :2] = tr.R
        cov[2, 2] = cov[3, 3] = self.p.new_track_speed_sigma ** 2
        aid = self.next_id
        self.next_id += 1
        peers.add_anonymous(aid, state, cov, t)
        self.t_noise[aid] = t
        self.last_update[aid] = t
        self.counts["confirmed"] += 1

    def _maneuver(self, t: float, peers) -> None:
        """Add ``maneuver_noise``'s white-noise acceleration covariance, since the last time, to every
        belief the sonar keeps (a report replaces the belief and ends this)."""
        q = self.p.maneuver_noise
        ids = set(peers.ids())
        for pid in list(self.t_noise):
            if pid not in ids or peers.belief(pid).intent is not None:
                del self.t_noise[pid]
                continue
            dt = t - self.t_noise[pid]
            if dt > 0 and q > 0:
                peers.add_noise(pid, q, dt)
                self.t_noise[pid] = t

    def _life_cycle(self, t: float, peers) -> None:
        p = self.p
        self.tentative = [tr for tr in self.tentative
                          if t - tr.t_first <= p.confirm_window_s and t - tr.t_last <= p.confirm_window_s]
        for aid, tu in list(self.last_update.items()):
            if t - tu > p.track_silence_s or aid not in peers.ids():
                if aid in peers.ids():
                    peers.forget(aid)
                    self.counts["dropped"] += 1
                del self.last_update[aid]
        # an anonymous belief that gates with a labelled one, or with an older anonymous one, is
        # the same vehicle: merge it (the labelled, else the older, belief stays)
        ids = peers.ids()
        anon = [i for i in ids if i >= ANON_BASE]
        if not anon:
            return
        states, covs = peers.arrays()
        row = {pid: i for i, pid in enumerate(ids)}
        kept = [i for i in ids if i < ANON_BASE]
        for aid in anon:                     # ascending ids: older tracks first
            a = row[aid]
            if kept:
                L = np.array([row[i] for i in kept])
                d2 = mahalanobis2(states[L], covs[L], states[a, :2], covs[a, :2, :2])
                close = np.hypot(*(states[L, :2] - states[a, :2]).T)
                # two uncertain beliefs gate with each other from far apart: a merge also needs them
                # near (two peers of a lattice are f apart)
                same = (close < p.spawn_exclusion_m) | ((d2 < p.gate_chi2) & (close < 2 * p.spawn_exclusion_m))
                if bool(same.any()):
                    peers.forget(aid)
                    self.last_update.pop(aid, None)
                    self.counts["merged"] += 1
                    continue
            kept.append(aid)


