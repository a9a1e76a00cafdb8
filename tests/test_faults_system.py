"""System tests of fleet faults (issue 6): real processes over zenoh, faults injected from the
launcher's event hook (which runs as the world reports progress), results read from the logs."""
from __future__ import annotations

import json
import os
import signal
import threading
import time

import msgpack
import numpy as np
import pytest

from comms import keys
from comms.messages import Estimate, encode
from comms.monitor import member_zid
from comms.session import open_session, wait_matching
from comms.zenoh_config import build_config
from fleet_util import max_difference, trajectories
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch
from world.analysis.rundata import load_run

pytestmark = pytest.mark.system


def _pid(sup, name):
    return sup.children[name].proc.pid


def paced(sc, warp: float = 10.0):
    """Real-time mode (same trajectories as lockstep): the world's progress events (about one per
    wall second) then fall every ``warp`` simulated seconds, so a fault hooked on a simulated time
    lands mid-run even when the fleet could run a minute of simulation in a second of wall time."""
    return sc.replace_block("clock", mode="realtime", time_warp=warp)


def test_killed_vehicle_is_detected_and_the_fleet_goes_on(short_sim1, tmp_path):
    sc = paced(short_sim1.replace_block("world", t_max_s=80.0))
    killed = {}

    def hook(ev, sup):
        if ev.get("event") == "progress" and ev["t"] >= 20.0 and not killed:
            os.kill(_pid(sup, "vehicle-2"), signal.SIGKILL)
            killed.update(wall=time.time(), t=ev["t"])
        if ev.get("event") == "death":
            killed["death"] = ev

    rec = launch(sc, tmp_path / "run", quiet=True, inherit_signals=False, on_event=hook)
    assert rec["status"] == "completed" and rec["stop_reason"] == "time limit", rec
    assert rec["exit_codes"]["vehicle-2"] == -signal.SIGKILL
    assert all(rec["exit_codes"][f"vehicle-{i}"] == 0 for i in (0, 1, 3))
    death = killed["death"]
    assert death["vehicle"] == 2 and death["reason"] == "liveliness lost"
    detect_s = death["wall"] - killed["wall"]
    print(f"death detected {detect_s * 1000:.0f} ms after SIGKILL")   # a figure, not an assert
    logs = load_run(tmp_path / "run")
    # the dead vehicle's log is readable up to its death (it loses at most the tick in progress)
    dead = logs.vehicles[2].table("step")
    assert dead["t"][-1] >= killed["t"] - 1.0
    assert logs.vehicles[2].unread_bytes < 4096
    # the others run to the end and drop the dead peer from their beliefs
    t_death = death["t"]
    for vid in (0, 1, 3):
        st = logs.vehicles[vid].table("step")
        assert st["t"][-1] == pytest.approx(79.8)
        after = [p for t, p in zip(st["t"], st["peers"]) if t > t_death + 1.0]
        assert after and all(2 not in peers for peers in after)
        before = [p for t, p in zip(st["t"], st["peers"]) if 10.0 < t < killed["t"] - 1.0]
        assert all(2 in peers for peers in before)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["alive"] == [0, 1, 3] and "2" in summary["dead"]


def test_world_death_makes_every_vehicle_exit_with_its_log(short_sim1, tmp_path):
    sc = paced(short_sim1.replace_block("world", t_max_s=300.0))
    killed = {}

    def hook(ev, sup):
        if ev.get("event") == "progress" and ev["t"] >= 15.0 and not killed:
            os.kill(_pid(sup, "world"), signal.SIGKILL)
            killed.update(wall=time.time(), t=ev["t"])

    rec = launch(sc, tmp_path / "run", quiet=True, inherit_signals=False, on_event=hook)
    assert rec["exit_codes"]["world"] == -signal.SIGKILL
    exits = {n: rec["exit_times"][n] - killed["wall"] for n in rec["exit_codes"] if n != "world"}
    print("vehicle exit after world death (s):", {n: round(v, 2) for n, v in exits.items()})
    for name, code in rec["exit_codes"].items():
        if name != "world":
            assert code == 3, (name, code)             # "world died"
    logs = load_run(tmp_path / "run")
    for vid, log in logs.vehicles.items():
        ex = log.last("exit")
        assert ex is not None and ex["reason"] == "world died"   # flushed on the way out
        assert log.table("step")["t"][-1] >= killed["t"] - 1.0


