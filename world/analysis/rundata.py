"""A run folder's process logs as numpy arrays (``load_run``); built on :mod:`comms.runlog`."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from comms.runfolder import RunFolder
from comms.runlog import ProcessLog, load_log


@dataclass
class RunLogs:
    run_dir: Path
    world: ProcessLog | None
    vehicles: dict[int, ProcessLog] = field(default_factory=dict)

    # -- tables (the interop extra: pyarrow; layout in world/interop/parquet_export.py) ----------
    def kinds(self) -> list[str]:
        """Every log kind in this run (``step``, ``truth``, ``rx``, ...)."""
        from world.interop.parquet_export import kinds
        return kinds(self)

    def to_arrow(self, kind: str):
        """One log kind as a ``pyarrow.Table``: ``t_ns``, ``vehicle_id``, ``source``, ``seq``, the
        fields flattened (``x_0 ... x_11``)."""
        from world.interop.parquet_export import table
        return table(self, kind)

    def to_pandas(self, kind: str):
        """:meth:`to_arrow` as a ``pandas.DataFrame`` (needs pandas, in the interop extra)."""
        return self.to_arrow(kind).to_pandas()

    def to_polars(self, kind: str):
        """:meth:`to_arrow` as a ``polars.DataFrame`` (needs polars, optional: ``pip install polars``)."""
        import polars
        return polars.from_arrow(self.to_arrow(kind))


def load_run(run_dir: Path) -> RunLogs:
    """Load every process log of a run folder."""
    folder = RunFolder(run_dir)
    world = load_log(folder.world_log) if folder.world_log.exists() else None
    vehicles = {vid: load_log(p) for vid, p in folder.vehicle_logs().items()}
    return RunLogs(run_dir=folder.root, world=world, vehicles=vehicles)
