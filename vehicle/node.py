"""The vehicle process shell: one :class:`VehicleAgent` on a zenoh client session.

Shaped like a MOOS app: :meth:`on_startup` (session, subscriptions, publishers, readiness token),
:meth:`on_new_mail` (validate through the one :class:`Inbox`, file by kind) and :meth:`iterate` (run
a tick once everything it depends on has arrived). Lockstep protocol, per tick ``k``:

1. the world publishes ``Sensing(k)`` for this vehicle and ``Tick(k)``, which carries the peer
   estimates the live vehicles broadcast during tick ``k-1`` (the world relays them: one message
   per vehicle and tick instead of one per estimate and receiver);
2. the vehicle waits until it holds its sensing and the tick; it hears the relayed estimates in
   (sender, seq) order, runs its samples and publishes the estimates it broadcast (to the world),
   then ``Truth(k)``: its true state and its cumulative estimate count (the stop tick gets an
   ``Ack(done)``).

The vehicle exits when the world says stop, when the world's liveliness token disappears (the
world died), or on SIGTERM/SIGINT; its log is flushed on every exit path.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from comms import keys, monitor
from comms.messages import Ack, Sensing, Telemetry, Tick, Truth, encode
from comms.runfolder import RunFolder
from comms.runlog import LogWriter
from comms.session import Mail, has_subscribers, wait_matching
from comms.shell import ProcessShell
from vehicle import kernels, member_junk
from vehicle import state as S
from vehicle.agent import VehicleAgent
from vehicle.tick import vehicle_tick


def monitor_record(agent, k: int) -> dict:
    """What this vehicle shows viewers after tick ``k`` (ARCHITECTURE.md, monitor keys)."""
    P = agent.ukf.P
    tab = agent.peers
    pos, var, age, cov = (a.tolist() for a in (tab.positions(), tab.position_vars(), tab.ages(agent.t),
                                               tab.position_covs()))
    peers = [{"id": int(p), "pos": pos[i], "var": var[i], "age": age[i], "cov": cov[i]}
             for i, p in enumerate(tab.ids())]
    c = agent.counts
    return {"vehicle": agent.id, "k": k, "t": agent.t, "xhat": agent.ukf.x, "P_diag": np.diag(P),
            "P_xy": P[np.ix_([S.X, S.Y], [S.X, S.Y])].ravel(), "peers": peers, "tx": c.get("tx", 0),
            "rx": c.get("rx", 0), "rx_delivered": c.get("rx_delivered", 0),
            "telemetry": agent.telemetry()}


class VehicleNode(ProcessShell):
    role = "vehicle"

    def __init__(self, scenario, vid: int, *, endpoint: str, run_id: str, run_dir: Path,
                 secret: bytes | None, connect_s: float = 20.0, ready_s: float = 30.0) -> None:
        log = LogWriter(RunFolder(run_dir).vehicle_log(vid), scenario.logging)
        super().__init__(zenoh_params=scenario.zenoh, endpoint=endpoint, run_id=run_id, secret=secret,
                         log=log, ident=vid, zenoh_role="client", connect_s=connect_s)
        self.sc = scenario
        self.id = vid
        self.run_dir = Path(run_dir)
        self.ready_s = ready_s
        self.frames: list[dict] = []     # this tick's rx records, for the monitor record (viewers)
        self.agent = VehicleAgent(scenario, vid, log=self._log)
        self.ticks: dict[int, Tick] = {}
        self.sensing: dict[int, Sensing] = {}
        self.held: Sensing | None = None          # the last Sensing used (issue 22: sent on change)
        self.next_k = 0
        self.telemetry_every = 10   # ticks
        # TEST-ONLY (vehicle/member_junk.py): set by tests through the environment, never by the CLI
        self.junk: dict | None = {"seen": {}, "sent": {}, "pubs": {}} \
            if member_junk.enabled_for(vid, os.environ) else None

    # -- MOOS-style hooks --------------------------------------------------------------------
    def on_startup(self) -> None:
        self.subscribe(keys.TICK, "tick")
        self.subscribe(keys.sensing(self.id), "sensing")
        self.subscribe_liveliness(keys.alive("world", 0), "world_alive")
        self.pub_est = self.publisher(keys.estimate(self.id))
        self.pub_truth = self.publisher(keys.truth(self.id))
        self.pub_ack = self.publisher(keys.ack(self.id))
        self.pub_tel = self.session.declare_publisher(keys.telemetry(self.id))   # best effort, not lockstep
        self.pub_mon = self.monitor_publisher(monitor.vehicle(self.id))
        pubs = [self.pub_truth, self.pub_ack] + ([self.pub_est] if len(self.sc.ids) > 1 else [])
        if not wait_matching(pubs, self.ready_s):
            raise RuntimeError("world/peers did not subscribe in time")
        # every compiled kernel loaded (or, cold cache, compiled) before the fleet can start: no
        # compile in the middle of a tick (a no-op in a child of the warm fork server)
        kernels.warm_up(self.sc)
        self.token = self.session.liveliness().declare_token(keys.alive("vehicle", self.id))

    def on_new_mail(self, mail: Mail) -> None:
        if mail.tag == "world_alive":
            if mail.delete:
                self.request_exit("world died")
            return
        msg = self.inbox.accept(mail.key, mail.payload)
        if msg is None:
            return
        if mail.tag in ("tick", "sensing"):
            held = self.ticks if mail.tag == "tick" else self.sensing
            if msg.k >= self.next_k and msg.k not in held:
                held[msg.k] = msg
                if self.junk is not None:
                    self.junk["seen"][mail.tag] = (msg.k, mail.payload)
            else:       # a tick or sensing already run or already held: a replay, counted
                self.inbox.dropped[member_junk.REPLAYED] += 1

    def on_exit_mail(self, mail: Mail) -> None:
        if mail.tag == "world_alive" and mail.delete:
            self.request_exit("world died")

    def on_idle(self, idle_s: float) -> None:
        if idle_s > self.sc.clock.ack_timeout_s * 4:
            self.request_exit("no mail", f"nothing from the world for {idle_s:.0f} s")

    def _ready(self, tick) -> bool:
        """Everything tick ``k`` depends on has arrived: its sensing (the tick carries the peers'
        estimates)."""
        return tick.stop or tick.k in self.sensing or (self.id in tick.same_sensing and self.held is not None)

    def iterate(self) -> None:
        while self.exit_kind is None:
            tick = self.ticks.get(self.next_k)
            if tick is None or not self._ready(tick):
                return
            self._run_tick(tick)

    def _log(self, kind: str, **fields) -> None:
        """The agent's log; its ``rx`` records are also kept for this tick's monitor record."""
        if kind == "rx":
            self.frames.append(dict(fields))
        self.log.write(kind, **fields)

    def _run_tick(self, tick) -> None:
        del self.ticks[tick.k]
        if tick.stop:
            self.agent.finish()
            self.log.write("inbox", **self.inbox.stats())
            self.pub_ack.put(encode(Ack(sender=self.id, k=tick.k, sent=self.agent.seq, status="done"),
                                    self.secret))
            self.request_exit("stop")
            return
        agent = self.agent
        # the world sends Sensing only when the sensed set changes; otherwise the held one stands
        sensing = self.sensing.pop(tick.k) if tick.k in self.sensing else self.held
        assert sensing is not None                 # _ready: a vehicle in same_sensing holds one
        self.held = sensing
        heard = [m for m in map(self.inbox.accept_relayed, tick.relay) if m is not None]
        sent: dict[str, bytes] = {}
        for m in vehicle_tick(agent, sensing, tick.alive, heard):
            sent[keys.estimate(self.id)] = data = encode(m, self.secret)
            self.pub_est.put(data)
        self.log.commit()
        sent[keys.truth(self.id)] = data = encode(Truth(sender=self.id, k=tick.k, t=agent.t,
                                                        x=tuple(float(v) for v in agent.truth),
                                                        sent=agent.seq), self.secret)
        self.pub_truth.put(data)
        if tick.k % self.telemetry_every == 0:
            sent[keys.telemetry(self.id)] = data = encode(
                Telemetry(sender=self.id, k=tick.k, t=agent.t, fields=agent.telemetry()), self.secret)
            self.pub_tel.put(data)
        if self.junk is not None:
            self._inject_junk(tick, sent)
        if has_subscribers(self.pub_mon):   # a viewer listens: build the record, else skip it
            self.pub_mon.put(monitor.encode("vehicle", **monitor_record(agent, tick.k), frames=self.frames))
        self.frames = []
        self.next_k = tick.k + 1
        for k in [k for k in self.sensing if k < self.next_k]:
            del self.sensing[k]

    def _inject_junk(self, tick, sent: dict[str, bytes]) -> None:
        """TEST-ONLY: publish vehicle/member_junk.py's batch after this tick's normal traffic. Replays:
        this vehicle's own messages of earlier ticks and the previous tick's Tick and Sensing."""
        j = self.junk
        assert j is not None
        if member_junk.due(tick.k) and tick.k >= 2:
            replays = dict(j["sent"])
            for tag, key in (("tick", keys.TICK), ("sensing", keys.sensing(self.id))):
                k_seen, payload = j["prev"].get(tag, (None, None)) if "prev" in j else (None, None)
                if payload is not None and k_seen < tick.k:
                    replays[key] = payload
            items = member_junk.batch(self.secret, self.id, self.sc.ids, tick.k, self.agent.t, replays)
            for item in items:
                if item.key not in j["pubs"]:
                    j["pubs"][item.key] = self.publisher(item.key)
                j["pubs"][item.key].put(item.payload)
            self.log.write("junk", k=tick.k, items=[[i.key, i.reason] for i in items])
        j["sent"].update(sent)                  # replayed from the next batch on (then stale)
        j["prev"] = dict(j["seen"])

    def on_exit(self) -> None:
        t = self.agent.t if math.isfinite(self.agent.t) else None
        self.log.write("exit", reason=self.exit_reason, code=self.exit_code, t=t, inbox=self.inbox.stats())