def _garbage(secret: bytes) -> list[tuple[str, bytes]]:
    rng = np.random.default_rng(0)
    good = Estimate(sender=1, seq=999, t=1.0, pos=(0.0, 0.0, 10.0), vel=(1.0, 0.0), heading=0.0,
                    speed=1.0, cov=tuple(np.eye(4).ravel()), tx_pos=(0.0, 0.0))
    forged = Estimate(sender=2, seq=999, t=1.0, pos=(0.0, 0.0, 10.0), vel=(1.0, 0.0), heading=0.0,
                      speed=1.0, cov=tuple(np.eye(4).ravel()), tx_pos=(0.0, 0.0))
    body = dict(msgpack.unpackb(encode(good), raw=False)[2])
    nan_body = {**body, "pos": [float("nan"), 0.0, 10.0]}
    out = []
    for key in (keys.estimate(1), keys.TICK, keys.ack(2), keys.truth(0), keys.sensing(3)):
        out.append((key, rng.bytes(64)))                                  # random bytes
    out.append((keys.estimate(1), msgpack.packb([2, "estimate", body, None])))   # wrong version
    from comms import auth
    from comms.messages import _signed_part
    nan_tag = auth.tag(secret, _signed_part(1, "estimate", nan_body))
    out.append((keys.estimate(1), msgpack.packb([1, "estimate", nan_body, nan_tag])))  # NaN field, signed
    out.append((keys.estimate(1), b"\x00" * 100_000))                    # oversized
    out.append((keys.estimate(1), encode(good)))                          # untagged (no secret)
    out.append((keys.estimate(1), encode(good, b"wrong key")))            # mistagged
    out.append((keys.estimate(1), encode(forged, secret)))               # forged sender id
    out.append((keys.TICK, encode(good, secret)))                         # wrong type for the key
    return out


def test_garbage_on_the_fleet_keys_is_dropped_and_counted(short_sim1, tmp_path):
    secret = os.urandom(32)
    sent = threading.Event()
    garbage = _garbage(secret)

    def inject(run_dir):
        info = json.loads((run_dir / "run.json").read_text())
        # an insider: holds the secret, so it takes the run's diagnostic seat on the fleet keys
        conf = build_config(short_sim1.zenoh, role="client", endpoint=info["endpoint"],
                            run_id=info["run_id"], zid=member_zid(secret, info["run_id"], "tool", 0))
        with open_session(conf, retry_s=5.0) as s:
            pubs = {key: s.declare_publisher(key) for key, _ in garbage}
            # a publisher's first puts can be lost before it knows its subscribers (ZENOH-NOTES):
            # wait for them, as every process of the fleet does
            wait_matching(list(pubs.values()), 10.0)
            for _ in range(3):
                for key, payload in garbage:
                    pubs[key].put(payload)
        sent.set()

    threads = []

    def hook(ev, sup):
        if ev.get("event") == "progress" and ev["t"] >= 10.0 and not threads:
            th = threading.Thread(target=inject, args=(tmp_path / "run",), daemon=True)
            th.start()
            threads.append(th)

    rec = launch(paced(short_sim1), tmp_path / "run", quiet=True, inherit_signals=False, on_event=hook,
                 secret=secret)
    assert sent.is_set()
    assert rec["status"] == "completed" and set(rec["exit_codes"].values()) == {0}, rec
    logs = load_run(tmp_path / "run")
    dropped = {}
    for vid, log in logs.vehicles.items():
        for reason, n in log.last("exit")["inbox"]["dropped"].items():
            dropped[reason] = dropped.get(reason, 0) + n
    world = json.loads((tmp_path / "run" / "summary.json").read_text())["inbox"]["dropped"]
    print("dropped by the vehicles:", dropped, "by the world:", world)
    # the estimate keys reach only the world (it relays the peers' estimates inside the tick):
    # their garbage is dropped there; the tick and sensing garbage by the vehicles
    for reason in ("malformed", "version", "nonfinite", "oversize", "auth", "forged"):
        assert dropped.get(reason, 0) + world.get(reason, 0) > 0, reason
    assert dropped.get("malformed", 0) > 0 and dropped.get("type", 0) > 0
    assert sum(world.values()) > 0
    # the result is the one of a clean run with the same seed
    run_inprocess(short_sim1, tmp_path / "clean")
    assert max_difference(trajectories(tmp_path / "run"), trajectories(tmp_path / "clean")) <= 1e-9


def _spy_config(params, run_dir):
    """A client of a fleet's router with no namespace: it sees every key the router carries."""
    import zenoh
    from comms.zenoh_config import config_dict
    info = json.loads((run_dir / "run.json").read_text())
    conf = zenoh.Config()
    for key, value in config_dict(params, role="client", endpoint=info["endpoint"],
                                  run_id=info["run_id"]).items():
        if key != "namespace":
            conf.insert_json5(key, json.dumps(value))
    return conf, info


