"""A vehicle's beliefs about its peers: the peer table.

Each belief is a constant-velocity estimate of the peer's horizontal state ``[x, y, vx, vy]`` (NED,
over ground) with its 4x4 covariance, valid at time ``t``. It is replaced by each newer estimate the
peer broadcasts (predicted forward from the message's time to the time of reception), predicted
forward between messages with a white-noise-acceleration model, so its covariance grows, and dropped
after ``silence_s`` without news. Pure: state in, state out; the time is always passed in.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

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

    def __post_init__(self) -> None:
        if not self.accel_noise >= 0:
            raise ValueError("accel_noise must be >= 0")
        if not self.silence_s > 0:
            raise ValueError("silence_s must be > 0")
        if not self.max_prediction_s >= 0:
            raise ValueError("max_prediction_s must be >= 0")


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


def predict(belief: PeerBelief, t: float, params: PeerParams) -> PeerBelief:
    """The belief predicted forward to time ``t`` (no-op for ``t <= belief.t``)."""
    dt = t - belief.t
    if dt <= 0:
        return belief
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
    """Beliefs about every peer heard from, keyed by peer id."""

    def __init__(self, own_id: int, params: PeerParams) -> None:
        self.own_id = own_id
        self.params = params
        self.beliefs: dict[int, PeerBelief] = {}
        self.dropped: list[tuple[float, int]] = []   # (time, peer) of silence drops

    def receive(self, *, peer: int, seq: int, t_source: float, state: np.ndarray, cov: np.ndarray,
                t_now: float) -> bool:
        """Take in a peer's broadcast estimate received at ``t_now``. Returns False if it is stale."""
        if peer == self.own_id:
            return False
        old = self.beliefs.get(peer)
        if old is not None and t_source <= old.t_source:
            return False   # out-of-order or duplicate: keep the newer belief
        belief = PeerBelief(peer=peer, t=t_source, state=np.asarray(state, float).copy(),
                            cov=np.asarray(cov, float).copy(), t_source=t_source, t_heard=t_now,
                            seq=seq)
        self.beliefs[peer] = predict(belief, t_now, self.params)
        return True

    def advance(self, t: float) -> None:
        """Predict every belief to ``t`` and drop peers silent for longer than ``silence_s``."""
        for peer in sorted(self.beliefs):
            b = self.beliefs[peer]
            if t - b.t_heard > self.params.silence_s:
                del self.beliefs[peer]
                self.dropped.append((t, peer))
            else:
                self.beliefs[peer] = predict(b, t, self.params)

    def forget(self, peer: int) -> None:
        self.beliefs.pop(peer, None)

    def ids(self) -> list[int]:
        return sorted(self.beliefs)

    def positions(self) -> np.ndarray:
        """``(M, 2)`` believed positions of the peers, in id order."""
        if not self.beliefs:
            return np.zeros((0, 2))
        return np.array([self.beliefs[p].state[:2] for p in self.ids()])
