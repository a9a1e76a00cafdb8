"""``auvfleet run``: launch a fleet as real OS processes and supervise it.

The launcher writes the run folder (resolved scenario, seed, versions, run id), creates the run's
secret (handed to the children in their environment, never on a command line, never logged), starts
the world process and one process per vehicle with ``subprocess`` (never ``fork``), relays progress,
and shuts everything down cleanly on Ctrl-C, SIGTERM or any failure. :class:`Supervisor` is the one
place that starts, watches and stops processes.
"""
from __future__ import annotations

import json
import os
import platform
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from comms.auth import ENV_NAME, new_secret, secret_to_env
from comms.runfolder import RunFolder
from comms.zenoh_config import endpoint_for_run
from world.runtime.outcome import death_lines, outcome

SECRET_ENV = ENV_NAME


def versions() -> dict:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for mod in ("numpy", "scipy", "zenoh", "filterpy", "msgpack"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", "?")
        except Exception:
            out[mod] = None
    try:
        from importlib.metadata import version
        out["auvfleet"] = version("auvfleet")
        out["eclipse-zenoh"] = version("eclipse-zenoh")
    except Exception:
        pass
    return out


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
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


class Progress:
    """One status line: sim time, real-time factor, vehicles alive."""

    def __init__(self, stream=sys.stderr, every_s: float = 2.0) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.every_s = every_s
        self.last = 0.0

    def show(self, ev: dict, t_max: float, n: int) -> None:
        now = time.monotonic()
        if not self.tty and now - self.last < self.every_s:
            return
        self.last = now
        line = (f"t = {ev['t']:7.1f} / {t_max:.0f} s   x{ev.get('rtf', 0):5.1f} real time   "
                f"alive {len(ev.get('alive', []))}/{n}")
        if self.tty:
            self.stream.write("\r" + line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def done(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def default_run_dir(scenario, root: Path = Path("runs")) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = root / f"{scenario.run.name}-s{scenario.seed}-{stamp}"
    p, i = base, 1
    while p.exists():
        i += 1
        p = Path(f"{base}-{i}")
    return p


class RunDirInUse(RuntimeError):
    pass


def prepare_run_dir(scenario, run_dir: Path, run_id: str, extra: dict | None = None) -> Path:
    """Create the run folder and write the resolved scenario and run.json. A folder that already
    holds logs is refused: logs are append-only, and two runs in one folder would mix."""
    folder = RunFolder(run_dir)
    if folder.has_logs():
        raise RunDirInUse(f"{run_dir}: already holds a run's logs; choose another --out or delete it")
    folder.make()
    folder.scenario.write_text(scenario.to_toml())
    info = {"scenario": scenario.source, "name": scenario.run.name, "seed": scenario.seed,
            "run_id": run_id, "versions": versions(), "argv": sys.argv,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **(extra or {})}
    folder.write_json(folder.record, info)
    return folder.scenario


def launch(scenario, run_dir: Path, *, quiet: bool = False, inherit_signals: bool = True,
           on_event=None, join_timeout_s: float = 60.0, secret: bytes | None = None) -> dict:
    """Run ``scenario`` as a multi-process fleet. Returns the run record written to run.json.

    ``on_event(event, supervisor)`` is called for every event the world emits (tests use it to
    inject faults); ``secret`` defaults to a fresh random per-run key.
    """
    run_dir = Path(run_dir)
    run_id = uuid.uuid4().hex[:12]
    endpoint = endpoint_for_run(scenario.zenoh, run_dir, run_id)
    resolved = prepare_run_dir(scenario, run_dir, run_id, {"mode": "processes", "endpoint": endpoint})
    env = dict(os.environ)
    env[SECRET_ENV] = secret_to_env(secret if secret is not None else new_secret())
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RUST_LOG", "error")
    sup = Supervisor(run_dir, env)
    progress = None if quiet else Progress()
    status = {"status": "running"}
    interrupted: list[str] = []

    old_handlers = {}
    if inherit_signals and threading.current_thread() is threading.main_thread():
        def on_signal(signum, _frame):
            interrupted.append(signal.Signals(signum).name)
        for s in (signal.SIGINT, signal.SIGTERM):
            old_handlers[s] = signal.signal(s, on_signal)

    common = ["--scenario", str(resolved), "--run-dir", str(run_dir), "--run-id", run_id]
    t0 = time.monotonic()
    world_end: dict | None = None
    started = False
    try:
        world = sup.start("world", [sys.executable, "-m", "world", *common, "--endpoint", endpoint,
                                    "--join-timeout", str(join_timeout_s)], read_events=True)
        # wait for the router to listen before starting its clients
        deadline = time.monotonic() + 30.0
        listening = False
        while not listening and time.monotonic() < deadline and not interrupted:
            try:
                ev = sup.events.get(timeout=0.2)
            except queue.Empty:
                if world.proc.poll() is not None:
                    break
                continue
            listening = ev.get("event") == "listening"
        if not listening:
            raise RuntimeError("the world process did not start listening "
                               f"(see {run_dir / 'logs' / 'world.err'})")
        for v in scenario.vehicles:
            sup.start(f"vehicle-{v.id}", [sys.executable, "-m", "vehicle", *common, "--id", str(v.id),
                                          "--endpoint", endpoint])
        while True:
            if interrupted:
                status["status"] = f"interrupted ({interrupted[0]})"
                break
            try:
                ev = sup.events.get(timeout=0.2)
            except queue.Empty:
                ev = None
            if ev is not None:
                if on_event is not None:
                    on_event(ev, sup)
                kind = ev.get("event")
                if kind == "progress" and progress:
                    progress.show(ev, scenario.world.t_max_s, len(scenario.vehicles))
                elif kind == "started":
                    started = True
                elif kind == "end":
                    world_end = ev
            sup.poll()
            if not started:
                # a vehicle that ends before the fleet started is a start-up failure: stop now
                early = [c for c in sup.children.values() if c.name != "world" and c.returncode is not None]
                if early:
                    c = early[0]
                    said = RunFolder(run_dir).last_line(RunFolder(run_dir).stderr(c.name))
                    raise RuntimeError(f"{c.name} exited with code {c.returncode} before the start"
                                       + (f": {said}" if said else ""))
            if world.returncode is not None:
                # drain the last events, give the vehicles time to exit on their own
                time.sleep(0.05)
                while not sup.events.empty():
                    ev = sup.events.get()
                    if ev.get("event") == "end":
                        world_end = ev
                if not sup.wait_all(10.0):
                    sup.stop_all()
                if world.returncode not in (0, 1):
                    said = RunFolder(run_dir).last_line(RunFolder(run_dir).stderr("world"))
                    status["error"] = f"the world process ended with code {world.returncode}" + \
                        (f": {said}" if said else "")
                break
    except Exception as exc:
        status["error"] = str(exc) if isinstance(exc, RuntimeError) else f"{type(exc).__name__}: {exc}"
    finally:
        if progress:
            progress.done()
        sup.stop_all()
        for s, h in old_handlers.items():
            signal.signal(s, h)
    folder = RunFolder(run_dir)
    record = folder.read_json(folder.record)
    summary = folder.read_json(folder.summary)
    exit_codes = {name: c.returncode for name, c in sup.children.items()}
    interrupted_by = status["status"][len("interrupted ("):-1] if status["status"].startswith("interrupted") else None
    if not summary and "error" not in status and interrupted_by is None:
        status["error"] = "the world wrote no summary"
    state, reason = outcome(summary, error=status.get("error"), interrupted=interrupted_by)
    said = {name: folder.last_line(folder.stderr(name)) for name in sup.children if name != "world"}
    record.update({
        "status": state,
        "reason": reason,
        "ended": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_s": time.monotonic() - t0,
        "exit_codes": exit_codes,
        "exit_times": {name: c.ended for name, c in sup.children.items()},
        "stop_reason": summary.get("stop_reason"),
        "world_exit": (world_end or {}).get("reason"),
        "deaths": death_lines(summary, exit_codes, said),
    })
    if status.get("error"):
        record["error"] = status["error"]
    folder.write_json(folder.record, record)
    return record
