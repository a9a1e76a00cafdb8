"""The fixed-point acoustic payload: byte sizes, round trip within the quantization, saturation,
for both report layouts (compact: bit-packed, the default; wide: byte-aligned)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.acoustic import payload as P

pytestmark = pytest.mark.unit


def report(**kw):
    base = {"sender": 3, "seq": 17, "t": 123.4, "pos": (512.345, -77.129, 10.2), "vel": (1.2345, -0.5678),
            "heading": -2.5, "speed": 1.5, "pos_cov": [[4.0, 1.0], [1.0, 2.25]], "vel_var": 0.01,
            "layout": "wide"}
    base.update(kw)
    return base


def compact(**kw):
    return report(**{"layout": "compact", **kw})


def test_sizes_fit_the_modem_frames():
    assert P.frame_bytes("report", layout="wide") == 25 == len(P.encode_report(**report()))
    intent = {"u_c": 1.4, "psi_c": 0.3, "r_c": -0.02, "parking": True}
    assert P.frame_bytes("report", intent=True, layout="wide") == 31 == len(P.encode_report(**report(intent=intent)))
    assert P.frame_bytes("poll") == 5 == len(P.encode_poll(requester=1, target=2, t=10.0))
    assert P.frame_bytes("report", intent=True, layout="wide") <= 32   # one fsk80 frame, even with intent
    # the compact layout (the default): 15 bytes, 18 with intent
    assert P.frame_bytes("report") == 15 == len(P.encode_report(**compact()))
    assert P.frame_bytes("report", intent=True) == 18 == len(P.encode_report(**compact(intent=intent)))
    with pytest.raises(P.PayloadError):
        P.frame_bytes("report", layout="tiny")


def test_compact_round_trip_within_resolution():
    r = compact(t=1000.35, pos=(-512.345, 7077.129, 10.2), seq=300)
    d = P.decode_report(P.encode_report(**r), t_now=1003.0, ref_xy=(-480.0, 7010.0))
    assert (d["kind"], d["layout"], d["sender"]) == ("report", "compact", 3)
    assert P.unwrap_seq(d["seq_mod"], 299, d["seq_wrap"]) == 300
    assert d["t"] == pytest.approx(1000.35, abs=P.T_RES / 2 + 1e-9)
    for a, b in zip(d["pos"][:2], r["pos"][:2]):
        assert abs(a - b) <= P.C_POS_RES / 2 + 1e-9
    assert abs(d["pos"][2] - 10.2) <= P.Z_RES / 2
    for a, b in zip(d["vel"], r["vel"]):
        assert abs(a - b) <= P.VEL_RES / 2 + 1e-12
    # heading and speed are not sent: course and speed over ground from the velocity
    assert d["speed"] == pytest.approx(np.hypot(*d["vel"]))
    assert d["heading"] == pytest.approx(np.arctan2(d["vel"][1], d["vel"][0]))
    # the position covariance becomes an isotropic bound: never smaller than the true one
    state, cov = P.peer_state_cov(d)
    C = np.array(r["pos_cov"])
    lam_max = np.linalg.eigvalsh(C)[-1]
    assert np.all(np.linalg.eigvalsh(cov[:2, :2] - C) >= -1e-12)
    assert cov[0, 0] <= lam_max * 10 ** (2 / P.C_SIGMA_STEPS_PER_DECADE) * (1 + 1e-12)
    assert d["sigma_v"] >= 0.1 and cov[2, 2] >= 0.01


@pytest.mark.parametrize("dx", [-6000.0, -10.0, 0.0, 3.3, 6000.0])
def test_compact_position_unwraps_against_the_receiver(dx):
    """Positions are sent modulo 13107.2 m: exact for any receiver within 6.5 km, wherever the
    fleet is (here 40 km from the origin, with negative coordinates)."""
    peer = (40123.45, -39876.54, 5.0)
    data = P.encode_report(**compact(pos=peer))
    d = P.decode(data, t_now=130.0, ref_xy=(peer[0] + dx, peer[1] - dx))
    assert d["pos"][0] == pytest.approx(peer[0], abs=0.05 + 1e-9)
    assert d["pos"][1] == pytest.approx(peer[1], abs=0.05 + 1e-9)
    far = P.decode(data, t_now=130.0, ref_xy=(peer[0] + 7000.0, peer[1]))   # beyond the window: aliased
    assert abs(far["pos"][0] - peer[0]) > 13000.0


def test_compact_intent_and_saturation():
    intent = {"u_c": 1.4, "psi_c": 3.0, "r_c": -0.0123, "parking": True}
    d = P.decode(P.encode_report(**compact(intent=intent)))
    assert d["intent"]["parking"] is True
    assert abs(d["intent"]["u_c"] - 1.4) <= P.C_UC_RES / 2 + 1e-12
    assert abs(d["intent"]["psi_c"] - 3.0) <= np.pi / 1024 + 1e-12
    assert abs(d["intent"]["r_c"] + 0.0123) <= P.C_RC_RES / 2 + 1e-12
    s = P.decode(P.encode_report(**compact(vel=(9.0, -9.0), pos_cov=[[1e12, 0], [0, 0]], vel_var=0.0,
                                           intent={"u_c": -5.0, "psi_c": 0.0, "r_c": 1.0, "parking": False})))
    assert s["vel"] == pytest.approx((2.047, -2.048))                       # saturates, never wraps
    assert s["sigma_x"] == pytest.approx(P.sigma_value(63, 12, -2))         # top code
    assert s["sigma_v"] == pytest.approx(0.01)                              # bottom code
    assert s["intent"]["u_c"] == pytest.approx(-512 * P.C_UC_RES) and s["intent"]["r_c"] == pytest.approx(0.127)
    assert s["intent"]["parking"] is False


def test_report_round_trip_within_resolution():
    r = report()
    d = P.decode_report(P.encode_report(**r), t_now=130.0)
    assert d["kind"] == "report" and d["sender"] == 3 and d["seq_mod"] == 17 and d["layout"] == "wide"
    assert d["t"] == pytest.approx(123.4, abs=P.T_RES / 2 + 1e-9)
    for a, b in zip(d["pos"][:2], r["pos"][:2]):
        assert abs(a - b) <= P.POS_RES / 2 + 1e-9
    assert abs(d["pos"][2] - 10.2) <= P.Z_RES / 2
    for a, b in zip(d["vel"], r["vel"]):
        assert abs(a - b) <= P.VEL_RES / 2 + 1e-12
    assert abs(d["heading"] - (-2.5)) <= math.pi / 65536 + 1e-12
    assert abs(d["speed"] - 1.5) <= P.VEL_RES / 2
    # sigmas are rounded UP, by less than one 7.5 % log step
    for got, true in ((d["sigma_x"], 2.0), (d["sigma_y"], 1.5), (d["sigma_v"], 0.1)):
        assert true <= got <= true * 10 ** (1 / 32) * (1 + 1e-12)
    assert abs(d["rho"] - 1.0 / 3.0) <= 0.5 / 127 + 1e-12
    assert d["intent"] is None
    state, cov = P.peer_state_cov(d)
    assert state.shape == (4,) and cov.shape == (4, 4)
    assert np.all(np.linalg.eigvalsh(cov) > 0)                # positive definite


def test_intent_round_trip_and_parking_flag():
    intent = {"u_c": 1.4, "psi_c": 3.0, "r_c": -0.0123, "parking": True}
    d = P.decode(P.encode_report(**report(intent=intent)))
    assert d["intent"]["parking"] is True
    assert abs(d["intent"]["u_c"] - 1.4) <= P.VEL_RES / 2
    assert abs(d["intent"]["psi_c"] - 3.0) <= math.pi / 65536
    assert abs(d["intent"]["r_c"] + 0.0123) <= P.RATE_RES / 2
    d2 = P.decode(P.encode_report(**report(intent={**intent, "parking": False})))
    assert d2["intent"]["parking"] is False


def test_poll_round_trip():
    d = P.decode(P.encode_poll(requester=7, target=250, t=4000.0), t_now=4001.0)
    assert (d["kind"], d["requester"], d["target"]) == ("poll", 7, 250)
    assert d["t"] == pytest.approx(4000.0)


def test_saturation_not_wrap():
    d = P.decode_report(P.encode_report(**report(pos=(1e6, -1e6, 500.0), vel=(99.0, -99.0),
                                                 speed=-50.0, pos_cov=[[1e12, 0], [0, 0]],
                                                 vel_var=0.0)))
    assert d["pos"][0] == pytest.approx((2**23 - 1) * P.POS_RES)
    assert d["pos"][1] == pytest.approx(-(2**23) * P.POS_RES)
    assert d["pos"][2] == pytest.approx(255 * P.Z_RES)
    assert d["vel"] == pytest.approx((32.767, -32.768))
    assert d["speed"] == pytest.approx(-32.768)
    assert d["sigma_x"] == pytest.approx(P.sigma_value(255)) and d["sigma_y"] == pytest.approx(1e-3)


def test_time_and_seq_unwrap():
    t = 5000.0                                          # beyond the 3276.8 s window
    d = P.decode_report(P.encode_report(**report(t=t)), t_now=t + 0.4)
    assert d["t"] == pytest.approx(t) and d["t_mod"] == pytest.approx(t - P.T_WRAP)
    assert P.unwrap_seq(3, 65534) == 65539
    assert P.unwrap_seq(5, None) == 5 and P.unwrap_seq(0, None) == 65536
    assert P.unwrap_seq(70000 % 65536, 69999) == 70000
    # compact: an 819.2 s time window and an 8-bit sequence number
    dc = P.decode_report(P.encode_report(**compact(t=t, seq=1000)), t_now=t + 3.3)
    assert dc["t"] == pytest.approx(t) and dc["t_mod"] == pytest.approx(t - 6 * P.C_T_WRAP)
    assert P.unwrap_seq(dc["seq_mod"], 999, dc["seq_wrap"]) == 1000


def test_bad_input_is_refused():
    with pytest.raises(P.PayloadError):
        P.encode_report(**report(sender=256))
    with pytest.raises(P.PayloadError):
        P.encode_report(**report(pos=(float("nan"), 0.0, 0.0)))
    with pytest.raises(P.PayloadError):
        P.decode(b"")
    with pytest.raises(P.PayloadError):
        P.decode(bytes([0x41]) + bytes(10))               # a report of the wrong length
    with pytest.raises(P.PayloadError):
        P.decode(bytes([0xC1, 0, 0]))                     # unknown kind 3


def test_channel_refuses_a_range_the_compact_positions_cannot_hold():
    from comms.channel import ChannelParams
    assert ChannelParams(modem="fsk80").report_layout == "compact"
    with pytest.raises(ValueError, match="too long for the compact report"):
        ChannelParams(modem="fsk80", range_m=7000.0)
    ChannelParams(modem="fsk80", range_m=7000.0, interference_range_m=8000.0, report_layout="wide")
    ChannelParams(modem="ideal", range_m=7000.0, interference_range_m=8000.0)   # no acoustic payload
    with pytest.raises(ValueError, match="report_layout"):
        ChannelParams(modem="fsk80", report_layout="tiny")
