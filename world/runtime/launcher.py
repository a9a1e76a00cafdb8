"""``auvfleet run``: launch a fleet as real OS processes and supervise it.

The launcher writes the run folder (resolved scenario, seed, versions, run id), creates the run's
secret (handed to the children in their environment, never on a command line, never logged), starts
the world process with ``subprocess`` and one process per vehicle, relays progress, and shuts
everything down cleanly on Ctrl-C, SIGTERM or any failure. :class:`world.runtime.supervisor.Supervisor`
is the one place that starts, watches and stops processes. Vehicles are forked from a warm fork server
(``world/runtime/forkserver.py``: imports and compiled kernels loaded once, no zenoh session and no
thread at fork time), or, with ``AUVFLEET_SPAWN=exec`` or if the server cannot start, each started
with ``subprocess``; either way a vehicle is ``python -m vehicle`` in its own session.
"""
from __future__ import annotations

import os
import platform
import queue
import signal
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from comms.auth import ENV_NAME, new_secret, secret_to_env
from comms.runfolder import RunFolder
from comms.zenoh_config import endpoint_for_run
from world.runtime.forkserver import ForkServer
from world.runtime.forkserver import enabled as forkserver_enabled
from world.runtime.outcome import death_lines, outcome
from world.runtime.supervisor import Child, Supervisor  # noqa: F401  (re-exported)

SECRET_ENV = ENV_NAME
WARM_BUDGET_S = 900.0   # longest wait for the vehicle fork server to warm up (a cold numba cache compiles)


def versions() -> dict:
    out: dict[str, str | None] = {"python": platform.python_version(), "platform": platform.platform()}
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


class Progress:
    """A tqdm progress bar of simulated time, with the real-time factor and vehicles alive
    (updated at most every ``every_s`` wall seconds when the stream is not a terminal)."""

    def __init__(self, stream=sys.stderr, every_s: float = 2.0) -> None:
        self.stream = stream
        self.every_s = every_s
        self.bar: Any = None

    def show(self, ev: dict, t_max: float, n: int) -> None:
        from tqdm import tqdm
        if self.bar is None:
            tty = self.stream.isatty()
            self.bar = tqdm(total=round(t_max, 3), unit="s sim", file=self.stream, dynamic_ncols=True,
                            mininterval=0.2 if tty else self.every_s, leave=True,
                            bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s sim [{elapsed}<{remaining}{postfix}]")
        self.bar.set_postfix_str(f"x{ev.get('rtf', 0):.1f} real time, alive {len(ev.get('alive', []))}/{n}",
                                 refresh=False)
        self.bar.update(max(0.0, min(float(ev["t"]), self.bar.total) - self.bar.n))

    def done(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def default_run_dir(scenario, root: Path = Path("runs")) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = root / f"{scenario.run.name}-s{scenario.seed}-{stamp}"
    p, i = base, 1
    while p.exists():
        i += 1
        p = Path(f"{base}-{i}")
    return p


def warm_kernels(scenario, stream=None) -> float:
    """Compile (cold numba cache) or load every vehicle kernel in the launcher, once, before exec'd
    vehicles start: the cache is then written by one process, not by every vehicle at once in the
    middle of the run (where a compile can outlast the world's ack deadline). A cold cache shows
    "compiling kernels (first run only)" on ``stream``."""
    from vehicle.kernels.coldstart import compile_all
    return compile_all(scenario, stream=stream)["seconds"]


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
        from vehicle.kernels.coldstart import cold, wait_line
        shown = None if quiet or not cold() else sys.stderr     # the first run says why it waits
        if not forkserver_enabled(env):
            warm_kernels(scenario, shown)       # before the world starts its join clock
        else:
            RunFolder(run_dir).make()
            sup.forkserver = ForkServer.start(resolved, env, open(RunFolder(run_dir).stderr("forkserver"), "ab"))
        # with a fork server the vehicles exist only once it is warm (a cold numba cache: it compiles
        # first); the world then waits longer and the launcher applies join_timeout_s from the spawn
        world_join_s = join_timeout_s + (WARM_BUDGET_S if sup.forkserver is not None else 0.0)
        world = sup.start("world", [sys.executable, "-m", "world", *common, "--endpoint", endpoint,
                                    "--join-timeout", str(world_join_s)], read_events=True)
        # wait for the router to listen before starting its clients
        deadline = time.monotonic() + 30.0
        listening = False
        ev: dict | None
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
        if sup.forkserver is not None:
            warm_deadline = time.monotonic() + WARM_BUDGET_S
            waiting = wait_line(shown) if shown is not None else None
            while (not sup.forkserver.wait_ready(0.5) and sup.forkserver.alive() and not interrupted
                   and world.proc.poll() is None and time.monotonic() < warm_deadline):
                if waiting is not None:
                    waiting[0]()
            if waiting is not None:
                waiting[1]()
            if not sup.forkserver.wait_ready(0.0):
                sup.forkserver.kill()               # warm-up failed or timed out: never leave it running
                sup.forkserver = None               # and start the vehicles one by one
            if sup.forkserver is None and not interrupted and world.proc.poll() is None:
                warm_kernels(scenario, shown)   # the world's join budget includes WARM_BUDGET_S
        spawned_at = time.monotonic()
        for v in scenario.vehicles:
            if interrupted or world.proc.poll() is not None:
                break
            sup.start_vehicle(f"vehicle-{v.id}", [*common, "--id", str(v.id), "--endpoint", endpoint])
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
            if not started and time.monotonic() - spawned_at > join_timeout_s and world.proc.poll() is None:
                raise RuntimeError(f"the vehicles did not join within {join_timeout_s:.0f} s")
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
        try:
            if progress:
                progress.done()
            sup.stop_all()
        finally:
            if sup.forkserver is not None:     # every exit path, a failed launch included
                sup.forkserver.close()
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
    last_words = {name: folder.last_line(folder.stderr(name)) for name in sup.children if name != "world"}
    record.update({
        "status": state,
        "reason": reason,
        "ended": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_s": time.monotonic() - t0,
        "exit_codes": exit_codes,
        "exit_times": {name: c.ended for name, c in sup.children.items()},
        "stop_reason": summary.get("stop_reason"),
        "world_exit": (world_end or {}).get("reason"),
        "deaths": death_lines(summary, exit_codes, last_words),
    })
    if status.get("error"):
        record["error"] = status["error"]
    folder.write_json(folder.record, record)
    return record
