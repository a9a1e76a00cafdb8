"""A vehicle's beliefs about its peers: the peer table.

Each belief is an estimate of the peer's horizontal state ``[x, y, vx, vy]`` (NED, over ground) with
its 4x4 covariance, valid at time ``t``. It is replaced by each newer report the peer broadcasts
(predicted forward from the report's time to the time of reception), predicted forward between
reports, so its covariance grows, and dropped after ``silence_s`` without news. Pure: state in,
state out; the time is always passed in.

Predictors (``[peers] predictor``):

``cv``
    constant velocity with white-noise acceleration (density ``accel_noise``); today's model.
``intent``
    the report carries the sender's conditioned command (:class:`Intent`: u_c, psi_c, r_c and
    whether it is parking, sec. 5.4) and the peer is predicted with the command kinematics the
    vehicle follows, holding that command: its speed goes from the reported u towards u_c (0 when
    parking) at the envelope's udot_max, its heading from the reported psi towards psi_c at the rate
    |r_c| (capped at r_max); the position integrates u (cos psi, sin psi) in closed form
    (:func:`intent_track`). The velocity is not extrapolated past ``max_prediction_s`` (as for cv).
    Covariance: the cv propagation ``F P0 F^T + Q(tau)`` with its own density
    ``intent_accel_noise`` (the command removes the drift of a constant velocity, not the noise).
    A report without an intent block is predicted with cv.
The intent mean and covariance are a pure function of (report, t - t_source), so a sender can run
on itself exactly the prediction its peers hold of it (the ``event`` MAC).
"""
from __future__ import annotations

import bisect
import cmath
import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from config.fields import param
from vehicle import kernels
from vehicle.kernels import peers as kpeers


@dataclass(frozen=True, kw_only=True)
class PeerParams:
    accel_noise: float = param(0.02, "m/s^2/sqrt(Hz)", "design choice",
                               "white-noise acceleration density of the constant-velocity peer model")
    silence_s: float = param(60.0, "s", "design choice",
                             "a peer not heard from for this long is dropped from the table")
    max_prediction_s: float = param(30.0, "s", "design choice",
                                    "velocity is not extrapolated further than this past the last message")
    predictor: str = param("cv", "-", "issue 12",
                           "'cv' (constant velocity) or 'intent' (the sender's command, see peers.py)",
                           choices=("cv", "intent"))
    intent_accel_noise: float = param(0.004, "m/s^2/sqrt(Hz)", "tuned: mean NEES ~2 on sim1, fsk80, tdma, seed 1",
                                      "white-noise acceleration density of the intent predictor's covariance")
    interaction_radius_m: float = param(0.0, "m", "issue 22 (locality of large fleets)",
                                        "peers believed farther than this from the own estimate are left out "
                                        "of guidance and of the step log (their vertex pull is exp(-R^2/2d_c^2)-small "
                                        "and their safety-disc push A_peer/R^2); 0 = every peer (the chapter)")

    def __post_init__(self) -> None:
        if not self.interaction_radius_m >= 0:
            raise ValueError("interaction_radius_m must be >= 0")
        if self.predictor not in PREDICTORS:
            raise ValueError(f"predictor must be one of {list(PREDICTORS)}, got {self.predictor!r}")
        if not self.intent_accel_noise >= 0:
            raise ValueError("intent_accel_noise must be >= 0")
        if not self.accel_noise >= 0:
            raise ValueError("accel_noise must be >= 0")
        if not self.silence_s > 0:
            raise ValueError("silence_s must be > 0")
        if not self.max_prediction_s >= 0:
            raise ValueError("max_prediction_s must be >= 0")


PREDICTORS = ("cv", "intent")


class Intent(NamedTuple):
    """The sender's conditioned command at the time of its report (sec. 5.4), plus the report's
    own speed and heading (the start of the predicted track)."""

    u_c: float         # commanded speed (m/s)
    psi_c: float       # commanded heading (rad)
    r_c: float         # commanded heading rate (rad/s)
    parking: bool      # the vehicle is parking: it brakes to rest and holds no lateral demand
    speed: float       # reported surge speed u (m/s)
    heading: float     # reported heading psi (rad)


