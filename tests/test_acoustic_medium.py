"""The physical medium: published formulas, propagation, collisions, half-duplex, SNR loss, reasons."""
from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from comms.acoustic import payload as P
from comms.acoustic.medium import (
    CommsFaults,
    Medium,
    ModemRx,
    band_noise_db,
    noise_psd_db,
    thorp_db_per_km,
    transmission_loss_db,
)
from comms.acoustic.modems import PRESETS, preset
from comms.channel import ChannelParams, Link

pytestmark = pytest.mark.unit

# Thorp (1967) as used by ns-3 UanPropModelThorp: alpha = 0.11 f^2/(1+f^2) + 44 f^2/(4100+f^2)
# + 2.75e-4 f^2 + 0.003 dB/km. Evaluated by hand (term by term) at the three test frequencies:
#   10 kHz: 0.108911 + 1.047619 + 0.027500 + 0.003 = 1.187030
#   25 kHz: 0.109824 + 5.820106 + 0.171875 + 0.003 = 6.104805
#   50 kHz: 0.109956 + 16.666667 + 0.687500 + 0.003 = 17.467123
THORP = {10.0: 1.187030, 25.0: 6.104805, 50.0: 17.467123}


@pytest.mark.parametrize("f", sorted(THORP))
def test_thorp_absorption_matches_the_published_formula(f):
    assert thorp_db_per_km(f) == pytest.approx(THORP[f], abs=2e-6)


@pytest.mark.parametrize("f", sorted(THORP))
def test_transmission_loss_spreading_plus_absorption(f):
    # TL = 1.5 * 10 log10(d) + d/1000 * alpha: at 1 km 45 dB + alpha, at 5 km 55.485 dB + 5 alpha
    assert transmission_loss_db(1000.0, f) == pytest.approx(45.0 + THORP[f], abs=1e-5)
    assert transmission_loss_db(5000.0, f) == pytest.approx(15 * math.log10(5000) + 5 * THORP[f], abs=1e-5)
    assert transmission_loss_db(5000.0, f) == pytest.approx(55.48455 + 5 * THORP[f], abs=1e-4)


def test_ambient_noise_is_the_urick_formula():
    # ns-3 defaults: wind 1 m/s, shipping 0; at 25 kHz the wind term dominates:
    # wind = 50 + 7.5 + 20 log10(25) - 40 log10(25.4) = 29.3 dB re uPa^2/Hz
    f = 25.0
    wind = 57.5 + 20 * math.log10(f) - 40 * math.log10(f + 0.4)
    turb = 17 - 30 * math.log10(f)
    ship = 40 - 10 + 26 * math.log10(f) - 60 * math.log10(f + 0.03)
    therm = -15 + 20 * math.log10(f)
    want = 10 * math.log10(sum(10 ** (x / 10) for x in (wind, turb, ship, therm)))
    assert noise_psd_db(f) == pytest.approx(want, abs=1e-9)
    # more wind, more noise; the band integral is close to N(f_c) + 10 log10(B) for a narrow band
    assert noise_psd_db(f, wind_mps=10.0) > noise_psd_db(f) + 5
    assert band_noise_db(25000, 500) == pytest.approx(noise_psd_db(25.0) + 10 * math.log10(500), abs=0.01)


def test_presets_and_airtime():
    assert preset("fsk80").airtime_s(32) == pytest.approx(3.2)             # 8 x 32 / 80
    assert preset("psk1000").airtime_s(37) == pytest.approx(0.296)
    assert preset("psk5000").airtime_s(256) == pytest.approx(0.4096)
    with pytest.raises(ValueError, match="at most 1"):
        preset("fsk80").airtime_s(33)                                      # refused: 2 frames
    assert preset("psk1000").n_frames(65) == 2
    assert preset("ideal").airtime_s(1000) == 0.0 and not preset("ideal").physical
    with pytest.raises(ValueError, match="unknown modem"):
        preset("fsk81")
    assert {"fsk80", "psk1000", "psk5000", "ideal"} <= set(PRESETS)


