"""``auvfleet run SCENARIO --cluster tcp://SCHEDULER:8786``: one fleet placed over the workers of a Dask
cluster, as long-running processes, joined by zenoh routers linked with mutual TLS.

Placement: worker 0 (the first in address order) is the world's host: the world process is that
host's zenoh router and listens on ``tls/<worker's IP>:<free port>``. Every other worker ``i`` is a
host with its own router (:mod:`world.runtime.hostrouter`) that listens on ``tls/127.0.0.1`` for the
host's vehicles and links to the world's router over TCP with mTLS. Vehicles are dealt round-robin
over the workers (vehicle ``j`` of the scenario on worker ``j % W``) and connect to their own host's
router. One Dask task per worker supervises that host's processes until the run ends; the world's
endpoint and its events (progress, deaths) travel through Dask (a ``Variable`` and a ``Queue``); the
run folders of every host are packed into the tasks' results and unpacked into the client's run
folder (always shipped: a shared file system is not assumed).

Certificates: each worker finds its host's folder (``ca.pem``, ``host.pem``, ``host.key``, from
``auvfleet certs``) in its ``AUVFLEET_CERTS`` environment variable, else in ``--certs DIR`` (the same
path on every host, or ``DIR/<worker's IP>``). Private keys never travel. The run secret travels in
the task's arguments: use a ``tls://`` Dask scheduler where the cluster's network is not trusted.

Honest outcomes (each one line in the record's ``error``/``hosts`` and ``run.json``; status ``failed``,
exit 1): a host whose router is refused by the world's (wrong certificate) or cannot link; a vehicle
that cannot reach its router (ends before the start); a router that dies mid-run; a Dask worker lost
mid-run. Every child is started with ``PR_SET_PDEATHSIG`` so a killed worker takes its processes
with it; an aborted run stops every host's processes.
"""
from __future__ import annotations

import ctypes
import dataclasses
import io
import os
import queue
import shutil
import signal
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from comms.runfolder import RunFolder
from world.runtime.outcome import death_lines, outcome
from world.runtime.supervisor import Child, Supervisor

POLL_S = 0.2
LINK_BUDGET_S = 30.0       # a host router must link to the world within this
ENV_CERTS = "AUVFLEET_CERTS"


def _pdeathsig() -> None:   # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except OSError:
        pass


def _host_of(address: str) -> str:
    return address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")


def deal(ids, workers: int) -> list[list[int]]:
    """Vehicle ids per worker: vehicle j of the scenario on worker j % workers."""
    out: list[list[int]] = [[] for _ in range(workers)]
    for j, vid in enumerate(ids):
        out[j % workers].append(int(vid))
    return out


def _cert_folder(hint: str | None, host: str) -> Path:
    from world.runtime.certs import CertsError
    env = os.environ.get(ENV_CERTS)
    if env:
        return Path(env)
    if hint:
        p = Path(hint)
        return p / host if (p / host).is_dir() else p
    raise CertsError(f"host {host}: no certificate folder ({ENV_CERTS} unset on the worker and no --certs)")


def _host_scenario(scenario_toml: str, folder: Path, host: str, certs_hint: str | None):
    """The scenario as this host runs it: its [zenoh] section with the host's TLS files."""
    from config.scenario import load_scenario
    from world.runtime.certs import host_files
    ca, cert, key = host_files(_cert_folder(certs_hint, host))
    src = folder / "cluster-scenario.toml"
    src.write_text(scenario_toml)
    sc = load_scenario(src)
    sc = sc.replace_block("zenoh", transport="tcp", host=host, allow_remote=True, tls_root_ca=ca, tls_cert=cert,
                          tls_key=key, mtls=True, port=0, socket_dir="", endpoint="", run_id="")
    path = RunFolder(folder).scenario
    path.write_text(sc.to_toml())
    src.unlink()
    return sc, path


class _Supervisor(Supervisor):
    """A Supervisor whose children die with the Dask worker (PR_SET_PDEATHSIG)."""

    def start(self, name: str, argv: list[str], *, read_events: bool = False) -> Child:
        folder = RunFolder(self.run_dir)
        folder.make()
        err = open(folder.stderr(name), "ab")
        out = subprocess.PIPE if read_events else open(folder.stdout(name), "ab")
        proc = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=self.env,
                                cwd=os.getcwd(), start_new_session=True, preexec_fn=_pdeathsig)
        child = Child(name, proc, time.time())
        self.children[name] = child
        if read_events:
            threading.Thread(target=self._read_events, args=(name, proc), daemon=True).start()
        return child


