"""The vehicle process shell: one :class:`VehicleAgent` on a zenoh client session.

Shaped like a MOOS app: :meth:`on_startup` (session, subscriptions, publishers, readiness token),
:meth:`on_new_mail` (validate through the one :class:`Inbox`, file by kind) and :meth:`iterate` (run
a tick once everything it depends on has arrived). Lockstep protocol, per tick ``k``:

1. the world publishes ``Sensing(k)`` for this vehicle and ``Tick(k)`` with every sender's
   cumulative estimate count at the end of tick ``k-1``;
2. the vehicle waits until it holds its sensing and, from every live peer, every estimate up to
   that count; it hears them in (sender, seq) order, runs its samples and publishes the estimates it
   broadcast, then ``Truth(k)`` and ``Ack(k, sent)``.

The vehicle exits when the world says stop, when the world's liveliness token disappears (the
world died), or on SIGTERM/SIGINT; its log is flushed on every exit path.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from comms import keys
from comms.inbox import Inbox
from comms.messages import Ack, Telemetry, Truth, encode
from comms.obstacles import obstacles_from_wire
from comms.runlog import LogWriter, vehicle_log_path
from comms.session import Mailbox, declare_publisher, signals_to_mail, open_session, wait_matching
from comms.zenoh_config import build_config
from vehicle.agent import VehicleAgent


class VehicleNode:
    def __init__(self, scenario, vid: int, *, endpoint: str, run_id: str, run_dir: Path,
                 secret: bytes | None, connect_s: float = 20.0, ready_s: float = 30.0) -> None:
        self.sc = scenario
        self.id = vid
        self.endpoint = endpoint
        self.run_id = run_id
        self.run_dir = Path(run_dir)
        self.secret = secret
        self.connect_s = connect_s
        self.ready_s = ready_s
        self.mail = Mailbox()
        self.inbox = Inbox(secret)
        self.log = LogWriter(vehicle_log_path(self.run_dir, vid), scenario.logging)
        self.agent = VehicleAgent(scenario, vid, log=self.log.write)
        self.ticks: dict[int, object] = {}
        self.sensing: dict[int, object] = {}
        self.estimates: dict[int, dict[int, object]] = {}   # sender -> seq -> Estimate
        self.heard_upto: dict[int, int] = {}                 # sender -> last seq heard
        self.next_k = 0
        self.telemetry_every = 10   # ticks
        self.exit_reason: str | None = None
        self.exit_code = 0

    # -- MOOS-style hooks --------------------------------------------------------------------
    def on_startup(self, session) -> None:
        self.session = session
        cb = self.mail.callback
        self.subs = [
            session.declare_subscriber(keys.TICK, cb("tick")),
            session.declare_subscriber(keys.sensing(self.id), cb("sensing")),
            session.declare_subscriber(keys.ESTIMATE_ALL, cb("estimate")),
            session.liveliness().declare_subscriber(keys.alive("world", 0), cb("world_alive"),
                                                    history=True),
        ]
        self.pub_est = declare_publisher(session, keys.estimate(self.id))
        self.pub_truth = declare_publisher(session, keys.truth(self.id))
        self.pub_ack = declare_publisher(session, keys.ack(self.id))
        self.pub_tel = session.declare_publisher(keys.telemetry(self.id))   # best effort, not lockstep
        pubs = [self.pub_truth, self.pub_ack] + ([self.pub_est] if len(self.sc.ids) > 1 else [])
        if not wait_matching(pubs, self.ready_s):
            raise RuntimeError("world/peers did not subscribe in time")
        self.token = session.liveliness().declare_token(keys.alive("vehicle", self.id))

    def on_new_mail(self, mail) -> None:
        if mail.tag == "signal":
            self.exit_reason, self.exit_code = f"signal {mail.key}", 0
            return
        if mail.tag == "world_alive":
            if mail.delete:
                self.exit_reason, self.exit_code = "world died", 3
            return
        msg = self.inbox.accept(mail.key, mail.payload)
        if msg is None:
            return
        if mail.tag == "tick":
            if msg.k >= self.next_k:
                self.ticks[msg.k] = msg
        elif mail.tag == "sensing":
            if msg.k >= self.next_k:
                self.sensing[msg.k] = msg
        elif mail.tag == "estimate":
            if msg.sender != self.id and msg.seq > self.heard_upto.get(msg.sender, 0):
                self.estimates.setdefault(msg.sender, {})[msg.seq] = msg

    def _ready(self, tick) -> bool:
        """Everything tick ``k`` depends on has arrived: its sensing and every counted estimate."""
        if tick.stop:
            return True
        if tick.k not in self.sensing:
            return False
        for sender, count in tick.counts.items():
            if sender == self.id or sender not in tick.alive:
                continue
            box = self.estimates.get(sender, {})
            if any(seq not in box for seq in range(self.heard_upto.get(sender, 0) + 1, count + 1)):
                return False
        return True

    def iterate(self) -> None:
        while self.exit_reason is None:
            tick = self.ticks.get(self.next_k)
            if tick is None or not self._ready(tick):
                return
            self._run_tick(tick)

    def _run_tick(self, tick) -> None:
        del self.ticks[tick.k]
        if tick.stop:
            self.agent.finish()
            self.log.write("inbox", **self.inbox.stats())
            self.pub_ack.put(encode(Ack(sender=self.id, k=tick.k, sent=self.agent.seq, status="done"),
                                    self.secret))
            self.exit_reason, self.exit_code = "stop", 0
            return
        agent = self.agent
        sensing = self.sensing.pop(tick.k)
        agent.start_tick(obstacles_from_wire(sensing.obstacles), tick.alive)
        for sender in sorted(tick.counts):
            if sender == self.id or sender not in tick.alive:
                continue
            box = self.estimates.get(sender, {})
            for seq in range(self.heard_upto.get(sender, 0) + 1, tick.counts[sender] + 1):
                agent.hear(box.pop(seq))
                self.heard_upto[sender] = seq
        for m in agent.advance():
            self.pub_est.put(encode(m, self.secret))
        self.log.commit()
        self.pub_truth.put(encode(Truth(sender=self.id, k=tick.k, t=agent.t,
                                        x=tuple(float(v) for v in agent.truth)), self.secret))
        self.pub_ack.put(encode(Ack(sender=self.id, k=tick.k, sent=agent.seq, status="ok"), self.secret))
        if tick.k % self.telemetry_every == 0:
            self.pub_tel.put(encode(Telemetry(sender=self.id, k=tick.k, t=agent.t, fields=agent.telemetry()),
                                    self.secret))
        self.next_k = tick.k + 1
        for k in [k for k in self.sensing if k < self.next_k]:
            del self.sensing[k]

    # -- main loop ---------------------------------------------------------------------------
    def run(self) -> int:
        signals_to_mail(self.mail)
        try:
            conf = build_config(self.sc.zenoh, role="client", endpoint=self.endpoint, run_id=self.run_id)
            with open_session(conf, retry_s=self.connect_s) as session:
                try:
                    self.on_startup(session)
                    last_mail = time.monotonic()
                    while self.exit_reason is None:
                        mail = self.mail.get(timeout=1.0)
                        if mail is None:
                            if time.monotonic() - last_mail > self.sc.clock.ack_timeout_s * 4:
                                self.exit_reason, self.exit_code = "no mail from the world", 4
                            continue
                        last_mail = time.monotonic()
                        self.on_new_mail(mail)
                        self.iterate()
                finally:
                    for s in getattr(self, "subs", []):
                        try:
                            s.undeclare()
                        except Exception:
                            pass
        except Exception as exc:   # report, flush, exit non-zero: never lose the log
            self.exit_reason, self.exit_code = f"error: {type(exc).__name__}: {exc}", 1
        finally:
            self.log.write("exit", reason=self.exit_reason, code=self.exit_code, t=self.agent.t,
                           inbox=self.inbox.stats())
            self.log.close()
        print(f"vehicle {self.id}: {self.exit_reason}", file=sys.stderr)
        return self.exit_code
