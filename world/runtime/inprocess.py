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
from typing import cast

from comms.messages import PEER_TYPES, Estimate, Sensing, Tick, decode, encode
from comms.runfolder import RunFolder
from comms.runlog import LogWriter
from vehicle.agent import VehicleAgent
from vehicle.tick import vehicle_tick
from world.core import WorldCore
from world.runtime.outcome import outcome


def run_inprocess(scenario, run_dir: Path, *, progress=None, key: bytes | None = None) -> dict:
    """Run ``scenario`` to its end inside this process; logs go to ``run_dir/logs``.

    ``progress(k, t, alive, wall_s)`` is called after every tick if given. Returns the world summary.
    """
    folder = RunFolder(run_dir)
    wlog = LogWriter(folder.world_log, scenario.logging)
    vlogs = {vid: LogWriter(folder.vehicle_log(vid), scenario.logging) for vid in scenario.ids}
    try:
        world = WorldCore(scenario, log=wlog.write)
        agents = {vid: VehicleAgent(scenario, vid, log=vlogs[vid].write) for vid in scenario.ids}
        in_flight: list[bytes] = []          # estimates broadcast during the previous tick
        held: dict[int, Sensing] = {}        # each vehicle's last Sensing (sent only when it changes)
        t0 = time.monotonic()
        while True:
            for vid, s in world.new_sensings().items():
                held[vid] = cast(Sensing, decode(encode(s, key), key, expect="sensing"))
            # the world relays the previous tick's peer messages inside the tick (as over zenoh)
            tick = cast(Tick, decode(encode(world.tick(relay=in_flight), key), key, expect="tick"))
            heard = [cast(Estimate, decode(b, key, expect=PEER_TYPES)) for b in tick.relay]
            in_flight = []
            for vid in tick.alive:
                agent = agents[vid]
                sensing = held[vid]
                try:
                    sent = [encode(m, key) for m in vehicle_tick(agent, sensing, tick.alive, heard)]
                except Exception as exc:   # noqa: BLE001 -- as a vehicle process that dies: the world
                    # sees a death (one line, the run goes on without it), never a traceback
                    world.on_death(vid, f"crashed: {type(exc).__name__}: {exc}"[:200])
                    continue
                in_flight.extend(sent)
                world.on_result(vid, tick.k, agent.truth, agent.seq)
            done = world.end_tick()
            if progress is not None:
                progress(world.k, world.t, list(world.alive), time.monotonic() - t0)
            if done:
                break
        for vid, agent in agents.items():
            if vid in world.dead and str(world.dead[vid].get("reason", "")).startswith("crashed"):
                continue                   # its state is what crashed it: nothing more to log
            agent.finish()
        return world.finish()
    finally:
        wlog.close()
        for w in vlogs.values():
            w.close()


def run_inprocess_record(scenario, run_dir: Path, *, progress=None) -> dict:
    """THE in-process run path (``auvfleet run --inprocess`` and in-process sweeps): prepare the run
    folder, run, write ``summary.json`` and the run record with its honest status. Returns the
    record. ``progress`` as for :func:`run_inprocess`; an exception it raises stops the run (the
    record says ``failed`` with that error); KeyboardInterrupt gives ``interrupted (SIGINT)``."""
    from world.runtime.launcher import prepare_run_dir
    folder = RunFolder(run_dir)
    prepare_run_dir(scenario, run_dir, "inprocess", {"mode": "inprocess"})
    t0 = time.monotonic()
    summary: dict = {}
    error = interrupted = None
    try:
        summary = run_inprocess(scenario, run_dir, progress=progress)
    except KeyboardInterrupt:
        interrupted = "SIGINT"
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
    folder.write_json(folder.summary, summary)
    status, reason = outcome(summary, error=error, interrupted=interrupted)
    record = folder.read_json(folder.record)
    record.update(status=status, reason=reason, wall_s=time.monotonic() - t0,
                  stop_reason=summary.get("stop_reason"), deaths=[])
    if error:
        record["error"] = error
    folder.write_json(folder.record, record)
    return record
