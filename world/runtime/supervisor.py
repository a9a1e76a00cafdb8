"""The Supervisor: the one place that starts, watches and stops the processes of a run.

Children are started with ``subprocess`` in their own session, with stdout/stderr to the run
folder's logs (the world's stdout is read as JSON events); vehicles may instead be forked from the
run's warm fork server (``start_vehicle``, ``world/runtime/forkserver.py``: same session, files and
exit codes, a :class:`ForkedProc` with the ``Popen`` surface); ``stop_all`` sends SIGTERM and
SIGCONT (a stopped, frozen process must wake to exit) and SIGKILLs what is left after a grace time.
"""
from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from comms.runfolder import RunFolder
from world.runtime.forkserver import ForkedProc, ForkServer


@dataclass
class Child:
    name: str
    proc: subprocess.Popen | ForkedProc
    started: float
    returncode: int | None = None
    ended: float | None = None


@dataclass
class Supervisor:
    """Starts, watches and stops the processes of one run."""

    run_dir: Path
    env: dict
    children: dict[str, Child] = field(default_factory=dict)
    events: "queue.Queue[dict]" = field(default_factory=queue.Queue)
    forkserver: ForkServer | None = None       # warm vehicle fork server (world/runtime/forkserver.py)

    def start_vehicle(self, name: str, args: list[str]) -> Child:
        """``python -m vehicle args``: forked from the warm fork server when there is one (same
        run-folder files, own session), else started as its own interpreter."""
        if self.forkserver is not None:
            folder = RunFolder(self.run_dir)
            folder.make()
            proc = self.forkserver.spawn(name, args, str(folder.stdout(name)), str(folder.stderr(name)))
            if proc is not None:
                child = Child(name, proc, time.time())
                self.children[name] = child
                return child
        return self.start(name, [sys.executable, "-m", "vehicle", *args])

    def start(self, name: str, argv: list[str], *, read_events: bool = False) -> Child:
        folder = RunFolder(self.run_dir)
        folder.make()
        err = open(folder.stderr(name), "ab")
        out = subprocess.PIPE if read_events else open(folder.stdout(name), "ab")
        proc = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=self.env,
                                cwd=os.getcwd(), start_new_session=True)
        child = Child(name, proc, time.time())
        self.children[name] = child
        if read_events:
            threading.Thread(target=self._read_events, args=(name, proc), daemon=True).start()
        return child

    def _read_events(self, name: str, proc: subprocess.Popen) -> None:
        for line in proc.stdout:   # type: ignore[union-attr]
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            if isinstance(ev, dict):
                ev["_from"] = name
                self.events.put(ev)

    def poll(self) -> list[Child]:
        """Children that ended since the last poll."""
        ended = []
        for c in self.children.values():
            if c.returncode is None and c.proc.poll() is not None:
                c.returncode, c.ended = c.proc.returncode, time.time()
                ended.append(c)
        return ended

    def running(self) -> list[Child]:
        return [c for c in self.children.values() if c.returncode is None and c.proc.poll() is None]

    def stop_all(self, grace_s: float = 5.0) -> None:
        """SIGTERM (and SIGCONT) everybody still running, then SIGKILL whoever is left after ``grace_s``."""
        for c in self.running():
            try:
                c.proc.send_signal(signal.SIGTERM)
                c.proc.send_signal(signal.SIGCONT)   # a stopped (frozen) process must wake to exit
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace_s
        for c in self.children.values():
            left = max(0.0, deadline - time.monotonic())
            try:
                c.proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait()
        self.poll()

    def wait_all(self, timeout_s: float) -> bool:
        """Wait for every child to end by itself; False if some are still running at the deadline."""
        deadline = time.monotonic() + timeout_s
        while self.running():
            if time.monotonic() >= deadline:
                return False
            for c in self.running():
                try:
                    c.proc.wait(timeout=0.02)
                except subprocess.TimeoutExpired:
                    pass
            self.poll()
        self.poll()
        return True
