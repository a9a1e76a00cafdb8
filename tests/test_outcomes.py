"""Honest outcomes (issue 10): statuses and exit codes that say what happened."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys

import pytest

from comms.runfolder import RunFolder, dumps
from config.scenario import builtin_scenario, load_scenario
from world.runtime.outcome import death_line, describe_exit, exit_code, outcome


@pytest.mark.unit
@pytest.mark.parametrize("summary, kw, status", [
    ({"stop_reason": "settled", "alive": [0, 1]}, {}, "completed"),
    ({"stop_reason": "time limit", "alive": [1]}, {}, "completed"),
    ({"stop_reason": "no vehicles alive", "alive": []}, {}, "failed"),
    ({"stop_reason": "time limit", "alive": []}, {}, "failed"),
    ({"stop_reason": None, "alive": [0], "exit_reason": "error: boom"}, {}, "failed"),
    ({}, {"error": "the world process did not start listening"}, "failed"),
    ({"stop_reason": "settled", "alive": [0]}, {"interrupted": "SIGINT"}, "interrupted (SIGINT)"),
])
def test_status_is_completed_only_at_a_stop_condition_with_someone_alive(summary, kw, status):
    got, reason = outcome(summary, **kw)
    assert got == status and reason
    assert exit_code(got) == {"completed": 0, "failed": 1}.get(got, 130)


@pytest.mark.unit
def test_death_lines_name_the_reason_and_the_exit():
    line = death_line({"vehicle": 2, "t": 20.0, "reason": "liveliness lost",
                       "exit": describe_exit(-signal.SIGKILL), "said": ""})
    assert line == "vehicle 2 died at t = 20.0 s: liveliness lost (killed by SIGKILL)"
    assert describe_exit(3) == "exit 3" and describe_exit(None) == "still running"


@pytest.mark.unit
def test_json_is_strict(tmp_path):
    folder = RunFolder(tmp_path)
    folder.write_json(folder.summary, {"min_clearance": float("inf"), "x": [float("nan"), 1.0]})
    text = folder.summary.read_text()
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text) == {"min_clearance": None, "x": [None, 1.0]}
    assert dumps({"a": float("-inf")}, indent=None) == '{"a": null}'


@pytest.mark.integration
def test_a_run_without_obstacles_writes_strict_json(tmp_path):
    from world.runtime.inprocess import run_inprocess_record
    sc = load_scenario(builtin_scenario("sim1"))
    sc = dataclasses.replace(sc, obstacles=())
    rec = run_inprocess_record(sc.replace_block("world", t_max_s=10.0), tmp_path / "run")
    assert rec["status"] == "completed" and rec["reason"] == "time limit"
    for name in ("summary.json", "run.json"):
        text = (tmp_path / "run" / name).read_text()
        assert "Infinity" not in text and "NaN" not in text
        json.loads(text)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["min_clearance"] is None


@pytest.mark.integration
@pytest.mark.slow
def test_a_vehicle_without_the_secret_refuses_to_start(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "AUVFLEET_SECRET"}
    args = [sys.executable, "-m", "vehicle", "--scenario", str(builtin_scenario("sim1")), "--id", "0",
            "--run-dir", str(tmp_path / "r"), "--endpoint", f"unixsock-stream/{tmp_path}/none.sock",
            "--run-id", "x", "--connect-timeout", "0.5"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "AUVFLEET_SECRET" in lines[0] and "insecure" in lines[0], proc.stderr
    assert not (tmp_path / "r").exists()
    # with [zenoh] insecure = true it goes on (and fails later for want of a world: exit 1)
    sc = tmp_path / "insecure.toml"
    sc.write_text(builtin_scenario("sim1").read_text() + "\n[zenoh]\ninsecure = true\n")
    args[4] = str(sc)
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 1 and "AUVFLEET_SECRET" not in proc.stderr, proc.stderr


@pytest.mark.system
def test_a_run_in_which_every_vehicle_died_fails(short_sim1, tmp_path):
    from world.runtime.launcher import launch
    killed = []

    def hook(ev, sup):
        if ev.get("event") == "progress" and ev["t"] >= 5.0 and not killed:
            for vid in short_sim1.ids:
                os.kill(sup.children[f"vehicle-{vid}"].proc.pid, signal.SIGKILL)
            killed.append(True)

    paced = short_sim1.replace_block("clock", mode="realtime", time_warp=10.0)   # the kill lands mid-run
    rec = launch(paced, tmp_path / "run", quiet=True, inherit_signals=False, on_event=hook)
    assert rec["status"] == "failed" and rec["reason"] == "no vehicles alive", rec
    assert exit_code(rec["status"]) == 1
    assert sorted(d["vehicle"] for d in rec["deaths"]) == sorted(short_sim1.ids)
    assert all(d["reason"] == "liveliness lost" and d["exit"] == "killed by SIGKILL" for d in rec["deaths"])
    on_disk = json.loads((tmp_path / "run" / "run.json").read_text())
    assert on_disk["status"] == "failed" and len(on_disk["deaths"]) == len(short_sim1.ids)
