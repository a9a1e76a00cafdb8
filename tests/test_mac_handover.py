"""Slot reuse (``[channel] slot_reuse = "handover"``, comms/acoustic/mac.py, issue 24).

Collision-freedom by construction over random send/loss patterns, determinism, and the rule itself:
a vehicle that reported since its previous own slot leaves its next own slot to the vehicle half a
cycle further on, which uses it only if it heard that report."""
import math

import numpy as np
import pytest

from comms.acoustic.mac import EventMac, PollMac, Send, SlotHandover, TdmaSchedule, make_mac
from comms.channel import ChannelParams

pytestmark = pytest.mark.unit
T = 0.2
SLOT = 1.0


class Inputs:
    def __init__(self, drift=0.0, sigmas=None):
        self.drift, self.sigmas = drift, sigmas or {}

    def drift_m(self, t):
        return self.drift

    def peer_sigmas(self, t):
        return self.sigmas


def _fleet(ids, kind="event", handover=True):
    out = {}
    for i in ids:
        sch = TdmaSchedule(ids, i, SLOT, T)
        out[i] = (EventMac(sch, 2.0, 30.0, handover) if kind == "event"
                  else PollMac(sch, i, 3.0, handover))
    return out


def _simulate(ids, seed, t_end=50.0, kind="event", p_need=0.5, p_loss=0.3):
    """Drive a fleet of MACs over random needs and random per-link losses; return the frames sent
    per slot (slot index -> list of (sender, kind)) and the per-vehicle count of borrowed slots."""
    rng = np.random.default_rng(seed)
    macs = _fleet(ids, kind)
    per_slot: dict[int, list] = {}
    for k in range(round(t_end / T)):
        t = k * T
        for i, mac in macs.items():
            need = rng.random() < p_need
            inp = Inputs(drift=5.0 if need else 0.0,
                         sigmas={p: (9.0 if rng.random() < p_need else 0.1) for p in ids if p != i})
            send = mac.want_send(t, inp)
            if send is None:
                continue
            per_slot.setdefault(round(t / SLOT - 0.5 + 1e-9), []).append((i, send.kind))
            for j, other in macs.items():          # each receiver hears the frame or loses it
                if j != i and rng.random() >= p_loss:
                    if send.kind == "report":
                        other.on_report(t + 0.5, i, t)
                    elif send.target == j:
                        other.on_poll(t + 0.5, i, j)
    return per_slot, {i: m.borrowed for i, m in macs.items()}


