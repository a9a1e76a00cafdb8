"""Run logs: each process appends msgpack records to its own file; a reader loads a run into numpy.

A log file is a plain concatenation of msgpack maps, each with a ``"kind"`` key. The writer buffers
records, hands them to the OS at every :meth:`LogWriter.commit` (the process shells commit once per
tick, so a killed process loses at most the tick in progress) and fsyncs them every ``flush_every``
records or ``flush_s`` seconds of wall time, and on close. The reader stops at
a truncated or damaged tail and reports how many bytes it could not read.
"""
from __future__ import annotations

import os
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import msgpack
import numpy as np

from config.fields import param


@dataclass(frozen=True, kw_only=True)
class LogParams:
    flush_every: int = param(200, "records", "design choice", "flush after this many records")
    flush_s: float = param(1.0, "s (wall)", "design choice", "flush at least this often")
    step_every: int = param(1, "samples", "design choice",
                            "log every n-th estimator sample of a vehicle (1 = every sample)")

    def __post_init__(self) -> None:
        if self.flush_every < 1 or self.step_every < 1:
            raise ValueError("flush_every and step_every must be >= 1")
        if not self.flush_s > 0:
            raise ValueError("flush_s must be > 0")


def _default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot log {type(obj).__name__}")


class LogWriter:
    """Append-only msgpack log with bounded loss on a crash."""

    def __init__(self, path: Path, params: LogParams | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.params = params or LogParams()
        self._fh = open(self.path, "ab", buffering=0)
        self._packer = msgpack.Packer(default=_default, use_bin_type=True)
        self._buf: list[bytes] = []
        self._last_flush = time.monotonic()
        self.records = 0

    def write(self, kind: str, **fields) -> None:
        fields["kind"] = kind
        self._buf.append(self._packer.pack(fields))
        self.records += 1
        if (len(self._buf) >= self.params.flush_every
                or time.monotonic() - self._last_flush >= self.params.flush_s):
            self.flush()

    def commit(self) -> None:
        """Hand the buffered records to the OS (no fsync): they survive the process being killed.
        Process shells call this once per tick, so SIGKILL loses at most the tick in progress."""
        if self._buf and self._fh is not None:
            self._fh.write(b"".join(self._buf))
            self._buf.clear()

    def flush(self) -> None:
        """Commit and fsync (survives a machine crash too); done every flush interval."""
        self.commit()
        if self._fh is not None:
            os.fsync(self._fh.fileno())
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._fh is not None:
            self.flush()
            self._fh.close()
            self._fh = None  # type: ignore[assignment]

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class LogContents:
    records: list[dict]
    unread_bytes: int   # bytes at the tail that did not form a whole record


def read_records(path: Path) -> LogContents:
    """Every whole record of a log file; a truncated or damaged tail is counted, not raised."""
    data = Path(path).read_bytes()
    unpacker = msgpack.Unpacker(raw=False, strict_map_key=False)
    unpacker.feed(data)
    records: list[dict] = []
    consumed = 0
    try:
        for rec in unpacker:
            if isinstance(rec, dict):
                records.append(rec)
            consumed = unpacker.tell()
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError):
        pass
    return LogContents(records=records, unread_bytes=len(data) - consumed)


def _stack(rows: list[dict]) -> dict[str, np.ndarray]:
    """Records of one kind -> dict of numpy arrays (numeric fields) or lists (others)."""
    out: dict[str, np.ndarray] = {}
    if not rows:
        return out
    keys = [k for k in rows[0] if k != "kind"]
    for k in keys:
        vals = [r.get(k) for r in rows]
        try:
            arr = np.asarray(vals, dtype=float)
            out[k] = arr
        except (TypeError, ValueError):
            out[k] = vals  # type: ignore[assignment]
    return out


@dataclass
class ProcessLog:
    name: str
    by_kind: dict[str, list[dict]]
    unread_bytes: int

    def table(self, kind: str) -> dict[str, np.ndarray]:
        return _stack(self.by_kind.get(kind, []))

    def first(self, kind: str) -> dict | None:
        rows = self.by_kind.get(kind)
        return rows[0] if rows else None

    def last(self, kind: str) -> dict | None:
        rows = self.by_kind.get(kind)
        return rows[-1] if rows else None


def load_log(path: Path) -> ProcessLog:
    contents = read_records(path)
    by_kind: dict[str, list[dict]] = defaultdict(list)
    for rec in contents.records:
        by_kind[str(rec.get("kind"))].append(rec)
    return ProcessLog(name=Path(path).stem, by_kind=dict(by_kind), unread_bytes=contents.unread_bytes)


def vehicle_log_path(run_dir: Path, vid: int) -> Path:
    from comms.runfolder import RunFolder
    return RunFolder(run_dir).vehicle_log(vid)


def world_log_path(run_dir: Path) -> Path:
    from comms.runfolder import RunFolder
    return RunFolder(run_dir).world_log
