"""The physical medium inside the fleet (in-process): timing on the sample grid, reasons, faults,
quantized payloads, load-time checks."""
from __future__ import annotations

import math

import pytest
from acoustic_util import acoustic_sim1

from comms.acoustic import payload as P
from comms.acoustic.modems import preset
from config.scenario import FaultSpec, parse_scenario
from config.schema import ConfigError
from world.analysis.metrics import analyze
from world.analysis.rundata import load_run
from world.runtime.inprocess import run_inprocess

pytestmark = pytest.mark.integration
C = 1500.0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    part = FaultSpec(kind="partition", groups=((0, 2), (1, 3)), start_s=12.0, duration_s=4.0)
    rx_out = FaultSpec(kind="modem_outage", vehicle=2, direction="rx", start_s=20.0, duration_s=2.0)
    sc = acoustic_sim1(30.0, faults=(part, rx_out))
    out = tmp_path_factory.mktemp("acoustic")
    run_inprocess(sc, out)
    return sc, out, load_run(out)


def test_receptions_are_decided_at_the_first_sample_after_their_physical_end(run):
    sc, _, logs = run
    T, air = sc.guidance.T, preset("psk1000").airtime_s(P.frame_bytes("report"))
    n = 0
    for pl in logs.vehicles.values():
        for r in pl.by_kind["rx"]:
            assert r["t_start"] == pytest.approx(r["t_send"] + r["d"] / C, abs=1e-12)
            assert r["t_end"] == pytest.approx(r["t_start"] + air, abs=1e-12)
            # the first sample at or after the end, but not before the frame is heard (next tick)
            first = max(math.ceil(r["t_end"] / T - 1e-9) * T, r["t_send"] + T)
            assert r["t"] == pytest.approx(first, abs=1e-9)
            assert r["t"] - r["t_end"] < T                 # no latency beyond the sample grid
            n += 1
    assert n > 80


def test_reasons_counted_per_link_and_faults_applied(run):
    sc, out, logs = run
    seen = {}
    for vid, pl in logs.vehicles.items():
        end = pl.last("end")
        counted = {}
        for r in pl.by_kind["rx"]:
            counted.setdefault(f"{r['sender']}->{vid}", {}).setdefault(r["reason"], 0)
            counted[f"{r['sender']}->{vid}"][r["reason"]] += 1
            seen.setdefault(r["reason"], []).append((r["sender"], vid, r["t_send"], r["t_start"]))
        assert end["drops"] == counted
    assert {"ok", "collision", "half_duplex", "partition", "outage"} <= set(seen)
    for s, r, t, _ in seen["partition"]:
        assert 12.0 <= t < 16.0 and ({s, r} in ({0, 1}, {0, 3}, {2, 1}, {2, 3}))
    for s, r, _, t0 in seen["outage"]:
        assert r == 2 and 20.0 - 1.0 < t0 < 22.0
    # vehicles 2 and 3 transmit at the same samples: they collide at 0 and 1 whenever both are heard
    assert all(s in (2, 3) and r in (0, 1) for s, r, _, _ in seen["collision"])
    m = analyze(out).metrics
    med = m["comms"]["medium"]
    assert med["drops_by_reason"]["collision"] == len(seen["collision"])
    assert 0.0 < med["channel_utilization"] < 1.0
    assert med["messages_per_vehicle_minute"] == pytest.approx(
        sum(len(pl.by_kind["tx"]) for pl in logs.vehicles.values()) / (4 * m["scalars"]["t_end_s"] / 60))
    assert med["decision_lag_max_s"] < sc.guidance.T


