"""A warm fork server for the vehicle processes of a run (issue 13: fast start-up).

A vehicle process spends most of its start-up CPU importing numpy, numba and the model (~0.5 s) and
loading the compiled kernels from the numba cache (~0.3 s); sixteen of them on two cores take ~7 s
before the first tick. The fork server pays that once: it is started by the launcher (a plain
``subprocess``, like every other child), imports ``vehicle.node``, runs one tick of a throw-away
agent of the run's scenario (every kernel is then loaded), and then forks one child per vehicle on
request (the parsed scenario of the run's file is inherited too, not parsed again). A child is
exactly ``python -m vehicle <args>`` from that point on: its own session
(``setsid``), stdin from /dev/null, stdout/stderr to the run folder's files, its own zenoh session,
its own agent built from the scenario and seed; a forked vehicle computes what an exec'd one does.

Fork safety: the server never opens a zenoh session and starts no thread (it reaps its children
with ``waitpid(WNOHANG)`` in its one loop); numpy's and scipy's OpenBLAS pools are kept off with
``OPENBLAS_NUM_THREADS=1`` (the matrices here are far below OpenBLAS's threading sizes). It checks
that it is single-threaded before each fork and refuses to fork otherwise (the launcher then starts
that vehicle the ordinary way).

Protocol (JSON lines): the launcher writes ``{"spawn": name, "argv": [...], "out": path, "err": path}``
to the server's stdin; the server answers on stdout ``{"event": "ready"}`` once, then
``{"event": "spawned", "name", "pid"}`` or ``{"event": "refused", "name", "why"}`` per request, and
``{"event": "exit", "pid", "code"}`` when a child ends (``code`` as ``Popen.returncode``: negative
for a signal). EOF on stdin: no more requests; the server exits once its children have ended.

``AUVFLEET_SPAWN=exec`` in the launcher's environment turns the fork server off.
"""
from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
import traceback

SPAWN_ENV = "AUVFLEET_SPAWN"


def enabled(env=os.environ) -> bool:
    """Whether the launcher forks vehicles from a warm server (default) or execs each one."""
    return env.get(SPAWN_ENV, "fork").strip().lower() != "exec"


