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
    [overrides]                  # section.key = value, applied to every run (one change with its grid point)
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

The package, one module per job (each imports only modules above it in this list;
:mod:`world.runtime.cluster` imports :mod:`.task` and what it needs, never :mod:`.driver`, so there is
no import cycle; tests/test_sweep_package.py checks both):

    experiment   the experiment file -> Experiment (sections, keys, types)
    plan         Experiment -> every run's checked scenario and key (RunSpec); the dry-run listing
    task         one run on any host: RunTask -> run_task -> Outcome; packing a run folder
    results      RunResult, results.csv and timing.csv
    summary      summary.csv (intervals from world.analysis.intervals)
    plots        figures/summary_vs_<param>.png
    folders      the sweep folder: resume, moving finished attempts into place, the lock
    executors    --jobs N: LocalExecutor (DaskExecutor lives in world.runtime.cluster)
    progress     the one status line
    driver       run_sweep: all of the above in order

Every public name is re-exported here (``from world.runtime.sweep import run_sweep, plan, ...``).
"""
from world.runtime.sweep.driver import dry_run, run_sweep, write_outputs
from world.runtime.sweep.executors import LocalExecutor
from world.runtime.sweep.experiment import (
    GRID_KEYS,
    MODES,
    SLUG_NAMES,
    Experiment,
    ExperimentInfo,
    GridSpec,
    load_experiment,
)
from world.runtime.sweep.folders import TMP, SweepBusy, finalize, finished_result
from world.runtime.sweep.folders import _lock as _lock  # noqa: F401  (tests)
from world.runtime.sweep.plan import (
    RunSpec,
    apply_changes,
    describe_plan,
    grid_points,
    plan,
    run_key,
    scenario_from_text,
    slug_of,
)
from world.runtime.sweep.plots import summary_plots
from world.runtime.sweep.progress import SweepProgress
from world.runtime.sweep.results import NONDETERMINISTIC, RunResult, result_rows, timing_rows, write_csv
from world.runtime.sweep.summary import (
    BINARY_METRICS,
    BOUNDED_METRICS,
    SUMMARY_METRICS,
    interval,
    summarize,
)
from world.runtime.sweep.task import (
    RUNNERS,
    Outcome,
    Runner,
    RunTask,
    SweepStopped,
    failed_outcome,
    pack_folder,
    run_here,
    run_processes,
    run_task,
    task_of,
    unpack_folder,
    write_sweep_json,
)

__all__ = [
    "BINARY_METRICS", "BOUNDED_METRICS", "GRID_KEYS", "MODES", "NONDETERMINISTIC", "RUNNERS", "SLUG_NAMES",
    "SUMMARY_METRICS", "TMP", "Experiment", "ExperimentInfo", "GridSpec", "LocalExecutor", "Outcome",
    "RunResult", "RunSpec", "RunTask", "Runner", "SweepBusy", "SweepProgress", "SweepStopped",
    "apply_changes", "describe_plan", "dry_run", "failed_outcome", "finalize", "finished_result", "grid_points", "interval", "load_experiment",
    "pack_folder", "plan", "result_rows", "run_here", "run_key", "run_processes", "run_sweep", "run_task",
    "scenario_from_text", "slug_of", "summarize", "summary_plots", "task_of", "timing_rows",
    "unpack_folder", "write_csv", "write_outputs", "write_sweep_json",
]
