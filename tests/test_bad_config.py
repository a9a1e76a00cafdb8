"""A bad scenario file: one clear line naming the file, the key and the problem; exit code 2;
nothing started (issue 6)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from config.scenario import builtin_scenario
from world.runtime.cli import main

SIM1 = builtin_scenario("sim1").read_text()

CASES = {
    "unknown_key": (SIM1.replace("[world]", "[world]\nsettle_tme_s = 3.0"), "world.settle_tme_s",
                    "unknown"),
    "wrong_type": (SIM1.replace('name = "sim1"', 'name = 12'), "run.name", "str"),
    "obstacle_on_waypoint": (SIM1 + '\n[[obstacles]]\nkind = "circle"\ncenter = [600.0, 15.0]\n'
                             'radius = 5.0\n', "obstacles[2]", "way-point"),
    "negative_time_step": (SIM1 + "\n[clock]\ntick_s = -1.0\n", "clock", "tick_s"),
    "unknown_section": (SIM1 + "\n[gudiance]\nf = 3.0\n", "gudiance", "guidance"),
    "not_toml": ("[run\nname=", "", "TOML"),
    "bad_channel": (SIM1 + "\n[channel]\nloss_prob = 1.5\n", "channel", "loss_prob"),
    "bad_slot_reuse": (SIM1 + '\n[channel]\nslot_reuse = "greedy"\n', "channel", "slot_reuse"),
    "bad_escape_mode": (SIM1 + '\n[escape]\nmode = "bug2"\n', "escape", "mode"),
    "bad_escape_stall": (SIM1 + "\n[escape]\nstall_s = 0.0\n", "escape", "stall_s"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario_is_refused_with_one_clear_line(case, tmp_path, capsys):
    text, key, problem = CASES[case]
    bad = tmp_path / f"{case}.toml"
    bad.write_text(text)
    out = tmp_path / "run"
    assert main(["run", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert str(bad) in line and key in line and problem.lower() in line.lower(), line
    assert "Traceback" not in err
    assert not out.exists()          # nothing started, no run folder


def test_the_command_line_process_refuses_with_exit_2_too(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(CASES["unknown_key"][0])
    proc = subprocess.run([sys.executable, "-m", "world.runtime.cli", "run", str(bad), "--out",
                           str(tmp_path / "run")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "run").exists()


def test_vehicle_process_refuses_a_bad_scenario_too(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SIM1.replace("[world]", "[world]\nnope = 1"))
    proc = subprocess.run([sys.executable, "-m", "vehicle", "--scenario", str(bad), "--id", "0",
                           "--run-dir", str(tmp_path / "r"), "--endpoint", "unixsock-stream//tmp/x",
                           "--run-id", "x"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "world.nope" in proc.stderr
    assert not (tmp_path / "r").exists()


def test_a_run_folder_with_logs_is_not_reused(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "logs").mkdir(parents=True)
    (out / "logs" / "world.msgpack").write_bytes(b"")
    assert main(["run", "sim1", "--out", str(out), "--quiet"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["world.msgpack"]
