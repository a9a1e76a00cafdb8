"""The functions and classes ``import auvfleet`` gives (see the package docstring)."""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np


def load_scenario(scenario: str | Path, *, seed: int | None = None,
                  overrides: dict[str, dict[str, Any]] | None = None):
    """A validated scenario from a TOML file or a built-in name (``"sim1"``, ``"sim2"``);
    ``overrides`` replaces fields block by block, e.g. ``{"world": {"t_max_s": 60.0}}``."""
    from config.scenario import builtin_scenario
    from config.scenario import load_scenario as _load
    p = Path(scenario)
    if not (p.exists() or p.suffix == ".toml" or "/" in str(scenario)):
        p = builtin_scenario(str(scenario))
    sc = _load(p, seed=seed)
    for block, changes in (overrides or {}).items():
        sc = sc.replace_block(block, **changes)
    return sc


@dataclass
class VehicleData:
    """One vehicle's logged estimator samples as arrays (state order u v w p q r x y z phi theta psi)."""

    id: int
    t: np.ndarray          # (n,) s
    x: np.ndarray          # (n, 12) true state
    xhat: np.ndarray       # (n, 12) estimate
    Pdiag: np.ndarray      # (n, 12) estimate variance
    death: dict | None     # {"t", "reason"} if it died


class Run:
    """A finished run folder: its record, metrics, vehicles and tables."""

    def __init__(self, run_dir: str | Path, record: dict | None = None) -> None:
        self.run_dir = Path(run_dir)
        if not (self.run_dir / "logs").is_dir():
            raise FileNotFoundError(f"{self.run_dir}: not a run folder (no logs/)")
        self.record = record if record is not None else self._read_record()

    def _read_record(self) -> dict:
        import json
        try:
            return json.loads((self.run_dir / "run.json").read_text())
        except (OSError, ValueError):
            return {}

    def __repr__(self) -> str:
        return f"Run({str(self.run_dir)!r}, status={self.status!r})"

    @property
    def status(self) -> str | None:
        return self.record.get("status")

    @cached_property
    def analysis(self):
        from world.analysis.metrics import analyze
        return analyze(self.run_dir)

    @property
    def metrics(self) -> dict:
        """The report's metrics (``metrics.json``'s content)."""
        return self.analysis.metrics

    @property
    def logs(self):
        return self.analysis.logs

    @cached_property
    def vehicles(self) -> list[VehicleData]:
        a = self.analysis
        deaths = {int(v): d.get("death") for v, d in a.metrics.get("vehicles", {}).items()}
        return [VehicleData(id=vid, t=s.t, x=s.x, xhat=s.xhat, Pdiag=s.Pdiag, death=deaths.get(vid))
                for vid, s in sorted(a.series.items())]

    def kinds(self) -> list[str]:
        return self.logs.kinds()

    def to_arrow(self, kind: str):
        return self.logs.to_arrow(kind)

    def to_pandas(self, kind: str):
        """One log kind as a DataFrame: ``t_ns``, ``vehicle_id``, ``seq``, flattened fields."""
        return self.logs.to_pandas(kind)

    def to_polars(self, kind: str):
        return self.logs.to_polars(kind)

    def view(self, out: str | Path | None = None, *, dt: float = 1.0) -> Path:
        """Write the HTML replay (default ``RUN_DIR/view.html``) and return its path."""
        from world.analysis.view import write_view
        return write_view(self.run_dir, Path(out) if out else None, dt=dt)

    def export(self, *, mcap: str | Path | None = None, rosbag2: str | Path | None = None,
               parquet: str | Path | None = None, force: bool = False) -> list[str]:
        """Write the MCAP / ROS 2 bag / Parquet exports; returns what the folder was missing."""
        from world.interop.records import read_run
        rec = read_run(self.run_dir)
        if mcap:
            from world.interop.mcap_export import write_mcap
            write_mcap(rec, Path(mcap), force=force)
        if rosbag2:
            from world.interop.rosbag_export import write_rosbag
            write_rosbag(rec, Path(rosbag2), force=force)
        if parquet:
            from world.interop.parquet_export import write_parquet
            write_parquet(rec, Path(parquet), force=force)
        return rec.missing


def load(run_dir: str | Path) -> Run:
    """An existing run folder."""
    return Run(run_dir)


def run(scenario, *, seed: int | None = None, inprocess: bool = True, out: str | Path | None = None,
        quiet: bool = True) -> Run:
    """Run a scenario (a :func:`load_scenario` result, a TOML path or a built-in name) to its end.

    ``inprocess=True`` runs every vehicle in this process (the same trajectories as the process
    fleet); ``False`` launches the real fleet of processes over zenoh. ``out``: the run folder
    (default: a fresh temporary folder). The returned run's ``status`` is ``"completed"`` only if
    the run ran to its end with no vehicle lost."""
    sc = scenario if hasattr(scenario, "replace_block") else load_scenario(scenario)
    if seed is not None:
        sc = sc.with_seed(seed)
    run_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix=f"auvfleet-{sc.run.name}-"))
    if inprocess:
        from world.runtime.inprocess import run_inprocess_record
        record = run_inprocess_record(sc, run_dir)
    else:
        from world.runtime.launcher import launch
        record = launch(sc, run_dir, quiet=quiet)
    return Run(run_dir, record)


@dataclass
class SweepResult:
    out: Path
    code: int             # 0 every run completed, 1 some did not, 130 interrupted

    def to_pandas(self):
        """``results.csv`` (one row per run) as a DataFrame."""
        import pandas
        return pandas.read_csv(self.out / "results.csv")


def sweep(experiment: str | Path, *, out: str | Path | None = None, jobs: int = 1, runner: str | None = "inprocess",
          seeds: int | None = None, quiet: bool = True) -> SweepResult:
    """Run (or resume) an experiment TOML (see ``auvfleet sweep``); ``runner`` "inprocess" or "processes"."""
    import io
    import sys

    from world.runtime.sweep import run_sweep
    exp = Path(experiment)
    out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix=f"auvfleet-sweep-{exp.stem}-"))
    code = run_sweep(exp, out_dir, jobs, runner=runner, seeds=seeds, stream=io.StringIO() if quiet else sys.stderr)
    return SweepResult(out=out_dir, code=code)
