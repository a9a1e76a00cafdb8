"""Sweeps on Dask distributed (the optional ``[cluster]`` extra): ``auvfleet sweep --cluster``.

``--cluster local:N`` starts a :class:`distributed.LocalCluster` of N single-threaded worker
processes on this machine (loopback only); ``--cluster tcp://HOST:PORT`` connects to a running
scheduler (started by hand, over ssh, or by dask-jobqueue on Slurm; see the README).

Each Dask task is one fleet run, :func:`world.runtime.sweep.run_task` on the worker: the worker launches the
world and vehicle processes locally, each run in its own zenoh namespace and socket (or, with the
in-process runner, runs the fleet inside the worker process). Where the run folder goes:

* **shared**: the worker sees the client's sweep folder (same path, same token file
  ``.sweep-token`` written by the client): the attempt is written to ``runs/.tmp/`` there and the
  client moves it into place;
* **shipped**: otherwise (or with ``ship=True``) the attempt is written to a local temporary folder
  on the worker, packed (tar.gz) into the task's result, deleted there, and unpacked by the client.

A worker that dies mid-run (killed, out of memory, node lost) loses its task; the scheduler hands it
to another worker (Dask's ``distributed.scheduler.allowed-failures``, default 3 deaths per task, after
which the run is recorded as failed with the reason ``KilledWorker``). Orphans of a killed worker
cannot spoil the retry: every attempt has its own folder, socket and namespace, and the world process
of an orphaned fleet exits at its next progress line (its stdout pipe to the dead worker is gone),
taking its vehicles with it.
"""
from __future__ import annotations

import os
import secrets
import shutil
import tempfile
from pathlib import Path
from typing import Any

from world.runtime.sweep.task import Outcome, RunTask, failed_outcome, pack_folder, run_task

TOKEN_FILE = ".sweep-token"


class ClusterUnavailable(ValueError):
    """Dask is not installed, or the scheduler cannot be reached (one line)."""


def parse_cluster(spec: str) -> tuple[str, Any]:
    """``"local:N"`` -> ("local", N); ``"tcp://HOST:PORT"`` (or tls://) -> ("address", spec)."""
    if not isinstance(spec, str):
        raise ValueError(f"--cluster must be local:N or tcp://HOST:PORT, got {spec!r}")
    if spec.startswith("local:"):
        n = spec.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise ValueError(f"--cluster local:N needs a worker count N >= 1, got {spec!r}")
        return "local", int(n)
    if spec.startswith(("tcp://", "tls://")) and ":" in spec.split("://", 1)[1]:
        return "address", spec
    raise ValueError(f"--cluster must be local:N or tcp://HOST:PORT, got {spec!r}")


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterUnavailable("--cluster needs Dask distributed: pip install -e '.[cluster]'") from None
    return distributed


def worker_task(task: RunTask, sweep_dir: str, token: str, ship: bool) -> Outcome:
    """Runs on a Dask worker: one fleet run, its folder written in place or packed to ship back."""
    shared = False
    if not ship:
        try:
            shared = (Path(sweep_dir) / TOKEN_FILE).read_text().strip() == token
        except OSError:
            shared = False
    if shared:
        out = run_task(task, Path(sweep_dir) / "runs" / ".tmp")
    else:
        root = Path(tempfile.mkdtemp(prefix="auvfleet-run-"))
        try:
            out = run_task(task, root)
            assert out.folder is not None
            out.archive = pack_folder(Path(out.folder))
            out.folder = None
        finally:
            shutil.rmtree(root, ignore_errors=True)
    try:
        from distributed import get_worker
        out.host = f"{out.host} {get_worker().address}"
    except Exception:
        pass
    return out


class DaskExecutor:
    """The executor interface of :func:`world.runtime.sweep.run_sweep` over a Dask cluster."""

    def __init__(self, cluster: Any, sweep_dir: Path, ship: bool = False, connect_timeout_s: float = 30.0) -> None:
        distributed = _import_distributed()
        self._distributed = distributed
        self.sweep_dir = Path(sweep_dir).resolve()
        self.ship = bool(ship)
        self.own_client = False
        self.local_cluster = None
        if isinstance(cluster, distributed.Client):
            self.client = cluster
            self.kind = "client"
        else:
            kind, arg = parse_cluster(cluster)
            self.kind = kind
            if kind == "local":
                self.local_cluster = distributed.LocalCluster(
                    n_workers=arg, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address="127.0.0.1:0", silence_logs=40)
                self.client = distributed.Client(self.local_cluster)
            else:
                try:
                    self.client = distributed.Client(arg, timeout=f"{connect_timeout_s}s")
                except (OSError, TimeoutError) as exc:
                    raise ClusterUnavailable(f"cannot reach the Dask scheduler at {arg}: "
                                             f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
            self.own_client = True
        self.token = secrets.token_hex(16)
        (self.sweep_dir / TOKEN_FILE).write_text(self.token)
        self.futures: dict[Any, RunTask] = {}
        self.dashboard = self._dashboard()

    def _dashboard(self) -> str | None:
        """The dashboard's address, or None when the scheduler runs none (bokeh missing)."""
        try:
            info = self.client.scheduler_info()
            if "dashboard" not in (info.get("services") or {}):
                return None
            return self.client.dashboard_link
        except Exception:
            return None

    def describe(self) -> str:
        try:
            n = str(len(self.client.scheduler_info().get("workers", {})))
        except Exception:
            n = "?"
        addr = getattr(self.client.scheduler, "address", "?")
        return f"{addr} ({n} workers{', run folders shipped back' if self.ship else ''})"

    def submit(self, task: RunTask) -> None:
        fut = self.client.submit(worker_task, task, str(self.sweep_dir), self.token, self.ship,
                                 key=f"auvfleet-run-{task.key[:24]}", pure=False)
        self.futures[fut] = task

    def pending(self) -> int:
        return len(self.futures)

    def running(self) -> int:
        try:
            mine = {f.key for f in self.futures}
            return sum(k in mine for keys in self.client.processing().values() for k in keys)
        except Exception:
            return 0

    def poll(self, timeout: float) -> list[tuple[RunTask, Outcome]]:
        if not self.futures:
            return []
        try:
            self._distributed.wait(list(self.futures), timeout=timeout, return_when="FIRST_COMPLETED")
        except (TimeoutError, self._distributed.TimeoutError):
            pass
        out = []
        for fut in [f for f in self.futures if f.done()]:
            task = self.futures.pop(fut)
            if fut.status == "finished":
                try:
                    out.append((task, fut.result()))
                except Exception as exc:
                    out.append((task, failed_outcome(task, f"result lost: {type(exc).__name__}: {exc}")))
            elif fut.status == "cancelled":
                out.append((task, Outcome(key=task.key, name=task.name, status="interrupted", error="cancelled",
                                          metrics={})))
            else:
                err = fut.exception()
                out.append((task, failed_outcome(task, f"{type(err).__name__}: {err}")))
            fut.release()
        return out

    def close(self, cancel: bool = False) -> None:
        if cancel and self.futures:
            try:
                self.client.cancel(list(self.futures))
            except Exception:
                pass
            self.futures.clear()
        if self.own_client:
            self.own_client = False
            try:
                self.client.close()
            finally:
                if self.local_cluster is not None:
                    self.local_cluster.close()
        try:
            os.unlink(self.sweep_dir / TOKEN_FILE)
        except OSError:
            pass
