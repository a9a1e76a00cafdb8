"""What every guidance law gets and returns (the interface of :mod:`vehicle.guidance.laws`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


class PeerView(Protocol):
    """The vehicle's beliefs of its peers (``vehicle.peers.PeerTable`` is one), in one row order."""

    def positions(self) -> np.ndarray: ...      # (M, 2) believed positions (m)

    def velocities(self) -> np.ndarray: ...     # (M, 2) believed over-ground velocities (m/s)


@dataclass(frozen=True)
class LawInputs:
    """One guidance sample's inputs, all from the vehicle's own knowledge (never the truth)."""

    position: np.ndarray        # (2,) own estimated position (m, NED x/y)
    velocity: np.ndarray        # (2,) own estimated over-ground velocity (m/s)
    peers: PeerView             # beliefs of the peers
    obstacles: list             # obstacles sensed this tick (comms.obstacles shapes)
    waypoint: np.ndarray | None  # (2,) the mission's way-point, or None


class Law(Protocol):
    """``force(inputs, state, blocks) -> (f (2,) m/s^2, new state)``; ``blocks`` is the vehicle's
    view of its scenario (``config.scenario.VehicleBlocks``: ``guidance``, ``flocking``, ...);
    ``state`` is None at the first sample."""

    def __call__(self, inputs: LawInputs, state: Any, blocks: Any) -> tuple[np.ndarray, Any]: ...
