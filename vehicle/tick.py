"""The vehicle's side of one lockstep tick: the ONE function both runners call.

Tick ``k`` for one vehicle (ARCHITECTURE.md, *Lockstep protocol*): take what the world says it
senses at the tick's start and which vehicles are alive, hear the peer estimates broadcast during
tick ``k-1`` in (sender, seq) order (the channel model acts in ``hear``), then run the tick's
samples. The zenoh vehicle shell (``vehicle/node.py``) and the in-process runner
(``world/runtime/inprocess.py``) differ only in how the messages reached them.
"""
from __future__ import annotations

from collections.abc import Iterable

from comms.messages import Estimate, Sensing
from comms.obstacles import obstacles_from_wire


def vehicle_tick(agent, sensing: Sensing, alive: Iterable[int], heard: Iterable[Estimate]) -> list[Estimate]:
    """Run one tick of ``agent``; returns the estimates its modem broadcast during it.

    ``heard``: the peer estimates of the previous tick (any order; own and dead senders skipped).
    """
    alive = tuple(alive)
    # a Sensing held over from an earlier tick (the Tick's same_sensing) keeps its obstacles, but
    # its sonar contacts were taken when it arrived
    fresh = sensing.k != agent.sensing_k
    agent.sensing_k = sensing.k
    agent.start_tick(obstacles_from_wire(sensing.obstacles), alive, sensing.contacts if fresh else ())
    for m in sorted(heard, key=lambda m: (m.sender, m.seq)):
        if m.sender != agent.id and m.sender in alive:
            agent.hear(m)
    return agent.advance()
