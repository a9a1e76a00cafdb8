"""The sweep folder on the client: which runs are finished (resume), moving a finished attempt into
place (unpacking it if it was shipped), and the lock that keeps a second sweep out of the folder.

Layout of the sweep folder ``out``: ``runs/<cell>-s<seed>-<key8>/`` one finished run folder each
(with ``sweep.json``), ``runs/.tmp/`` the attempts in progress, ``.lock``.
"""
from __future__ import annotations

import fcntl
import shutil
import uuid
from dataclasses import replace
from pathlib import Path

from comms.runfolder import RunFolder
from world.runtime.sweep.plan import RunSpec
from world.runtime.sweep.results import RunResult
from world.runtime.sweep.task import Outcome, unpack_folder, write_sweep_json

TMP = ".tmp"                           # out/runs/.tmp: attempts in progress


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

