"""Medium access: when a vehicle's modem transmits, and what (pure, in simulation time).

One :class:`Mac` object per vehicle. The agent calls :meth:`Mac.want_send` once per sample (period
``T``) and transmits the frame it returns (a :class:`Send`: ``"report"``, the own-state report, or
``"poll"``, a short request addressed to one peer); it hands every delivered poll request to
:meth:`Mac.on_poll`. The medium (``comms/acoustic/medium.py``) charges the airtime and decides
reception; the MAC never sees the medium. Nothing here reads a clock or draws a random number:
a MAC's decisions are a function of the times and inputs passed in.

Schemes (``[channel] mac``), after the chapter's sec. 7.1 (c) (i)-(iii):

``broadcast``
    Today's behaviour: a report whenever the modem's rate limit allows (:class:`SendSchedule`,
    one per ``min_interval_s``). Random access without carrier sense: frames may collide on a
    physical medium. With ``broadcast_phase = "aligned"`` (the default) every vehicle's first
    report is at t = 0, so on a physical modem the fleet transmits in step and every frame is lost
    to half-duplex; ``"random"`` starts each vehicle at its own seeded offset in
    ``[0, min_interval_s)`` (clocks not in step: periodic ALOHA).
``tdma``
    Synchronous, pre-scheduled (7.1 (c) (i)). Slot length ``airtime + max_range / c + guard``
    (:func:`tdma_slot_s`); the vehicles own one slot each per cycle, in ascending id order (slot
    ``i`` for the i-th smallest id of the scenario; dead vehicles keep their slot, so the schedule
    never depends on who is alive), from simulation time 0 (clocks are synchronized: simulation
    time). A vehicle sends its report at the first sample at or after the start of its slot, so
    a frame starts up to one sample ``T`` late: the guard must cover ``T``
    (``tdma_guard_s >= T``, checked by :meth:`TdmaSchedule.check`).
``poll``
    On demand (7.1 (c) (ii)). Channel access: the same TDMA slots (so requests and answers never
    collide). In its slot a vehicle answers (sends its report) if some peer asked it since its last
    report; otherwise, if the belief of some live peer has grown past ``poll_sigma_m`` (position
    sigma, sqrt of the trace of the 2x2 position covariance; a live peer never heard from counts as
    infinitely uncertain), it sends a poll request to the most uncertain one (lowest id on ties);
    otherwise it stays silent. A request is answered in the target's next slot.
``event``
    Predictive broadcast (7.1 (c) (iii)). Each vehicle runs on itself the predictor its peers run on
    its last report (the quantized values they received) and transmits when the prediction has
    drifted from its own estimate by more than ``event_threshold_m``, or when it has been silent
    for ``event_max_silence_s``. Channel access: the same TDMA slots, checked at the slot's first
    sample (chosen over random access with backoff: at 80 bit/s a report occupies the medium for
    3.2 s, so four vehicles sending at random with a cycle of ~15 s would load an ALOHA channel at
    G ~ 0.9 and lose most frames to collisions; slots make the comparison with ``tdma`` one of
    message counts alone).

Slot reuse (``[channel] slot_reuse``, ``poll`` and ``event`` only; issue 24): with ``"handover"``
(the default) a vehicle that sent a report since its previous own slot start leaves its next own
slot silent, and that slot goes to one fixed beneficiary, the vehicle half a cycle further on
(:class:`SlotHandover`), which may use it only if it heard such a report. The owner knows what it
sent; the beneficiary's knowledge is a subset of it (a frame heard was sent), so owner and
beneficiary never both transmit in a slot, whatever was lost; no third vehicle ever may.
``"off"``: every slot is its owner's alone (the previous milestone, bit for bit).

Parameters live in ``[channel]`` (:class:`comms.channel.ChannelParams`): ``mac``,
``tdma_guard_s``, ``tdma_max_range_m``, ``sound_speed_mps``, ``poll_sigma_m``,
``event_threshold_m``, ``event_max_silence_s``, ``slot_reuse``.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple, Protocol

from comms.acoustic.rules import guard_problem
from comms.channel import (  # MACS: the one list, next to ChannelParams
    MACS,
    SendSchedule,
)

FRAME_KINDS = ("report", "poll")
_EPS_T = 1e-9      # tolerance on comparisons of sums of float time steps (s, relative to max(1, t))


def tdma_slot_s(airtime_s: float, max_range_m: float, sound_speed_mps: float, guard_s: float) -> float:
    """TDMA slot length (s): airtime of the largest frame + the longest propagation delay + guard.

    ACOUSTIC-NOTES "Medium access": slot = airtime + max range / c + guard (DESERT's sea-trial
    script: 0.3 s guard). 32 bytes at 80 bit/s, 300 m, 1500 m/s: 3.2 + 0.2 + 0.3 = 3.7 s."""
    for name, v in (("airtime_s", airtime_s), ("max_range_m", max_range_m), ("guard_s", guard_s)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if not (math.isfinite(sound_speed_mps) and sound_speed_mps > 0):
        raise ValueError(f"sound_speed_mps must be > 0, got {sound_speed_mps!r}")
    return airtime_s + max_range_m / sound_speed_mps + guard_s


class Send(NamedTuple):
    """A frame the MAC wants transmitted now."""

    kind: str                  # "report" | "poll"
    target: int | None = None  # poll: the peer asked to report


class MacInputs(Protocol):
    """What a MAC may ask the vehicle, lazily (only at a transmit opportunity)."""

    def drift_m(self, t: float) -> float:
        """Distance (m) between the peers' prediction of this vehicle (from its last report) and its
        own estimate at ``t``; ``inf`` before the first report."""
        ...

    def peer_sigmas(self, t: float) -> Mapping[int, float]:
        """Position sigma (m) of this vehicle's belief of each live peer (``inf``: never heard)."""
        ...


