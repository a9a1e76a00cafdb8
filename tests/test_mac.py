"""Medium access schemes (comms/acoustic/mac.py): pure objects driven by simulation time."""
import math

import pytest

from comms.acoustic.mac import (
    BroadcastMac,
    EventMac,
    PollMac,
    Send,
    TdmaMac,
    TdmaSchedule,
    make_mac,
    tdma_slot_s,
)
from comms.channel import ChannelParams, SendSchedule

pytestmark = pytest.mark.unit
T = 0.2


class Inputs:
    def __init__(self, drift=0.0, sigmas=None):
        self.drift = drift
        self.sigmas = sigmas or {}
        self.asked = 0

    def drift_m(self, t):
        self.asked += 1
        return self.drift

    def peer_sigmas(self, t):
        return self.sigmas


def _samples(t_end, T=T):
    return [k * T for k in range(round(t_end / T))]


def test_tdma_cycle_for_4_vehicles_at_300_m_matches_the_hand_computation():
    # ACOUSTIC-NOTES worked examples: 32 bytes at 80 bit/s -> 3.2 + 300/1500 + 0.3 = 3.7 s, cycle 14.8 s;
    # 37 bytes at 1000 bit/s -> 0.296 + 0.2 + 0.3 = 0.796 s, cycle 3.184 s
    slot = tdma_slot_s(8 * 32 / 80, 300.0, 1500.0, 0.3)
    assert slot == pytest.approx(3.7, abs=1e-12)
    s = TdmaSchedule([0, 1, 2, 3], 2, slot, T)
    assert s.cycle_s == pytest.approx(14.8, abs=1e-12)
    assert tdma_slot_s(8 * 37 / 1000, 300.0, 1500.0, 0.3) * 4 == pytest.approx(3.184, abs=1e-12)
    # each vehicle transmits at the first sample at or after its slot start, once per cycle
    starts = {}
    for vid in range(4):
        sch = TdmaSchedule([3, 1, 0, 2], vid, slot, T)
        starts[vid] = [t for t in _samples(60.0) if sch.opportunity(t)]
    assert [round(t, 6) for t in starts[0]] == [0.0, 14.8, 29.6, 44.4, 59.2]
    assert [round(t, 6) for t in starts[1]] == [3.8, 18.6, 33.4, 48.2]      # 3.7 -> next sample 3.8
    assert [round(t, 6) for t in starts[2]] == [7.4, 22.2, 37.0, 51.8]
    assert [round(t, 6) for t in starts[3]] == [11.2, 26.0, 40.8, 55.6]     # 11.1 -> 11.2
    # frames never overlap: a frame started up to T late still ends (airtime + propagation) in its slot
    for vid, ts in starts.items():
        for t in ts:
            m = round((t - vid * slot) / s.cycle_s)
            start = m * s.cycle_s + vid * slot
            assert 0 <= t - start < T
            assert t + 3.2 + 0.2 <= start + slot + 1e-9


def test_tdma_schedule_is_a_function_of_time_only_and_checks_its_guard():
    s = TdmaSchedule([0, 1, 2, 3], 1, 0.8, T)
    assert [s.opportunity(t) for t in (0.8, 0.8, 1.0, 4.0, 4.2)] == [True, True, False, True, False]
    assert not s.opportunity(0.6)
    with pytest.raises(ValueError, match="guard"):
        s.check(0.1)
    s.check(0.3)
    with pytest.raises(ValueError):
        TdmaSchedule([0, 1], 5, 1.0, T)
    with pytest.raises(ValueError):
        tdma_slot_s(1.0, 300.0, 0.0, 0.3)


def test_broadcast_is_todays_send_schedule_bit_for_bit():
    mac = BroadcastMac(4.0)
    ref = SendSchedule(4.0)
    got, want = [], []
    for t in _samples(100.0, 0.2):
        got.append(mac.want_send(t, None) is not None)
        w = ref.due(t)
        if w:
            ref.mark(t)
        want.append(w)
    assert got == want and sum(got) == 25
    assert mac.sent["report"] == 25


def test_tdma_mac_reports_once_per_cycle():
    sch = TdmaSchedule([0, 1, 2, 3], 0, 3.7, T)
    mac = TdmaMac(sch)
    sends = [(t, mac.want_send(t, Inputs())) for t in _samples(148.0)]
    sends = [(t, s) for t, s in sends if s is not None]
    assert len(sends) == 10 and all(s == Send("report") for _, s in sends)


