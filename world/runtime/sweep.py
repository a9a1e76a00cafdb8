"""Comms-degradation sweeps: a grid of channel parameters x seeds, each run a real fleet.

Experiment file (TOML; unknown keys and bad values are :class:`config.schema.ConfigError`)::

    [experiment]
    name = "loss_delay"
    scenario = "sim1"            # built-in name, or a path (relative to this file or the cwd)
    seeds = [1, 2, 3]
    mode = "processes"           # or "inprocess" (quick tests: every vehicle in one process)
    report = false               # also write each run's figures and report.md
    [grid]                       # any of these, each a list; the full cartesian product is run
    loss_prob = [0.0, 0.3]
    delay_s = [0.0, 2.0]         # (burst_length, jitter_s, range_m too)
    channel.mac = ["tdma", "event"]   # or any section.key of the scenario (numbers or strings)
    peers.predictor = ["cv", "intent"]
    [overrides]                  # section.key = value, applied to every run before the grid
    world.t_max_s = 600.0

Layout of the sweep folder ``out`` (default ``runs/sweep-NAME``)::

    out/experiment.toml         copy of the experiment file
    out/runs/<slug>-s<seed>/    one run folder per grid point and seed (run.json, logs/, metrics.json)
    out/results.csv             one row per run: swept parameters, seed, status, every scalar metric
    out/summary.csv             per grid point: mean and 95 % interval over seeds of the key metrics
    out/figures/summary_vs_<param>.png

Each run is launched with its own run id (zenoh namespace, socket), several at a time from a thread
pool. A run whose folder holds a ``metrics.json`` with status ``completed`` is skipped on restart; any
other run folder is deleted and run again.
"""
from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import shutil
import sys
import threading
import time
import tomllib
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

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


@dataclass(frozen=True, kw_only=True)
class ExperimentInfo:
    name: str = param("sweep", "-", "-", "name of the experiment (default output folder runs/sweep-NAME)")
    scenario: str = param("sim1", "-", "-", "built-in scenario name or path of a scenario TOML")
    seeds: tuple[int, ...] = param((1,), "-", "-", "master seeds; every grid point runs once per seed")
    mode: str = param("processes", "-", "issue 7",
                      "'processes': a real multi-process fleet per run; 'inprocess': one process (tests)")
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
    slug: str
    scenario: Any               # config.scenario.Scenario


@dataclass
class RunResult:
    spec: RunSpec
    status: str
    metrics: dict
    skipped: bool = False
    wall_s: float = 0.0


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
            specs.append(RunSpec(point=point, seed=seed, slug=f"{slug}-s{seed}", scenario=sc.with_seed(seed)))
    return specs


# --------------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------------

Runner = Callable[[Any, Path], dict]   # (scenario, run_dir) -> run record (with "status")


def launch_runner(stop: threading.Event) -> Runner:
    """Each run a real multi-process fleet (``world.runtime.launcher.launch``), stoppable via ``stop``."""
    def run(scenario, run_dir: Path) -> dict:
        from world.runtime.launcher import launch

        def on_event(_ev, _sup=None):
            if stop.is_set():
                raise SweepStopped("sweep interrupted")
        return launch(scenario, run_dir, quiet=True, inherit_signals=False, on_event=on_event)
    return run


def inprocess_runner(stop: threading.Event) -> Runner:
    """Each run inside this process (``world.runtime.inprocess.run_inprocess``); for quick tests."""
    def run(scenario, run_dir: Path) -> dict:
        from world.runtime.inprocess import run_inprocess_record

        def progress(*_):
            if stop.is_set():
                raise SweepStopped("sweep interrupted")
        return run_inprocess_record(scenario, run_dir, progress=progress)
    return run


def completed_metrics(run_dir: Path) -> dict | None:
    """The metrics of a finished run folder, or None if it must be (re)run."""
    try:
        m = json.loads(RunFolder(run_dir).metrics.read_text())
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and m.get("status") == "completed" else None


def execute(spec: RunSpec, run_dir: Path, runner: Runner, report: bool = False) -> RunResult:
    """Run one spec in a fresh ``run_dir`` and compute its metrics (never raises)."""
    from world.analysis.metrics import compute_metrics, write_metrics
    if run_dir.exists():
        shutil.rmtree(run_dir)       # a stale partial run: its logs would be appended to
    run_dir.mkdir(parents=True)
    t0 = time.monotonic()
    try:
        record = runner(spec.scenario, run_dir) or {}
    except Exception as exc:
        record = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    status = str(record.get("status", "failed"))
    if "SweepStopped" in str(record.get("error", "")):
        status = "interrupted"
    try:
        metrics = compute_metrics(run_dir)
    except Exception as exc:
        metrics = {"status": status, "scalars": {}, "warnings": [f"metrics failed: {type(exc).__name__}: {exc}"]}
    if metrics.get("status") != status:
        metrics["status"] = status
        metrics.setdefault("run", {})["error"] = record.get("error")
        write_metrics(run_dir, metrics)
    if report and status == "completed":
        try:
            from world.analysis.report import write_report
            write_report(run_dir)
        except Exception as exc:      # the metrics are what the sweep needs
            print(f"sweep: report of {run_dir} failed: {exc}", file=sys.stderr)
    return RunResult(spec=spec, status=status, metrics=metrics, wall_s=time.monotonic() - t0)


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class SweepProgress:
    """One line per finished run: done / total, elapsed, ETA."""

    def __init__(self, name: str, total: int, skipped: int, stream=sys.stderr) -> None:
        self.name, self.total, self.skipped, self.stream = name, total, skipped, stream
        self.t0 = time.monotonic()
        self.new = 0
        self.failed = 0

    def line(self, res: RunResult | None = None) -> str:
        done = self.skipped + self.new
        el = time.monotonic() - self.t0
        left = self.total - done
        eta = _hms(el / self.new * left) if self.new and left else ("0:00:00" if not left else "?")
        text = (f"sweep {self.name}: {done}/{self.total} runs done ({self.skipped} skipped, "
                f"{self.failed} failed), elapsed {_hms(el)}, ETA {eta}")
        if res is not None:
            ok = res.metrics.get("scalars", {}).get("success")
            text += f"  [{res.spec.slug}: {res.status}" + \
                (f", success {'yes' if ok else 'no'}" if res.status == "completed" else "") + "]"
        return text

    def update(self, res: RunResult) -> None:
        self.new += 1
        self.failed += res.status != "completed"
        print(self.line(res), file=self.stream, flush=True)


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
    scalar_keys: list[str] = []
    for r in results:
        for k in r.metrics.get("scalars", {}):
            if k not in scalar_keys:
                scalar_keys.append(k)
    cols = [*axes, "seed", "status", "run", "stop_reason", *scalar_keys]
    rows = []
    for r in sorted(results, key=lambda r: (tuple(r.spec.point[a] for a in axes), r.spec.seed)):
        s = r.metrics.get("scalars", {})
        row = {a: r.spec.point[a] for a in axes}
        row.update(seed=r.spec.seed, status=r.status, run=f"runs/{r.spec.slug}",
                   stop_reason=(r.metrics.get("run") or {}).get("stop_reason") or "")
        row.update({k: _cell(s.get(k)) for k in scalar_keys})
        rows.append(row)
    return cols, rows


