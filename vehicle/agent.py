"""One AUV as a pure model: plant, noise, sensors, SP-UKF, peer table, guidance, autopilot.

The agent knows nothing about processes or zenoh. A shell (the zenoh vehicle process or the
in-process runner) feeds it, for every world tick: the obstacles it senses, the peers' estimate
messages delivered by the transport, and the tick's end time; the agent runs its sample loop up to
that time and hands back the estimate messages it broadcast. Everything it draws comes from streams
of the run seed, so a run is a function of the scenario and seed alone.

Per sample of period T (all in simulation time):
  1. deliver channel-delayed peer messages that have arrived; predict peer beliefs to t
  2. measure the true state (+ Gauss-Markov noise, NaN on faults); SP-UKF update
  3. guidance on the estimate: force (eq. 2), conditioning (Table 3) -> command c
  4. autopilot (eqs. 41-45) -> actuators; ask the MAC (comms/acoustic/mac.py) whether to transmit
     now, and what: an own-state report (with the conditioned command as intent when the peers
     predict from intent) or a poll request to one peer
  5. plant RK4 over T with process noise; SP-UKF predict with the same actuator values
A delivered report goes to the peer table, a delivered poll request to the MAC.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from comms.acoustic.mac import make_mac
from comms.acoustic.modems import preset
from comms.acoustic.payload import frame_bytes
from comms.channel import Link
from comms.messages import Estimate
from config.seeding import rng
from vehicle import state as S
from vehicle.control import ControllerState, autopilot
from vehicle.dynamics import derivative
from vehicle.estimation import SPUKF
from vehicle.guidance.conditioning import condition
from vehicle.guidance.field import total_force
from vehicle.integrator import rk4_step
from vehicle.noise import GaussMarkovBank, ProcessNoise
from vehicle.peers import Intent, Limits, PeerTable
from vehicle.sensors import measure


def initial_state(spec) -> np.ndarray:
    x = np.zeros(S.N_STATES)
    x[S.U] = spec.speed
    x[S.X], x[S.Y] = spec.position
    x[S.Z] = spec.depth_m
    x[S.PSI] = math.radians(spec.heading_deg)
    return x


def ground_velocity(x: np.ndarray) -> np.ndarray:
    """Horizontal over-ground velocity (NED) from body velocities and heading (level flight)."""
    c, s = math.cos(x[S.PSI]), math.sin(x[S.PSI])
    return np.array([x[S.U] * c - x[S.V] * s, x[S.U] * s + x[S.V] * c])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def intent_of(cmd, parking_now: bool) -> tuple[float, float, float, float]:
    """The intent block of a report: (u_c, psi_c, r_c, parking 0/1)."""
    return (float(cmd.u_c), float(_wrap(cmd.psi_c)), float(cmd.r_c), 1.0 if parking_now else 0.0)


class _MacInputs:
    """What the MAC may ask the vehicle at a transmit opportunity (lazily)."""

    def __init__(self, agent: "VehicleAgent", pos: np.ndarray) -> None:
        self.agent, self.pos = agent, pos

    def drift_m(self, t: float) -> float:
        b = self.agent.self_belief
        if b is None:
            return math.inf
        p = self.agent.peers.predict(b, t).state[:2]
        return float(math.hypot(p[0] - self.pos[0], p[1] - self.pos[1]))

    def peer_sigmas(self, t: float) -> dict[int, float]:
        a = self.agent
        return {p: a.peers.sigma(p) for p in a.alive if p != a.id}


@dataclass
class Delivery:
    t_arrive: float
    sender: int
    seq: int
    msg: Estimate

    def __lt__(self, other: "Delivery") -> bool:
        return (self.t_arrive, self.sender, self.seq) < (other.t_arrive, other.sender, other.seq)


class VehicleAgent:
    """The pure model of one vehicle of a scenario."""

    def __init__(self, scenario, vid: int, log=None) -> None:
        self.sc = scenario
        self.id = vid
        spec = next(v for v in scenario.vehicles if v.id == vid)
        seed = scenario.seed
        self.plant = scenario.plant
        self.T = scenario.guidance.T
        clock = scenario.clock
        ratio = clock.tick_s / self.T
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"clock.tick_s ({clock.tick_s}) must be a whole multiple of guidance.T ({self.T})")
        self.samples_per_tick = int(round(ratio))
        self.plant_substeps = max(1, int(round(self.T / clock.plant_dt_s)))   # plant RK4 steps per sample
        self.log = log or (lambda kind, **f: None)

        self.x = initial_state(spec)
        self.noise = GaussMarkovBank(scenario.measurement_noise, rng(seed, "vehicle", vid, "measurement"), self.T)
        for f in scenario.faults:
            if f.vehicle == vid:
                self.noise.force_fault(f.channel_indices, f.start_s, f.start_s + f.duration_s)
        self.proc = ProcessNoise(scenario.process_noise, rng(seed, "vehicle", vid, "process"), self.T)
        self.ukf = SPUKF(scenario.estimator, self.plant, self.x.copy(), dt=self.T)
        g = scenario.guidance
        self.peers = PeerTable(vid, scenario.peers, limits=Limits(udot_max=g.udot_max, r_max=g.r_max))
        self.links = {j: Link(scenario.channel, seed, j, vid) for j in scenario.ids if j != vid}
        self.send_intent = scenario.peers.predictor == "intent"
        self.mac = make_mac(scenario.channel, scenario.ids, vid, self.T, self.report_airtime_s())
        self.alive: list[int] = list(scenario.ids)
        self.self_belief = None      # what the peers hold of this vehicle from its last report
        self.ctrl = ControllerState()
        self.u_act = np.zeros(S.N_INPUTS)
        self.obstacles: list = []
        self.waypoint = np.asarray(scenario.mission.waypoint, float)
        self.depth_c = scenario.mission.depth_m
        self.t = 0.0
        self.k_sample = 0
        self.seq = 0
        self.pending: list[Delivery] = []
        self.counts = {"rx": 0, "rx_delivered": 0, "rx_loss": 0, "rx_burst": 0, "rx_range": 0,
                       "rx_stale": 0, "rx_poll": 0, "tx": 0, "tx_report": 0, "tx_poll": 0}
        self.log("start", vehicle=vid, x=self.x, t=self.t, samples_per_tick=self.samples_per_tick)

    # -- inputs from the shell ---------------------------------------------------------------
    def sense(self, obstacles: list) -> None:
        """The obstacles the world says are within sonar range this tick."""
        self.obstacles = list(obstacles)

    def start_tick(self, obstacles: list, alive) -> None:
        """Begin a world tick: take the sensed obstacles and forget peers the world no longer lists
        as alive. Both runners call this, so they cannot diverge on it."""
        self.sense(obstacles)
        self.alive = sorted(alive)
        for peer in self.peers.ids():
            if peer not in alive:
                self.forget_peer(peer)

    def hear(self, msg: Estimate) -> None:
        """A peer's estimate message reached this vehicle's modem (the transport delivered it).

        The channel model decides, from this link's own random stream, whether the acoustic medium
        lost it and when it arrives. Must be called in (sender, seq) order within a tick."""
        link = self.links.get(msg.sender)
        self.counts["rx"] += 1
        if link is None:
            return
        d = link.transmit(msg.seq, msg.t, np.asarray(msg.tx_pos, float), self.x[S.X:S.Z])
        self.counts["rx_" + d.reason if d.reason != "ok" else "rx_delivered"] += 1
        self.log("rx", t=self.t, sender=msg.sender, seq=msg.seq, t_send=msg.t, delivered=d.delivered,
                 t_arrive=d.t_arrive, reason=d.reason)
        if d.delivered:
            heapq.heappush(self.pending, Delivery(d.t_arrive, msg.sender, msg.seq, msg))

    def report_airtime_s(self) -> float:
        """Airtime (s) of the largest frame a TDMA slot must hold: the report (with its intent block
        when the peers predict from intent) on this scenario's modem (0 for the ideal modem)."""
        return preset(self.sc.channel.modem).airtime_s(frame_bytes("report", intent=self.send_intent))

    def forget_peer(self, peer: int) -> None:
        """The world reports ``peer`` dead: drop its belief and anything still in flight from it."""
        self.peers.forget(peer)
        self.pending = [d for d in self.pending if d.sender != peer]
        heapq.heapify(self.pending)

    # -- the sample loop ---------------------------------------------------------------------
    def advance(self, n_samples: int | None = None) -> list[Estimate]:
        """Run ``n_samples`` samples (default: one tick). Returns the estimates broadcast."""
        out: list[Estimate] = []
        for _ in range(self.samples_per_tick if n_samples is None else n_samples):
            msg = self._sample()
            if msg is not None:
                out.append(msg)
        return out

    def _sample(self) -> Estimate | None:
        t = self.t
        while self.pending and self.pending[0].t_arrive <= t + 1e-9:
            d = heapq.heappop(self.pending)
            self._deliver(d.msg, t)
        self.peers.advance(t)

        noise = self.noise.sample(t)
        y = measure(self.x, noise)
        report = self.ukf.update(y)
        xh = self.ukf.x

        pos = xh[S.X:S.Z]
        vel = ground_velocity(xh)
        f, parts = total_force(pos, vel, self.waypoint, self.obstacles, self.peers.positions(),
                               self.sc.guidance)
        cmd = condition(f, xh[S.U], xh[S.PSI], xh[S.R], self.sc.guidance)
        u_act, self.ctrl = autopilot(xh, cmd, self.depth_c, self.ctrl, self.sc.control, self.plant)
        self.u_act = np.asarray(u_act, float)

        msg = None
        send = self.mac.want_send(t, _MacInputs(self, pos))
        if send is not None:
            self.seq += 1
            P = self.ukf.P
            idx = [S.X, S.Y]
            cov = np.zeros((4, 4))
            cov[:2, :2] = P[np.ix_(idx, idx)]
            # velocity covariance from body-velocity and heading covariance (first order)
            c, s = math.cos(xh[S.PSI]), math.sin(xh[S.PSI])
            J = np.array([[c, -s, -xh[S.U] * s - xh[S.V] * c], [s, c, xh[S.U] * c - xh[S.V] * s]])
            jdx = [S.U, S.V, S.PSI]
            cov[2:, 2:] = J @ P[np.ix_(jdx, jdx)] @ J.T
            cov = 0.5 * (cov + cov.T)
            intent = ()
            if send.kind == "report" and self.send_intent:
                intent = intent_of(cmd, self._parking(f, xh))
            msg = Estimate(sender=self.id, seq=self.seq, t=t, pos=tuple(float(v) for v in xh[S.X:S.PHI]),
                           vel=(float(vel[0]), float(vel[1])), heading=float(_wrap(xh[S.PSI])),
                           speed=float(xh[S.U]), cov=tuple(float(v) for v in cov.ravel()),
                           tx_pos=(float(self.x[S.X]), float(self.x[S.Y])), intent=intent,
                           poll=-1 if send.kind == "report" else int(send.target))
            self.counts["tx"] += 1
            self.counts["tx_" + send.kind] += 1
            if send.kind == "report":
                self.self_belief = self._belief_of(msg, t)
                self.log("tx", t=t, seq=self.seq, frame="report")
            else:
                self.log("tx", t=t, seq=self.seq, frame="poll", target=int(send.target))

        if self.k_sample % self.sc.logging.step_every == 0:
            self.log("step", t=t, x=self.x, xhat=xh, Pdiag=np.diag(self.ukf.P), y=y, u=self.u_act,
                     cmd=(cmd.udot_c, cmd.u_c, cmd.r_c, cmd.psi_c), force=f,
                     peers=self.peers.ids(), peer_pos=self.peers.positions(),
                     peer_var=[float(np.trace(self.peers.beliefs[p].cov[:2, :2])) for p in self.peers.ids()],
                     peer_cov=[(float(c[0, 0]), float(c[0, 1]), float(c[1, 1]))
                               for c in (self.peers.beliefs[p].cov for p in self.peers.ids())],
                     peer_age=[t - self.peers.beliefs[p].t_source for p in self.peers.ids()],
                     used=getattr(report, "used", None), gated=getattr(report, "gated", None),
                     nobs=len(self.obstacles))

        xn = rk4_step(lambda x, u: derivative(x, u, self.plant), self.x, self.u_act, self.T,
                      substeps=self.plant_substeps)
        self.x = self.proc.apply(xn)
        self.ukf.predict(self.u_act)
        self.k_sample += 1
        self.t = self.k_sample * self.T
        return msg

    # -- frames ------------------------------------------------------------------------------
    def _parking(self, f, xh) -> bool:
        """Whether the conditioning parks the vehicle (``conditioning.park``'s test, in its frame)."""
        g = self.sc.guidance
        if g.park_force <= 0:
            return False
        u = max(float(xh[S.U]), 0.0)
        c, s_ = math.cos(xh[S.PSI]), math.sin(xh[S.PSI])
        f_par, f_perp = f[0] * c + f[1] * s_, -f[0] * s_ + f[1] * c
        threshold = g.park_force * g.unpark_factor if u < g.rest_speed else g.park_force
        return bool(math.hypot(f_par + g.damping * u, f_perp) < threshold)

    def _report_values(self, m: Estimate):
        """(state [x, y, vx, vy], cov 4x4, intent or None) of a report as its receivers get it."""
        cov = np.asarray(m.cov, float).reshape(4, 4)
        state = np.array([m.pos[0], m.pos[1], m.vel[0], m.vel[1]], float)
        intent = None
        if m.intent:
            u_c, psi_c, r_c, park = m.intent
            intent = Intent(u_c=u_c, psi_c=psi_c, r_c=r_c, parking=park >= 0.5, speed=m.speed, heading=m.heading)
        return state, cov, intent

    def _belief_of(self, m: Estimate, t_now: float):
        state, cov, intent = self._report_values(m)
        return self.peers.belief_from_report(peer=m.sender, seq=m.seq, t_source=m.t, state=state, cov=cov,
                                            t_now=t_now, intent=intent)

    def _deliver(self, m: Estimate, t: float) -> None:
        """A frame reached this vehicle at ``t``: a poll request goes to the MAC, a report to the peers."""
        if m.poll >= 0:
            self.counts["rx_poll"] += 1
            self.mac.on_poll(t, m.sender, m.poll)
            return
        state, cov, intent = self._report_values(m)
        if not self.peers.receive(peer=m.sender, seq=m.seq, t_source=m.t, state=state, cov=cov, t_now=t,
                                  intent=intent):
            self.counts["rx_stale"] += 1

    # -- outputs to the shell ---------------------------------------------------------------
    @property
    def truth(self) -> np.ndarray:
        return self.x.copy()

    def telemetry(self) -> dict[str, float]:
        """A few health figures of this vehicle, for the world's log (not part of the protocol)."""
        P = self.ukf.P
        c = self.counts
        return {"speed": float(self.ukf.x[S.U]), "pos_sigma": float(math.sqrt(P[S.X, S.X] + P[S.Y, S.Y])),
                "peers": float(len(self.peers.beliefs)), "rx": float(c["rx"]),
                "rx_delivered": float(c["rx_delivered"]), "tx": float(c["tx"]),
                "gated": float(np.sum(self.ukf.counts.get("gated", 0))),
                "ukf_repairs": float(getattr(self.ukf, "repairs", 0))}

    def finish(self) -> None:
        self.log("end", t=self.t, x=self.x, counts=self.counts,
                 ukf_counts=dict(getattr(self.ukf, "counts", {})),
                 peers_dropped=self.peers.dropped, mac=self.mac.name, mac_sent=dict(self.mac.sent),
                 mac_triggers=dict(getattr(self.mac, "triggers", {})))