def test_poll_requests_the_most_uncertain_peer_and_answers_requests_in_its_slot():
    sch = TdmaSchedule([0, 1, 2, 3], 0, 1.0, T)
    mac = PollMac(sch, 0, 3.0)
    # all peers fine: silent in its slot
    assert mac.want_send(0.0, Inputs(sigmas={1: 1.0, 2: 2.9, 3: 0.5})) is None
    # two over the threshold: the larger first; never heard (inf) beats any number; ties -> lowest id
    assert mac.want_send(4.0, Inputs(sigmas={1: 3.5, 2: 7.0, 3: 0.5})) == Send("poll", 2)
    assert mac.want_send(8.0, Inputs(sigmas={1: math.inf, 2: 7.0, 3: math.inf})) == Send("poll", 1)
    # not its slot: nothing whatever the beliefs
    assert mac.want_send(9.0, Inputs(sigmas={1: math.inf})) is None
    # a request for someone else is ignored; one for us is answered at the next own slot
    mac.on_poll(9.5, requester=2, target=3)
    assert mac.want_send(12.0, Inputs()) is None
    mac.on_poll(13.0, requester=3, target=0)
    mac.on_poll(13.5, requester=1, target=0)
    assert mac.want_send(13.6, Inputs()) is None                  # not a slot start
    assert mac.want_send(16.0, Inputs(sigmas={1: math.inf})) == Send("report")   # answer beats polling
    assert mac.want_send(20.0, Inputs()) is None                  # answered once for both requesters
    assert mac.sent == {"poll": 2, "report": 1}


def test_event_reports_on_drift_or_silence_only_in_its_slot():
    sch = TdmaSchedule([0, 1], 1, 1.0, T)          # slots of vehicle 1 start at 1, 3, 5, ...
    mac = EventMac(sch, threshold_m=2.0, max_silence_s=10.0)
    inp = Inputs(drift=0.0)
    assert mac.want_send(0.0, inp) is None          # not its slot
    assert mac.want_send(1.0, inp) == Send("report")   # first report whatever the drift
    assert inp.asked == 0
    assert mac.want_send(3.0, inp) is None and inp.asked == 1   # the drift is asked only in a slot
    assert mac.want_send(3.2, Inputs(drift=5.0)) is None        # drifted, but not a slot start
    assert mac.want_send(5.0, Inputs(drift=2.5)) == Send("report")
    assert mac.want_send(7.0, Inputs(drift=math.nan)) == Send("report")   # NaN counts as drifted
    for t in (9.0, 11.0, 13.0, 15.0):
        assert mac.want_send(t, Inputs(drift=1.0)) is None
    assert mac.want_send(17.0, Inputs(drift=1.0)) == Send("report")   # 10 s of silence
    assert mac.triggers == {"first": 1, "drift": 2, "silence": 1}


def test_make_mac_from_channel_params_and_validation():
    ch = ChannelParams()
    assert isinstance(make_mac(ch, [0, 1], 0, T, 0.0), BroadcastMac)
    tdma = make_mac(ChannelParams(mac="tdma"), [0, 1, 2, 3], 3, T, 3.2)
    assert isinstance(tdma, TdmaMac) and tdma.schedule.cycle_s == pytest.approx(14.8)
    assert isinstance(make_mac(ChannelParams(mac="poll"), [0, 1], 0, T, 0.3), PollMac)
    assert isinstance(make_mac(ChannelParams(mac="event"), [0, 1], 0, T, 0.3), EventMac)
    with pytest.raises(ValueError, match="guard"):
        make_mac(ChannelParams(mac="tdma", tdma_guard_s=0.1), [0, 1], 0, T, 0.3)
    with pytest.raises(ValueError, match="mac"):
        ChannelParams(mac="aloha")
    for bad in ({"sound_speed_mps": 0.0}, {"poll_sigma_m": -1.0}, {"event_max_silence_s": math.nan}):
        with pytest.raises(ValueError):
            ChannelParams(**bad)


def test_opportunity_is_a_side_effect_free_peek():
    b = BroadcastMac(4.0)
    assert b.opportunity(0.0) and b.opportunity(0.0)
    assert b.want_send(0.0) == Send("report") and not b.opportunity(0.2) and b.opportunity(4.0)
    t = TdmaMac(TdmaSchedule([0, 1], 1, 1.0, T))
    assert [t.opportunity(x) for x in (0.0, 1.0, 1.2, 3.0)] == [False, True, False, True]
    assert t.sent == {}


def test_broadcast_phase_random_offsets_are_seeded_and_within_one_interval():
    from comms.acoustic.mac import broadcast_start_s
    from comms.channel import ChannelParams
    from config.seeding import rng
    aligned = ChannelParams(modem="psk1000")
    assert broadcast_start_s(aligned, rng(1, "channel", "broadcast_phase", 0)) == 0.0
    c = ChannelParams(modem="psk1000", broadcast_phase="random", min_interval_s=4.0)
    starts = [broadcast_start_s(c, rng(1, "channel", "broadcast_phase", v)) for v in range(4)]
    again = [broadcast_start_s(c, rng(1, "channel", "broadcast_phase", v)) for v in range(4)]
    assert starts == again and len(set(starts)) == 4 and all(0 <= s < 4.0 for s in starts)
    mac = make_mac(c, [0, 1, 2, 3], 2, 0.2, 0.1, starts[2])
    grid = [round(k * 0.2, 10) for k in range(60)]
    sent = [t for t in grid if mac.want_send(t) is not None]
    assert sent[0] >= starts[2] - 1e-9 and sent[0] - starts[2] < 0.2
    assert all(abs(b - a - 4.0) < 0.2 + 1e-9 for a, b in zip(sent, sent[1:]))
    with pytest.raises(ValueError, match="broadcast_phase"):
        ChannelParams(broadcast_phase="jittered")
