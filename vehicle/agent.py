"""One AUV as a pure model: plant, noise, sensors, SP-UKF, peer table, guidance, autopilot.

The agent knows nothing about processes or zenoh. A shell (the zenoh vehicle process or the
in-process runner) feeds it, for every world tick: the obstacles it senses, the peers' estimate
messages delivered by the transport, and the tick's end time; the agent runs its sample loop up to
that time and hands back the estimate messages it broadcast. Everything it draws comes from streams
of the run seed, so a run is a function of the scenario and seed alone.

Per sample of period T (all in simulation time):
  1. deliver channel-delayed peer messages that have arrived; predict peer beliefs to t
  2. measure the true state (+ Gauss-Markov noise, NaN on faults); SP-UKF update
  3. guidance on the estimate: the force of the [guidance] law (vehicle/guidance/laws; the
     chapter's eq. 2 by default), conditioning (Table 3) -> command c
  4. autopilot (eqs. 41-45) -> actuators; ask the MAC (comms/acoustic/mac.py) whether to transmit
     now, and what: an own-state report (with the conditioned command as intent when the peers
     predict from intent) or a poll request to one peer; nothing while the own modem transmits
  5. plant RK4 over T with process noise; SP-UKF predict with the same actuator values
A delivered report goes to the peer table, a delivered poll request to the MAC.

Two transports for peer traffic, chosen by ``[channel] modem``:
- ``ideal`` (default, the original model): :class:`Estimate` messages through one
  :class:`comms.channel.Link` per peer (loss, fixed delay + jitter, range), decided on hearing;
- a physical modem (``fsk80``, ``psk1000``, ``psk5000``): :class:`Frame` messages carrying the
  fixed-point acoustic payload (comms/acoustic/payload.py) plus medium metadata; the vehicle's
  :class:`comms.acoustic.medium.ModemRx` decides each reception at the first sample at or after
  its end (propagation, airtime, half-duplex, collisions, SNR, overlays, faults) and the peer
  table gets the QUANTIZED values of the payload. Needs ``clock.tick_s == guidance.T``.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from comms.acoustic import payload as acoustic_payload
from comms.acoustic.mac import Send, broadcast_start_s, make_mac
from comms.acoustic.medium import CommsFaults, Medium, ModemRx, Reception
from comms.acoustic.modems import preset
from comms.channel import Delivery as LinkDelivery
from comms.channel import Link
from comms.messages import Estimate, Frame
from config.angles import wrap_angle
from config.seeding import rng
from vehicle import kernels
from vehicle import state as S
from vehicle.control import ControllerState, autopilot
from vehicle.currents import VehicleCurrents
from vehicle.estimation import SPUKF
from vehicle.guidance.escape import EscapeState, escape_one
from vehicle.guidance.laws import LawInputs, law
from vehicle.integrator import rk4_step
from vehicle.noise import GaussMarkovBank, ProcessNoise
from vehicle.peers import Intent, Limits, PeerBelief, PeerTable
from vehicle.sensors import measure
from vehicle.tracking import ANON_BASE, PeerTracker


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


def intent_from_report(dec: dict) -> Intent | None:
    """The :class:`vehicle.peers.Intent` of a decoded acoustic report (None without intent block)."""
    it = dec.get("intent")
    if not it:
        return None
    return Intent(u_c=it["u_c"], psi_c=it["psi_c"], r_c=it["r_c"], parking=bool(it["parking"]),
                  speed=dec["speed"], heading=dec["heading"])


def _estimate_values(m: Estimate):
    """(state [x, y, vx, vy], cov 4x4, intent or None) of an ideal-modem report."""
    cov = np.asarray(m.cov, float).reshape(4, 4)
    state = np.array([m.pos[0], m.pos[1], m.vel[0], m.vel[1]], float)
    intent = None
    if m.intent:
        u_c, psi_c, r_c, park = m.intent
        intent = Intent(u_c=u_c, psi_c=psi_c, r_c=r_c, parking=park >= 0.5, speed=m.speed, heading=m.heading)
    return state, cov, intent


class _PeerSubset:
    """The peers within the interaction radius (``[peers] interaction_radius_m``), as a law sees them."""

    def __init__(self, positions: np.ndarray, velocities: np.ndarray) -> None:
        self._p, self._v = positions, velocities

    def positions(self) -> np.ndarray:
        return self._p

    def velocities(self) -> np.ndarray:
        return self._v


class _MacInputs:
    """What the MAC may ask the vehicle at a transmit opportunity (lazily)."""

    def __init__(self, agent: VehicleAgent, pos: np.ndarray) -> None:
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

    def __lt__(self, other: Delivery) -> bool:
        return (self.t_arrive, self.sender, self.seq) < (other.t_arrive, other.sender, other.seq)


class VehicleAgent:
    """The pure model of one vehicle of a scenario."""

    def __init__(self, scenario, vid: int, log=None) -> None:
        # the agent takes only its own blocks (config.scenario.VehicleBlocks, same attribute names)
        scenario = scenario.for_vehicle(vid) if hasattr(scenario, "for_vehicle") else scenario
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
        channel = scenario.channel
        self.acoustic = channel.modem != "ideal"
        if self.acoustic and round(ratio) != 1:
            raise ValueError(f"modem {channel.modem!r} needs clock.tick_s == guidance.T ({self.T} s), "
                             f"got tick_s = {clock.tick_s} s (receptions are decided on tick boundaries)")
        self.samples_per_tick = int(round(ratio))
        self.plant_substeps = max(1, int(round(self.T / clock.plant_dt_s)))   # plant RK4 steps per sample
        self.log = log or (lambda kind, **f: None)

        self.water = VehicleCurrents(scenario)          # issue 21: current, DVL reference, filter
        self.x = self.water.initial(initial_state(spec))
        self.noise = GaussMarkovBank(scenario.measurement_noise, rng(seed, "vehicle", vid, "measurement"), self.T)
        for f in scenario.faults:
            if getattr(f, "kind", "sensor") == "sensor" and f.vehicle == vid:
                self.noise.force_fault(f.channel_indices, f.start_s, f.start_s + f.duration_s)
        self.faults = CommsFaults.from_specs(scenario.faults)
        self._comms_faults = bool(self.faults.outages or self.faults.partitions)
        self.proc = ProcessNoise(scenario.process_noise, rng(seed, "vehicle", vid, "process"), self.T)
        self.ukf = self.water.estimator(scenario, self.plant, self.x, self.T) or \
            SPUKF(scenario.estimator, self.plant, self.x.copy(), dt=self.T)
        g = scenario.guidance
        self.peers = PeerTable(vid, scenario.peers, limits=Limits(udot_max=g.udot_max, r_max=g.r_max))
        self.links = {j: Link(scenario.channel, seed, j, vid) for j in scenario.ids if j != vid}
        self.send_intent = scenario.peers.predictor == "intent"
        self.mac = make_mac(channel, scenario.ids, vid, self.T, self.report_airtime_s(),
                            broadcast_start_s(channel, rng(seed, "channel", "broadcast_phase", vid)))
        self.alive: list[int] = list(scenario.ids)
        self.self_belief: PeerBelief | None = None   # the peers' belief of this vehicle from its last report (event MAC)
        self.modem: ModemRx | None = None
        if self.acoustic:
            self.modem = ModemRx(Medium(channel), seed, vid, self.links, self.faults)
        self.peer_seq: dict[int, int] = {}          # last full seq decoded per peer (acoustic)
        self.peer_intent: dict[int, dict | None] = {}   # last intent block per peer (acoustic)
        self.ctrl = ControllerState()
        self.cmd = None
        self.law = law(scenario.guidance.law)   # [guidance] law (vehicle/guidance/laws)
        self.law_state = None  # the law's own state, in/out (potentials: the rotor's sides)
        self.escape_state: EscapeState | None = None   # the escape layer's mode and progress record
        self.escape_samples = 0
        self.u_act = np.zeros(S.N_INPUTS)
        self.obstacles: list = []
        sonar = getattr(scenario, "sonar", None)
        self.tracker: PeerTracker | None = None
        self.own_history: list[tuple] = []     # own estimates of the last samples (sonar fixes)
        self.sensing_k = -1                    # tick of the last Sensing taken (vehicle/tick.py)
        if sonar is not None and sonar.enabled:
            self.tracker = PeerTracker(scenario.tracking, sonar.range_sigma_m, math.radians(sonar.bearing_sigma_deg),
                                       beam_rad=math.radians(sonar.beam_h_deg) if sonar.kind == "msis" else 0.0,
                                       hull_length_m=sonar.hull_length_m)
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

    def start_tick(self, obstacles: list, alive, contacts=()) -> None:
        """Begin a world tick: take the sensed obstacles, forget peers the world no longer lists
        as alive, and hand the sonar's contacts of the previous tick to the peer tracker. Both
        runners call this, so they cannot diverge on it."""
        self.sense(obstacles)
        self.alive = sorted(alive)
        for peer in self.peers.ids():
            if peer not in alive and peer < ANON_BASE:
                self.forget_peer(peer)
        if self.tracker is not None:
            self.peers.advance(self.t)
            self.tracker.process(self.t, contacts, self.own_history, self.peers, self.obstacles,
                                 self._obstacle_clearance)
            self.own_history = self.own_history[-self.samples_per_tick:]

    def _obstacle_clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) of each point to the nearest sensed obstacle (inf without obstacles)."""
        if not self.obstacles:
            return np.full(len(points), np.inf)
        if kernels.compiled():
            from vehicle.kernels.obstacles import signed_distances
            return signed_distances(self.obstacles, np.asarray(points, float)).min(axis=1)
        d = np.stack([np.atleast_1d(ob.distance_normal(points)[0]) for ob in self.obstacles], axis=1)
        return d.min(axis=1)

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def hear(self, msg: Estimate | Frame) -> None:
        """A peer's message reached this vehicle's modem (the transport delivered it).

        The channel model decides, from this link's own random stream, whether the acoustic medium
        lost it and when it arrives. Must be called in (sender, seq) order within a tick."""
        if isinstance(msg, Frame):
            self._hear_frame(msg)
            return
        link = self.links.get(msg.sender)
        self.counts["rx"] += 1
        if link is None:
            return
        d = link.transmit(msg.seq, msg.t, np.asarray(msg.tx_pos, float), self.x[S.X:S.Z])
        if self._comms_faults and d.delivered:
            if self.faults.partitioned(msg.sender, self.id, msg.t):
                d = LinkDelivery(False, math.inf, "partition")
            elif self.faults.rx_out(self.id, d.t_arrive, d.t_arrive):
                d = LinkDelivery(False, math.inf, "outage")
        self._count("rx_" + d.reason if d.reason != "ok" else "rx_delivered")
        self.log("rx", t=self.t, sender=msg.sender, seq=msg.seq, t_send=msg.t, delivered=d.delivered,
                 t_arrive=d.t_arrive, reason=d.reason)
        if d.delivered:
            heapq.heappush(self.pending, Delivery(d.t_arrive, msg.sender, msg.seq, msg))

    def _hear_frame(self, msg: Frame) -> None:
        """An acoustic frame some peer put on the water: the modem decides it when it has ended."""
        self.counts["rx"] += 1
        if self.modem is None or msg.sender not in self.links:
            self._count("rx_unexpected")
            return
        self.modem.hear(sender=msg.sender, seq=msg.seq, kind=msg.kind, t_send=msg.t,
                        payload=msg.payload, tx_pos=msg.tx_pos, rx_pos=self.x[S.X:S.Z + 1])

    def _on_reception(self, r: Reception, t: float) -> None:
        """A decided reception at sample ``t``: count, log, and hand a decoded payload on."""
        self._count("rx_delivered" if r.delivered else "rx_" + r.reason)
        self.log("rx", t=t, sender=r.sender, seq=r.seq, t_send=r.t_send, delivered=r.delivered,
                 t_arrive=r.t_end if r.delivered else math.inf, reason=r.reason, frame=r.kind,
                 t_start=r.t_start, t_end=r.t_end, d=r.d, snr_db=r.snr_db, nbytes=len(r.payload))
        if not r.delivered:
            return
        try:
            dec = acoustic_payload.decode(r.payload, t_now=t, ref_xy=self.ukf.x[S.X:S.Y + 1])
        except acoustic_payload.PayloadError:
            self._count("rx_undecodable")
            return
        if dec["kind"] == "report":
            self.on_report(dec, r, t)
        elif dec["kind"] == "poll":
            self.on_poll(dec, r, t)

    def on_report(self, dec: dict, r: Reception, t: float) -> None:
        """A received own-state report (quantized values) updates the peer table."""
        sender = r.sender
        if dec["sender"] != sender:
            self._count("rx_forged")
            return
        self.mac.on_report(t, sender, dec["t"])      # slot reuse: a heard report may release a slot
        seq = acoustic_payload.unwrap_seq(dec["seq_mod"], self.peer_seq.get(sender), dec["seq_wrap"])
        state, cov = acoustic_payload.peer_state_cov(dec)
        if not self.peers.receive(peer=sender, seq=seq, t_source=dec["t"], state=state, cov=cov, t_now=t,
                                  intent=intent_from_report(dec)):
            self._count("rx_stale")
            return
        self.peer_seq[sender] = seq
        self.peer_intent[sender] = dec["intent"]

    def on_poll(self, dec: dict, r: Reception, t: float) -> None:
        """A received poll request (the poll MAC answers it; the others ignore it)."""
        if dec["requester"] != r.sender:
            self._count("rx_forged")
            return
        self._count("rx_poll")
        self.mac.on_poll(t, dec["requester"], dec["target"])

    def report_airtime_s(self) -> float:
        """Airtime (s) of the largest frame a TDMA slot must hold: the report (with its intent block
        when the peers predict from intent) on this scenario's modem (0 for the ideal modem)."""
        return preset(self.sc.channel.modem).airtime_s(
            acoustic_payload.frame_bytes("report", intent=self.send_intent,
                                         layout=self.sc.channel.report_layout))

    def forget_peer(self, peer: int) -> None:
        """The world reports ``peer`` dead: drop its belief and anything still in flight from it."""
        self.peers.forget(peer)
        if self.modem is not None:
            self.modem.forget(peer)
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
        if self.modem is not None:
            for r in self.modem.decide(t):
                self._on_reception(r, t)
        while self.pending and self.pending[0].t_arrive <= t + 1e-9:
            d = heapq.heappop(self.pending)
            self._deliver(d.msg, t)
        self.peers.advance(t)

        noise = self.noise.sample(t)
        y = measure(self.water.sensed(self.x, t), noise)
        report = self.ukf.update(y)
        xh = self.ukf.x
        if self.tracker is not None:
            P = self.ukf.P
            v = ground_velocity(xh)
            self.own_history.append((t, float(xh[S.X]), float(xh[S.Y]), float(xh[S.PSI]), float(P[S.X, S.X]),
                                     float(P[S.X, S.Y]), float(P[S.Y, S.Y]), float(P[S.PSI, S.PSI]),
                                     float(v[0]), float(v[1])))

        pos = xh[S.X:S.Z]
        vel = ground_velocity(xh)
        peer_pos = self.peers.positions()
        near = self._near(pos, peer_pos)
        peers = self.peers if near is None else _PeerSubset(peer_pos[near], self.peers.velocities()[near])
        f, self.law_state = self.law(LawInputs(pos, vel, peers, self.obstacles, self.waypoint),
                                     self.law_state, self.sc)
        f, self.escape_state = escape_one(self.escape_state, t, pos, vel, f, self.waypoint, self.obstacles,
                                          self.sc.escape)    # concave-trap escape: inert unless stalled
        self.escape_samples += int(self.escape_state.mode[0])     # samples spent wall-following
        cmd = self.water.command(f, xh, self.ukf, self.sc.guidance)   # crab angle in a current
        self.cmd = cmd  # type: ignore[assignment]  # this sample's command (for an intent block)
        u_act, self.ctrl = autopilot(self.water.relative(xh, self.ukf), cmd, self.depth_c, self.ctrl,
                                     self.sc.control, self.plant)
        self.u_act = np.asarray(u_act, float)

        msg: Frame | Estimate | None = None
        send = None
        if self._comms_faults and self.faults.tx_out(self.id, t):
            if self.mac.opportunity(t):
                self._count("tx_outage")         # the modem is off: nothing goes on the water
        elif not (self.modem is not None and self.modem.busy(t)):   # half-duplex: one frame at a time
            send = self.mac.want_send(t, _MacInputs(self, pos))
        if send is not None:
            intent = self._intent(cmd, f, xh) if send.kind == "report" and self.send_intent else None
            if self.acoustic:
                msg = self._send_frame(t, xh, vel, send, intent)
            else:
                msg = self._send_estimate(t, xh, vel, send, intent)

        if self.k_sample % self.sc.logging.step_every == 0:
            peers = self.peers
            ids, ppos, pvar, pcov, page = (peers.ids(), peers.positions(), peers.position_vars(),
                                           peers.position_covs(), peers.ages(t))
            if near is not None:                 # only the neighbourhood is logged (peers.interaction_radius_m)
                ids = [i for i, keep in zip(ids, near) if keep]
                ppos, pvar, pcov, page = ppos[near], pvar[near], pcov[near], page[near]
            self.log("step", t=t, x=self.x, xhat=xh, Pdiag=np.diag(self.ukf.P), y=y, u=self.u_act,
                     Pxy=float(self.ukf.P[S.X, S.Y]),
                     cmd=(cmd.udot_c, cmd.u_c, cmd.r_c, cmd.psi_c), force=f,
                     peers=ids, peer_pos=ppos,
                     peer_var=pvar,
                     # believed position covariance of each peer (xx, xy, yy): the viewer's ellipses
                     peer_cov=pcov,
                     peer_age=page,
                     used=getattr(report, "used", None), gated=getattr(report, "gated", None),
                     nobs=len(self.obstacles), **self.water.log_fields(self.x, self.ukf, t, cmd))

        xn = rk4_step(self.plant.rhs, self.x, self.u_act, self.T, substeps=self.plant_substeps,
                      field=self.water.field, t=t)
        self.x = self.proc.apply(xn)
        self.ukf.predict(self.u_act)
        self.k_sample += 1
        self.t = self.k_sample * self.T
        return msg  # type: ignore[return-value]

    def _near(self, pos: np.ndarray, peer_pos: np.ndarray) -> np.ndarray | None:
        """Mask of the peers within ``peers.interaction_radius_m`` of ``pos``; None when every peer
        counts (radius 0, the default: the arrays are then used as they are, bit for bit)."""
        R = self.sc.peers.interaction_radius_m
        if R <= 0.0 or not len(peer_pos):
            return None
        d = peer_pos - pos[None, :2]
        return (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) <= R * R

    def _own_cov(self, xh: np.ndarray) -> np.ndarray:
        """4x4 covariance of the own [x, y, vx, vy] estimate (what a report carries)."""
        P = self.ukf.P
        idx = [S.X, S.Y]
        cov = np.zeros((4, 4))
        cov[:2, :2] = P[np.ix_(idx, idx)]
        # velocity covariance from body-velocity and heading covariance (first order)
        c, s = math.cos(xh[S.PSI]), math.sin(xh[S.PSI])
        J = np.array([[c, -s, -xh[S.U] * s - xh[S.V] * c], [s, c, xh[S.U] * c - xh[S.V] * s]])
        jdx = [S.U, S.V, S.PSI]
        cov[2:, 2:] = J @ P[np.ix_(jdx, jdx)] @ J.T
        return 0.5 * (cov + cov.T)

    def _intent(self, cmd, f, xh) -> dict:
        """The intent block of a report: the conditioned command of this sample (sec. 5.4) and
        whether the conditioning parks the vehicle (``conditioning.park``'s test, in its frame:
        |f_pot| below park_force, with the unpark hysteresis at rest)."""
        g = self.sc.guidance
        parking = False
        if g.park_force > 0:
            u = max(float(xh[S.U]), 0.0)
            c, s_ = math.cos(xh[S.PSI]), math.sin(xh[S.PSI])
            f_par, f_perp = f[0] * c + f[1] * s_, -f[0] * s_ + f[1] * c
            threshold = g.park_force * g.unpark_factor if u < g.rest_speed else g.park_force
            parking = bool(math.hypot(f_par + g.damping * u, f_perp) < threshold)
        u_c, psi_c = self.water.over_ground(cmd, self.ukf)    # in a current: speed and course over ground
        return {"u_c": float(u_c), "psi_c": float(wrap_angle(psi_c)), "r_c": float(cmd.r_c),
                "parking": parking}

    def report_payload(self, t: float, xh: np.ndarray, vel: np.ndarray, intent: dict | None = None) -> bytes:
        """The acoustic own-state report of this sample (comms/acoustic/payload.py)."""
        cov = self._own_cov(xh)
        return acoustic_payload.encode_report(
            sender=self.id, seq=self.seq, t=t, pos=(xh[S.X], xh[S.Y], xh[S.Z]), vel=vel,
            heading=float(xh[S.PSI]), speed=float(xh[S.U]), pos_cov=cov[:2, :2],
            vel_var=float(np.linalg.eigvalsh(cov[2:, 2:])[-1]), intent=intent,
            layout=self.sc.channel.report_layout)

    def _sent(self, t: float, send: Send, **fields) -> None:
        self.counts["tx"] += 1
        self.counts["tx_" + send.kind] += 1
        extra = {"target": int(send.target or 0)} if send.kind == "poll" else {}
        self.log("tx", t=t, seq=self.seq, frame=send.kind, **extra, **fields)

    def _send_frame(self, t: float, xh: np.ndarray, vel: np.ndarray, send: Send,
                    intent: dict | None = None) -> Frame:
        """Put one frame on the water at ``t``: airtime charged on this modem (half-duplex)."""
        self.seq += 1
        if send.kind == "report":
            data = self.report_payload(t, xh, vel, intent)
            # the event MAC predicts itself from exactly what the peers decode
            dec = acoustic_payload.decode_report(data, t_now=t, ref_xy=xh[S.X:S.Y + 1])
            state, cov = acoustic_payload.peer_state_cov(dec)
            self.self_belief = self.peers.belief_from_report(
                peer=self.id, seq=self.seq, t_source=dec["t"], state=state, cov=cov, t_now=t,
                intent=intent_from_report(dec))
        else:
            data = acoustic_payload.encode_poll(requester=self.id, target=int(send.target or 0), t=t)
        assert self.modem is not None   # frames exist only with a physical modem
        air = self.modem.transmit(t, len(data))
        self._sent(t, send, nbytes=len(data), airtime=air)
        return Frame(sender=self.id, seq=self.seq, t=t, kind=send.kind, payload=data,
                     tx_pos=(float(self.x[S.X]), float(self.x[S.Y]), float(self.x[S.Z])))

    def _send_estimate(self, t: float, xh: np.ndarray, vel: np.ndarray, send: Send,
                       intent: dict | None = None) -> Estimate:
        """The ideal modem's message (full floats; a poll request carries the state unused)."""
        self.seq += 1
        cov = self._own_cov(xh)
        block = () if intent is None else (intent["u_c"], intent["psi_c"], intent["r_c"],
                                           1.0 if intent["parking"] else 0.0)
        msg = Estimate(sender=self.id, seq=self.seq, t=t, pos=(float(xh[S.X]), float(xh[S.Y]), float(xh[S.Z])),
                       vel=(float(vel[0]), float(vel[1])), heading=float(wrap_angle(xh[S.PSI])),
                       speed=float(xh[S.U]), cov=tuple(float(v) for v in cov.ravel()),
                       tx_pos=(float(self.x[S.X]), float(self.x[S.Y])), intent=block,
                       poll=-1 if send.kind == "report" else int(send.target or 0))
        if send.kind == "report":
            state, cov4, it = _estimate_values(msg)
            self.self_belief = self.peers.belief_from_report(peer=self.id, seq=self.seq, t_source=t,
                                                            state=state, cov=cov4, t_now=t, intent=it)
            self._sent(t, send)
        else:
            self._sent(t, send)
        return msg

    def _deliver(self, m: Estimate, t: float) -> None:
        """An ideal-modem message reached this vehicle at ``t``: a poll request goes to the MAC, a
        report to the peer table."""
        if m.poll >= 0:
            self._count("rx_poll")
            self.mac.on_poll(t, m.sender, m.poll)
            return
        self.mac.on_report(t, m.sender, m.t)
        R = self.sc.peers.interaction_radius_m
        if R > 0.0 and math.hypot(m.pos[0] - self.ukf.x[S.X], m.pos[1] - self.ukf.x[S.Y]) > R:
            # locality (peers.interaction_radius_m): a peer reporting from beyond the radius is left
            # out of the table too (guidance would ignore it); it is taken in again once it reports
            # from within
            self._count("rx_far")
            if m.sender in self.peers.ids():
                self.peers.forget(m.sender)
            return
        state, cov, intent = _estimate_values(m)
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
                "peers": float(len(self.peers)), "rx": float(c["rx"]),
                "rx_delivered": float(c["rx_delivered"]), "tx": float(c["tx"]),
                "gated": float(np.sum(self.ukf.counts.get("gated", 0))),
                "ukf_repairs": float(getattr(self.ukf, "repairs", 0))}

    def finish(self) -> None:
        extra: dict = {"drops": self.modem.drop_counts()} if self.modem is not None else {}
        if self.tracker is not None:
            extra["tracker"] = dict(self.tracker.counts)
        self.log("end", t=self.t, x=self.x, counts=self.counts, **extra,
                 ukf_counts=dict(getattr(self.ukf, "counts", {})),
                 peers_dropped=self.peers.dropped, mac=self.mac.name, mac_sent=dict(self.mac.sent),
                 mac_triggers=dict(getattr(self.mac, "triggers", {})),
                 mac_borrowed=self.mac.borrowed, escape_follow_s=self.escape_samples * self.T)