def _rx(vid=0, modem="psk1000", faults=None, loss_prob=0.0, seed=1, senders=(1, 2, 3), **ch):
    c = ChannelParams(modem=modem, loss_prob=loss_prob, **ch)
    links = {s: Link(c, seed, s, vid) for s in senders}
    return ModemRx(Medium(c), seed, vid, links, faults)


REP = P.encode_report(sender=1, seq=1, t=0.0, pos=(0, 0, 0), vel=(0, 0), heading=0, speed=0,
                      pos_cov=[[1, 0], [0, 1]], vel_var=0.01, layout="wide")   # 25 bytes: 0.2 s at 1000 bit/s


def _hear(rx, sender, t, tx, rx_pos, seq=1):
    return rx.hear(sender=sender, seq=seq, kind="report", t_send=t, payload=REP,
                   tx_pos=(*tx, 0.0), rx_pos=(*rx_pos, 0.0))


def test_propagation_delay_and_reception_interval():
    rx = _rx()
    h = _hear(rx, 1, 10.0, (0.0, 0.0), (300.0, 400.0))
    assert h.d == pytest.approx(500.0)
    assert h.t_start == pytest.approx(10.0 + 500.0 / 1500.0)
    assert h.t_end == pytest.approx(h.t_start + 0.2)
    assert rx.decide(10.4) == []                         # not ended yet: undecided
    (r,) = rx.decide(10.6)
    assert r.delivered and r.reason == "ok" and r.payload == REP


def test_collision_at_one_receiver_and_not_at_another():
    """A at x = -750 and B at x = +750 send 0.1 s apart. At R1 (midway) both arrive after 0.5 s
    and overlap ([0.5, 0.7) and [0.6, 0.8)): both lost. At R2, next to A, A's frame ends 1 s
    before B's starts: both received."""
    A, B, R1, R2 = (-750.0, 0.0), (750.0, 0.0), (0.0, 0.0), (-750.0, 10.0)
    out = {}
    for name, pos in (("R1", R1), ("R2", R2)):
        rx = _rx(range_m=2000.0)
        _hear(rx, 1, 0.0, A, pos)
        _hear(rx, 2, 0.1, B, pos)
        out[name] = {r.sender: r.reason for r in rx.decide(2.0)}
    assert out["R1"] == {1: "collision", 2: "collision"}
    assert out["R2"] == {1: "ok", 2: "ok"}


def test_interference_range_is_larger_than_the_communication_range():
    # B is beyond the communication range of R (not received) but within interference range:
    # it still destroys A's frame
    # (A from 500 m sent at 1.0 s and B from 2000 m sent at 0 both arrive over [1.333, 1.533))
    rx = _rx(range_m=1000.0, interference_range_m=3000.0)
    _hear(rx, 2, 0.0, (2000.0, 0.0), (0.0, 0.0))
    _hear(rx, 1, 1.0, (500.0, 0.0), (0.0, 0.0))
    assert {r.sender: r.reason for r in rx.decide(3.0)} == {1: "collision", 2: "range"}
    rx = _rx(range_m=1000.0, interference_range_m=1500.0)       # now B is too far to interfere
    _hear(rx, 2, 0.0, (2000.0, 0.0), (0.0, 0.0))
    _hear(rx, 1, 1.0, (500.0, 0.0), (0.0, 0.0))
    assert {r.sender: r.reason for r in rx.decide(3.0)} == {1: "ok", 2: "range"}


def test_half_duplex_loses_what_arrives_while_transmitting():
    rx = _rx()
    _hear(rx, 1, 0.0, (750.0, 0.0), (0.0, 0.0))     # arrives [0.5, 0.7)
    assert rx.transmit(0.6, 25) == pytest.approx(0.2)  # own frame [0.6, 0.8)
    assert rx.busy(0.7) and not rx.busy(0.8)
    with pytest.raises(ValueError, match="busy"):
        rx.transmit(0.7, 25)
    _hear(rx, 2, 1.0, (750.0, 0.0), (0.0, 0.0))     # arrives [1.5, 1.7): modem idle again
    assert {r.sender: r.reason for r in rx.decide(2.0)} == {1: "half_duplex", 2: "ok"}
    # back to back is not an overlap (half-open intervals)
    rx = _rx()
    _hear(rx, 1, 0.0, (750.0, 0.0), (0.0, 0.0))     # [0.5, 0.7)
    rx.transmit(0.7, 25)
    assert rx.decide(1.0)[0].reason == "ok"