def write_csv(path: Path, cols: list[str], rows: list[dict]) -> Path:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow({c: row.get(c, "") for c in cols})
    tmp.replace(path)
    return path


def interval(values, binary: bool = False) -> tuple[float, float, float, int]:
    """(mean, low, high, n) over the finite values: 95 % Student-t interval of the mean, or the
    Wilson score interval for 0/1 outcomes. NaNs if there is no value."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    n = len(v)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = float(v.mean())
    if binary:
        z = 1.959963984540054
        den = 1 + z * z / n
        c = (m + z * z / (2 * n)) / den
        h = z * math.sqrt(m * (1 - m) / n + z * z / (4 * n * n)) / den
        return m, max(0.0, c - h), min(1.0, c + h), n
    if n == 1:
        return m, m, m, 1
    from scipy.stats import t as student_t
    h = float(student_t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return m, m - h, m + h, n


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
            m, lo, hi, n = interval([_value(r, key) for r in ok], key in BINARY_METRICS)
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
                stats = [interval([_value(r, key) for r in sel if r.spec.point[xp] == x], key in BINARY_METRICS)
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
    if plots:
        write_csv(out / "summary.csv", *summarize(results, axes))
        if results:
            summary_plots(results, exp.grid.axes(), out / "figures", exp.info.name)


# --------------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------------

def run_sweep(experiment_path: str | Path, out: str | Path | None = None, jobs: int = 2, *,
              runner: Runner | None = None, stream=sys.stderr) -> int:
    """Run (or resume) the experiment. Returns 0 if every run completed, 1 if some did not, 130 if
    interrupted. ``runner(scenario, run_dir) -> record`` replaces the real one (tests)."""
    exp = load_experiment(experiment_path)
    if not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(str(experiment_path), "jobs", f"must be an integer >= 1, got {jobs!r}")
    specs = plan(exp)
    out = Path(out) if out is not None else Path("runs") / f"sweep-{exp.info.name}"
    (out / "runs").mkdir(parents=True, exist_ok=True)
    if exp.path.resolve() != (out / "experiment.toml").resolve():
        shutil.copyfile(exp.path, out / "experiment.toml")
    stop = threading.Event()
    if runner is None:
        runner = launch_runner(stop) if exp.info.mode == "processes" else inprocess_runner(stop)

    results: list[RunResult] = []
    todo: list[RunSpec] = []
    for spec in specs:
        m = completed_metrics(out / "runs" / spec.slug)
        if m is not None:
            results.append(RunResult(spec=spec, status="completed", metrics=m, skipped=True))
        else:
            todo.append(spec)
    prog = SweepProgress(exp.info.name, len(specs), len(results), stream)
    print(f"sweep {exp.info.name}: {len(specs)} runs ({len(grid_points(exp.grid))} grid points x "
          f"{len(exp.info.seeds)} seeds, mode {exp.info.mode}), {len(results)} already completed, "
          f"{len(todo)} to run, {jobs} at a time -> {out}", file=stream, flush=True)
    interrupted = False
    pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="sweep")
    try:
        futures: set[Future] = {pool.submit(execute, s, out / "runs" / s.slug, runner, exp.info.report)
                                for s in todo}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                res = fut.result()
                results.append(res)
                prog.update(res)
                write_outputs(out, exp, results, plots=False)
    except KeyboardInterrupt:
        interrupted = True
        stop.set()
        print(f"sweep {exp.info.name}: interrupted, stopping the running fleets ...", file=stream, flush=True)
        for fut in futures:
            fut.cancel()
        for fut in futures:
            if not fut.cancelled():
                try:
                    res = fut.result()
                except Exception:
                    continue
                if res not in results:
                    results.append(res)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    write_outputs(out, exp, results)
    n_ok = sum(r.status == "completed" for r in results)
    print(f"sweep {exp.info.name}: {n_ok}/{len(specs)} runs completed; results in {out / 'results.csv'}",
          file=stream, flush=True)
    if interrupted:
        return 130
    return 0 if n_ok == len(specs) else 1
