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


def load_run(run_dir: Path) -> RunLogs:
    """Load every process log of a run folder."""
    folder = RunFolder(run_dir)
    world = load_log(folder.world_log) if folder.world_log.exists() else None
    vehicles = {vid: load_log(p) for vid, p in folder.vehicle_logs().items()}
    return RunLogs(run_dir=folder.root, world=world, vehicles=vehicles)
