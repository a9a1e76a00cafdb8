"""The warm vehicle fork server (world/runtime/forkserver.py): real OS processes.

A forked vehicle behaves as ``python -m vehicle`` started on its own: same exit codes, same run-folder
files, signals reach it, and a fleet of forked vehicles gives the same trajectories, bit for bit, as a
fleet of exec'd ones."""
from __future__ import annotations

import os
import signal

import pytest
from fleet_util import max_difference, trajectories

from comms.auth import ENV_NAME, new_secret, secret_to_env
from world.runtime.forkserver import ForkedProc, ForkServer
from world.runtime.launcher import launch

pytestmark = pytest.mark.system


@pytest.fixture
def server(short_sim1, tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(short_sim1.to_toml())
    env = dict(os.environ, **{ENV_NAME: secret_to_env(new_secret())})
    srv = ForkServer.start(path, env, open(tmp_path / "server.err", "ab"))
    assert srv.wait_ready(120.0), (tmp_path / "server.err").read_text()
    yield srv, path, tmp_path
    srv.close()


def test_a_forked_child_is_python_m_vehicle(server):
    srv, path, tmp = server
    p = srv.spawn("help", ["--help"], str(tmp / "help.out"), str(tmp / "help.err"))
    assert isinstance(p, ForkedProc) and p.wait(30.0) == 0
    assert "python -m vehicle" in (tmp / "help.out").read_text()
    bad = srv.spawn("bad", ["--scenario", str(path), "--run-dir", str(tmp / "run"), "--id", "99",
                            "--endpoint", "tcp/127.0.0.1:9", "--run-id", "forktest"],
                    str(tmp / "bad.out"), str(tmp / "bad.err"))
    assert bad.wait(30.0) == 2
    assert "no vehicle with id 99" in (tmp / "bad.err").read_text()


def test_signals_reach_a_forked_child_and_its_code_is_reported(server):
    srv, path, tmp = server
    # a vehicle with no world to connect to keeps retrying: kill it
    p = srv.spawn("v0", ["--scenario", str(path), "--run-dir", str(tmp / "run"), "--id", "0",
                         "--endpoint", "tcp/127.0.0.1:9", "--run-id", "forktest", "--connect-timeout", "60"],
                  str(tmp / "v0.out"), str(tmp / "v0.err"))
    assert p.poll() is None
    assert os.getsid(p.pid) == p.pid                      # its own session, like start_new_session
    p.send_signal(signal.SIGKILL)
    assert p.wait(30.0) == -signal.SIGKILL


def test_forked_fleet_equals_execd_fleet(short_sim1, tmp_path, monkeypatch):
    sc = short_sim1.replace_block("world", t_max_s=20.0)
    seen = []

    def on_event(ev, sup):
        if ev.get("event") == "started":
            seen.extend(type(c.proc).__name__ for n, c in sup.children.items() if n != "world")
    a = launch(sc, tmp_path / "fork", quiet=True, inherit_signals=False, on_event=on_event)
    assert seen and set(seen) == {"ForkedProc"}
    monkeypatch.setenv("AUVFLEET_SPAWN", "exec")
    b = launch(sc, tmp_path / "exec", quiet=True, inherit_signals=False)
    for rec in (a, b):
        assert rec["status"] == "completed" and set(rec["exit_codes"].values()) == {0}, rec
    assert max_difference(trajectories(tmp_path / "fork"), trajectories(tmp_path / "exec")) == 0.0
