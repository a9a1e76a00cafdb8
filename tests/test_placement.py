"""``auvfleet run --cluster``: one fleet placed over the workers of a Dask LocalCluster on loopback
(world/runtime/placement.py): the world on worker 0, a host router per other worker linked with mTLS,
vehicles dealt over the workers; the trajectories equal the in-process run bit for bit, the run
folder comes back whole, and a host without the fleet's certificate is refused in one line."""
from __future__ import annotations

import pytest

from tests.fleet_util import max_difference, trajectories
from world.runtime.placement import deal

pytest.importorskip("distributed")
pytest.importorskip("cryptography")


@pytest.mark.unit
def test_vehicles_are_dealt_round_robin():
    assert deal([0, 1, 2, 3, 4], 3) == [[0, 3], [1, 4], [2]]
    assert deal([7], 2) == [[7], []]


@pytest.fixture(scope="module")
def local_cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=3, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=40) as cluster:
        yield cluster


@pytest.mark.system
@pytest.mark.slow
def test_a_fleet_over_three_workers_equals_the_in_process_run(tmp_path, local_cluster):
    import auvfleet
    from world.runtime.certs import make_certs
    from world.runtime.placement import run_on_cluster
    certs = make_certs(tmp_path / "certs", ["127.0.0.1"])["127.0.0.1"]
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 6.0}})
    rec = run_on_cluster(sc, tmp_path / "c", local_cluster.scheduler_address, certs=str(certs), quiet=True)
    assert rec["status"] == "completed", rec
    assert rec["mode"] == "cluster" and len(rec["hosts"]) == 3
    assert sorted(v for h in rec["hosts"].values() for v in h["vehicles"]) == sorted(sc.ids)
    assert rec["deaths"] == [] and all(code == 0 for code in rec["exit_codes"].values()), rec["exit_codes"]
    assert {"world", "router-1", "router-2"} <= set(rec["exit_codes"])
    assert auvfleet.run(sc, out=tmp_path / "i").status == "completed"
    assert max_difference(trajectories(tmp_path / "c"), trajectories(tmp_path / "i")) == 0.0


@pytest.mark.system
@pytest.mark.slow
def test_a_host_without_the_fleets_certificate_is_refused(tmp_path, local_cluster):
    import auvfleet
    from world.runtime.certs import make_certs
    from world.runtime.placement import run_on_cluster
    certs = make_certs(tmp_path / "certs", ["127.0.0.1"])["127.0.0.1"]
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 4.0}})
    # the folder exists but holds no certificate: every host refuses to start without one
    rec = run_on_cluster(sc, tmp_path / "none", local_cluster.scheduler_address, certs=str(tmp_path), quiet=True)
    assert rec["status"] == "failed" and "no fleet certificate" in rec["reason"], rec
    assert certs.is_dir()


def _pids_with(*needles: bytes) -> list[int]:
    import os
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                argv = open(f"/proc/{d}/cmdline", "rb").read()
            except OSError:
                continue
            if all(n in argv for n in needles):
                out.append(int(d))
    return out


@pytest.mark.system
@pytest.mark.slow
@pytest.mark.parametrize("victim", ["router", "worker"])
def test_a_router_or_worker_lost_mid_run_fails_the_run_in_one_line(tmp_path, local_cluster, victim):
    """SIGKILL the router of host 1 (or the Dask worker process that holds it) once the fleet ticks:
    the run fails with one line naming it, and none of that run's processes is left."""
    import json
    import os
    import signal

    import auvfleet
    from world.runtime.certs import make_certs
    from world.runtime.placement import run_on_cluster
    certs = make_certs(tmp_path / "certs", ["127.0.0.1"])["127.0.0.1"]
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 40.0},
                                                   "clock": {"mode": "realtime", "time_warp": 4.0}})
    out = tmp_path / "c"
    killed: list[int] = []

    def on_event(ev):
        if killed or ev.get("event") != "progress" or ev["t"] < 3.0:
            return
        run_id = json.loads((out / "run.json").read_text())["run_id"].encode()
        routers = _pids_with(b"world.runtime.hostrouter", run_id, b"--index\x001\x00")
        assert len(routers) == 1
        pid = routers[0]
        if victim == "worker":
            pid = int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])   # its parent
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)
    rec = run_on_cluster(sc, out, local_cluster.scheduler_address, certs=str(certs), quiet=True, on_event=on_event)
    assert killed
    assert rec["status"] == "failed", rec
    if victim == "router":
        assert rec["reason"] == "the router of host 127.0.0.1 died (killed by SIGKILL) with vehicles running"
    else:
        assert "was lost mid-run" in rec["reason"] and "Dask worker" in rec["reason"], rec["reason"]
    assert _pids_with(rec["run_id"].encode()) == []


@pytest.mark.system
@pytest.mark.slow
def test_a_vehicle_that_ends_before_the_start_fails_the_run_in_one_line(tmp_path, local_cluster):
    """Vehicle 1 (on the second worker) is SIGKILLed as soon as its process exists, before it could
    join: the run fails with one line naming it (from its host, not the world's join timeout)."""
    import os
    import signal
    import threading
    import time

    import auvfleet
    from world.runtime.certs import make_certs
    from world.runtime.placement import run_on_cluster
    certs = make_certs(tmp_path / "certs", ["127.0.0.1"])["127.0.0.1"]
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 6.0}})
    out = tmp_path / "c"
    killed: list[int] = []

    def killer():
        deadline = time.monotonic() + 120
        while not killed and time.monotonic() < deadline:
            try:
                import json
                run_id = json.loads((out / "run.json").read_text())["run_id"].encode()
            except (OSError, ValueError):
                time.sleep(0.01)
                continue
            pids = _pids_with(b"-m\x00vehicle\x00", run_id, b"--id\x001\x00")
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            time.sleep(0.005)
    th = threading.Thread(target=killer, daemon=True)
    th.start()
    rec = run_on_cluster(sc, out, local_cluster.scheduler_address, certs=str(certs), quiet=True)
    th.join(5)
    assert killed
    assert rec["status"] == "failed"
    assert rec["reason"].startswith("vehicle-1 on host 127.0.0.1 ended before the start (killed by SIGKILL)"), rec
    assert _pids_with(rec["run_id"].encode()) == []
