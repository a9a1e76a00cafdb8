"""The in-process runner: the same world core and vehicle agents, over an in-memory bus.

Every message still goes through the wire encoding (msgpack, strict decode), and each tick follows
the lockstep protocol of the zenoh runtime exactly: at tick k a vehicle senses what the world
computed from the truth at the tick's start, hears the peer estimates broadcast during the previous
tick in (sender, seq) order, runs its samples and reports its truth and send count. So a lockstep
zenoh run and an in-process run of the same scenario and seed give the same trajectories.
"""
from __future__ import annotations

import time
from pathlib import Path

from comms.messages import PEER_TYPES, decode, encode
from comms.obstacles import obstacles_from_wire
from comms.runlog import LogWriter, vehicle_log_path, world_log_path
from vehicle.agent import VehicleAgent
from world.core import WorldCore


def run_inprocess(scenario, run_dir: Path, *, progress=None, key: bytes | None = None) -> dict:
    """Run ``scenario`` to its end inside this process; logs go to ``run_dir/logs``.

    ``progress(k, t, alive, wall_s)`` is called after every tick if given. Returns the world summary.
    """
    run_dir = Path(run_dir)
    wlog = LogWriter(world_log_path(run_dir), scenario.logging)
    vlogs = {vid: LogWriter(vehicle_log_path(run_dir, vid), scenario.logging) for vid in scenario.ids}
    try:
        world = WorldCore(scenario, log=wlog.write)
        agents = {vid: VehicleAgent(scenario, vid, log=vlogs[vid].write) for vid in scenario.ids}
        in_flight: list[bytes] = []          # estimates broadcast during the previous tick
        t0 = time.monotonic()
        while True:
            tick = decode(encode(world.tick(), key), key, expect="tick")
            heard = sorted((decode(b, key, expect=PEER_TYPES) for b in in_flight),
                           key=lambda m: (m.sender, m.seq))
            in_flight = []
            for vid in tick.alive:
                agent = agents[vid]
                sensing = decode(encode(world.sensing(vid), key), key, expect="sensing")
                agent.start_tick(obstacles_from_wire(sensing.obstacles), tick.alive)
                for m in heard:
                    if m.sender != vid:
                        agent.hear(m)
                for m in agent.advance():
                    in_flight.append(encode(m, key))
                world.on_result(vid, tick.k, agent.truth, agent.seq)
            done = world.end_tick()
            if progress is not None:
                progress(world.k, world.t, list(world.alive), time.monotonic() - t0)
            if done:
                break
        for agent in agents.values():
            agent.finish()
        return world.finish()
    finally:
        wlog.close()
        for w in vlogs.values():
            w.close()
