"""RunFolder: the one object that knows the file names of a run folder.

```
RUN_DIR/
  scenario.toml      the resolved scenario           run.json       the run record (status, exit codes)
  summary.json       the world's summary             metrics.json   the metrics of the run
  report.md          the report                      figures/       its figures
  sweep.json         a sweep's record of the run (key, status, error, host; world.runtime.sweep)
  logs/world.msgpack, logs/vehicle-<id>.msgpack      one append-only log per process
  logs/<name>.err, logs/<name>.out                   each child process's stderr / stdout
  zenoh.sock         the router's unix socket (default transport)
```

JSON is written strictly (:func:`dumps`): NaN and infinities become ``null``, never ``Infinity``.
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_VEHICLE_LOG = re.compile(r"^vehicle-(0|[1-9][0-9]*)\.msgpack$")


def strict(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None and numpy values made plain."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if hasattr(obj, "tolist") and callable(obj.tolist):      # numpy arrays and scalars
        return strict(obj.tolist())
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text (no NaN/Infinity tokens)."""
    return json.dumps(strict(obj), indent=indent, allow_nan=False)


@dataclass(frozen=True)
class RunFolder:
    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    # -- names -------------------------------------------------------------------------------
    @property
    def scenario(self) -> Path:
        return self.root / "scenario.toml"

    @property
    def record(self) -> Path:
        return self.root / "run.json"

    @property
    def summary(self) -> Path:
        return self.root / "summary.json"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.json"

    @property
    def sweep_record(self) -> Path:
        return self.root / "sweep.json"

    @property
    def report(self) -> Path:
        return self.root / "report.md"

    @property
    def figures(self) -> Path:
        return self.root / "figures"

    @property
    def logs(self) -> Path:
        return self.root / "logs"

    @property
    def world_log(self) -> Path:
        return self.logs / "world.msgpack"

    def vehicle_log(self, vid: int) -> Path:
        return self.logs / f"vehicle-{int(vid)}.msgpack"

    def vehicle_logs(self) -> dict[int, Path]:
        """vehicle id -> log path of every vehicle log present."""
        out = {}
        if self.logs.is_dir():
            for p in sorted(self.logs.iterdir()):
                m = _VEHICLE_LOG.match(p.name)
                if m:
                    out[int(m.group(1))] = p
        return dict(sorted(out.items()))

    def stderr(self, name: str) -> Path:
        return self.logs / f"{name}.err"

    def stdout(self, name: str) -> Path:
        return self.logs / f"{name}.out"

    def socket_path(self) -> Path:
        return self.root / "zenoh.sock"

    # -- state -------------------------------------------------------------------------------
    def is_run(self) -> bool:
        return self.logs.is_dir()

    def has_logs(self) -> bool:
        return self.logs.is_dir() and any(self.logs.glob("*.msgpack"))

    def make(self) -> None:
        self.logs.mkdir(parents=True, exist_ok=True)

    # -- JSON --------------------------------------------------------------------------------
    def write_json(self, path: Path, obj: Any) -> Path:
        tmp = Path(f"{path}.tmp")
        tmp.write_text(dumps(obj))
        os.replace(tmp, path)
        return path

    def read_json(self, path: Path) -> dict:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    def last_line(self, path: Path, limit: int = 400) -> str:
        """The last non-empty line of a text file (a child's stderr), '' if none."""
        try:
            text = Path(path).read_text(errors="replace")
        except OSError:
            return ""
        lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
        return lines[-1][:limit] if lines else ""
