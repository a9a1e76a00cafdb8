"""The fixed-point acoustic payload: byte sizes, round trip within the quantization, saturation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.acoustic import payload as P

pytestmark = pytest.mark.unit


def report(**kw):
    base = {"sender": 3, "seq": 17, "t": 123.4, "pos": (512.345, -77.129, 10.2), "vel": (1.2345, -0.5678),
            "heading": -2.5, "speed": 1.5, "pos_cov": [[4.0, 1.0], [1.0, 2.25]], "vel_var": 0.01}
    base.update(kw)
    return base


def test_sizes_fit_the_modem_frames():
    assert P.frame_bytes("report") == 25 == len(P.encode_report(**report()))
    intent = {"u_c": 1.4, "psi_c": 0.3, "r_c": -0.02, "parking": True}
    assert P.frame_bytes("report", intent=True) == 31 == len(P.encode_report(**report(intent=intent)))
    assert P.frame_bytes("poll") == 5 == len(P.encode_poll(requester=1, target=2, t=10.0))
    assert P.frame_bytes("report", intent=True) <= 32         # one fsk80 frame, even with intent


def test_report_round_trip_within_resolution():
    r = report()
    d = P.decode_report(P.encode_report(**r), t_now=130.0)
    assert d["kind"] == "report" and d["sender"] == 3 and d["seq16"] == 17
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
