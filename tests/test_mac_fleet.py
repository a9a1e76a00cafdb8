"""The MACs driving a fleet (in-process, physical fsk80 modem): schedules, polls, events."""
from __future__ import annotations

import math

import pytest

from comms.runlog import load_log, vehicle_log_path
from world.runtime.inprocess import run_inprocess

pytestmark = pytest.mark.integration


def _run(short_sim1, tmp_path, t_max=32.0, **channel):
    sc = short_sim1.replace_block("world", t_max_s=t_max).replace_block("clock", tick_s=0.2)
    sc = sc.replace_block("channel", modem="fsk80", **channel)
    run_inprocess(sc, tmp_path)
    return {vid: load_log(vehicle_log_path(tmp_path, vid)) for vid in sc.ids}


def _kind(log, kind):
    return log.by_kind.get(kind, [])


def test_tdma_fleet_transmits_in_its_slots_without_collisions(short_sim1, tmp_path):
    logs = _run(short_sim1, tmp_path, mac="tdma")
    slot = 8 * 15 / 80 + 300 / 1500 + 0.3            # 15-byte compact report at 80 bit/s: 2.0 s slot, 8 s cycle
    for vid, log in logs.items():
        tx = [r["t"] for r in _kind(log, "tx")]
        starts = [s for s in (vid * slot + k * 4 * slot for k in range(4)) if s < 32.0 - 0.2]
        assert len(tx) == len(starts) >= 2
        for t, s in zip(tx, starts):
            assert 0 <= t - s < 0.2 + 1e-9
        rx = _kind(log, "rx")
        assert rx and all(r["reason"] == "ok" for r in rx), {r["reason"] for r in rx}
        assert {r["sender"] for r in rx} == set(logs) - {vid}


def test_poll_fleet_requests_and_answers(short_sim1, tmp_path):
    t_max, T = 40.0, 0.2
    logs = _run(short_sim1, tmp_path, t_max=t_max, mac="poll")
    polls = [(vid, r["target"], r["t"]) for vid, log in logs.items() for r in _kind(log, "tx")
             if r["frame"] == "poll"]
    reports = {vid: [r["t"] for r in _kind(log, "tx") if r["frame"] == "report"] for vid, log in logs.items()}
    assert polls
    slot = 8 * 15 / 80 + 300 / 1500 + 0.3            # 2.0 s (15-byte compact report, 80 bit/s), 8 s cycle
    ids = sorted(logs)
    cycle = len(ids) * slot

    def next_opportunity(vid, t):
        """The first sample at or after the start of vid's first slot that is not before t."""
        m = 0
        while True:
            start = m * cycle + ids.index(vid) * slot
            first = math.ceil(start / T - 1e-9) * T
            if first >= t - 1e-9:
                return first
            m += 1

    # every request heard by its target is answered by a report in the target's next slot
    checked = 0
    for vid, log in logs.items():
        heard = [r for r in _kind(log, "rx") if r.get("frame") == "poll" and r["delivered"]]
        for r in heard:
            req = next(p for p in polls if p[0] == r["sender"] and abs(p[2] - r["t_send"]) < 1e-9)
            if req[1] != vid:
                continue                           # a request for another vehicle: not this one's to answer
            answer = next_opportunity(vid, r["t"])
            if answer >= t_max - 1e-9:
                continue                           # the run ends before the target's next slot
            assert any(abs(t - answer) < 1e-9 for t in reports[vid]), (vid, r["t"], answer, reports[vid])
            checked += 1
    heard_for_target = sum(1 for vid, log in logs.items() for r in _kind(log, "rx")
                           if r.get("frame") == "poll" and r["delivered"]
                           and next(p for p in polls if p[0] == r["sender"]
                                    and abs(p[2] - r["t_send"]) < 1e-9)[1] == vid)
    print(f"{len(polls)} polls sent, {heard_for_target} heard by their target, {checked} answers checked")
    assert checked >= 3 and checked >= heard_for_target - len(ids)   # at most one per vehicle cut by the end


