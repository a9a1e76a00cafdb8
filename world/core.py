"""The world's per-tick bookkeeping, shared by the zenoh world process and the in-process runner.

It owns the obstacle map and the clock: for every tick it decides what each live vehicle senses and
builds the :class:`Tick` message (with each sender's cumulative estimate count, which makes the
lockstep exact); it takes in the vehicles' true states and acknowledgements, tracks collisions and
clearances, and decides when the run ends. Pure bookkeeping: no clocks, no transport.
"""
from __future__ import annotations

import numpy as np

from comms.messages import MAX_CONTACTS, Sensing, Tick
from comms.obstacles import to_wire
from vehicle.agent import initial_state
from world.clock import tick_time
from world.model import WorldTracker, clearances, sensed
from world.sonar import SonarWorld


class WorldCore:
    def __init__(self, scenario, log=None) -> None:
        # the referee takes only its blocks (config.scenario.WorldBlocks, same attribute names)
        scenario = scenario.for_world() if hasattr(scenario, "for_world") else scenario
        self.sc = scenario
        self.log = log or (lambda kind, **f: None)
        self.obstacles = list(scenario.obstacles)
        self.obstacle_dicts = [ob.to_dict() for ob in self.obstacles]
        self.obstacle_wire = [to_wire(ob, i) for i, ob in enumerate(self.obstacles)]
        wp = scenario.world
        radius = wp.arrival_radius_m or 3.0 * scenario.guidance.f
        self.tracker = WorldTracker(ids=list(scenario.ids), arrival_radius=radius,
                                    settle_time=wp.settle_time_s, settle_speed=wp.settle_speed_mps)
        self.truth: dict[int, np.ndarray] = {v.id: initial_state(v) for v in scenario.vehicles}
        self.alive: list[int] = sorted(scenario.ids)
        self.dead: dict[int, dict] = {}
        self.counts: dict[int, int] = {vid: 0 for vid in scenario.ids}
        self.k = 0
        self.stop_reason: str | None = None
        self.last_sensed: dict[int, tuple[int, ...]] = {}   # obstacle indices of each vehicle's last Sensing
        self.same_sensing: tuple[int, ...] = ()              # this tick: vehicles sent no Sensing
        sonar = getattr(scenario, "sonar", None)
        self.sonar = SonarWorld(sonar, scenario.seed, scenario.ids) if sonar is not None and sonar.enabled else None
        self.contacts: dict[int, tuple] = {}        # each vehicle's contacts of the previous tick
        self.sonar_overflow = 0                     # contacts beyond a Sensing message's MAX_CONTACTS
        self.tick_start: dict[int, np.ndarray] = dict(self.truth)
        self.log("world_start", ids=self.alive, obstacles=self.obstacle_dicts,
                 waypoint=list(scenario.mission.waypoint), arrival_radius=radius)
        self.tracker.observe(0.0, self.truth, self.obstacles, scenario.mission.waypoint,
                             wp.collision_distance_m)

    @property
    def t(self) -> float:
        return tick_time(self.k, self.sc.clock)

    def sensing(self, vid: int) -> Sensing:
        """What vehicle ``vid`` senses at the start of the current tick (from its true position)."""
        idx = sensed(self.obstacles, self.truth[vid][6:8], self.sc.world.sonar_range_m)
        obs = tuple(self.obstacle_wire[i] for i in idx)
        return Sensing(k=self.k, vehicle=vid, t=self.t, obstacles=obs, contacts=self.contacts.get(vid, ()))

    def new_sensings(self) -> dict[int, Sensing]:
        """This tick's Sensing messages: only for the live vehicles whose sensed obstacle set
        differs from their last one or whose sonar returned contacts (every vehicle at its first
        tick); the others are listed in the tick's ``same_sensing`` and keep the obstacles they
        hold (a held Sensing's contacts are not taken twice: vehicle/tick.py). One batched clearance call for all
        live vehicles (the same per-point arithmetic as :meth:`sensing`)."""
        ids = list(self.alive)
        out: dict[int, Sensing] = {}
        same: list[int] = []
        if ids and self.obstacles:
            xy = np.array([self.truth[v][6:8] for v in ids], float)
            within = clearances(self.obstacles, xy) <= self.sc.world.sonar_range_m
            sets = [tuple(int(i) for i in np.flatnonzero(row)) for row in within]
        else:
            sets = [() for _ in ids]
        for vid, idx in zip(ids, sets):
            contacts = self.contacts.get(vid, ())
            if self.last_sensed.get(vid) == idx and not contacts:
                same.append(vid)
                continue
            self.last_sensed[vid] = idx
            out[vid] = Sensing(k=self.k, vehicle=vid, t=self.t, obstacles=tuple(self.obstacle_wire[i] for i in idx),
                               contacts=contacts)
        self.same_sensing = tuple(same)
        return out

    def tick(self, stop: bool = False, relay=()) -> Tick:
        """The current tick's message; ``relay``: the wire bytes of the peer messages the live
        vehicles broadcast during the previous tick, in (sender, seq) order."""
        return Tick(k=self.k, t=self.t, dt=self.sc.clock.tick_s,
                    counts={vid: self.counts[vid] for vid in sorted(self.counts)}, stop=stop,
                    alive=tuple(self.alive), relay=tuple(relay),
                    same_sensing=() if stop else tuple(v for v in self.same_sensing if v in self.alive))

    def on_result(self, vid: int, k: int, x: np.ndarray, sent: int) -> None:
        """Vehicle ``vid`` finished tick ``k``: its true state at the tick's end and its send count."""
        if k != self.k or vid not in self.alive:
            return
        self.truth[vid] = np.asarray(x, float)
        self.counts[vid] = int(sent)

    def on_death(self, vid: int, reason: str, wall_detect_s: float | None = None) -> None:
        if vid in self.alive:
            self.alive.remove(vid)
            self.dead[vid] = {"t": self.t, "k": self.k, "reason": reason, "detect_s": wall_detect_s}
            self.log("death", vehicle=vid, t=self.t, k=self.k, reason=reason, detect_s=wall_detect_s)

    def end_tick(self) -> bool:
        """Close the current tick once every live vehicle reported. Returns True if the run ends."""
        t_end = tick_time(self.k + 1, self.sc.clock)
        live_truth = {vid: self.truth[vid] for vid in self.alive}
        self.tracker.observe(t_end, live_truth, self.obstacles, self.sc.mission.waypoint,
                             self.sc.world.collision_distance_m)
        self.log("truth", k=self.k, t=t_end, ids=list(self.alive),
                 x=[self.truth[v] for v in self.alive])
        if self.sonar is not None:
            self._scan(self.t, t_end, live_truth)
        self.k += 1
        if not self.alive:
            self.stop_reason = "no vehicles alive"
        elif self.tracker.settled(t_end, self.alive):
            self.stop_reason = "settled"
        elif t_end >= self.sc.world.t_max_s - 1e-9:
            self.stop_reason = "time limit"
        return self.stop_reason is not None

    def _scan(self, t0: float, t1: float, live_truth: dict) -> None:
        """Play every live vehicle's sonar pings of the tick ``[t0, t1)`` (world/sonar.py); their
        contacts go out with the next tick's sensing, their truth labels to the world's log."""
        assert self.sonar is not None
        start = {v: self.tick_start.get(v, x) for v, x in live_truth.items()}
        self.contacts = {}
        for vid in self.alive:
            cs = self.sonar.scan(vid, t0, t1, start, live_truth, self.obstacles)
            if len(cs) > MAX_CONTACTS:       # the strongest returns fit the message; the rest are counted
                self.sonar_overflow += len(cs) - MAX_CONTACTS
                cs = sorted(cs, key=lambda c: -c.intensity)[:MAX_CONTACTS]
                cs.sort(key=lambda c: c.t)
            self.contacts[vid] = tuple(c.wire() for c in cs)
            if cs:
                self.log("sonar", vehicle=vid, t=t1, contacts=[c.wire() for c in cs],
                         labels=[c.label for c in cs])
        self.tick_start = dict(live_truth)

    def summary(self) -> dict:
        tr = self.tracker
        return {"stop_reason": self.stop_reason, "t_end": self.t, "ticks": self.k,
                "alive": list(self.alive), "dead": {str(k): v for k, v in self.dead.items()},
                "collisions": tr.collisions, "min_clearance": tr.min_clearance,
                "min_separation": tr.min_separation,
                **({"sonar_pings": sum(self.sonar.pings.values()), "sonar_overflow": self.sonar_overflow}
                   if self.sonar is not None else {}),
                "arrived_since": {str(k): v for k, v in tr.arrived_since.items()}}

    def finish(self) -> dict:
        s = self.summary()
        self.log("world_end", **s)
        return s