@pytest.mark.parametrize("kind", ["event", "poll"])
@pytest.mark.parametrize("ids", [[0, 1], [0, 1, 2], [0, 1, 2, 3], [2, 5, 7, 11, 13]])
def test_at_most_one_frame_per_slot_over_random_needs_and_losses(ids, kind):
    for seed in range(6):
        per_slot, borrowed = _simulate(ids, seed, kind=kind, p_loss=[0.0, 0.3, 0.9][seed % 3])
        assert all(len(v) == 1 for v in per_slot.values()), {j: v for j, v in per_slot.items() if len(v) > 1}
        # a frame in a slot comes from its owner or the owner's one beneficiary
        n = len(ids)
        for j, ((sender, _),) in per_slot.items():
            owner = j % n
            assert ids.index(sender) in (owner, (owner + n // 2) % n)
        if seed % 3 != 2:
            assert sum(borrowed.values()) > 0          # reuse happens (not a test that cannot fail)


def test_without_handover_only_owners_send_and_nothing_is_borrowed():
    ids = [0, 1, 2, 3]
    rng = np.random.default_rng(0)
    macs = _fleet(ids, handover=False)
    for k in range(round(60 / T)):
        t = k * T
        for i, mac in macs.items():
            s = mac.want_send(t, Inputs(drift=5.0 if rng.random() < 0.5 else 0.0))
            if s is not None:
                assert round(t / SLOT - 0.5 + 1e-9) % 4 == i
                for j in ids:
                    if j != i:
                        macs[j].on_report(t, i, t)
    assert all(m.borrowed == 0 for m in macs.values())


def test_decisions_are_a_pure_function_of_the_inputs():
    a = _simulate([0, 1, 2, 3], 5)
    b = _simulate([0, 1, 2, 3], 5)
    assert a == b


def test_the_rule_on_four_vehicles_by_hand():
    ids = [0, 1, 2, 3]                     # slots: 0 at 0, 4, 8; 1 at 1, 5; 2 at 2, 6, 10; 3 at 3, 7
    h0 = SlotHandover(TdmaSchedule(ids, 0, SLOT, T))
    h2 = SlotHandover(TdmaSchedule(ids, 2, SLOT, T))
    assert h2.benefactor_id == 0 and h0.benefactor_id == 2      # half a cycle on: 0 <-> 2, 1 <-> 3
    h0.sent_report(0.2)                    # vehicle 0 reports in its slot of cycle 0 (0.2 s late)
    assert not h0.own_slot_free(4.0) and h0.own_slot_free(8.0)  # silent in cycle 1 only
    assert not h2.borrowed(4.0)            # 2 did not hear it: it may not use slot 4
    h2.heard_report(0, 0.2)
    assert h2.borrowed(4.0) and not h2.borrowed(4.2) and not h2.borrowed(8.0)
    assert not h2.borrowed(0.0)
    # a decoded send time a little before its slot start (quantized) still names that slot
    h2.heard_report(0, 7.9)                # slot 8: vehicle 0's own slot of cycle 2 -> releases cycle 3
    assert h2.granted == 3 and h2.borrowed(12.0)
    h2b = SlotHandover(TdmaSchedule(ids, 2, SLOT, T))
    h2b.heard_report(0, 6.1)               # a report of 0 in slot 6 (2's slot, lent to 0) -> cycle 2
    assert h2b.granted == 2 and h2b.borrowed(8.0)
    h2b.heard_report(1, 100.0)             # not the benefactor: ignored
    assert h2b.granted == 2


def test_event_mac_uses_a_handed_slot_and_keeps_its_own_released_slot_silent():
    ids = [0, 1, 2, 3]
    m0 = EventMac(TdmaSchedule(ids, 0, SLOT, T), 2.0, 30.0, handover=True)
    m2 = EventMac(TdmaSchedule(ids, 2, SLOT, T), 2.0, 30.0, handover=True)
    assert m0.want_send(0.0, Inputs()) == Send("report")            # first
    m2.on_report(1.0, 0, 0.0)
    assert m2.want_send(2.0, Inputs()) == Send("report")            # its own first
    m0.on_report(3.0, 2, 2.0)
    assert not m0.opportunity(4.0) and m0.want_send(4.0, Inputs(drift=9.0)) is None   # released
    assert m2.opportunity(4.0) and m2.want_send(4.0, Inputs(drift=9.0)) == Send("report")
    assert m2.borrowed == 1 and m2.triggers["drift"] == 1
    # 2 reported (borrowed, in cycle 0's window of its own slots? no: slot 4 is before its slot 6)
    assert not m2.opportunity(6.0)                                   # so its slot 6 is released
    assert m0.opportunity(6.0) and m0.want_send(6.0, Inputs(drift=9.0)) == Send("report")
    assert m0.borrowed == 1


def test_poll_answers_in_a_handed_slot():
    ids = [0, 1, 2, 3]
    p1 = PollMac(TdmaSchedule(ids, 1, SLOT, T), 1, 3.0, handover=True)
    p1.on_report(3.5, 3, 3.0)              # 3 reported in its slot of cycle 0: slot 7 goes to 1
    p1.on_poll(4.5, requester=0, target=1)
    assert p1.want_send(5.0, Inputs()) == Send("report")             # own slot: the answer
    assert not p1.opportunity(9.0)                                    # its report at 5 released slot 9
    p1.on_poll(6.0, requester=2, target=1)
    assert p1.want_send(7.0, Inputs()) == Send("report")             # slot 7 (3's) was handed to 1
    assert p1.borrowed == 1 and p1.sent == {"report": 2}
    p1.on_poll(8.0, requester=2, target=1)
    assert p1.want_send(9.0, Inputs()) is None and p1.want_send(11.0, Inputs()) is None  # 3 silent: 11 not handed
    assert p1.want_send(13.0, Inputs()) == Send("report")            # answered in its next free own slot


def test_make_mac_reads_slot_reuse_and_validation_refuses_unknown_values():
    ch = ChannelParams(mac="event")
    assert ch.slot_reuse == "handover"
    assert make_mac(ch, [0, 1, 2, 3], 1, T, 1.8).handover is not None
    assert make_mac(ChannelParams(mac="event", slot_reuse="off"), [0, 1, 2, 3], 1, T, 1.8).handover is None
    assert make_mac(ChannelParams(mac="poll"), [0, 1], 1, T, 1.8).handover is not None
    assert not hasattr(make_mac(ChannelParams(mac="tdma"), [0, 1], 1, T, 1.8), "_decide")
    with pytest.raises(ValueError, match="slot_reuse"):
        ChannelParams(slot_reuse="greedy")
    assert math.isfinite(SLOT)