def test_peers_get_the_quantized_report(run):
    """Vehicle 2's belief of vehicle 0, right after each report it decodes, is exactly what that
    report's QUANTIZED values predict (the payload rebuilt from vehicle 0's logged estimate at the
    send time, decoded as vehicle 2 decodes it, through a fresh peer table), and its age is counted
    from the quantized send time: not the sender's exact estimate."""
    import numpy as np

    from vehicle.agent import ground_velocity
    from vehicle.guidance.params import GuidanceParams
    from vehicle.peers import Limits, PeerTable
    from vehicle.state import PSI, U, X, Y, Z
    sc, _, logs = run
    steps0 = {round(s["t"], 6): s for s in logs.vehicles[0].by_kind["step"]}
    steps2 = {round(s["t"], 6): s for s in logs.vehicles[2].by_kind["step"]}
    rx = [r for r in logs.vehicles[2].by_kind["rx"] if r["sender"] == 0 and r["delivered"]
          and r.get("frame") == "report"]
    assert rx and all(r["nbytes"] == P.frame_bytes("report") for r in rx)
    g: GuidanceParams = sc.guidance
    checked, worst_exact = 0, 0.0
    for r in rx:
        s0, s2 = steps0[round(r["t_send"], 6)], steps2[round(r["t"], 6)]
        xh = np.asarray(s0["xhat"], float)
        pd = np.asarray(s0["Pdiag"], float)
        data = P.encode_report(sender=0, seq=1, t=r["t_send"], pos=(xh[X], xh[Y], xh[Z]),
                               vel=ground_velocity(xh), heading=float(xh[PSI]), speed=float(xh[U]),
                               pos_cov=[[pd[X], s0["Pxy"]], [s0["Pxy"], pd[Y]]], vel_var=1.0,
                               layout=sc.channel.report_layout)
        dec = P.decode_report(data, t_now=r["t"], ref_xy=np.asarray(s2["xhat"], float)[X:Y + 1])
        state, cov = P.peer_state_cov(dec)
        table = PeerTable(2, sc.peers, limits=Limits(udot_max=g.udot_max, r_max=g.r_max))
        table.receive(peer=0, seq=1, t_source=dec["t"], state=state, cov=cov, t_now=r["t"])
        i = list(s2["peers"]).index(0)
        assert np.allclose(s2["peer_pos"][i], table.positions()[0], rtol=0, atol=1e-9), (r["t"], s2["peer_pos"][i])
        assert s2["peer_age"][i] == pytest.approx(r["t"] - dec["t"], abs=1e-9)
        # ... and those are the quantized values, not the sender's estimate
        assert abs(dec["t"] / P.T_RES - round(dec["t"] / P.T_RES)) < 1e-6
        assert np.max(np.abs(np.asarray(dec["pos"][:2]) - xh[X:Y + 1])) <= P.C_POS_RES / 2 + 1e-9
        exact = xh[X:Y + 1] + ground_velocity(xh) * (r["t"] - r["t_send"])
        worst_exact = max(worst_exact, float(np.max(np.abs(np.asarray(s2["peer_pos"][i]) - exact))))
        checked += 1
    assert checked == len(rx) >= 2
    assert worst_exact > 1e-6         # the exact estimate would not have passed: quantization shows


def test_physical_modem_needs_tick_equal_to_T():
    sc = acoustic_sim1(10.0)
    doc = {**sc.to_dict()}
    doc["clock"] = {**doc["clock"], "tick_s": 1.0}
    with pytest.raises(ConfigError, match="tick_s = guidance.T"):
        parse_scenario(doc)
    doc["channel"] = {**doc["channel"], "modem": "ideal"}
    parse_scenario(doc)                                   # the ideal modem keeps the 1 s tick


def test_comms_fault_specs_are_validated():
    with pytest.raises(ValueError, match="two non-empty, disjoint"):
        FaultSpec(kind="partition", groups=((0, 1), (1, 2)))
    with pytest.raises(ValueError, match="direction"):
        FaultSpec(kind="modem_outage", direction="up")
    with pytest.raises(ValueError, match="kind must be"):
        FaultSpec(kind="sonar")
    assert FaultSpec().kind == "sensor" and math.isclose(FaultSpec().duration_s, 120.0)


def test_comms_faults_also_act_on_the_ideal_modem(tmp_path):
    import dataclasses

    from config.scenario import builtin_scenario, load_scenario
    sc = load_scenario(builtin_scenario("sim1")).replace_block("world", t_max_s=20.0)
    sc = dataclasses.replace(sc, faults=(
        FaultSpec(kind="partition", groups=((0, 1), (2, 3)), start_s=0.0, duration_s=10.0),
        FaultSpec(kind="modem_outage", vehicle=3, direction="tx", start_s=0.0, duration_s=20.0)))
    run_inprocess(sc, tmp_path)
    logs = load_run(tmp_path)
    assert logs.vehicles[3].last("end")["counts"]["tx"] == 0          # vehicle 3 never sent
    assert all(r["sender"] != 3 for pl in logs.vehicles.values() for r in pl.by_kind.get("rx", []))
    for vid, pl in logs.vehicles.items():
        for r in pl.by_kind["rx"]:
            across = ({r["sender"], vid} & {0, 1}) and ({r["sender"], vid} & {2, 3})
            if across and r["t_send"] < 10.0:
                assert r["reason"] == "partition"
            else:
                assert r["reason"] == "ok"
    assert any(r["reason"] == "partition" for r in logs.vehicles[2].by_kind["rx"])
    assert any(r["reason"] == "ok" and r["sender"] == 0 for r in logs.vehicles[2].by_kind["rx"])
