"""The sweep itself: :func:`run_sweep` plans the experiment, skips the finished runs, hands the rest
to an executor (``--jobs``: :class:`~world.runtime.sweep.executors.LocalExecutor`; ``--cluster``:
:class:`world.runtime.cluster.DaskExecutor`), moves each finished attempt into place and writes the
CSV files and figures."""
from __future__ import annotations

import shutil
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from config.schema import ConfigError
from world.runtime.sweep.executors import LocalExecutor
from world.runtime.sweep.experiment import Experiment, load_experiment
from world.runtime.sweep.folders import TMP, _lock, finalize, finished_result
from world.runtime.sweep.plan import RunSpec, describe_plan, plan
from world.runtime.sweep.plots import summary_plots
from world.runtime.sweep.progress import SweepProgress
from world.runtime.sweep.results import RunResult, result_rows, timing_rows, write_csv
from world.runtime.sweep.summary import summarize
from world.runtime.sweep.task import RUNNERS, Runner, task_of


def write_outputs(out: Path, exp: Experiment, results: list[RunResult], plots: bool = True) -> None:
    axes = list(exp.grid.axes())
    write_csv(out / "results.csv", *result_rows(results, axes))
    write_csv(out / "timing.csv", *timing_rows(results, axes))
    if plots:
        write_csv(out / "summary.csv", *summarize(results, axes))
        if results:
            summary_plots(results, exp.grid.axes(), out / "figures", exp.info.name)


def dry_run(experiment_path: str | Path, *, runner: str | None = None, seeds: int | None = None,
            stream=None) -> int:
    """``auvfleet sweep --dry-run``: load and plan the experiment (every run's scenario built and
    checked), print the plan, start nothing. Returns 0; a bad experiment raises :class:`ConfigError`
    (one line ``FILE: KEY: problem``; the CLI exits 2)."""
    exp = load_experiment(experiment_path)
    file = str(experiment_path)
    if runner is not None and runner not in RUNNERS:
        raise ConfigError(file, "runner", f"must be one of {list(RUNNERS)}, got {runner!r}")
    if seeds is not None and (not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1):
        raise ConfigError(file, "seeds", f"must be an integer >= 1, got {seeds!r}")
    specs = plan(exp)
    if seeds is not None:
        keep = set(exp.info.seeds[:seeds])
        specs = [s for s in specs if s.seed in keep]
    print(describe_plan(exp, specs, runner), file=stream or sys.stdout, flush=True)
    return 0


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
