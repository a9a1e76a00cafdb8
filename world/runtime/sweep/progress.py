"""The sweep's progress: one status line (done / running / failed / remaining, rate, ETA)."""
from __future__ import annotations

import math
import sys
import time

from world.runtime.sweep.results import RunResult


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class SweepProgress:
    """One status line for the whole sweep: done / running / failed / remaining, runs per minute,
    ETA, and the Dask dashboard's address when there is one. On a terminal it is a tqdm line
    redrawn in place; otherwise a plain line at most every ``every_s`` (and at the end)."""

    def __init__(self, name: str, total: int, skipped: int, stream=sys.stderr, every_s: float = 10.0,
                 dashboard: str | None = None) -> None:
        self.name, self.total, self.skipped, self.stream = name, total, skipped, stream
        self.every_s, self.dashboard = every_s, dashboard
        self.t0 = time.monotonic()
        self.completed = skipped          # completed runs (skipped ones included)
        self.failed = 0
        self.running = 0
        self.new = 0                      # runs finished in this session (completed or failed)
        self._last_print = -math.inf
        self._last_text = ""
        self.bar = None
        if getattr(stream, "isatty", lambda: False)():
            from tqdm import tqdm
            self.bar = tqdm(total=total, file=stream, bar_format="{desc}", dynamic_ncols=True, leave=True)

    def line(self) -> str:
        el = time.monotonic() - self.t0
        remaining = max(0, self.total - self.completed - self.failed - self.running)
        rate = self.new / (el / 60.0) if el > 0 and self.new else 0.0
        left = remaining + self.running
        eta = "0:00:00" if not left else (_hms(left / rate * 60.0) if rate > 0 else "?")
        text = (f"sweep {self.name}: {self.completed} done, {self.running} running, {self.failed} failed, "
                f"{remaining} remaining of {self.total} | {rate:.1f} runs/min | elapsed {_hms(el)} | ETA {eta}")
        if self.dashboard:
            text += f" | dashboard {self.dashboard}"
        return text

    def show(self, force: bool = False) -> None:
        text = self.line()
        if self.bar is not None:
            self.bar.set_description_str(text, refresh=True)
            return
        now = time.monotonic()
        if force or (now - self._last_print >= self.every_s and text != self._last_text):
            self._last_print, self._last_text = now, text
            print(text, file=self.stream, flush=True)

    def update(self, res: RunResult, running: int) -> None:
        self.new += 1
        self.running = running
        if res.status == "completed":
            self.completed += 1
        else:
            self.failed += 1
            self.note(f"sweep {self.name}: run {res.spec.name} {res.status}: {res.error}")
        self.show()

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.set_description_str(self.line(), refresh=True)
            self.bar.close()
        else:
            self.show(force=True)

