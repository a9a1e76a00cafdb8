"""Comms-degradation sweeps: a grid of channel parameters x seeds, each run a fleet run.

Experiment file (TOML; unknown keys and bad values are :class:`config.schema.ConfigError`)::

    [experiment]
    name = "loss_delay"
    scenario = "sim1"            # built-in name, or a path (relative to this file or the cwd)
    seeds = [1, 2, 3]
    mode = "processes"           # default runner: "processes" (real fleet) or "inprocess"
    report = false               # also write each run's figures and report.md
    [grid]                       # any of these, each a list; the full cartesian product is run
    loss_prob = [0.0, 0.3]
    delay_s = [0.0, 2.0]         # (burst_length, jitter_s, range_m too)
    [overrides]                  # section.key = value, applied to every run before the grid
    world.t_max_s = 600.0

Layout of the sweep folder ``out`` (default ``runs/sweep-NAME``)::

    out/experiment.toml         copy of the experiment file
    out/runs/<cell>-s<seed>-<key8>/   one run folder per grid point and seed (run.json, logs/,
                                metrics.json, sweep.json); key = sha256 of the resolved scenario
    out/results.csv             one row per run: swept parameters, seed, status, error, key and every
                                scalar metric -- a pure function of the experiment (no wall times)
    out/timing.csv              per run: runner, host, wall time (what results.csv leaves out)
    out/summary.csv             per grid point: mean and 95 % interval over seeds of the key metrics
    out/figures/summary_vs_<param>.png

Every run is keyed by the sha256 of its resolved scenario (seed included): a run whose folder holds a
``sweep.json`` with that key and status ``completed`` is skipped on restart; anything else is run
again. Each attempt runs in a fresh folder under ``out/runs/.tmp/`` and is moved into place only when
it has finished (so a killed attempt never leaves a half-written run behind). A run that fails is
recorded (status and reason in ``results.csv`` and its ``sweep.json``) and the sweep goes on.

Executors: ``--jobs N`` (no Dask: threads for the multi-process runner, spawned processes for the
in-process one) or ``--cluster`` (Dask distributed, :mod:`world.runtime.cluster`). Both call
:func:`run_task`, so their results are equal bit for bit.
"""
from __future__ import annotations