def _pack(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        logs = RunFolder(folder).logs
        if logs.is_dir():
            tar.add(logs, arcname="logs")
        summary = RunFolder(folder).summary
        if summary.exists():
            tar.add(summary, arcname=summary.name)
    return buf.getvalue()


def _unpack(data: bytes, run_dir: Path) -> None:
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(run_dir, filter="data")


def _names(run_id: str) -> dict[str, str]:
    return {k: f"auvfleet-{run_id}-{k}" for k in ("world", "events", "abort", "started")}


def _early_exit(sup, folder: Path, host: str, skip: str) -> str | None:
    """One line for a vehicle of this host that ended before the fleet's start (a start-up failure)."""
    from world.runtime.outcome import describe_exit
    sup.poll()
    for name, c in sup.children.items():
        if name != skip and name.startswith("vehicle-") and c.returncode is not None:
            said = RunFolder(folder).last_line(RunFolder(folder).stderr(name))
            return (f"{name} on host {host} ended before the start ({describe_exit(c.returncode)})"
                    + (f": {said}" if said else ""))
    return None


def _env(secret_hex: str) -> dict:
    from comms.auth import ENV_NAME
    env = dict(os.environ)
    env[ENV_NAME] = secret_hex
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RUST_LOG", "error")
    return env


def _my_host() -> tuple[str, str]:
    from distributed import get_worker
    addr = get_worker().address
    return addr, _host_of(addr)


def _result(host: str, addr: str, sup, folder: Path, error: str | None, **extra) -> dict:
    sup.poll()
    f = RunFolder(folder)
    names = list(sup.children)
    return {"host": host, "worker": addr, "error": error,
            "exit_codes": {n: c.returncode for n, c in sup.children.items()},
            "exit_times": {n: c.ended for n, c in sup.children.items()},
            "said": {n: f.last_line(f.stderr(n)) for n in names},
            "archive": _pack(folder), **extra}


def world_task(scenario_toml: str, run_id: str, secret_hex: str, vids: list[int], routers: int,
               certs_hint: str | None, join_s: float) -> dict:
    """Worker 0: the world (its host's router) and this host's vehicles."""
    from distributed import Event, Queue, Variable

    from world.runtime.launcher import warm_kernels
    names = _names(run_id)
    addr, host = _my_host()
    folder = Path(tempfile.mkdtemp(prefix=f"auvfleet-{run_id}-"))
    RunFolder(folder).make()
    events, abort = Queue(names["events"]), Event(names["abort"])
    sup = _Supervisor(folder, _env(secret_hex))
    error: str | None = None
    endpoint: str | None = None
    try:
        try:
            sc, resolved = _host_scenario(scenario_toml, folder, host, certs_hint)
        except ValueError as exc:
            Variable(names["world"]).set("refused")
            return _result(host, addr, sup, folder, f"host {host}: {exc}")
        from comms.zenoh_config import endpoint_for_run
        endpoint = endpoint_for_run(sc.zenoh, folder, run_id)
        common = ["--scenario", str(resolved), "--run-dir", str(folder), "--run-id", run_id]
        if vids:
            warm_kernels(sc)
        world = sup.start("world", [sys.executable, "-m", "world", *common, "--endpoint", endpoint,
                                    "--join-timeout", str(join_s), "--routers", str(routers)], read_events=True)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and world.proc.poll() is None:
            try:
                if sup.events.get(timeout=POLL_S).get("event") == "listening":
                    break
            except queue.Empty:
                continue
        else:
            Variable(names["world"]).set("refused")
            return _result(host, addr, sup, folder, f"host {host}: the world did not start listening")
        Variable(names["world"]).set(endpoint)
        for vid in vids:
            sup.start_vehicle(f"vehicle-{vid}", [*common, "--id", str(vid), "--endpoint", endpoint])
        started = False
        while world.proc.poll() is None:
            try:
                ev = sup.events.get(timeout=POLL_S)
                if ev.get("event") in ("progress", "started", "death", "end"):
                    ev["host"] = host
                    events.put(ev)
                if ev.get("event") == "started":
                    started = True
                    Variable(names["started"]).set(1)
            except queue.Empty:
                pass
            if not started:
                error = _early_exit(sup, folder, host, "world")
                if error:
                    break
            if abort.is_set():
                error = "aborted"
                break
        while not sup.events.empty():
            ev = sup.events.get()
            if ev.get("event") in ("death", "end"):
                events.put(ev)
        if not sup.wait_all(10.0):
            sup.stop_all()
    except Exception as exc:
        error = f"host {host}: {type(exc).__name__}: {exc}"
    finally:
        sup.stop_all()
    try:
        return _result(host, addr, sup, folder, error, endpoint=endpoint)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def host_task(scenario_toml: str, run_id: str, secret_hex: str, index: int, vids: list[int], routers: int,
              certs_hint: str | None) -> dict:
    """Worker ``index`` >= 1: this host's router, linked to the world's, and this host's vehicles."""
    from distributed import Event, Variable

    from comms.zenoh_config import _free_tcp_port
    from world.runtime.launcher import warm_kernels
    from world.runtime.outcome import describe_exit
    names = _names(run_id)
    addr, host = _my_host()
    folder = Path(tempfile.mkdtemp(prefix=f"auvfleet-{run_id}-"))
    RunFolder(folder).make()
    abort = Event(names["abort"])
    sup = _Supervisor(folder, _env(secret_hex))
    error: str | None = None
    rname = f"router-{index}"
    try:
        try:
            sc, resolved = _host_scenario(scenario_toml, folder, host, certs_hint)
        except ValueError as exc:
            return _result(host, addr, sup, folder, f"host {host}: {exc}")
        if vids:
            warm_kernels(sc)
        world_ep = Variable(names["world"]).get(timeout=f"{LINK_BUDGET_S + 60}s")
        if world_ep == "refused":
            return _result(host, addr, sup, folder, None)
        listen = f"tls/127.0.0.1:{_free_tcp_port('127.0.0.1')}"
        router = sup.start(rname, [sys.executable, "-m", "world.runtime.hostrouter", "--scenario", str(resolved),
                                   "--run-id", run_id, "--listen", listen, "--connect", world_ep,
                                   "--index", str(index), "--routers", str(routers)], read_events=True)
        deadline = time.monotonic() + LINK_BUDGET_S
        linked = False
        while not linked and time.monotonic() < deadline and router.proc.poll() is None:
            try:
                linked = sup.events.get(timeout=POLL_S).get("event") == "linked"
            except queue.Empty:
                continue
        if not linked:
            sup.poll()
            said = RunFolder(folder).last_line(RunFolder(folder).stderr(rname))
            return _result(host, addr, sup, folder,
                           f"host {host} refused: its router could not join the fleet" + (f" ({said})" if said else ""))
        common = ["--scenario", str(resolved), "--run-dir", str(folder), "--run-id", run_id]
        for vid in vids:
            sup.start_vehicle(f"vehicle-{vid}", [*common, "--id", str(vid), "--endpoint", listen])
        started = False
        while True:
            sup.poll()
            if not started:
                try:
                    started = Variable(names["started"]).get(timeout=0.01) == 1
                except Exception:
                    error = _early_exit(sup, folder, host, rname)
                    if error:
                        break
            vehicles = [c for n, c in sup.children.items() if n != rname]
            if all(c.returncode is not None for c in vehicles):
                break
            if router.returncode not in (None, 0):   # 0: it left because the world's token went (run over)
                error = f"the router of host {host} died ({describe_exit(router.returncode)}) with vehicles running"
                break
            if router.returncode == 0:
                if not sup.wait_all(10.0):           # the vehicles follow their world out by themselves
                    error = f"host {host}: vehicles still running 10 s after the world ended"
                break
            if abort.is_set():
                error = "aborted"
                break
            time.sleep(POLL_S)
    except Exception as exc:
        error = f"host {host}: {type(exc).__name__}: {exc}"
    finally:
        sup.stop_all()
    try:
        return _result(host, addr, sup, folder, error)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@dataclasses.dataclass
class _Slot:
    index: int
    worker: str
    vids: list[int]
    future: Any = None
    result: dict | None = None


def run_on_cluster(scenario, run_dir: Path, cluster: str, *, certs: str | None = None, quiet: bool = False,
                   on_event=None, join_timeout_s: float = 120.0, connect_timeout_s: float = 30.0) -> dict:
    """Run ``scenario`` over the workers of the Dask scheduler at ``cluster``; returns the run record
    (written to run.json), with the same fields as a local run plus ``hosts``."""
    from comms.auth import new_secret, secret_to_env
    from world.runtime.cluster import ClusterUnavailable, _import_distributed
    from world.runtime.launcher import Progress, prepare_run_dir
    distributed = _import_distributed()
    run_dir = Path(run_dir)
    t0 = time.monotonic()
    try:
        client = distributed.Client(cluster, timeout=f"{connect_timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise ClusterUnavailable(f"cannot reach the Dask scheduler at {cluster}: "
                                 f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    run_id = uuid.uuid4().hex[:12]
    secret_hex = secret_to_env(new_secret())
    names = _names(run_id)
    progress = None if quiet else Progress()
    status: dict[str, Any] = {}
    slots: list[_Slot] = []
    world_end: dict | None = None
    deaths_wall: dict[int, float] = {}
    try:
        workers = sorted(client.scheduler_info()["workers"])
        if not workers:
            raise RuntimeError(f"the Dask scheduler at {cluster} has no workers")
        per = deal(scenario.ids, len(workers))
        slots = [_Slot(i, w, per[i]) for i, w in enumerate(workers)]
        prepare_run_dir(scenario, run_dir, run_id, {
            "mode": "cluster", "cluster": cluster,
            "placement": {w: {"host": _host_of(w), "role": "world" if i == 0 else f"router-{i}", "vehicles": per[i]}
                          for i, w in enumerate(workers)}})
        toml = scenario.to_toml()
        events, abort = distributed.Queue(names["events"], client=client), distributed.Event(names["abort"], client=client)
        routers = len(workers) - 1
        for s in slots:
            if s.index == 0:
                s.future = client.submit(world_task, toml, run_id, secret_hex, s.vids, routers, certs, join_timeout_s,
                                         workers=[s.worker], allow_other_workers=False, pure=False,
                                         key=f"auvfleet-world-{run_id}")
            else:
                s.future = client.submit(host_task, toml, run_id, secret_hex, s.index, s.vids, routers, certs,
                                         workers=[s.worker], allow_other_workers=False, pure=False,
                                         key=f"auvfleet-host{s.index}-{run_id}")
        while True:
            n = events.qsize()
            batch = events.get(batch=n) if n else []
            if not batch:
                time.sleep(POLL_S)
            for ev in batch:
                if on_event is not None:
                    on_event(ev)
                kind = ev.get("event")
                if kind == "progress" and progress:
                    progress.show(ev, scenario.world.t_max_s, len(scenario.vehicles))
                elif kind == "death":
                    deaths_wall[int(ev["vehicle"])] = float(ev.get("wall", time.time()))
                elif kind == "end":
                    world_end = ev
            alive = set(client.scheduler_info()["workers"])
            for s in slots:
                if s.result is None and s.future.done():
                    try:
                        s.result = s.future.result()
                    except Exception as exc:
                        s.result = {"host": _host_of(s.worker), "worker": s.worker, "archive": None,
                                    "error": f"worker {s.worker} failed: {type(exc).__name__}: {exc}"}
                elif s.result is None and s.worker not in alive:
                    s.result = {"host": _host_of(s.worker), "worker": s.worker, "archive": None,
                                "error": f"the Dask worker {s.worker} (host {_host_of(s.worker)}, vehicles "
                                         f"{s.vids}) was lost mid-run; its logs are lost with it"}
                    client.cancel([s.future])
                if s.result is not None and s.result.get("error") and not abort.is_set():
                    if s.result["error"] != "aborted":
                        status.setdefault("error", s.result["error"])
                    abort.set()
            if all(s.result is not None for s in slots):
                break
        n = events.qsize()
        for ev in events.get(batch=n) if n else []:     # the last events (the world's end)
            if ev.get("event") == "end":
                world_end = ev
    except KeyboardInterrupt:
        status["interrupted"] = "SIGINT"
    except Exception as exc:
        status.setdefault("error", str(exc) if isinstance(exc, RuntimeError) else f"{type(exc).__name__}: {exc}")
    finally:
        if progress:
            progress.done()
        try:
            distributed.Event(names["abort"], client=client).set()
            for s in slots:
                if s.result is None and s.future is not None:
                    try:
                        s.result = s.future.result(timeout=30)
                    except Exception:
                        client.cancel([s.future])
                        s.result = {"host": _host_of(s.worker), "worker": s.worker, "archive": None,
                                    "error": "stopped"}
            for v in ("world", "started"):
                distributed.Variable(names[v], client=client).delete()
        finally:
            client.close()
    exit_codes: dict = {}
    exit_times: dict = {}
    said: dict = {}
    hosts = {}
    for s in slots:
        r = s.result or {}
        if r.get("archive"):
            _unpack(r["archive"], run_dir)
        exit_codes.update(r.get("exit_codes") or {})
        exit_times.update(r.get("exit_times") or {})
        said.update(r.get("said") or {})
        hosts[s.worker] = {"host": r.get("host"), "vehicles": s.vids, "error": r.get("error")}
    folder = RunFolder(run_dir)
    record = folder.read_json(folder.record)
    summary = folder.read_json(folder.summary)
    if not summary and "error" not in status and "interrupted" not in status:
        status["error"] = "the world wrote no summary"
    state, reason = outcome(summary, error=status.get("error"), interrupted=status.get("interrupted"))
    record.update({
        "status": state, "reason": reason, "ended": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_s": time.monotonic() - t0, "exit_codes": exit_codes, "exit_times": exit_times,
        "stop_reason": summary.get("stop_reason"), "world_exit": (world_end or {}).get("reason"),
        "deaths": death_lines(summary, exit_codes, {n: v for n, v in said.items() if n.startswith("vehicle-")}),
        "death_wall": {str(k): v for k, v in deaths_wall.items()},
        "hosts": hosts,
    })
    if status.get("error"):
        record["error"] = status["error"]
    folder.write_json(folder.record, record)
    return record