# ---------------------------------------------------------------------------------------- client
class ForkedProc:
    """The ``subprocess.Popen`` surface the Supervisor uses, for a child of the fork server."""

    def __init__(self, server: ForkServer, pid: int) -> None:
        self._server = server
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._server.exit_code(self.pid)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(f"forked pid {self.pid}", timeout or 0.0)
            if not self._server.alive() and self.poll() is None:
                # the server is gone and cannot report: fall back to asking the kernel
                try:
                    os.kill(self.pid, 0)
                except ProcessLookupError:
                    self.returncode = -signal.SIGKILL
                    break
            self._server.changed.wait(0.02)
        return self.returncode  # type: ignore[return-value]

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """The launcher's handle on the fork server process."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        self._exits: dict[int, int] = {}
        self._replies: dict[str, dict] = {}
        self._ready = threading.Event()
        self.changed = threading.Event()
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    @classmethod
    def start(cls, scenario_path, env: dict, stderr) -> ForkServer:
        env = dict(env)
        env["OPENBLAS_NUM_THREADS"] = "1"          # no BLAS thread pool in the server (fork safety)
        proc = subprocess.Popen([sys.executable, "-m", "world.runtime.forkserver", str(scenario_path)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=stderr, env=env,
                                cwd=os.getcwd(), start_new_session=True)
        return cls(proc)

    def _read(self) -> None:
        for line in self.proc.stdout:   # type: ignore[union-attr]
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            kind = ev.get("event")
            with self._lock:
                if kind == "ready":
                    self._ready.set()
                elif kind in ("spawned", "refused"):
                    self._replies[ev["name"]] = ev
                elif kind == "exit":
                    self._exits[int(ev["pid"])] = int(ev["code"])
            self.changed.set()
            self.changed.clear()
        self._ready.set()                          # EOF: the server is gone; wake any waiter
        self.changed.set()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def exit_code(self, pid: int) -> int | None:
        with self._lock:
            return self._exits.get(pid)

    def wait_ready(self, timeout_s: float) -> bool:
        return self._ready.wait(timeout_s) and self.alive()

    def spawn(self, name: str, argv: list[str], out: str, err: str, timeout_s: float = 10.0) -> ForkedProc | None:
        """Fork ``python -m vehicle argv`` as ``name``; None if the server refused or is gone."""
        if not self.alive():
            return None
        req = json.dumps({"spawn": name, "argv": list(argv), "out": str(out), "err": str(err)}) + "\n"
        try:
            self.proc.stdin.write(req.encode())   # type: ignore[union-attr]
            self.proc.stdin.flush()               # type: ignore[union-attr]
        except (BrokenPipeError, OSError):
            return None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                ev = self._replies.pop(name, None)
            if ev is not None:
                return ForkedProc(self, int(ev["pid"])) if ev["event"] == "spawned" else None
            if not self.alive():
                return None
            self.changed.wait(0.01)
        return None

    def close(self, timeout_s: float = 5.0) -> None:
        """No more requests; wait for the server to exit (it does once its children are gone)."""
        try:
            self.proc.stdin.close()               # type: ignore[union-attr]
        except OSError:
            pass
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


# ---------------------------------------------------------------------------------------- server
def _emit(**ev) -> None:
    sys.stdout.write(json.dumps(ev) + "\n")
    sys.stdout.flush()


def _threads() -> int:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 1


def _warm(scenario_path: str) -> None:
    """Import the vehicle process's code and run one tick of a throw-away agent: every compiled
    kernel it uses is loaded (from the numba cache, or compiled) before the first fork."""
    import comms.process_args as pa
    import vehicle.__main__
    import vehicle.node  # noqa: F401
    from vehicle.agent import VehicleAgent
    # a child loads the run's scenario like any vehicle process (``process_args.resolve``); the
    # parsed, validated scenario of the same unchanged file is kept here and inherited instead of
    # parsed again in every child
    real = pa.load_scenario
    cache: dict = {}

    def load_once(path, seed=None, **kw):
        st = os.stat(path)
        key = (os.path.realpath(path), st.st_mtime_ns, st.st_size, seed, tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = real(path, seed=seed, **kw)
        return cache[key]

    pa.load_scenario = load_once
    sc = load_once(scenario_path)
    agent = VehicleAgent(sc, sc.ids[0])
    agent.start_tick(list(sc.obstacles), sc.ids)
    agent.advance()


def _child(req: dict, started_fd: int) -> None:
    """In the forked child: become ``python -m vehicle argv`` and never return. One byte on
    ``started_fd`` tells the server the child has its own session and files (as ``Popen`` returns
    only once the child exists on its own)."""
    code = 1
    try:
        os.setsid()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD):
            signal.signal(sig, signal.SIG_DFL)
        fd = os.open(os.devnull, os.O_RDONLY)
        os.dup2(fd, 0)
        os.close(fd)
        for target, path in ((1, req["out"]), (2, req["err"])):
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            os.dup2(fd, target)
            os.close(fd)
        os.write(started_fd, b"1")
        os.close(started_fd)
        sys.argv = ["python -m vehicle", *req["argv"]]
        from vehicle.__main__ import main
        code = main(list(req["argv"]))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - a child must never return into the server loop
        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(int(code) if isinstance(code, int) else 1)


def serve(scenario_path: str) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the launcher decides; its children get SIGTERM
    t0 = time.monotonic()
    try:
        _warm(scenario_path)
    except Exception as exc:  # noqa: BLE001 - the launcher falls back to exec'd vehicles
        print(f"fork server: warm-up failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    _emit(event="ready", warm_s=round(time.monotonic() - t0, 3), threads=_threads())
    children: set[int] = set()
    buf = b""
    open_in = True
    stdin = sys.stdin.buffer
    while open_in or children:
        while children:                              # reap every child that ended
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                children.clear()
                break
            if pid == 0:
                break
            children.discard(pid)
            _emit(event="exit", pid=pid, code=os.waitstatus_to_exitcode(status))
        if not open_in:
            time.sleep(0.02)
            continue
        ready, _, _ = select.select([stdin], [], [], 0.02)
        if not ready:
            continue
        chunk = os.read(stdin.fileno(), 65536)
        if not chunk:
            open_in = False
            continue
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            try:
                req = json.loads(line)
                name = str(req["spawn"])
            except (ValueError, KeyError, TypeError):
                continue
            if _threads() != 1:
                _emit(event="refused", name=name, why=f"{_threads()} threads")
                continue
            sys.stdout.flush()
            sys.stderr.flush()
            r, w = os.pipe()
            pid = os.fork()
            if pid == 0:
                os.close(r)
                _child(req, w)
            os.close(w)
            select.select([r], [], [], 10.0)            # until the child is on its own (or died)
            os.close(r)
            children.add(pid)
            _emit(event="spawned", name=name, pid=pid)
    return 0


if __name__ == "__main__":
    sys.exit(serve(sys.argv[1]))