def test_snr_loss_grows_with_range():
    m = Medium(ChannelParams(modem="fsk80", range_m=1e5, interference_range_m=1e5, report_layout="wide"))
    ds = [500.0 * 1.25 ** i for i in range(20)]                       # 0.5 .. 35 km
    snr = [m.snr_db(d) for d in ds]
    per = [m.per(s, 25) for s in snr]
    assert all(a > b for a, b in itertools.pairwise(snr))                   # SNR falls with range
    assert all(a <= b for a, b in itertools.pairwise(per))                  # PER never falls
    assert per[0] < 1e-12 and per[-1] > 1 - 1e-9
    mt = Medium(ChannelParams(modem="fsk80", per_model="threshold", range_m=1e5, interference_range_m=1e5, report_layout="wide"))
    assert mt.per(8.0, 25) == 0.0 and mt.per(7.99, 25) == 1.0


def test_every_drop_counted_by_reason():
    faults = CommsFaults(outages=((0, False, True, 100.0, 110.0),),
                         partitions=((frozenset({0}), frozenset({3}), 0.0, 1e9),))
    rx = _rx(faults=faults, loss_prob=1.0, range_m=1500.0, senders=(1, 2, 3))
    near = (300.0, 0.0)
    _hear(rx, 3, 10.0, near, (0, 0))                       # partition
    _hear(rx, 1, 100.0, near, (0, 0))                      # rx outage
    _hear(rx, 1, 200.0, (1600.0, 0.0), (0, 0))             # range
    _hear(rx, 1, 300.0, near, (0, 0))                      # collision with 2
    _hear(rx, 2, 300.0, (0.0, 300.0), (0, 0))
    _hear(rx, 1, 400.0, near, (0, 0))                      # half duplex
    rx.transmit(400.1, 25)
    _hear(rx, 1, 500.0, near, (0, 0))                      # overlay loss (loss_prob = 1)
    got = [r.reason for r in rx.decide(1000.0)]
    assert got == ["partition", "outage", "range", "collision", "collision", "half_duplex", "loss"]
    assert rx.drop_counts() == {"1->0": {"collision": 1, "half_duplex": 1, "loss": 1, "outage": 1,
                                         "range": 1},
                                "2->0": {"collision": 1}, "3->0": {"partition": 1}}
    # the SNR reason: far away with a weak source
    m = Medium(ChannelParams(modem="fsk80", range_m=1e5, interference_range_m=1e5, report_layout="wide"),
               dataclasses.replace(preset("fsk80"), source_level_db=120.0))
    rx = ModemRx(m, 1, 0, {})
    for i in range(50):
        rx.hear(sender=1, seq=i + 1, kind="report", t_send=10.0 * i, payload=REP,
                tx_pos=(20000.0, 0, 0), rx_pos=(0, 0, 0))
    assert {r.reason for r in rx.decide(1e4)} == {"snr"}


def test_fixed_draws_per_frame_make_outcomes_reproducible():
    def outcomes(extra_collision):
        rx = _rx(modem="fsk80", range_m=1e5, interference_range_m=1e5, report_layout="wide")
        res = []
        for i in range(40):
            rx.hear(sender=1, seq=i + 1, kind="report", t_send=10.0 * i, payload=REP,
                    tx_pos=(14250.0, 0, 0), rx_pos=(0, 0, 0))
            if extra_collision and i == 5:
                rx.hear(sender=2, seq=1, kind="report", t_send=10.0 * i, payload=REP,
                        tx_pos=(14250.0, 10.0, 0), rx_pos=(0, 0, 0))
            res += [(r.sender, r.seq, r.reason) for r in rx.decide(10.0 * i + 9.9)]
        return [o for o in res if o[0] == 1 and o[1] != 6]
    a, b = outcomes(False), outcomes(False)
    assert a == b and {"ok", "snr"} <= {o[2] for o in a}    # PER is between 0 and 1 at 14.25 km
    assert outcomes(True) == a        # another link's frames do not shift this link's draws