def test_two_fleets_at_once_share_nothing(short_sim1, tmp_path):
    sc_a = short_sim1.replace_block("world", t_max_s=40.0)
    sc_b = sc_a.with_seed(7)
    records, seen, spies = {}, [], []
    done = threading.Event()

    def spy(run_dir):
        conf, info = _spy_config(sc_a.zenoh, run_dir)
        with open_session(conf, retry_s=5.0) as s:
            # everything it may see (the ACL grants a non-member the monitor keys only) ...
            subs = [s.declare_subscriber("**", lambda sample: seen.append(str(sample.key_expr))),
                    s.declare_subscriber(f"auvfleet/{info['run_id']}/monitor/**",
                                         lambda sample: seen.append(str(sample.key_expr)))]
            done.wait(120)
            for sub in subs:
                sub.undeclare()

    def hook(ev, sup):
        if ev.get("event") == "started" and not spies:
            th = threading.Thread(target=spy, args=(tmp_path / "a",), daemon=True)
            th.start()
            spies.append(th)

    def run(name, sc, on_event=None):
        records[name] = launch(sc, tmp_path / name, quiet=True, inherit_signals=False, on_event=on_event)

    ta = threading.Thread(target=run, args=("a", sc_a, hook))
    tb = threading.Thread(target=run, args=("b", sc_b))
    ta.start(); tb.start(); ta.join(); tb.join()
    done.set()
    spies[0].join(10)
    for name in ("a", "b"):
        assert records[name]["status"] == "completed", records[name]
        assert set(records[name]["exit_codes"].values()) == {0}
    ia = json.loads((tmp_path / "a" / "run.json").read_text())
    ib = json.loads((tmp_path / "b" / "run.json").read_text())
    assert ia["endpoint"] != ib["endpoint"] and ia["run_id"] != ib["run_id"]
    # fleet A's router carried only fleet A's keys
    assert len(seen) > 100
    assert all(k.startswith(f"auvfleet/{ia['run_id']}/") for k in seen), {k for k in seen
                                                                          if ia["run_id"] not in k}
    # ... and of those only the monitor keys: a non-member never reaches the fleet's traffic
    assert all(k.startswith(f"auvfleet/{ia['run_id']}/monitor/") for k in seen), \
        {k for k in seen if "/monitor/" not in k}
    # each fleet gives the same result as when run alone
    run_inprocess(sc_a, tmp_path / "a-alone")
    run_inprocess(sc_b, tmp_path / "b-alone")
    assert max_difference(trajectories(tmp_path / "a"), trajectories(tmp_path / "a-alone")) <= 1e-9
    assert max_difference(trajectories(tmp_path / "b"), trajectories(tmp_path / "b-alone")) <= 1e-9
    for name in ("a", "b"):
        for vid, log in load_run(tmp_path / name).vehicles.items():
            assert log.last("exit")["inbox"]["dropped_total"] == 0


def test_frozen_vehicle_is_dropped_by_the_lease_and_the_fleet_goes_on(short_sim1, tmp_path):
    sc = paced(short_sim1.replace_block("world", t_max_s=60.0))
    frozen = {}

    def hook(ev, sup):
        if ev.get("event") == "progress" and ev["t"] >= 20.0 and not frozen:
            os.kill(_pid(sup, "vehicle-1"), signal.SIGSTOP)
            frozen.update(wall=time.time(), t=ev["t"])
        if ev.get("event") == "death":
            frozen["death"] = ev

    rec = launch(sc, tmp_path / "run", quiet=True, inherit_signals=False, on_event=hook)
    assert rec["status"] == "completed" and rec["stop_reason"] == "time limit", rec
    death = frozen["death"]
    detect_s = death["wall"] - frozen["wall"]
    print(f"frozen vehicle dropped {detect_s:.2f} s after SIGSTOP ({death['reason']})")
    assert death["vehicle"] == 1
    assert death["reason"] == "liveliness lost"                   # the lease, not the 30 s tick timeout
    assert all(rec["exit_codes"][f"vehicle-{i}"] == 0 for i in (0, 2, 3))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["alive"] == [0, 2, 3]
    # woken at shutdown, the frozen vehicle still exits through its own handler, log flushed
    assert rec["exit_codes"]["vehicle-1"] == 0
    assert load_run(tmp_path / "run").vehicles[1].last("exit") is not None
