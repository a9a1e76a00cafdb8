"""Junk from inside the fleet (issue 25, item 5): one fleet MEMBER (vehicle 1, holding the run secret
and its member id) publishes, besides its normal traffic, malformed, mistyped, oversized,
NaN-carrying and replayed messages and messages claiming another sender, on every fleet key,
during a real zenoh run (vehicle/member_junk.py, switched on by a test-only environment variable).

No process crashes; every trajectory, the injector's included, equals the run without the junk
bit for bit; and every process's drop counters equal, reason by reason, what it was sent (the
injector logs each batch; who receives a key is fixed by the protocol: estimate, truth, ack and
telemetry keys reach the world, the tick key every vehicle, a sensing key its vehicle)."""
from __future__ import annotations

import json
import os
from collections import Counter

import pytest

from fleet_util import max_difference, trajectories
from vehicle import member_junk
from world.analysis.rundata import load_run
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch

pytestmark = [pytest.mark.system, pytest.mark.slow]

INJECTOR = 1
REASONS = {"malformed", "version", "nonfinite", "type", "oversize", "auth", "forged", "replayed"}


def test_the_injection_is_off_unless_a_test_sets_it():
    assert not member_junk.enabled_for(1, {})
    assert not member_junk.enabled_for(1, {member_junk.JUNK_ENV: ""})
    assert not member_junk.enabled_for(1, {member_junk.JUNK_ENV: "2"})
    assert member_junk.enabled_for(1, {member_junk.JUNK_ENV: "1"})


def test_junk_from_a_member_changes_nothing_and_every_drop_is_counted(short_sim1, tmp_path, monkeypatch):
    sc = short_sim1.replace_block("world", t_max_s=40.0)
    monkeypatch.setenv(member_junk.JUNK_ENV, str(INJECTOR))
    rec = launch(sc, tmp_path / "run", quiet=True, inherit_signals=False, secret=os.urandom(32))
    monkeypatch.delenv(member_junk.JUNK_ENV)
    assert rec["status"] == "completed" and set(rec["exit_codes"].values()) == {0}, rec

    logs = load_run(tmp_path / "run")
    batches = logs.vehicles[INJECTOR].by_kind.get("junk", [])
    assert len(batches) >= 4, len(batches)
    expected: dict[str, Counter] = {"world": Counter(), **{f"vehicle-{i}": Counter() for i in sc.ids}}
    families, reasons = set(), set()
    for b in batches:
        for key, reason in b["items"]:
            families.add(key.split("/")[1])
            reasons.add(reason)
            for proc in member_junk.receivers(key, sc.ids):
                expected[proc][reason] += 1
    # the junk covered every fleet key family and every kind of junk the issue names
    assert families == {"estimate", "truth", "ack", "telemetry", "tick", "sensing"}
    assert reasons == REASONS
    actual = {"world": Counter(json.loads((tmp_path / "run" / "summary.json").read_text())["inbox"]["dropped"])}
    for vid, log in logs.vehicles.items():
        actual[f"vehicle-{vid}"] = Counter(log.last("exit")["inbox"]["dropped"])
    print("drops per process and reason (sent = counted):")
    for proc in sorted(expected):
        print(f"  {proc}: {dict(sorted(actual[proc].items()))}")
    assert actual == expected

    # the same run without the junk, bit for bit (the in-process runner is the lockstep's twin)
    run_inprocess(sc, tmp_path / "clean")
    assert max_difference(trajectories(tmp_path / "run"), trajectories(tmp_path / "clean")) == 0.0