class Limits(NamedTuple):
    """The command envelope the intent kinematics respect (GuidanceParams udot_max, r_max)."""

    udot_max: float    # m/s^2
    r_max: float       # rad/s


@dataclass(frozen=True)
class PeerBelief:
    """What a vehicle believes about one peer, valid at time ``t``."""

    peer: int
    t: float              # time the belief is valid at (s)
    state: np.ndarray     # [x, y, vx, vy]
    cov: np.ndarray       # 4x4
    t_source: float       # sim time of the peer's own estimate this belief comes from (s)
    t_heard: float        # sim time the last message arrived (s)
    seq: int              # sequence number of that message
    intent: Intent | None = None      # intent predictor: the command of the report
    state0: np.ndarray | None = None  # intent predictor: the report's [x, y, vx, vy] and covariance
    cov0: np.ndarray | None = None

    @property
    def position(self) -> np.ndarray:
        return self.state[:2]


def _cv_matrices(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    # white-noise acceleration, discretized (continuous density q)
    q11, q12, q22 = dt**3 / 3.0, dt**2 / 2.0, dt
    Q = q * np.array([[q11, 0, q12, 0], [0, q11, 0, q12], [q12, 0, q22, 0], [0, q12, 0, q22]])
    return F, Q


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _segment(u0: float, a: float, psi0: float, w: float, d: float) -> complex:
    """Displacement x + i y of int_0^d (u0 + a s) exp(i (psi0 + w s)) ds (closed form)."""
    if d <= 0.0:
        return 0j
    if abs(w * d) < 1e-6:   # straight: Taylor to first order in w (error ~ w^2 d^3 u / 6)
        return cmath.exp(1j * psi0) * complex(u0 * d + 0.5 * a * d * d, w * (0.5 * u0 * d * d + a * d ** 3 / 3.0))
    e = cmath.exp(1j * w * d)
    return cmath.exp(1j * psi0) * (((u0 + a * d) * e - u0) / (1j * w) + a * (e - 1.0) / (w * w))


def intent_track(intent: Intent, tau: float, limits: Limits) -> tuple[complex, float, float]:
    """Displacement (x + i y, m), speed (m/s) and heading (rad) after ``tau`` s of holding the command.

    Speed: from ``intent.speed`` towards u_c (0 when parking) at udot_max. Heading: from
    ``intent.heading`` towards psi_c at |r_c| (at most r_max; r_max when r_c is ~0 and only a
    rounding offset is left). Pieces of constant acceleration and turn rate, integrated exactly."""
    u0 = max(float(intent.speed), 0.0)
    u_t = 0.0 if intent.parking else max(float(intent.u_c), 0.0)
    du = u_t - u0
    a = math.copysign(limits.udot_max, du) if du != 0.0 and limits.udot_max > 0 else 0.0
    tau_u = abs(du) / limits.udot_max if a != 0.0 else 0.0
    dpsi = _wrap(float(intent.psi_c) - float(intent.heading))
    rate = min(abs(float(intent.r_c)), limits.r_max)
    if rate < 1e-6:
        rate = limits.r_max
    w = math.copysign(rate, dpsi) if dpsi != 0.0 and rate > 0 else 0.0
    tau_h = abs(dpsi) / rate if w != 0.0 else 0.0
    tau = max(float(tau), 0.0)
    cuts = sorted({0.0, min(tau_u, tau), min(tau_h, tau), tau})
    z = 0j
    for s0, s1 in itertools.pairwise(cuts):
        u_s = u0 + a * min(s0, tau_u)                      # speed at the piece's start
        psi_s = float(intent.heading) + w * min(s0, tau_h)
        z += _segment(u_s, a if s0 < tau_u else 0.0, psi_s, w if s0 < tau_h else 0.0, s1 - s0)
    u_end = u0 + a * min(tau, tau_u)
    psi_end = float(intent.heading) + w * min(tau, tau_h)
    return z, u_end, psi_end


def _predict_intent(belief: PeerBelief, t: float, params: PeerParams, limits: Limits) -> PeerBelief:
    assert belief.intent is not None and belief.state0 is not None and belief.cov0 is not None
    tau = t - belief.t_source
    moving = max(0.0, min(tau, params.max_prediction_s))
    z, u, psi = intent_track(belief.intent, moving, limits)
    s0 = belief.state0
    state = np.array([s0[0] + z.real, s0[1] + z.imag, u * math.cos(psi), u * math.sin(psi)])
    F, _ = _cv_matrices(moving, 0.0)
    _, Q = _cv_matrices(tau, params.intent_accel_noise)
    cov = F @ belief.cov0 @ F.T + Q
    cov = 0.5 * (cov + cov.T)
    return dataclasses.replace(belief, t=t, state=state, cov=cov)


def predict(belief: PeerBelief, t: float, params: PeerParams, limits: Limits | None = None) -> PeerBelief:
    """The belief predicted forward to time ``t`` (no-op for ``t <= belief.t``). Intent beliefs
    (``belief.intent`` set) need the envelope ``limits`` and are computed from the report itself."""
    dt = t - belief.t
    if dt <= 0:
        return belief
    if belief.intent is not None:
        if limits is None:
            raise ValueError("an intent belief needs the command envelope (limits)")
        return _predict_intent(belief, t, params, limits)
    # stop extrapolating the velocity long after the source estimate: position is then held
    moving = max(0.0, min(t, belief.t_source + params.max_prediction_s) - belief.t)
    state, cov = cv_predict(belief.state, belief.cov, moving, dt, params.accel_noise)
    return dataclasses.replace(belief, t=t, state=state, cov=cov)


def cv_predict(state: np.ndarray, cov: np.ndarray, moving: float, dt: float, q: float):
    """``(F state, sym(F cov F^T + Q))`` of the cv model: the compiled kernel
    (``vehicle.kernels.peers``) unless the numpy backend is selected."""
    if kernels.compiled():
        return kpeers.cv_predict(np.asarray(state, dtype=np.float64), np.asarray(cov, dtype=np.float64),
                                 float(moving), float(dt), float(q))
    return _cv_predict_reference(state, cov, moving, dt, q)


def _cv_predict_reference(state, cov, moving: float, dt: float, q: float):
    """The numpy oracle of :func:`cv_predict`."""
    F, _ = _cv_matrices(moving, 0.0)
    _, Q = _cv_matrices(dt, q)
    state = F @ state
    cov = F @ cov @ F.T + Q
    cov = 0.5 * (cov + cov.T)
    return state, cov


class PeerTable:
    """Beliefs about every peer heard from, keyed by peer id.

    Stored as arrays, one row per peer in id order (``state`` (M, 4), ``cov`` (M, 4, 4), the times
    and the report of each row), so that :meth:`advance` predicts every cv belief with one compiled
    call (``vehicle.kernels.peers.cv_advance_many``, the same arithmetic as :func:`predict` row by
    row). :attr:`beliefs` is a read-only snapshot of the rows as :class:`PeerBelief` objects."""

    def __init__(self, own_id: int, params: PeerParams, limits: Limits | None = None) -> None:
        if params.predictor == "intent" and limits is None:
            raise ValueError("the intent predictor needs the command envelope (limits)")
        self.own_id = own_id
        self.params = params
        self.limits = limits
        self._ids: list[int] = []                  # peer of each row, ascending
        self._state = np.zeros((0, 4))
        self._cov = np.zeros((0, 4, 4))
        self._t = np.zeros(0)                      # time each row is valid at
        self._t_source = np.zeros(0)
        self._t_heard = np.zeros(0)
        self._t_report = np.zeros(0)               # t_source of the last modem report (-inf: sonar only)
        self._seq: list[int] = []
        self._intent: list[Intent | None] = []     # intent predictor: the report's command, else None
        self._state0: list[np.ndarray | None] = []
        self._cov0: list[np.ndarray | None] = []
        self._cv_rows = np.zeros(0, dtype=np.int64)  # rows predicted by cv (no intent)
        self.dropped: list[tuple[float, int]] = []   # (time, peer) of silence drops

    # -- rows <-> beliefs ----------------------------------------------------------------------
    def _row_belief(self, i: int) -> PeerBelief:
        return PeerBelief(peer=self._ids[i], t=float(self._t[i]), state=self._state[i].copy(),
                          cov=self._cov[i].copy(), t_source=float(self._t_source[i]),
                          t_heard=float(self._t_heard[i]), seq=self._seq[i], intent=self._intent[i],
                          state0=self._state0[i], cov0=self._cov0[i])

    def _write_row(self, i: int, b: PeerBelief, report: bool = True) -> None:
        if report:
            self._t_report[i] = b.t_source
        self._t[i] = b.t
        self._state[i] = b.state
        self._cov[i] = b.cov
        self._t_source[i] = b.t_source
        self._t_heard[i] = b.t_heard
        self._seq[i] = b.seq
        self._intent[i] = b.intent
        self._state0[i] = b.state0
        self._cov0[i] = b.cov0

    def _set(self, b: PeerBelief, report: bool = True) -> None:
        """Put belief ``b`` in its peer's row (a new row, in id order, for a new peer); ``report``:
        ``b`` comes from a modem report (its ``t_source`` is the stale check's reference)."""
        ids = self._ids
        if b.peer in ids:
            i = ids.index(b.peer)
            cv_before = self._intent[i] is None
            self._write_row(i, b, report)
            if (b.intent is None) == cv_before:
                return                    # same predictor for this row: the cv row index stands
        else:
            i = bisect.bisect_left(ids, b.peer)
            ids.insert(i, b.peer)
            self._state = np.insert(self._state, i, 0.0, axis=0)
            self._cov = np.insert(self._cov, i, 0.0, axis=0)
            self._t = np.insert(self._t, i, 0.0)
            self._t_source = np.insert(self._t_source, i, 0.0)
            self._t_heard = np.insert(self._t_heard, i, 0.0)
            self._t_report = np.insert(self._t_report, i, -np.inf)
            for lst in (self._seq, self._intent, self._state0, self._cov0):
                lst.insert(i, None)  # type: ignore[arg-type]
            self._write_row(i, b, report)
        self._index_rows()

    def _delete(self, rows: list[int]) -> None:
        keep = [i for i in range(len(self._ids)) if i not in set(rows)]
        self._state, self._cov = self._state[keep], self._cov[keep]
        self._t, self._t_source, self._t_heard = self._t[keep], self._t_source[keep], self._t_heard[keep]
        self._t_report = self._t_report[keep]
        for name in ("_ids", "_seq", "_intent", "_state0", "_cov0"):
            lst = getattr(self, name)
            setattr(self, name, [lst[i] for i in keep])
        self._index_rows()

    def _index_rows(self) -> None:
        self._cv_rows = np.array([i for i, it in enumerate(self._intent) if it is None], dtype=np.int64)

    @property
    def beliefs(self) -> dict[int, PeerBelief]:
        """Every belief, by peer id (a snapshot: copies of the rows)."""
        return {p: self._row_belief(i) for i, p in enumerate(self._ids)}

    def belief(self, peer: int) -> PeerBelief | None:
        return self._row_belief(self._ids.index(peer)) if peer in self._ids else None

    def __len__(self) -> int:
        return len(self._ids)

    # -- the model -----------------------------------------------------------------------------
    def belief_from_report(self, *, peer: int, seq: int, t_source: float, state: np.ndarray,
                           cov: np.ndarray, t_now: float, intent: Intent | None = None) -> PeerBelief:
        """The belief a report creates, valid at its own time ``t_source`` (not yet predicted)."""
        state = np.asarray(state, float).copy()
        cov = np.asarray(cov, float).copy()
        use = intent if self.params.predictor == "intent" else None
        return PeerBelief(peer=peer, t=t_source, state=state, cov=cov, t_source=t_source, t_heard=t_now,
                          seq=seq, intent=use, state0=state if use is not None else None,
                          cov0=cov if use is not None else None)

    def predict(self, belief: PeerBelief, t: float) -> PeerBelief:
        return predict(belief, t, self.params, self.limits)

    def receive(self, *, peer: int, seq: int, t_source: float, state: np.ndarray, cov: np.ndarray,
                t_now: float, intent: Intent | None = None) -> bool:
        """Take in a peer's broadcast report received at ``t_now``. Returns False if it is stale.
        ``intent`` is used when the table's predictor is ``intent``."""
        if peer == self.own_id:
            return False
        if peer in self._ids and t_source <= self._t_report[self._ids.index(peer)]:
            return False   # out-of-order or duplicate: keep the newer belief
        belief = self.belief_from_report(peer=peer, seq=seq, t_source=t_source, state=state, cov=cov,
                                         t_now=t_now, intent=intent)
        self._set(self.predict(belief, t_now))
        return True

    def advance(self, t: float) -> None:
        """Predict every belief to ``t`` and drop peers silent for longer than ``silence_s``."""
        if not self._ids:
            return
        silent = [i for i in range(len(self._ids)) if t - self._t_heard[i] > self.params.silence_s]
        if silent:
            self.dropped.extend((t, self._ids[i]) for i in silent)
            self._delete(silent)
        p = self.params
        if kernels.compiled():
            if len(self._cv_rows):
                kpeers.cv_advance_many(self._state, self._cov, self._t, self._t_source, self._cv_rows,
                                       float(t), float(p.max_prediction_s), float(p.accel_noise))
        else:
            for row in self._cv_rows.tolist():
                self._write_row(row, self.predict(self._row_belief(row), t))
        for i, it in enumerate(self._intent):
            if it is not None:
                self._write_row(i, self.predict(self._row_belief(i), t))

    def fuse(self, peer: int, state: np.ndarray, cov: np.ndarray, t: float) -> None:
        """A sonar fix updated ``peer``'s belief to ``state``/``cov`` at ``t`` (vehicle/tracking.py):
        the row holds it, is predicted with constant velocity from now on (an intent belief gives up
        its command until the next report), counts as heard and as fresh information at ``t``."""
        i = self._ids.index(peer)
        b = dataclasses.replace(self._row_belief(i), t=t, state=np.asarray(state, float).copy(),
                                cov=np.asarray(cov, float).copy(), t_source=t, t_heard=t,
                                intent=None, state0=None, cov0=None)
        self._write_row(i, b, report=False)
        self._index_rows()

    def add_anonymous(self, peer: int, state: np.ndarray, cov: np.ndarray, t: float) -> None:
        """A confirmed sonar track without identity (id >= tracking.ANON_BASE) joins the table."""
        self._set(PeerBelief(peer=peer, t=t, state=np.asarray(state, float).copy(),
                             cov=np.asarray(cov, float).copy(), t_source=t, t_heard=t, seq=0), report=False)

    def add_noise(self, peer: int, q: float, dt: float) -> None:
        """Add the cv white-noise acceleration covariance of density ``q`` over ``dt`` to ``peer``'s
        belief (the tracker's manoeuvre allowance for beliefs it keeps)."""
        i = self._ids.index(peer)
        _, Qd = _cv_matrices(dt, q)
        self._cov[i] = self._cov[i] + Qd

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(M, 4)`` states and ``(M, 4, 4)`` covariances in id order (copies)."""
        return self._state.copy(), self._cov.copy()

    def forget(self, peer: int) -> None:
        if peer in self._ids:
            self._delete([self._ids.index(peer)])

    def ids(self) -> list[int]:
        return list(self._ids)

    def positions(self) -> np.ndarray:
        """``(M, 2)`` believed positions of the peers, in id order."""
        return self._state[:, :2].copy()

    def velocities(self) -> np.ndarray:
        """``(M, 2)`` believed over-ground velocities of the peers, in id order."""
        return self._state[:, 2:4].copy()

    def position_covs(self) -> np.ndarray:
        """``(M, 3)`` believed position covariances ``(xx, xy, yy)`` of the peers, in id order."""
        c = self._cov
        return np.stack([c[:, 0, 0], c[:, 0, 1], c[:, 1, 1]], axis=1)

    def position_vars(self) -> np.ndarray:
        """``(M,)`` traces of the peers' 2x2 position covariances, in id order."""
        return self._cov[:, 0, 0] + self._cov[:, 1, 1]

    def ages(self, t: float) -> np.ndarray:
        """``(M,)`` ``t - t_source`` of each peer's belief (s), in id order."""
        return t - self._t_source

    def sigma(self, peer: int) -> float:
        """Position sigma (m, sqrt of the trace of the 2x2 position covariance); inf if unknown."""
        if peer not in self._ids:
            return math.inf
        c = self._cov[self._ids.index(peer)]
        return math.sqrt(max(float(c[0, 0] + c[1, 1]), 0.0))
