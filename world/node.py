"""The world process shell: the fleet's zenoh router, its clock and its referee.

It listens on the run's endpoint (vehicles connect to it as clients), waits until every vehicle of
the scenario has declared its liveliness token (each does so only after its subscriptions and
publishers are matched), then runs the lockstep (or paced real-time) tick loop of
:class:`world.core.WorldCore`. A vehicle whose token disappears (process death) or that does not
answer a tick within ``clock.ack_timeout_s`` is declared dead and the run goes on without it.
Progress goes to stdout as one JSON object per line (read by the launcher).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from comms import keys, monitor
from comms.inbox import REPLAYED
from comms.messages import encode
from comms.monitor import member_zid
from comms.runfolder import RunFolder, dumps
from comms.runlog import LogWriter
from comms.session import Mail, has_subscribers, wait_matching
from comms.shell import ProcessShell
from world.clock import Pacer
from world.core import WorldCore


def emit(kind: str, **fields) -> None:
    print(dumps({"event": kind, **fields}, indent=None), flush=True)


class WorldNode(ProcessShell):
    role = "world"

    def __init__(self, scenario, *, endpoint: str, run_id: str, run_dir: Path,
                 secret: bytes | None, join_s: float = 60.0, progress_every_s: float = 1.0,
                 routers: int = 0) -> None:
        self.folder = RunFolder(run_dir)
        log = LogWriter(self.folder.world_log, scenario.logging)
        super().__init__(zenoh_params=scenario.zenoh, endpoint=endpoint, run_id=run_id, secret=secret,
                         log=log, ident=0, zenoh_role="router")
        self.sc = scenario
        self.run_dir = Path(run_dir)
        self.join_s = join_s
        self.routers = routers                   # host routers linked to this one (a fleet over hosts)
        self.progress_every_s = progress_every_s
        self.core = WorldCore(scenario, log=self.log.write)
        self.joined: set[int] = set()
        self.results: dict[int, dict] = {}       # vid -> {"x": truth, "sent": count} for current k
        self.relay_box: dict[int, dict[int, bytes]] = {}   # sender -> seq -> wire bytes not yet relayed
        self.relay: list[bytes] = []             # the peer messages the next Tick carries
        self.telemetry_k: dict[int, int] = {}    # sender -> last telemetry tick logged
        self.pending: set[int] = set()           # live vehicles the current tick still waits for
        self.done_acks: set[int] = set()
        self.stop_signal: str | None = None
        self.death_wall: dict[int, float] = {}
        self.stopping = False
        self.stop_reason = "?"

    def members(self) -> list[str]:
        """The vehicles of the scenario, plus one diagnostic ``tool`` seat for a holder of the secret
        (fault-injection tests, debugging); everyone else sees only the monitor keys."""
        return [member_zid(self.secret, self.run_id, "vehicle", vid) for vid in self.sc.ids] + \
            [member_zid(self.secret, self.run_id, "tool", 0)] + \
            [member_zid(self.secret, self.run_id, "router", i) for i in range(1, self.routers + 1)]

    # -- MOOS-style hooks --------------------------------------------------------------------
    def on_startup(self) -> None:
        self.subscribe(keys.ACK_ALL, "ack")
        self.subscribe(keys.TRUTH_ALL, "truth")
        self.subscribe(keys.ESTIMATE_ALL, "estimate")     # relayed to the vehicles in the next Tick
        self.subscribe(keys.TELEMETRY_ALL, "telemetry")
        self.subscribe_liveliness(keys.alive("vehicle", 0).rsplit("/", 1)[0] + "/*", "alive")
        self.pub_tick = self.publisher(keys.TICK)
        self.pub_sensing = {vid: self.publisher(keys.sensing(vid)) for vid in self.sc.ids}
        self.mon = {name: self.monitor_publisher(key) for name, key in (
            ("info", monitor.WORLD_INFO), ("truth", monitor.WORLD_TRUTH), ("death", monitor.WORLD_DEATH),
            ("status", monitor.WORLD_STATUS))}
        self.token = self.session.liveliness().declare_token(keys.alive("world", 0))
        emit("listening", endpoint=self.endpoint)

    def handle_signal_mail(self, mail: Mail) -> bool:
        if mail.tag == "signal":
            self.stop_signal = mail.key
            self.request_exit("signal", mail.key)
            return True
        return False

    def _death(self, vid: int, reason: str) -> None:
        if vid in self.core.alive:
            self.core.on_death(vid, reason)
            emit("death", vehicle=vid, t=self.core.t, reason=reason, wall=time.time())
            self.mon["death"].put(monitor.encode("death", vehicle=vid, k=self.core.k, t=self.core.t,
                                                 reason=reason))

    def on_new_mail(self, mail: Mail) -> None:
        if mail.tag == "alive":
            vid = keys.parse_vid(mail.key)
            if vid is None or vid not in self.sc.ids:
                self.inbox.dropped["alive_unknown"] += 1
                return
            if mail.delete:
                if self.stopping:
                    return          # vehicles leaving after the stop tick are not deaths
                self.death_wall[vid] = time.time()
                self._death(vid, "liveliness lost")
            else:
                self.joined.add(vid)
            return
        msg = self.inbox.accept(mail.key, mail.payload)
        if msg is None:
            return
        if mail.tag == "ack":
            if msg.status == "done":
                self.done_acks.add(msg.sender)
            elif msg.k == self.core.k:    # (a normal tick's count comes with its Truth)
                self.results.setdefault(msg.sender, {})["sent"] = msg.sent
                self._note(msg.sender)
        elif mail.tag == "telemetry":
            if msg.k <= self.telemetry_k.get(msg.sender, -1):
                self.inbox.dropped[REPLAYED] += 1       # a tick's telemetry again: a replay
                return
            self.telemetry_k[msg.sender] = msg.k
            self.log.write("telemetry", vehicle=msg.sender, k=msg.k, t=msg.t, **{"fields": msg.fields})
        elif mail.tag == "estimate":
            if msg.sender in self.core.alive:
                box = self.relay_box.setdefault(msg.sender, {})
                if msg.seq <= self.core.counts[msg.sender] or msg.seq in box:
                    self.inbox.dropped[REPLAYED] += 1   # already relayed or held: a replay
                    return
                box[msg.seq] = mail.payload
                self._note(msg.sender)
        elif mail.tag == "truth":
            if msg.k == self.core.k and "x" not in self.results.get(msg.sender, {}):
                self.results[msg.sender] = {"x": np.asarray(msg.x, float), "sent": msg.sent}
                self._note(msg.sender)
            elif msg.sender in self.core.alive and msg.k <= self.core.k:
                self.inbox.dropped[REPLAYED] += 1       # a tick already answered: a replay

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
            if mail is not None and not self.handle_signal_mail(mail):
                self.on_new_mail(mail)
        return True

    def _answered(self, vid: int) -> bool:
        """Vehicle ``vid`` sent the current tick's truth (with its count) and every estimate it counts."""
        r = self.results.get(vid)
        if r is None or "x" not in r or "sent" not in r:
            return False
        box = self.relay_box.get(vid, {})
        return all(seq in box for seq in range(self.core.counts[vid] + 1, r["sent"] + 1))

    def _note(self, vid: int) -> None:
        """Mail about ``vid`` arrived: it may have answered the current tick now."""
        if vid in self.pending and self._answered(vid):
            self.pending.discard(vid)

    def _tick_complete(self) -> bool:
        return self.pending.isdisjoint(self.core.alive)

    def _collect_relay(self, before: dict[int, int]) -> list[bytes]:
        """The estimates the live vehicles sent during the tick just closed (seq after ``before``
        up to their acked count), in (sender, seq) order; every other held message is dropped."""
        core = self.core
        out: list[bytes] = []
        for vid in sorted(core.alive):
            box = self.relay_box.get(vid, {})
            out.extend(box.pop(seq) for seq in range(before[vid] + 1, core.counts[vid] + 1))
        self.relay_box = {vid: box for vid, box in self.relay_box.items() if vid in core.alive and box}
        return out

    def _info(self) -> None:
        sc = self.sc
        self.mon["info"].put(monitor.encode(
            "info", run_id=self.run_id, ids=list(sc.ids), obstacles=self.core.obstacle_dicts,
            waypoint=list(sc.mission.waypoint), arrival_radius=self.core.tracker.arrival_radius,
            f=sc.guidance.f, tick_s=sc.clock.tick_s, T=sc.guidance.T, t_max_s=sc.world.t_max_s))

    def _status(self, event: str, wall: float, **extra) -> None:
        core = self.core
        self.mon["status"].put(monitor.encode(
            "status", event=event, k=core.k, t=core.t, alive=list(core.alive), wall=wall,
            rtf=core.t / wall if wall > 0 else 0.0, **extra))

    def _loop(self) -> str:
        core, clock = self.core, self.sc.clock
        if not self._pump(lambda: self.joined >= set(self.sc.ids), self.join_s):
            missing = sorted(set(self.sc.ids) - self.joined)
            if self.stop_signal:
                return f"signal {self.stop_signal}"
            raise RuntimeError(f"vehicles {missing} did not join within {self.join_s:.0f} s")
        if not wait_matching([self.pub_tick, *self.pub_sensing.values()], 10.0):
            raise RuntimeError("vehicles' subscriptions were not matched")
        emit("started", vehicles=sorted(self.joined), t=0.0)
        self._info()
        self._status("started", 0.0)
        pacer = Pacer(clock)
        t_wall0 = time.monotonic()
        last_progress = 0.0
        while True:
            pacer.wait_for(core.k)
            self.results = {}
            self.pending = set(core.alive)
            for vid, sensing in core.new_sensings().items():      # only where it changed (issue 22)
                self.pub_sensing[vid].put(encode(sensing, self.secret))
            self.pub_tick.put(encode(core.tick(relay=self.relay), self.secret))
            if not self._pump(self._tick_complete, clock.ack_timeout_s):
                if self.stop_signal:
                    return f"signal {self.stop_signal}"
                for vid in list(core.alive):
                    if not self._answered(vid):
                        self._death(vid, "tick timeout")
            before = dict(core.counts)
            for vid in core.alive:
                r = self.results[vid]
                core.on_result(vid, core.k, r["x"], r["sent"])
            self.relay = self._collect_relay(before)
            k_closed = core.k
            done = core.end_tick()
            self.log.commit()
            if has_subscribers(self.mon["truth"]):   # only while a viewer listens
                self.mon["truth"].put(monitor.encode("truth", k=k_closed, t=core.t, ids=list(core.alive),
                                                     x=[core.truth[v] for v in core.alive]))
            now = time.monotonic()
            if done or now - last_progress >= self.progress_every_s:
                last_progress = now
                wall = now - t_wall0
                emit("progress", k=core.k, t=core.t, wall=wall, rtf=core.t / wall if wall > 0 else 0.0,
                     alive=list(core.alive))
                self._status("progress", wall)
                self._info()
            if done:
                return core.stop_reason or "done"

    def main_loop(self) -> None:
        self.stop_reason = self._loop()
        # tell the vehicles to stop and wait (briefly) for their final acks
        self.stopping = True
        self.pub_tick.put(encode(self.core.tick(stop=True), self.secret))
        self._pump(lambda: self.done_acks >= set(self.core.alive), 10.0)
        if self.exit_kind is None:
            if self.core.stop_reason == "no vehicles alive":
                self.request_exit("error", "no vehicles alive")
            else:
                self.request_exit("stop", self.stop_reason)
        self._status("end", 0.0, reason=self.stop_reason, status=self.exit_reason)

    def on_exit(self) -> None:
        summary = self.core.finish()
        reason = self.exit_reason or "?"
        summary.update(exit_reason=reason, inbox=self.inbox.stats(),
                       death_detect_wall={str(k): v for k, v in self.death_wall.items()})
        self.folder.write_json(self.folder.summary, summary)
        emit("end", reason=reason if self.exit_kind != "stop" else self.stop_reason, code=self.exit_code)

    def report_exit(self) -> None:
        if self.exit_code:
            print(f"world: {self.exit_reason}", file=sys.stderr)