import csv
import dataclasses
import fcntl
import hashlib
import io
import itertools
import math
import multiprocessing
import shutil
import signal
import socket
import sys
import tarfile
import threading
import time
import tomllib
import uuid
from collections.abc import Callable
from concurrent.futures import (
    FIRST_COMPLETED,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from comms.runfolder import RunFolder
from config.fields import param
from config.schema import ConfigError, build, resolve_dataclass

GRID_KEYS = ("loss_prob", "burst_length", "delay_s", "jitter_s", "range_m")   # ChannelParams fields
SLUG_NAMES = {"loss_prob": "loss", "burst_length": "burst", "delay_s": "delay", "jitter_s": "jitter",
              "range_m": "range"}
MODES = ("processes", "inprocess")
# scalar metrics plotted against every swept parameter (mean and 95 % interval over seeds)
SUMMARY_METRICS = (
    ("success", "success rate"),
    ("formation_error_final", "final formation error (f)"),
    ("delivered_ratio", "delivered / sent"),
    ("peer_error_mean_m", "peer belief error (m)"),
    ("aoi_mean_s", "age of information (s)"),
    ("arrival_time_max_s", "arrival time, last vehicle (s)"),
)
BINARY_METRICS = {"success", "success_sim1", "success_sim2", "all_arrived"}
# metrics with a natural range (all >= 0; delivered_ratio in [0, 1]): their intervals stay inside it
BOUNDED_METRICS = {"formation_error_final", "delivered_ratio", "peer_error_mean_m", "aoi_mean_s",
                   "arrival_time_max_s"}


@dataclass(frozen=True, kw_only=True)
class ExperimentInfo:
    name: str = param("sweep", "-", "-", "name of the experiment (default output folder runs/sweep-NAME)")
    scenario: str = param("sim1", "-", "-", "built-in scenario name or path of a scenario TOML")
    seeds: tuple[int, ...] = param((1,), "-", "-", "master seeds; every grid point runs once per seed")
    mode: str = param("processes", "-", "issue 7",
                      "default runner (--runner overrides it): 'processes', a real multi-process fleet "
                      "per run; 'inprocess', one process per run (identical trajectories)")
    report: bool = param(False, "-", "-", "also write each run's figures and report.md")
    description: str = param("", "-", "-", "free text")

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        if any(s < 0 for s in self.seeds) or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and >= 0, got {list(self.seeds)}")
        if not self.name or any(c in self.name for c in "/\\"):
            raise ValueError(f"name must be a non-empty folder name, got {self.name!r}")


@dataclass(frozen=True, kw_only=True)
class GridSpec:
    loss_prob: tuple[float, ...] | None = param(None, "-", "comms.channel", "message loss probabilities")
    burst_length: tuple[float, ...] | None = param(None, "messages", "comms.channel", "mean loss-burst lengths")
    delay_s: tuple[float, ...] | None = param(None, "s", "comms.channel", "fixed propagation delays")
    jitter_s: tuple[float, ...] | None = param(None, "s", "comms.channel", "delay jitters")
    range_m: tuple[float, ...] | None = param(None, "m", "comms.channel", "acoustic ranges")

    def __post_init__(self) -> None:
        for k in GRID_KEYS:
            v = getattr(self, k)
            if v is not None and (not v or len(set(v)) != len(v)):
                raise ValueError(f"{k} must be a non-empty list of distinct values, got {list(v)}")

    # section.key axes (issue 12), appended after the channel keys above; set by load_experiment
    dotted: tuple[tuple[str, tuple[Any, ...]], ...] = param((), "-", "issue 12",
                                                            "(section.key, values) axes of any scenario block")

    def axes(self) -> dict[str, tuple[Any, ...]]:
        out: dict[str, tuple[Any, ...]] = {k: getattr(self, k) for k in GRID_KEYS if getattr(self, k) is not None}
        out.update(dict(self.dotted))
        return out


def _dotted_axes(table: dict, file: str) -> tuple[dict, tuple[tuple[str, tuple[Any, ...]], ...]]:
    """Split ``[grid]`` into the plain channel keys and the ``section.key`` axes (validated)."""
    from config.scenario import SECTIONS, section_class
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    axes = []
    for key, values in _flatten({k: v for k, v in table.items() if isinstance(v, dict)}, file).items():
        section, _, name = key.partition(".")
        if section not in SECTIONS or not name or "." in name:
            raise ConfigError(file, f"grid.{key}", f"expected section.key with section one of {sorted(SECTIONS)}")
        if name not in {f.name for f in dataclasses.fields(section_class(section))}:
            raise ConfigError(file, f"grid.{key}", f"[{section}] has no key {name!r}")
        if not isinstance(values, list) or not values or len(set(map(repr, values))) != len(values):
            raise ConfigError(file, f"grid.{key}", "must be a non-empty list of distinct values")
        axes.append((key, tuple(values)))
    return plain, tuple(axes)


@dataclass(frozen=True)
class Experiment:
    path: Path
    info: ExperimentInfo
    grid: GridSpec
    overrides: dict[str, dict[str, Any]]     # section -> {key: value}
    scenario_path: Path


@dataclass(frozen=True)
class RunSpec:
    point: dict[str, float]     # swept parameter -> value
    seed: int
    slug: str                   # "<cell>-s<seed>"
    scenario: Any               # config.scenario.Scenario
    key: str = ""               # sha256 of the resolved scenario TOML (seed included)

    @property
    def name(self) -> str:
        """The run's folder name under ``runs/``."""
        return f"{self.slug}-{self.key[:8]}"


@dataclass
class RunResult:
    spec: RunSpec
    status: str
    metrics: dict
    skipped: bool = False
    wall_s: float = 0.0
    error: str | None = None
    host: str = ""
    runner: str = ""


class SweepStopped(Exception):
    """Raised inside a running launch to stop it when the sweep is interrupted."""


# --------------------------------------------------------------------------------------------------
# experiment file -> runs
# --------------------------------------------------------------------------------------------------

def _flatten(table: dict, file: str, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(v, file, key))
        else:
            out[key] = v
    return out


def _resolve_scenario_path(name: str, base: Path, file: str) -> Path:
    from config.scenario import builtin_scenario
    for p in (base / name, Path(name)):
        if p.is_file():
            return p
    if name.endswith(".toml") or "/" in name:
        raise ConfigError(file, "experiment.scenario", f"no such scenario file {name!r}")
    try:
        return builtin_scenario(name)
    except ConfigError:
        raise ConfigError(file, "experiment.scenario",
                          f"{name!r} is neither a scenario file nor a built-in scenario") from None


def load_experiment(path: str | Path) -> Experiment:
    path = Path(path)
    file = str(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(file, "", f"cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(file, "", f"not valid TOML: {exc}") from None
    for key in doc:
        if key not in ("experiment", "grid", "overrides"):
            raise ConfigError(file, key, "unknown section (expected [experiment], [grid], [overrides])")
        if not isinstance(doc[key], dict):
            raise ConfigError(file, key, f"must be a table ([{key}])")
    if "experiment" not in doc:
        raise ConfigError(file, "experiment", "missing section [experiment]")
    info = build(ExperimentInfo, doc["experiment"], file=file, where="experiment")
    plain_grid, dotted = _dotted_axes(doc.get("grid", {}), file)
    grid = dataclasses.replace(build(GridSpec, plain_grid, file=file, where="grid"), dotted=dotted)
    from config.scenario import SECTIONS
    overrides: dict[str, dict[str, Any]] = {}
    for key, value in _flatten(doc.get("overrides", {}), file).items():
        section, _, name = key.partition(".")
        if section not in SECTIONS or not name or "." in name:
            raise ConfigError(file, f"overrides.{key}",
                              f"expected section.key with section one of {sorted(SECTIONS)}")
        overrides.setdefault(section, {})[name] = value
    return Experiment(path=path, info=info, grid=grid, overrides=overrides,
                      scenario_path=_resolve_scenario_path(info.scenario, path.parent, file))


def _replace(scenario, section: str, changes: dict[str, Any], file: str, where: str):
    """``scenario`` with ``changes`` to one block, type-checked and validated by the block's class."""
    from config.scenario import section_class
    block = scenario.blocks[section]
    checked = build(section_class(section), {**resolve_dataclass(block), **changes}, file=file, where=where)
    return scenario.replace_block(section, **{k: getattr(checked, k) for k in changes})


def _slug_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def slug_of(point: dict[str, Any]) -> str:
    if not point:
        return "base"
    return "_".join(f"{SLUG_NAMES[k]}{_slug_value(v)}" if k in SLUG_NAMES
                    else f"{k.partition('.')[2]}-{_slug_value(v)}" for k, v in point.items())


def _point_changes(point: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Grid point -> section -> {key: value} (plain keys are [channel] keys)."""
    out: dict[str, dict[str, Any]] = {}
    for k, v in point.items():
        section, _, name = k.partition(".") if "." in k else ("channel", "", k)
        out.setdefault(section, {})[name] = v
    return out


def grid_points(grid: GridSpec) -> list[dict[str, float]]:
    """Full cartesian product of the grid axes, in GRID_KEYS order (last axis fastest)."""
    axes = grid.axes()
    return [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())]


def plan(exp: Experiment) -> list[RunSpec]:
    """Every run of the experiment, each scenario built and validated (so bad values fail up front)."""
    from config.scenario import load_scenario
    file = str(exp.path)
    base = load_scenario(exp.scenario_path)
    for section, changes in exp.overrides.items():
        base = _replace(base, section, changes, file, f"overrides.{section}")
    specs = []
    for point in grid_points(exp.grid):
        slug = slug_of(point)
        sc = base
        for section, changes in _point_changes(point).items():
            sc = _replace(sc, section, changes, file, f"grid ({slug})")
        for seed in exp.info.seeds:
            run_sc = sc.with_seed(seed)
            specs.append(RunSpec(point=point, seed=seed, slug=f"{slug}-s{seed}", scenario=run_sc,
                                 key=run_key(run_sc)))
    return specs


def run_key(scenario) -> str:
    """The run's identity: sha256 of its resolved scenario TOML (every default filled in, seed included)."""
    return hashlib.sha256(scenario.to_toml().encode()).hexdigest()


def scenario_from_text(text: str, file: str = "<resolved scenario>"):
    """The scenario of a resolved TOML text (what :func:`run_task` gets, on whatever host)."""
    from config.scenario import parse_scenario
    return parse_scenario(tomllib.loads(text), file=file)


# --------------------------------------------------------------------------------------------------
# one run (the unit of work of every executor)
# --------------------------------------------------------------------------------------------------

RUNNERS = MODES
NONDETERMINISTIC = ("wall_s",)         # scalars that depend on the machine, kept out of results.csv
TMP = ".tmp"                           # out/runs/.tmp: attempts in progress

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


def finished_result(spec: RunSpec, run_dir: Path) -> RunResult | None:
    """The result of a finished run folder with the right key, or None if it must be (re)run."""
    rf = RunFolder(run_dir)
    info, m = rf.read_json(rf.sweep_record), rf.read_json(rf.metrics)
    if info.get("key") != spec.key:
        return None
    if info.get("status") != "completed" or m.get("status") != "completed":
        return None
    return RunResult(spec=spec, status="completed", metrics=m, skipped=True, wall_s=float(info.get("wall_s") or 0),
                     host=str(info.get("host", "")), runner=str(info.get("runner", "")))


def finalize(out: Outcome, spec: RunSpec, runs_dir: Path) -> RunResult:
    """Move a finished attempt into ``runs_dir/<name>`` (unpacking it if it was shipped) and make its result."""
    dest = runs_dir / spec.name
    src: Path | None = None
    if out.archive is not None:
        src = runs_dir / TMP / f"{spec.name}.{uuid.uuid4().hex[:8]}.shipped"
        try:
            unpack_folder(out.archive, src)
        except Exception as exc:
            out = replace(out, status="failed", error=f"shipped run folder unreadable: {exc}")
            shutil.rmtree(src, ignore_errors=True)
            src = None
    elif out.folder and Path(out.folder).is_dir():
        src = Path(out.folder)
    if dest.exists():
        shutil.rmtree(dest)
    if src is not None:
        src.rename(dest)
    else:
        dest.mkdir(parents=True)
    write_sweep_json(dest, out)
    if out.status != "completed" and not RunFolder(dest).metrics.exists():
        from world.analysis.metrics import write_metrics
        write_metrics(dest, {**out.metrics, "status": out.status, "run": {"error": out.error}})
    return RunResult(spec=spec, status=out.status, metrics=out.metrics, wall_s=out.wall_s, error=out.error,
                     host=out.host, runner=out.runner)


def failed_outcome(task: RunTask, error: str) -> Outcome:
    return Outcome(key=task.key, name=task.name, status="failed", error=error,
                   metrics={"status": "failed", "scalars": {}}, runner=task.runner)


# --------------------------------------------------------------------------------------------------
# executors: --jobs (here) and --cluster (world.runtime.cluster); the same small interface
# --------------------------------------------------------------------------------------------------

class LocalExecutor:
    """``--jobs N`` without Dask. The multi-process runner runs in threads (its fleets are child
    processes); the in-process runner in N spawned processes (never forked). A pool process that
    dies breaks the pool: a new pool is made and every run in flight is resubmitted, unless it has
    already been started ``max_attempts`` times (counted by its attempt folders); then it is
    recorded as failed."""

    dashboard: str | None = None

    def __init__(self, jobs: int, runner: str, work_root: Path, custom: Runner | None = None,
                 max_attempts: int = 3) -> None:
        self.jobs, self.runner, self.work_root, self.custom = jobs, runner, work_root, custom
        self.max_attempts = max_attempts
        self.stop = threading.Event()
        self.use_processes = custom is None and runner == "inprocess"
        self.pool = self._new_pool()
        self.futures: dict[Future, RunTask] = {}
        self._started = 0
        self.notes: list[str] = []          # events worth a line (drained by the sweep)
        self._lock = threading.Lock()

    def _new_pool(self):
        if self.use_processes:
            return ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("spawn"))
        return ThreadPoolExecutor(self.jobs, thread_name_prefix="sweep")

    def _thread_task(self, task: RunTask) -> Outcome:
        with self._lock:
            self._started += 1
        try:
            return run_task(task, self.work_root, self.custom, self.stop)
        finally:
            with self._lock:
                self._started -= 1

    def submit(self, task: RunTask) -> None:
        if self.use_processes:
            fut = self.pool.submit(run_task, task, self.work_root)
        else:
            fut = self.pool.submit(self._thread_task, task)
        self.futures[fut] = task

    def running(self) -> int:
        if self.use_processes:     # a queued call counts as "running" before a process takes it
            return min(self.jobs, sum(f.running() for f in self.futures))
        return self._started

    def pending(self) -> int:
        return len(self.futures)

    def poll(self, timeout: float) -> list[tuple[RunTask, Outcome]]:
        if not self.futures:
            return []
        done, _ = wait(list(self.futures), timeout=timeout, return_when=FIRST_COMPLETED)
        out, lost = [], []
        for fut in done:
            task = self.futures.pop(fut)
            try:
                out.append((task, fut.result()))
            except BrokenProcessPool:
                lost.append(task)
            except Exception as exc:        # run_task does not raise for a run; this is a bug or a crash
                out.append((task, failed_outcome(task, f"{type(exc).__name__}: {exc}")))
        if lost:         # a pool process died: every future of the pool is lost; new pool, resubmit
            lost += list(self.futures.values())
            self.notes.append(f"a pool process died; {len(lost)} runs in flight are resubmitted to a new pool")
            self.futures.clear()
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new_pool()
            for task in lost:
                started = len(list(self.work_root.glob(f"{task.name}.*")))    # one folder per attempt
                if started >= self.max_attempts:
                    out.append((task, failed_outcome(task, f"its process died in {started} attempts")))
                else:
                    self.submit(task)
        return out

    def close(self, cancel: bool = False) -> None:
        if cancel:
            self.stop.set()                      # threads: the fleets stop at their next event
            if self.use_processes:               # pool processes cannot see the event: end them
                for proc in list(getattr(self.pool, "_processes", {}).values()):
                    proc.terminate()
                self.pool.shutdown(wait=False, cancel_futures=True)
                return
        self.pool.shutdown(wait=True, cancel_futures=cancel)


# --------------------------------------------------------------------------------------------------
# progress: one line per sweep
# --------------------------------------------------------------------------------------------------

def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class SweepProgress:
    """One status line for the whole sweep: done / running / failed / remaining, runs per minute,
    ETA, and the Dask dashboard's address when there is one. On a terminal it is a tqdm line
    redrawn in place; otherwise a plain line at most every ``every_s`` (and at the end)."""

    def __init__(self, name: str, total: int, skipped: int, stream=sys.stderr, every_s: float = 10.0,
                 dashboard: str | None = None) -> None:
        self.name, self.total, self.skipped, self.stream = name, total, skipped, stream
        self.every_s, self.dashboard = every_s, dashboard
        self.t0 = time.monotonic()
        self.completed = skipped          # completed runs (skipped ones included)
        self.failed = 0
        self.running = 0
        self.new = 0                      # runs finished in this session (completed or failed)
        self._last_print = -math.inf
        self._last_text = ""
        self.bar = None
        if getattr(stream, "isatty", lambda: False)():
            from tqdm import tqdm
            self.bar = tqdm(total=total, file=stream, bar_format="{desc}", dynamic_ncols=True, leave=True)

    def line(self) -> str:
        el = time.monotonic() - self.t0
        remaining = max(0, self.total - self.completed - self.failed - self.running)
        rate = self.new / (el / 60.0) if el > 0 and self.new else 0.0
        left = remaining + self.running
        eta = "0:00:00" if not left else (_hms(left / rate * 60.0) if rate > 0 else "?")
        text = (f"sweep {self.name}: {self.completed} done, {self.running} running, {self.failed} failed, "
                f"{remaining} remaining of {self.total} | {rate:.1f} runs/min | elapsed {_hms(el)} | ETA {eta}")
        if self.dashboard:
            text += f" | dashboard {self.dashboard}"
        return text

    def show(self, force: bool = False) -> None:
        text = self.line()
        if self.bar is not None:
            self.bar.set_description_str(text, refresh=True)
            return
        now = time.monotonic()
        if force or (now - self._last_print >= self.every_s and text != self._last_text):
            self._last_print, self._last_text = now, text
            print(text, file=self.stream, flush=True)

    def update(self, res: RunResult, running: int) -> None:
        self.new += 1
        self.running = running
        if res.status == "completed":
            self.completed += 1
        else:
            self.failed += 1
            self.note(f"sweep {self.name}: run {res.spec.name} {res.status}: {res.error}")
        self.show()

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.set_description_str(self.line(), refresh=True)
            self.bar.close()
        else:
            self.show(force=True)


# --------------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------------

def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    return v


def result_rows(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    """results.csv: a pure function of the experiment and the code (sorted; no wall times or hosts),
    so the same sweep run by any executor gives the same file byte for byte."""
    results = sorted(results, key=lambda r: (tuple(r.spec.point[a] for a in axes), r.spec.seed))
    scalar_keys: list[str] = []
    for r in results:
        for k in r.metrics.get("scalars", {}):
            if k not in scalar_keys and k not in NONDETERMINISTIC:
                scalar_keys.append(k)
    cols = [*axes, "seed", "status", "error", "run", "key", "stop_reason", *scalar_keys]
    rows = []
    for r in results:
        s = r.metrics.get("scalars", {})
        row: dict[str, Any] = {a: r.spec.point[a] for a in axes}
        err = r.error if r.error is not None else (r.metrics.get("run") or {}).get("error")
        row.update(seed=r.spec.seed, status=r.status, error="" if r.status == "completed" else (err or ""),
                   run=f"runs/{r.spec.name}", key=r.spec.key,
                   stop_reason=(r.metrics.get("run") or {}).get("stop_reason") or "")
        row.update({k: _cell(s.get(k)) for k in scalar_keys})
        rows.append(row)
    return cols, rows


def timing_rows(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    results = sorted(results, key=lambda r: (tuple(r.spec.point[a] for a in axes), r.spec.seed))
    cols = ["run", "status", "runner", "host", "wall_s", "skipped"]
    return cols, [{"run": f"runs/{r.spec.name}", "status": r.status, "runner": r.runner, "host": r.host,
                   "wall_s": f"{r.wall_s:.3f}", "skipped": int(r.skipped)} for r in results]


def write_csv(path: Path, cols: list[str], rows: list[dict]) -> Path:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow({c: row.get(c, "") for c in cols})
    tmp.replace(path)
    return path


def interval(values, binary: bool = False, bounded: bool = False) -> tuple[float, float, float, int]:
    """(mean, low, high, n) over the finite values, a 95 % interval from ``scipy.stats``:

    - ``binary`` (0/1 outcomes): the Wilson score interval of the rate (``binomtest``);
    - ``bounded`` (a metric with a natural range, e.g. >= 0 or in [0, 1]): the BCa bootstrap
      interval of the mean (9999 resamples, seeded), which lies within the range of the data and so
      never leaves the metric's natural range (a t-interval can go below 0);
    - otherwise the Student-t interval of the mean.
    NaNs if there is no value; a single value (or all equal) gives a zero-width interval."""
    from scipy import stats
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    n = len(v)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = float(v.mean())
    if binary:
        ci = stats.binomtest(int(round(v.sum())), n).proportion_ci(confidence_level=0.95, method="wilson")
        return m, float(ci.low), float(ci.high), n
    if n == 1 or float(v.max()) == float(v.min()):
        return m, m, m, n
    if bounded:
        from config.seeding import rng
        res = stats.bootstrap((v,), np.mean, confidence_level=0.95, n_resamples=9999, method="BCa",
                              rng=rng(0, "sweep", "bootstrap", n))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return m, max(lo, float(v.min())), min(hi, float(v.max())), n
    lo, hi = stats.t.interval(0.95, n - 1, loc=m, scale=float(v.std(ddof=1)) / math.sqrt(n))
    return m, float(lo), float(hi), n


def _value(r: RunResult, key: str):
    v = r.metrics.get("scalars", {}).get(key)
    return float(v) if isinstance(v, (int, float)) else None      # bools count as 0/1


def summarize(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    """Per grid point: runs, completed runs and mean/low/high of every summary metric."""
    groups: dict[tuple, list[RunResult]] = {}
    for r in results:
        groups.setdefault(tuple(r.spec.point[a] for a in axes), []).append(r)
    cols = [*axes, "runs", "completed"]
    for key, _ in SUMMARY_METRICS:
        cols += [f"{key}_mean", f"{key}_lo", f"{key}_hi", f"{key}_n"]
    rows = []
    for combo in sorted(groups):
        rs = groups[combo]
        ok = [r for r in rs if r.status == "completed"]
        row = dict(zip(axes, combo), runs=len(rs), completed=len(ok))
        for key, _ in SUMMARY_METRICS:
            m, lo, hi, n = interval([_value(r, key) for r in ok], key in BINARY_METRICS, key in BOUNDED_METRICS)
            row.update({f"{key}_mean": _cell(m), f"{key}_lo": _cell(lo), f"{key}_hi": _cell(hi), f"{key}_n": n})
        rows.append(row)
    return cols, rows


def summary_plots(results: list[RunResult], axes_values: dict[str, tuple], figdir: Path,
                  title: str) -> list[Path]:
    """For every swept parameter with > 1 value: one PNG, a panel per summary metric, x = that
    parameter, one line (mean, 95 % interval over seeds) per combination of the other parameters."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figdir.mkdir(parents=True, exist_ok=True)
    done = [r for r in results if r.status == "completed"]
    names = list(axes_values)
    out = []
    for xp in [a for a in names if len(axes_values[a]) > 1]:
        others = [a for a in names if a != xp and len(axes_values[a]) > 1]
        combos = list(itertools.product(*[axes_values[o] for o in others])) or [()]
        ncol = 3
        nrow = math.ceil(len(SUMMARY_METRICS) / ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow), squeeze=False,
                                layout="constrained")
        vals = list(axes_values[xp])
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        xs = np.asarray(vals, float) if numeric else np.arange(len(vals), dtype=float)   # strings: categories
        for ax, (key, label) in zip(axs.ravel(), SUMMARY_METRICS):
            for ci, combo in enumerate(combos):
                sel = [r for r in done if all(r.spec.point[o] == v for o, v in zip(others, combo))]
                stats = [interval([_value(r, key) for r in sel if r.spec.point[xp] == x], key in BINARY_METRICS,
                                  key in BOUNDED_METRICS)
                         for x in vals]
                m, lo, hi, _ = (np.asarray(c, float) for c in zip(*stats))
                lab = ", ".join(f"{o} = {_slug_value(v)}" for o, v in zip(others, combo)) or "all runs"
                line, = ax.plot(xs, m, "o-", ms=4, label=lab)
                ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
            if not any(np.isfinite(_value(r, key) if _value(r, key) is not None else np.nan) for r in done):
                ax.text(0.5, 0.5, "no data (no completed run has it)", ha="center", va="center",
                        transform=ax.transAxes, color="0.4")
            if key in BINARY_METRICS:
                ax.set_ylim(-0.05, 1.05)
            if not numeric:
                ax.set_xticks(xs, [str(v) for v in vals])
            ax.set_xlabel(xp)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        for ax in axs.ravel()[len(SUMMARY_METRICS):]:
            ax.set_visible(False)
        axs[0, 0].legend(fontsize=7, loc="best")
        fig.suptitle(f"{title}: metrics vs {xp} (mean and 95 % interval over seeds)")
        p = figdir / f"summary_vs_{xp}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        out.append(p)
    return out


def write_outputs(out: Path, exp: Experiment, results: list[RunResult], plots: bool = True) -> None:
    axes = list(exp.grid.axes())
    write_csv(out / "results.csv", *result_rows(results, axes))
    write_csv(out / "timing.csv", *timing_rows(results, axes))
    if plots:
        write_csv(out / "summary.csv", *summarize(results, axes))
        if results:
            summary_plots(results, exp.grid.axes(), out / "figures", exp.info.name)


# --------------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------------

class SweepBusy(RuntimeError):
    """Another sweep process holds the sweep folder."""


def _lock(out: Path):
    fh = open(out / ".lock", "w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise SweepBusy(f"{out}: another sweep is running in this folder") from None
    return fh


def run_sweep(experiment_path: str | Path, out: str | Path | None = None, jobs: int = 2, *,
              runner: str | Runner | None = None, cluster: Any = None, ship: bool = False,
              seeds: int | None = None, stream=sys.stderr, progress_every_s: float = 10.0) -> int:
    """Run (or resume) the experiment. Returns 0 if every run completed, 1 if some did not, 130 if
    interrupted.

    ``runner``: "processes" | "inprocess" (default: the experiment's ``mode``), or a callable
    ``runner(scenario, run_dir) -> record`` that replaces the real one (tests; threads only).
    ``cluster``: None (``jobs`` at a time on this machine), "local:N", "tcp://HOST:PORT", or a
    ``distributed.Client``. ``ship``: always ship run folders back instead of writing them in place.
    ``seeds``: run only the first N seeds of the experiment."""
    exp = load_experiment(experiment_path)
    file = str(experiment_path)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ConfigError(file, "jobs", f"must be an integer >= 1, got {jobs!r}")
    custom = runner if callable(runner) else None
    runner_name = exp.info.mode if runner is None or custom is not None else runner
    if runner_name not in RUNNERS:
        raise ConfigError(file, "runner", f"must be one of {list(RUNNERS)}, got {runner_name!r}")
    if seeds is not None and (not isinstance(seeds, int) or seeds < 1):
        raise ConfigError(file, "seeds", f"must be an integer >= 1, got {seeds!r}")
    specs = plan(exp)
    if seeds is not None:
        keep = set(exp.info.seeds[:seeds])
        specs = [s for s in specs if s.seed in keep]
    out = Path(out) if out is not None else Path("runs") / f"sweep-{exp.info.name}"
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    old_term = None
    if threading.current_thread() is threading.main_thread():      # SIGTERM stops it like Ctrl-C
        def on_term(_signum, _frame):
            raise KeyboardInterrupt
        old_term = signal.signal(signal.SIGTERM, on_term)
    try:
        return _sweep(exp, specs, out, runs_dir, jobs, runner_name, custom, cluster, ship, stream,
                      progress_every_s)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        lock.close()


def _sweep(exp, specs, out, runs_dir, jobs, runner_name, custom, cluster, ship, stream, every_s) -> int:
    if exp.path.resolve() != (out / "experiment.toml").resolve():
        shutil.copyfile(exp.path, out / "experiment.toml")
    shutil.rmtree(runs_dir / TMP, ignore_errors=True)      # attempts of an earlier, killed sweep
    (runs_dir / TMP).mkdir()
    results: list[RunResult] = []
    todo: list[RunSpec] = []
    for spec in specs:
        r = finished_result(spec, runs_dir / spec.name)
        if r is not None:
            results.append(r)
        else:
            todo.append(spec)
    # seed by seed (every cell's seed 1, then every cell's seed 2, ...): a sweep stopped early has
    # balanced cells, and the pairs of a paired comparison come first
    seed_rank = {seed: i for i, seed in enumerate(exp.info.seeds)}
    todo.sort(key=lambda s: seed_rank[s.seed])             # stable: cells keep the grid order
    by_key = {s.key: s for s in todo}
    if cluster is None:
        executor: Any = LocalExecutor(jobs, runner_name, (runs_dir / TMP).resolve(), custom)
        where = f"{jobs} at a time here"
    else:
        if custom is not None:
            raise ValueError("a custom runner cannot be shipped to a cluster")
        from world.runtime.cluster import DaskExecutor
        executor = DaskExecutor(cluster, out, ship=ship)
        where = f"on Dask {executor.describe()}"
    n_points = len({s.slug.rsplit('-s', 1)[0] for s in specs})
    n_seeds = len({s.seed for s in specs})
    prog = SweepProgress(exp.info.name, len(specs), len(results), stream, every_s, executor.dashboard)
    prog.note(f"sweep {exp.info.name}: {len(specs)} runs ({n_points} grid points x {n_seeds} seeds, "
              f"runner {runner_name}), {len(results)} already completed, {len(todo)} to run, {where} -> {out}")
    interrupted = False
    try:
        for spec in todo:
            executor.submit(task_of(spec, runner_name, exp.info.report))
        prog.show(force=True)
        while executor.pending():
            finished = executor.poll(1.0)
            for note in getattr(executor, "notes", []):
                prog.note(f"sweep {exp.info.name}: {note}")
            getattr(executor, "notes", []).clear()
            for task, outcome in finished:
                spec = by_key[task.key]
                if outcome.status == "interrupted":
                    continue
                res = finalize(outcome, spec, runs_dir)
                results.append(res)
                prog.update(res, executor.running())
            if finished:
                write_outputs(out, exp, results, plots=False)
            else:
                prog.running = executor.running()
                prog.show()
    except KeyboardInterrupt:
        interrupted = True
        prog.note(f"sweep {exp.info.name}: interrupted, stopping the running fleets ...")
        executor.close(cancel=True)
    finally:
        executor.close()
        prog.close()
        shutil.rmtree(runs_dir / TMP, ignore_errors=True)
    write_outputs(out, exp, results)
    n_ok = sum(r.status == "completed" for r in results)
    print(f"sweep {exp.info.name}: {n_ok}/{len(specs)} runs completed; results in {out / 'results.csv'}",
          file=stream, flush=True)
    if interrupted:
        return 130
    return 0 if n_ok == len(specs) else 1
