"""A run folder's process logs as numpy arrays (``load_run``); built on :mod:`comms.runlog`."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from comms.runlog import ProcessLog, load_log, world_log_path


@dataclass
class RunLogs:
    run_dir: Path
    world: ProcessLog | None
    vehicles: dict[int, ProcessLog] = field(default_factory=dict)


def load_run(run_dir: Path) -> RunLogs:
    """Load every process log of a run folder."""
    run_dir = Path(run_dir)
    wpath = world_log_path(run_dir)
    world = load_log(wpath) if wpath.exists() else None
    vehicles = {}
    for p in sorted((run_dir / "logs").glob("vehicle-*.msgpack")):
        try:
            vid = int(p.stem.split("-", 1)[1])
        except ValueError:
            continue
        vehicles[vid] = load_log(p)
    return RunLogs(run_dir=run_dir, world=world, vehicles=vehicles)
