"""The chapter's law: the total decentralized control function f_i (eq. 2, :mod:`..field`).

Its state is the rotor's circulation sides (hysteresis, issue 11), passed back in every sample.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from vehicle.guidance.field import total_force
from vehicle.guidance.laws.base import LawInputs


def force(inputs: LawInputs, state: Any, blocks: Any) -> tuple[np.ndarray, Any]:
    """f_i at the own estimate from the believed peer positions (velocities unused)."""
    f, parts = total_force(inputs.position, inputs.velocity, inputs.waypoint, inputs.obstacles,
                           inputs.peers.positions(), blocks.guidance, rotor_state=state)
    return f, parts.rotor_state