class TdmaSchedule:
    """One slot per vehicle per cycle, from simulation time 0, in ascending id order."""

    def __init__(self, ids: Sequence[int], own_id: int, slot_s: float, T: float) -> None:
        order = sorted({int(i) for i in ids})
        if own_id not in order:
            raise ValueError(f"vehicle {own_id} is not among the scheduled ids {order}")
        if not (math.isfinite(slot_s) and slot_s > 0):
            raise ValueError(f"slot_s must be > 0, got {slot_s!r}")
        if not (math.isfinite(T) and T > 0):
            raise ValueError(f"T must be > 0, got {T!r}")
        self.ids = order
        self.index = order.index(own_id)
        self.slot_s = float(slot_s)
        self.cycle_s = len(order) * self.slot_s
        self.T = float(T)

    def slot_start(self, cycle: int) -> float:
        """Start (s) of this vehicle's slot in cycle ``cycle`` (0, 1, ...)."""
        return cycle * self.cycle_s + self.index * self.slot_s

    def opportunity(self, t: float) -> bool:
        """True iff the sample at ``t`` is the first sample at or after one of this vehicle's slot
        starts (``start <= t < start + T``)."""
        eps = _EPS_T * max(1.0, abs(t))
        m = math.floor((t - self.index * self.slot_s + eps) / self.cycle_s)
        if m < 0:
            return False
        return t - self.slot_start(m) < self.T - eps

    def check(self, guard_s: float) -> None:
        """A frame may start up to one sample late: the guard must absorb it."""
        problem = guard_problem(guard_s, self.T)     # the same rule the scenario checks at load
        if problem:
            raise ValueError(problem)
        if self.slot_s < self.T:
            raise ValueError(f"TDMA slot ({self.slot_s} s) shorter than the sample period T ({self.T} s)")


