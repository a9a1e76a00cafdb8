"""A fleet over three "hosts": Linux network namespaces joined by veth pairs into a bridge (itself in
a namespace of its own, on the private 10.231.7.0/24 that exists only inside these namespaces), each
with its own Dask worker and zenoh router; the scheduler and the client run in the first.

A 12-vehicle fleet spread over them completes and its trajectories equal the single-host in-process
run bit for bit; a vehicle SIGKILLed on the third host is detected by the world on the first; a
fourth host whose certificate comes from another CA is refused and the run says so. No process is
left behind in any namespace (checked), and the fixture removes namespaces and processes on every
exit path."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.fleet_util import max_difference, trajectories

pytest.importorskip("distributed")
pytest.importorskip("cryptography")
pytestmark = [pytest.mark.system, pytest.mark.slow]

NET = "10.231.7"
PY = sys.executable
ROOT = Path(__file__).resolve().parents[1]
FLEET_PROCS = (b"-m\0vehicle", b"-m\0world", b"world.runtime.hostrouter")


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20, check=check)


def _netns_permitted() -> str | None:
    if shutil.which("ip") is None:
        return "needs the ip command (iproute2)"
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    name = f"auvf-probe-{os.getpid()}"
    r = _ip("netns", "add", name, check=False)
    if r.returncode != 0:
        return f"network namespaces not permitted here: {r.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return None


def _pids(ns: str) -> list[int]:
    r = _ip("netns", "pids", ns, check=False)
    return [int(p) for p in r.stdout.split()]


def _cmdline(pid: int) -> bytes:
    try:
        return open(f"/proc/{pid}/cmdline", "rb").read()
    except OSError:
        return b""


class Hosts:
    def __init__(self, tag: str) -> None:
        self.switch = f"auvf-sw-{tag}"
        self.names = [f"auvf-h{i}-{tag}" for i in range(1, 5)]
        self.procs: list[subprocess.Popen] = []

    def create(self) -> None:
        _ip("netns", "add", self.switch)
        _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.switch, "link", "set", "br0", "up")
        for i, ns in enumerate(self.names, start=1):
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"p{i}", "netns", self.switch)
            _ip("-n", ns, "addr", "add", f"{NET}.{i}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", self.switch, "link", "set", f"p{i}", "master", "br0")
            _ip("-n", self.switch, "link", "set", f"p{i}", "up")

    def start(self, i: int, argv: list[str], log: Path, env: dict | None = None) -> subprocess.Popen:
        e = dict(os.environ, PYTHONPATH=str(ROOT), RUST_LOG="error", **(env or {}))
        p = subprocess.Popen(["ip", "netns", "exec", self.names[i - 1], *argv], stdout=open(log, "ab"),
                             stderr=subprocess.STDOUT, env=e, cwd=ROOT)
        self.procs.append(p)
        return p

    def fleet_leftovers(self) -> dict[str, list[str]]:
        out = {}
        for ns in self.names:
            left = [_cmdline(p).replace(b"\0", b" ").decode(errors="replace")[:120] for p in _pids(ns)
                    if any(k in _cmdline(p) for k in FLEET_PROCS)]
            if left:
                out[ns] = left
        return out

    def destroy(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        for ns in self.names:          # whatever is still in our namespaces was started by this test
            for pid in _pids(ns):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for ns in [*self.names, self.switch]:
            _ip("netns", "del", ns, check=False)


@pytest.fixture
def hosts(tmp_path):
    why = _netns_permitted()
    if why:
        pytest.skip(why)
    h = Hosts(str(os.getpid()))
    try:
        h.create()
        yield h
    finally:
        h.destroy()
        assert not any(ns in _ip("netns", "list").stdout for ns in h.names), "a namespace was left behind"


def _scenario(path: Path, t_max: float, clock: str = "") -> Path:
    rows = []
    for vid in range(12):
        r, c = divmod(vid, 4)
        rows.append(f"[[vehicles]]\nid = {vid}\nposition = [{-30.0 * r}, {30.0 * c}]\ndepth_m = 10.0\n"
                    "heading_deg = 0.0\nspeed = 0.5\n")
    path.write_text('[run]\nname = "hosts12"\nseed = 3\n\n[mission]\nwaypoint = [600.0, 45.0]\ndepth_m = 10.0\n\n'
                    + "\n".join(rows) + f"\n[world]\nt_max_s = {t_max}\nsettle_time_s = 60.0\n" + clock)
    return path


def _drive(hosts: Hosts, tmp: Path, scenario: Path, out: str, workers: int, kill: int) -> dict:
    r = subprocess.run(["ip", "netns", "exec", hosts.names[0], PY, str(ROOT / "tests" / "netns_driver.py"),
                        f"tcp://{NET}.1:8786", str(scenario), str(tmp / out), str(workers), str(kill)],
                       capture_output=True, text=True, timeout=240, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT), RUST_LOG="error"))
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    assert lines, r.stderr[-3000:]
    return json.loads(lines[-1])


def test_a_fleet_over_three_namespaces(hosts, tmp_path):
    from config.scenario import load_scenario
    from world.runtime.certs import make_certs
    from world.runtime.inprocess import run_inprocess_record
    t0 = time.monotonic()
    certs = make_certs(tmp_path / "certs", [f"{NET}.{i}" for i in range(1, 5)])
    foreign = make_certs(tmp_path / "foreign", [f"{NET}.4"])
    logs = tmp_path / "proc-logs"
    logs.mkdir()
    hosts.start(1, [PY, "-m", "distributed.cli.dask_scheduler", "--host", f"{NET}.1", "--port", "8786",
                    "--no-dashboard"], logs / "scheduler.log")
    for i in (1, 2, 3):
        hosts.start(i, [PY, "-m", "distributed.cli.dask_worker", f"tcp://{NET}.1:8786", "--host", f"{NET}.{i}",
                        "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], logs / f"worker{i}.log",
                    env={"AUVFLEET_CERTS": str(certs[f"{NET}.{i}"])})
    scenario = _scenario(tmp_path / "hosts12.toml", 20.0)

    rec = _drive(hosts, tmp_path, scenario, "full", 3, -1)
    assert rec["status"] == "completed", (rec.get("reason"), rec.get("hosts"))
    assert sorted(h["host"] for h in rec["hosts"].values()) == [f"{NET}.{i}" for i in (1, 2, 3)]
    assert all(len(h["vehicles"]) == 4 for h in rec["hosts"].values())
    ref = tmp_path / "inprocess"
    run_inprocess_record(load_scenario(scenario), ref)
    assert max_difference(trajectories(tmp_path / "full"), trajectories(ref)) == 0.0
    assert hosts.fleet_leftovers() == {}
    t_full = time.monotonic() - t0

    victim = 2           # dealt to the third worker (vehicle j on worker j % 3)
    # paced (4 simulated seconds per wall second) so that the kill lands mid-run
    paced = _scenario(tmp_path / "paced.toml", 20.0, '\n[clock]\nmode = "realtime"\ntime_warp = 4.0\n')
    rec = _drive(hosts, tmp_path, paced, "kill", 3, victim)
    assert rec["killed"], "the vehicle to kill was never found"
    deaths = {d["vehicle"]: d for d in rec["deaths"]}
    assert list(deaths) == [victim] and deaths[victim]["reason"] == "liveliness lost", rec["deaths"]
    assert deaths[victim]["exit"] == "killed by SIGKILL"
    assert float(rec["death_wall"][str(victim)]) >= rec["killed"]["wall"]
    detect_s = float(rec["death_wall"][str(victim)]) - rec["killed"]["wall"]
    host_of_victim = [h["host"] for h in rec["hosts"].values() if victim in h["vehicles"]]
    assert host_of_victim == [f"{NET}.3"]
    assert hosts.fleet_leftovers() == {}

    hosts.start(4, [PY, "-m", "distributed.cli.dask_worker", f"tcp://{NET}.1:8786", "--host", f"{NET}.4",
                    "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], logs / "worker4.log",
                env={"AUVFLEET_CERTS": str(foreign[f"{NET}.4"])})
    rec = _drive(hosts, tmp_path, _scenario(tmp_path / "short.toml", 5.0), "refused", 4, -1)
    assert rec["status"] == "failed" and f"host {NET}.4 refused" in rec["reason"], rec["reason"]
    assert hosts.fleet_leftovers() == {}
    print(f"\nmulti-host: full run + in-process ref {t_full:.1f} s; kill detected after {detect_s:.2f} s; "
          f"refused: {rec['reason']}; total {time.monotonic() - t0:.1f} s")
