"""One run, the unit of work of every executor (``--jobs`` here, Dask workers elsewhere): plain-data
:class:`RunTask` in, :class:`Outcome` out (:func:`run_task`), plus packing a run folder to ship it.

What a worker imports: it needs nothing of the client's files (the task carries the resolved
scenario), and nothing here imports an executor (so :mod:`world.runtime.cluster` can import this
module without a cycle).
"""
from __future__ import annotations

import io
import socket
import sys
import tarfile
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comms.runfolder import RunFolder
from world.runtime.sweep.experiment import MODES
from world.runtime.sweep.plan import RunSpec, scenario_from_text


class SweepStopped(Exception):
    """Raised inside a running launch to stop it when the sweep is interrupted."""


RUNNERS = MODES

Runner = Callable[[Any, Path], dict]   # (scenario, run_dir) -> run record (with "status")


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to do one run: plain data, picklable, independent of the client's files."""
    key: str
    name: str                  # folder name under runs/
    scenario_toml: str         # the resolved scenario (seed included)
    runner: str                # "processes" | "inprocess"
    report: bool = False


@dataclass
class Outcome:
    """What a worker hands back: status, reason, metrics and where the finished folder is."""
    key: str
    name: str
    status: str
    error: str | None
    metrics: dict
    folder: str | None = None          # the finished attempt folder (on the host that ran it)
    archive: bytes | None = None       # or the folder itself, tar.gz, when it cannot be shared
    host: str = ""
    runner: str = ""
    wall_s: float = 0.0
    attempt: str = ""                  # the attempt folder's name (one per try)


def task_of(spec: RunSpec, runner: str, report: bool = False) -> RunTask:
    return RunTask(key=spec.key, name=spec.name, scenario_toml=spec.scenario.to_toml(), runner=runner,
                   report=report)


def _stopper(stop: threading.Event | None):
    def check(*_args):
        if stop is not None and stop.is_set():
            raise SweepStopped("sweep interrupted")
    return check


def run_processes(scenario, run_dir: Path, stop: threading.Event | None = None) -> dict:
    """One real multi-process fleet (``world.runtime.launcher.launch``), stoppable via ``stop``."""
    from world.runtime.launcher import launch
    return launch(scenario, run_dir, quiet=True, inherit_signals=False, on_event=_stopper(stop))


def run_here(scenario, run_dir: Path, stop: threading.Event | None = None) -> dict:
    """One run inside this process (``world.runtime.inprocess.run_inprocess_record``, the one
    in-process run path): identical trajectories to the multi-process fleet."""
    from world.runtime.inprocess import run_inprocess_record
    return run_inprocess_record(scenario, run_dir, progress=_stopper(stop))


def run_task(task: RunTask, work_root: str | Path, runner: Runner | None = None,
             stop: threading.Event | None = None) -> Outcome:
    """Do one run in a fresh attempt folder under ``work_root`` and compute its metrics there.

    Never raises for a failing run (the reason is in the outcome); only an interrupt propagates.
    ``runner(scenario, run_dir)`` replaces the real runner (tests)."""
    from world.analysis.metrics import compute_metrics, write_metrics
    folder = Path(work_root) / f"{task.name}.{uuid.uuid4().hex[:8]}"
    folder.mkdir(parents=True)
    t0 = time.monotonic()
    record: dict = {}
    try:
        scenario = scenario_from_text(task.scenario_toml, file=f"{task.name}/scenario.toml")
        if runner is not None:
            record = runner(scenario, folder) or {}
        elif task.runner == "processes":
            record = run_processes(scenario, folder, stop)
        elif task.runner == "inprocess":
            record = run_here(scenario, folder, stop)
        else:
            record = {"status": "failed", "error": f"unknown runner {task.runner!r}"}
    except SweepStopped:
        record = {"status": "interrupted", "error": "SweepStopped: sweep interrupted"}
    except Exception as exc:
        record = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    status = str(record.get("status", "failed"))
    error = record.get("error") or (record.get("reason") if status != "completed" else None)
    if "SweepStopped" in str(error or "") or status.startswith("interrupted"):
        status = "interrupted"
    elif status != "completed" and not error:
        codes = record.get("exit_codes") or {}
        error = f"stop reason {record.get('stop_reason')!r}, exit codes {codes}" if codes else status
    try:
        metrics = compute_metrics(folder)
    except Exception as exc:
        metrics = {"status": status, "scalars": {}, "warnings": [f"metrics failed: {type(exc).__name__}: {exc}"]}
        if status == "completed":                       # a run we cannot measure is not a result
            status, error = "failed", f"metrics failed: {type(exc).__name__}: {exc}"
    if metrics.get("status") != status:
        metrics["status"] = status
        metrics.setdefault("run", {})["error"] = error
        write_metrics(folder, metrics)
    if task.report and status == "completed":
        try:
            from world.analysis.report import write_report
            write_report(folder)
        except Exception as exc:      # the metrics are what the sweep needs
            print(f"sweep: report of {task.name} failed: {exc}", file=sys.stderr)
    out = Outcome(key=task.key, name=task.name, status=status, error=error, metrics=metrics,
                  folder=str(folder), host=socket.gethostname(), runner=task.runner if runner is None else "custom",
                  wall_s=time.monotonic() - t0, attempt=folder.name)
    write_sweep_json(folder, out)
    return out


def write_sweep_json(folder: Path, out: Outcome) -> None:
    info = {"key": out.key, "name": out.name, "status": out.status, "error": out.error,
            "runner": out.runner, "host": out.host, "wall_s": out.wall_s, "attempt": out.attempt}
    rf = RunFolder(folder)
    rf.write_json(rf.sweep_record, info)


def pack_folder(folder: Path) -> bytes:
    """A run folder as tar.gz bytes (to ship it to a client that cannot see the worker's disk)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz", compresslevel=6) as tar:
        tar.add(folder, arcname=".")
    return buf.getvalue()


def unpack_folder(data: bytes, dest: Path) -> None:
    dest.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(dest, filter="data")


def failed_outcome(task: RunTask, error: str) -> Outcome:
    return Outcome(key=task.key, name=task.name, status="failed", error=error,
                   metrics={"status": "failed", "scalars": {}}, runner=task.runner)

