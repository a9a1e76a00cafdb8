"""System tests: real OS processes over real zenoh sessions (issue 5).

Each test launches the world and one process per vehicle with ``world.runtime.launcher.launch`` and waits
on the processes' own events (the launcher returns when the world has ended); nothing sleeps.
"""
from __future__ import annotations

import json

import pytest

from acoustic_util import acoustic_sim1
from fleet_util import max_difference, trajectories
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch

pytestmark = pytest.mark.system


def test_zenoh_lockstep_equals_inprocess_and_repeats(short_sim1, tmp_path):
    rec_a = launch(short_sim1, tmp_path / "zenoh-a", quiet=True, inherit_signals=False)
    rec_b = launch(short_sim1, tmp_path / "zenoh-b", quiet=True, inherit_signals=False)
    run_inprocess(short_sim1, tmp_path / "inproc")
    for rec in (rec_a, rec_b):
        assert rec["status"] == "completed", rec
        assert set(rec["exit_codes"].values()) == {0}, rec["exit_codes"]
        assert rec["stop_reason"] == "time limit"
    a, b = trajectories(tmp_path / "zenoh-a"), trajectories(tmp_path / "zenoh-b")
    c = trajectories(tmp_path / "inproc")
    assert len(a[0]["t"]) == 300                       # 60 s at T = 0.2 s
    assert max_difference(a, b) == 0.0                 # two zenoh runs, same seed: identical
    assert max_difference(a, c) <= 1e-9                # zenoh lockstep == in-process
    # the vehicles really talked: estimates were received over zenoh and fed to the channel
    summary = json.loads((tmp_path / "zenoh-a" / "summary.json").read_text())
    assert summary["inbox"]["dropped_total"] == 0


def test_acoustic_zenoh_lockstep_equals_inprocess(tmp_path):
    """A physical modem (psk1000, tick = T): frames, collisions and half-duplex losses decided on the
    receivers' side give the same run over zenoh as in-process, bit for bit."""
    from world.analysis.rundata import load_run
    sc = acoustic_sim1(20.0)
    rec = launch(sc, tmp_path / "zenoh", quiet=True, inherit_signals=False)
    run_inprocess(sc, tmp_path / "inproc")
    assert rec["status"] == "completed", rec
    assert set(rec["exit_codes"].values()) == {0}, rec["exit_codes"]
    a, c = trajectories(tmp_path / "zenoh"), trajectories(tmp_path / "inproc")
    assert len(a[0]["t"]) == 100                       # 20 s at tick = T = 0.2 s
    assert max_difference(a, c) == 0.0
    rx = [{v: [(r["sender"], r["seq"], r["t"], r["reason"]) for r in pl.by_kind["rx"]]
           for v, pl in load_run(d).vehicles.items()} for d in (tmp_path / "zenoh", tmp_path / "inproc")]
    assert rx[0] == rx[1]
    reasons = {r[3] for rows in rx[0].values() for r in rows}
    assert {"ok", "collision", "half_duplex"} <= reasons


def test_different_seed_gives_a_different_run(short_sim1, tmp_path):
    run_inprocess(short_sim1, tmp_path / "s1")
    run_inprocess(short_sim1.with_seed(2), tmp_path / "s2")
    a, b = trajectories(tmp_path / "s1"), trajectories(tmp_path / "s2")
    assert max_difference(a, b) > 1e-3


def test_real_time_mode_is_paced_and_gives_the_lockstep_result(short_sim1, tmp_path):
    sc = short_sim1.replace_block("world", t_max_s=20.0)
    paced = sc.replace_block("clock", mode="realtime", time_warp=8.0)
    progress = []
    rec = launch(paced, tmp_path / "rt", quiet=True, inherit_signals=False,
                 on_event=lambda ev, _s: progress.append(ev) if ev.get("event") == "progress" else None)
    assert rec["status"] == "completed", rec
    print(f"real-time run: {progress[-1]['wall']:.2f} s wall for 20 s at warp 8 "
          f"(rtf {progress[-1]['rtf']:.2f}); the pacing itself is tested in tests/test_clock.py")
    run_inprocess(sc, tmp_path / "lockstep")
    assert max_difference(trajectories(tmp_path / "rt"), trajectories(tmp_path / "lockstep")) <= 1e-9


def test_ctrl_c_stops_the_whole_fleet_cleanly(tmp_path):
    import signal
    import subprocess
    import sys
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "world.runtime.cli", "run", "sim1", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True)
    try:
        seen = ""
        while "s sim" not in seen:               # wait for the progress bar (tqdm: "... s sim ...")
            ch = proc.stderr.read(1)
            if not ch:
                break
            seen += ch
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=30)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, rest
    rec = json.loads((out / "run.json").read_text())
    assert rec["status"].startswith("interrupted")
    assert all(code is not None for code in rec["exit_codes"].values())   # nobody left running
    logs = trajectories(out)
    assert sorted(logs) == [0, 1, 2, 3] and all(len(v["t"]) > 0 for v in logs.values())