class SlotHandover:
    """Who may use which TDMA slot under ``slot_reuse = "handover"`` (pure, integer bookkeeping).

    Slot ``j`` (start ``j * slot_s``) belongs to ``ids[j mod N]``; cycle ``m = j // N``. Vehicle
    ``A`` *releases* its own slot of cycle ``m + 1`` iff it sent a report in
    ``[start_A(m), start_A(m + 1))``; a released slot may be used by ``A``'s beneficiary alone,
    the vehicle ``N // 2`` places further in the id order (a rotation: each vehicle is the
    beneficiary of exactly one other), and only if it received such a report. ``A`` never
    transmits in a released slot. Collision-free by construction: the beneficiary's evidence is a
    frame that was sent, so it can never act on a release the owner did not make."""

    def __init__(self, schedule: TdmaSchedule) -> None:
        self.own = schedule
        n = len(schedule.ids)
        self.active = n >= 2
        b = (schedule.index - n // 2) % n          # the benefactor: whose released slot we may use
        self.benefactor_id = schedule.ids[b]
        self.lender = TdmaSchedule(schedule.ids, self.benefactor_id, schedule.slot_s, schedule.T)
        self.released = -1       # cycle of the own slot this vehicle has released (silent in it)
        self.granted = -1        # cycle of the benefactor's slot this vehicle may use

    @staticmethod
    def _release_cycle(sch: TdmaSchedule, t_send: float) -> int:
        """The cycle whose own slot a report sent at ``t_send`` releases: ``m + 1`` for a send in
        ``[start(m), start(m + 1))``. Sends happen within ``T`` after some slot start, so the send
        time is first rounded to the nearest slot start (robust to a quantized decoded time)."""
        j = round(t_send / sch.slot_s)
        return math.floor((j - sch.index) / len(sch.ids)) + 1

    def cycle(self, sch: TdmaSchedule, t: float) -> int:
        eps = _EPS_T * max(1.0, abs(t))
        return math.floor((t - sch.index * sch.slot_s + eps) / sch.cycle_s)

    def sent_report(self, t: float) -> None:
        if self.active:
            self.released = max(self.released, self._release_cycle(self.own, t))

    def heard_report(self, sender: int, t_source: float) -> None:
        if self.active and sender == self.benefactor_id and math.isfinite(t_source):
            self.granted = max(self.granted, self._release_cycle(self.lender, t_source))

    def own_slot_free(self, t: float) -> bool:
        """At an own opportunity: the slot is not released (the owner may transmit)."""
        return not (self.active and self.cycle(self.own, t) == self.released)

    def borrowed(self, t: float) -> bool:
        """The sample at ``t`` opens the benefactor's slot, and that slot was handed to us."""
        return (self.active and self.lender.opportunity(t)
                and self.cycle(self.lender, t) == self.granted)


class Mac:
    """Base: counts what was asked for. ``want_send`` is called once per sample."""

    name = ""

    def __init__(self) -> None:
        self.sent: Counter[str] = Counter()
        self.last_report: float | None = None
        self.schedule: Any = None    # set by each MAC: SendSchedule (broadcast) or TdmaSchedule

    def want_send(self, t: float, inputs: MacInputs) -> Send | None:   # pragma: no cover - abstract
        raise NotImplementedError

    def opportunity(self, t: float) -> bool:
        """Whether the sample at ``t`` is a transmit opportunity (without deciding or changing
        anything): the agent skips the MAC while its modem is off and counts the lost chances."""
        return self.schedule.opportunity(t)

    def on_poll(self, t: float, requester: int, target: int) -> None:
        """A poll request was delivered to this vehicle (any MAC may hear one; only ``poll`` acts)."""

    def on_report(self, t: float, sender: int, t_source: float) -> None:
        """A report of ``sender``, sent at ``t_source`` (its decoded send time), was received here
        (slot reuse acts on it; the other MACs ignore it)."""

    def _emit(self, t: float, send: Send) -> Send:
        self.sent[send.kind] += 1
        if send.kind == "report":
            self.last_report = float(t)
            if self.handover is not None:
                self.handover.sent_report(t)
        return send

    handover: SlotHandover | None = None
    borrowed = 0                 # frames sent in a slot handed over by its owner

    def _slot_open(self, t: float) -> bool:
        """A slotted MAC with optional handover: may this vehicle transmit at ``t``? (Counts a
        borrowed slot's use in :meth:`_borrow` only when a frame actually goes out.)"""
        if self.schedule.opportunity(t):
            return self.handover is None or self.handover.own_slot_free(t)
        return self.handover is not None and self.handover.borrowed(t)

    def _note_borrow(self, t: float, send: Send | None) -> Send | None:
        if send is not None and self.handover is not None and not self.schedule.opportunity(t):
            self.borrowed += 1
        return send


class BroadcastMac(Mac):
    """Periodic, rate-limited: exactly today's :class:`SendSchedule` behaviour."""

    name = "broadcast"

    def __init__(self, min_interval_s: float, start_s: float = 0.0) -> None:
        super().__init__()
        self.schedule = SendSchedule(min_interval_s, start_s)

    def opportunity(self, t: float) -> bool:
        return self.schedule.due(t)

    def want_send(self, t: float, inputs: MacInputs | None = None) -> Send | None:
        if not self.schedule.due(t):
            return None
        self.schedule.mark(t)
        return self._emit(t, Send("report"))


class TdmaMac(Mac):
    """A report in every own slot."""

    name = "tdma"

    def __init__(self, schedule: TdmaSchedule) -> None:
        super().__init__()
        self.schedule = schedule

    def want_send(self, t: float, inputs: MacInputs | None = None) -> Send | None:
        if not self.schedule.opportunity(t):
            return None
        return self._emit(t, Send("report"))


class PollMac(Mac):
    """Answer requests in the own slot; else poll the most uncertain peer past the threshold."""

    name = "poll"

    def __init__(self, schedule: TdmaSchedule, own_id: int, sigma_threshold_m: float,
                 handover: bool = False) -> None:
        super().__init__()
        if not (sigma_threshold_m > 0):
            raise ValueError(f"poll_sigma_m must be > 0, got {sigma_threshold_m!r}")
        self.schedule = schedule
        self.handover = SlotHandover(schedule) if handover else None
        self.own_id = int(own_id)
        self.threshold = float(sigma_threshold_m)
        self.requested_by: set[int] = set()      # peers that asked since the last own report
        self.polls_heard = 0

    def on_poll(self, t: float, requester: int, target: int) -> None:
        self.polls_heard += 1
        if target == self.own_id and requester != self.own_id:
            self.requested_by.add(int(requester))

    def opportunity(self, t: float) -> bool:
        return self._slot_open(t)

    def on_report(self, t: float, sender: int, t_source: float) -> None:
        if self.handover is not None:
            self.handover.heard_report(sender, t_source)

    def want_send(self, t: float, inputs: MacInputs) -> Send | None:
        if not self._slot_open(t):
            return None
        return self._note_borrow(t, self._decide(t, inputs))

    def _decide(self, t: float, inputs: MacInputs) -> Send | None:
        if self.requested_by:
            self.requested_by.clear()
            return self._emit(t, Send("report"))
        sig = {p: s for p, s in inputs.peer_sigmas(t).items() if p != self.own_id}
        over = [(math.inf if math.isnan(s) else s, p) for p, s in sig.items()   # NaN counts as inf
                if not s <= self.threshold]
        if not over:
            return None
        target = min(over, key=lambda a: (-a[0], a[1]))[1]                 # most uncertain, lowest id
        return self._emit(t, Send("poll", target))


class EventMac(Mac):
    """Report in the own slot when the peers' prediction of this vehicle has drifted too far."""

    name = "event"

    def __init__(self, schedule: TdmaSchedule, threshold_m: float, max_silence_s: float,
                 handover: bool = False) -> None:
        super().__init__()
        if not (threshold_m > 0):
            raise ValueError(f"event_threshold_m must be > 0, got {threshold_m!r}")
        if not (max_silence_s > 0):
            raise ValueError(f"event_max_silence_s must be > 0, got {max_silence_s!r}")
        self.schedule = schedule
        self.handover = SlotHandover(schedule) if handover else None
        self.threshold = float(threshold_m)
        self.max_silence = float(max_silence_s)
        self.triggers: Counter[str] = Counter()  # why each report went out: first / drift / silence

    def opportunity(self, t: float) -> bool:
        return self._slot_open(t)

    def on_report(self, t: float, sender: int, t_source: float) -> None:
        if self.handover is not None:
            self.handover.heard_report(sender, t_source)

    def want_send(self, t: float, inputs: MacInputs) -> Send | None:
        if not self._slot_open(t):
            return None
        return self._note_borrow(t, self._decide(t, inputs))

    def _decide(self, t: float, inputs: MacInputs) -> Send | None:
        if self.last_report is None:
            why = "first"
        elif t - self.last_report >= self.max_silence - _EPS_T * max(1.0, abs(t)):
            why = "silence"
        elif not inputs.drift_m(t) <= self.threshold:      # NaN / inf count as drifted
            why = "drift"
        else:
            return None
        self.triggers[why] += 1
        return self._emit(t, Send("report"))


def make_mac(channel, ids: Sequence[int], own_id: int, T: float, report_airtime_s: float,
             broadcast_start: float = 0.0) -> Mac:
    """The MAC of vehicle ``own_id`` for ``[channel]`` parameters ``channel`` (ChannelParams).

    ``report_airtime_s``: airtime of the largest frame a slot must hold (the report, with its
    intent block when the peers predict from intent). ``broadcast_start``: the broadcast MAC's
    first send time (:func:`broadcast_start_s`; drawn by the caller: a MAC draws nothing)."""
    kind = channel.mac
    if kind == "broadcast":
        return BroadcastMac(channel.min_interval_s, broadcast_start)
    if kind not in MACS:
        raise ValueError(f"mac must be one of {list(MACS)}, got {kind!r}")
    slot = tdma_slot_s(report_airtime_s, channel.tdma_max_range_m, channel.sound_speed_mps,
                       channel.tdma_guard_s)
    schedule = TdmaSchedule(ids, own_id, slot, T)
    schedule.check(channel.tdma_guard_s)
    if kind == "tdma":
        return TdmaMac(schedule)
    handover = channel.slot_reuse == "handover"
    if kind == "poll":
        return PollMac(schedule, own_id, channel.poll_sigma_m, handover)
    return EventMac(schedule, channel.event_threshold_m, channel.event_max_silence_s, handover)


def broadcast_start_s(channel, rng) -> float:
    """The broadcast MAC's first send time: 0 with ``broadcast_phase = "aligned"``; with "random",
    uniform in ``[0, min_interval_s)`` from ``rng`` (the caller's seeded stream
    ``("channel", "broadcast_phase", id)``)."""
    if channel.broadcast_phase == "aligned":
        return 0.0
    return float(rng.uniform(0.0, channel.min_interval_s))
