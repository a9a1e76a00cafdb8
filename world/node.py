"""The world process shell: the fleet's zenoh router, its clock and its referee.

It listens on the run's endpoint (vehicles connect to it as clients), waits until every vehicle of
the scenario has declared its liveliness token (each does so only after its subscriptions and
publishers are matched), then runs the lockstep (or paced real-time) tick loop of
:class:`world.core.WorldCore`. A vehicle whose token disappears (process death) or that does not
answer a tick within ``clock.ack_timeout_s`` is declared dead and the run goes on without it.
Progress goes to stdout as one JSON object per line (read by the launcher).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from comms import keys
from comms.inbox import Inbox
from comms.messages import encode
from comms.runlog import LogWriter, world_log_path
from comms.session import Mailbox, declare_publisher, signals_to_mail, wait_matching
from comms.zenoh_config import build_config
from world.clock import Pacer
from world.core import WorldCore

import zenoh


def emit(kind: str, **fields) -> None:
    print(json.dumps({"event": kind, **fields}, default=float), flush=True)


class WorldNode:
    def __init__(self, scenario, *, endpoint: str, run_id: str, run_dir: Path,
                 secret: bytes | None, join_s: float = 60.0, progress_every_s: float = 1.0) -> None:
        self.sc = scenario
        self.endpoint = endpoint
        self.run_id = run_id
        self.run_dir = Path(run_dir)
        self.secret = secret
        self.join_s = join_s
        self.progress_every_s = progress_every_s
        self.mail = Mailbox()
        self.inbox = Inbox(secret)
        self.log = LogWriter(world_log_path(self.run_dir), scenario.logging)
        self.core = WorldCore(scenario, log=self.log.write)
        self.joined: set[int] = set()
        self.results: dict[int, dict] = {}       # vid -> {"truth": x, "ack": sent} for current k
        self.done_acks: set[int] = set()
        self.stop_signal: str | None = None
        self.death_wall: dict[int, float] = {}
        self.stopping = False

    # -- MOOS-style hooks --------------------------------------------------------------------
    def on_startup(self, session) -> None:
        cb = self.mail.callback
        self.subs = [
            session.declare_subscriber(keys.ACK_ALL, cb("ack")),
            session.declare_subscriber(keys.TRUTH_ALL, cb("truth")),
            session.declare_subscriber(keys.TELEMETRY_ALL, cb("telemetry")),
            session.liveliness().declare_subscriber(keys.alive("vehicle", 0).rsplit("/", 1)[0] + "/*",
                                                    cb("alive"), history=True),
        ]
        self.pub_tick = declare_publisher(session, keys.TICK)
        self.pub_sensing = {vid: declare_publisher(session, keys.sensing(vid)) for vid in self.sc.ids}
        self.token = session.liveliness().declare_token(keys.alive("world", 0))

    def on_new_mail(self, mail) -> None:
        if mail.tag == "signal":
            self.stop_signal = mail.key
            return
        if mail.tag == "alive":
            vid = keys.parse_vid(mail.key)
            if vid is None or vid not in self.sc.ids:
                self.inbox.dropped["alive_unknown"] += 1
                return
            if mail.delete:
                if self.stopping:
                    return          # vehicles leaving after the stop tick are not deaths
                self.death_wall[vid] = time.time()
                if vid in self.core.alive:
                    self.core.on_death(vid, "liveliness lost")
                    emit("death", vehicle=vid, t=self.core.t, reason="liveliness lost", wall=time.time())
            else:
                self.joined.add(vid)
            return
        msg = self.inbox.accept(mail.key, mail.payload)
        if msg is None:
            return
        if mail.tag == "ack":
            if msg.status == "done":
                self.done_acks.add(msg.sender)
            elif msg.k == self.core.k:
                self.results.setdefault(msg.sender, {})["sent"] = msg.sent
        elif mail.tag == "telemetry":
            self.log.write("telemetry", vehicle=msg.sender, k=msg.k, t=msg.t, **{"fields": msg.fields})
        elif mail.tag == "truth" and msg.k == self.core.k:
            self.results.setdefault(msg.sender, {})["x"] = np.asarray(msg.x, float)

    # -- main loop ---------------------------------------------------------------------------
    def _pump(self, until, timeout_s: float) -> bool:
        """Process mail until ``until()`` holds or ``timeout_s`` passes (or a stop signal)."""
        deadline = time.monotonic() + timeout_s
        while not until():
            if self.stop_signal:
                return False
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            mail = self.mail.get(timeout=min(left, 0.5))
            if mail is not None:
                self.on_new_mail(mail)
        return True

    def _tick_complete(self) -> bool:
        return all(vid in self.results and "x" in self.results[vid] and "sent" in self.results[vid]
                   for vid in self.core.alive)

    def _loop(self, session) -> str:
        core, clock = self.core, self.sc.clock
        if not self._pump(lambda: self.joined >= set(self.sc.ids), self.join_s):
            missing = sorted(set(self.sc.ids) - self.joined)
            if self.stop_signal:
                return f"signal {self.stop_signal}"
            raise RuntimeError(f"vehicles {missing} did not join within {self.join_s:.0f} s")
        if not wait_matching([self.pub_tick, *self.pub_sensing.values()], 10.0):
            raise RuntimeError("vehicles' subscriptions were not matched")
        emit("started", vehicles=sorted(self.joined), t=0.0)
        pacer = Pacer(clock)
        t_wall0 = time.monotonic()
        last_progress = 0.0
        while True:
            pacer.wait_for(core.k)
            self.results = {}
            for vid in core.alive:
                self.pub_sensing[vid].put(encode(core.sensing(vid), self.secret))
            self.pub_tick.put(encode(core.tick(), self.secret))
            if not self._pump(self._tick_complete, clock.ack_timeout_s):
                if self.stop_signal:
                    return f"signal {self.stop_signal}"
                for vid in list(core.alive):
                    if not ("x" in self.results.get(vid, {}) and "sent" in self.results.get(vid, {})):
                        core.on_death(vid, "tick timeout")
                        emit("death", vehicle=vid, t=core.t, reason="tick timeout", wall=time.time())
            for vid in core.alive:
                r = self.results[vid]
                core.on_result(vid, core.k, r["x"], r["sent"])
            done = core.end_tick()
            self.log.commit()
            now = time.monotonic()
            if done or now - last_progress >= self.progress_every_s:
                last_progress = now
                wall = now - t_wall0
                emit("progress", k=core.k, t=core.t, wall=wall, rtf=core.t / wall if wall > 0 else 0.0,
                     alive=list(core.alive))
            if done:
                return core.stop_reason or "done"

    def run(self) -> int:
        signals_to_mail(self.mail)
        code, reason = 0, "?"
        try:
            conf = build_config(self.sc.zenoh, role="router", endpoint=self.endpoint, run_id=self.run_id)
            with zenoh.open(conf) as session:
                try:
                    self.on_startup(session)
                    emit("listening", endpoint=self.endpoint)
                    reason = self._loop(session)
                    # tell the vehicles to stop and wait (briefly) for their final acks
                    self.stopping = True
                    self.pub_tick.put(encode(self.core.tick(stop=True), self.secret))
                    self._pump(lambda: self.done_acks >= set(self.core.alive), 10.0)
                finally:
                    for s in getattr(self, "subs", []):
                        try:
                            s.undeclare()
                        except Exception:
                            pass
        except Exception as exc:
            code, reason = 1, f"error: {type(exc).__name__}: {exc}"
        finally:
            summary = self.core.finish()
            summary.update(exit_reason=reason, inbox=self.inbox.stats(),
                           death_detect_wall={str(k): v for k, v in self.death_wall.items()})
            self.log.close()
            (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
            emit("end", reason=reason, code=code)
        if code:
            print(f"world: {reason}", file=sys.stderr)
        return code