@pytest.mark.slow
def test_event_fleet_sends_fewer_reports_than_tdma(short_sim1, tmp_path):
    tdma = _run(short_sim1, tmp_path / "tdma", t_max=60.0, mac="tdma")
    event = _run(short_sim1, tmp_path / "event", t_max=60.0, mac="event", event_threshold_m=3.0)
    n_tdma = sum(len(_kind(log, "tx")) for log in tdma.values())
    n_event = sum(len(_kind(log, "tx")) for log in event.values())
    assert 4 <= n_event < n_tdma
    for log in event.values():
        end = _kind(log, "end")[-1]
        assert end["mac"] == "event" and end["mac_triggers"].get("first") == 1


@pytest.mark.system
@pytest.mark.slow
def test_poll_and_intent_zenoh_lockstep_equals_inprocess(short_sim1, tmp_path):
    """Poll requests, answers and intent blocks cross real processes over zenoh and give the
    in-process run bit for bit (psk1000: short slots, so 20 s hold several poll rounds)."""
    from fleet_util import max_difference, trajectories
    from world.analysis.rundata import load_run
    from world.runtime.launcher import launch
    sc = short_sim1.replace_block("world", t_max_s=20.0).replace_block("clock", tick_s=0.2)
    sc = sc.replace_block("channel", modem="psk1000", mac="poll").replace_block("peers", predictor="intent")
    rec = launch(sc, tmp_path / "zenoh", quiet=True, inherit_signals=False)
    run_inprocess(sc, tmp_path / "inproc")
    assert rec["status"] == "completed", rec
    a, c = trajectories(tmp_path / "zenoh"), trajectories(tmp_path / "inproc")
    assert max_difference(a, c) == 0.0
    tx = [{v: [(r["t"], r["frame"], r.get("target")) for r in pl.by_kind["tx"]]
           for v, pl in load_run(d).vehicles.items()} for d in (tmp_path / "zenoh", tmp_path / "inproc")]
    assert tx[0] == tx[1]
    kinds = {f for rows in tx[0].values() for _, f, _ in rows}
    assert kinds == {"poll", "report"}


@pytest.mark.slow
def test_sim1_holds_its_formation_over_fsk80_with_tdma_and_intent(tmp_path):
    """Issue 12's target cell, seed 1: the whole of Simulation 1 over the slowest modem (80 bit/s,
    compact 18-byte reports, a 9.2 s TDMA cycle) ends in formation at the way-point (success: the
    sim1 criteria, final formation error < 0.15 f, no collision)."""
    from config.scenario import builtin_scenario, load_scenario
    from world.analysis.metrics import compute_metrics
    sc = load_scenario(builtin_scenario("sim1")).replace_block("clock", tick_s=0.2)
    sc = sc.replace_block("channel", modem="fsk80", mac="tdma").replace_block("peers", predictor="intent")
    sc = sc.replace_block("logging", step_every=5)
    run_inprocess(sc, tmp_path)
    m = compute_metrics(tmp_path)["scalars"]
    assert m["n_alive_end"] == 4 and m["collisions"] == 0
    assert m["messages_delivered"] == m["messages_sent"] > 0
    assert m["formation_error_final"] < 0.15 and m["success"]


@pytest.mark.slow
@pytest.mark.parametrize("mac", ["event", "poll"])
def test_slot_handover_fleet_reuses_slots_without_collisions(short_sim1, tmp_path, mac):
    """slot_reuse = "handover" (the default) over fsk80: some frames go out in a slot handed over by
    its owner, every frame lies in its owner's or the owner's beneficiary's slot, and no frame is
    lost to a collision or to half-duplex (the physical medium decides)."""
    logs = _run(short_sim1, tmp_path, t_max=60.0, mac=mac, event_threshold_m=1.0)
    slot = 8 * 15 / 80 + 300 / 1500 + 0.3            # compact 15-byte report: 2.0 s slot, 8 s cycle
    ids = sorted(logs)
    borrowed = 0
    for vid, log in logs.items():
        for r in _kind(log, "tx"):
            j = int((r["t"] + 1e-9) // slot)            # the slot the frame starts in
            owner = ids[j % 4]
            assert vid in (owner, ids[(ids.index(owner) + 2) % 4]), (vid, r["t"])
            borrowed += vid != owner
        reasons = {r["reason"] for r in _kind(log, "rx")}
        assert not reasons & {"collision", "half_duplex"}, reasons
        end = _kind(log, "end")[-1]
        assert end["mac"] == mac
    assert borrowed > 0 and borrowed == sum(_kind(log, "end")[-1]["mac_borrowed"] for log in logs.values())
