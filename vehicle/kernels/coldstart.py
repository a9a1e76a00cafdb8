"""Cold start of the compiled kernels (issue 22): is the numba cache cold, and compile it with a
visible progress line.

A fresh install has no machine code in ``vehicle/kernels/__pycache__``; the first process that
uses the kernels compiles them (30-50 s of CPU on the 2-core machine). ``auvfleet kernels`` (run
once after install: the Makefile's install step) does it ahead with a progress line, and a run that
meets a cold cache says "compiling kernels (first run only)" instead of sitting at 0 %.

:func:`cold` reads numba's own cache index of every kernel (an index whose source stamp no longer
matches, after an edit, counts as cold); :func:`compile_all` runs :func:`vehicle.kernels.warm_up`
while a listener on numba's compile events counts the functions compiled.
"""
from __future__ import annotations

import sys
import threading
import time

MODULES = ("guidance", "noise", "obstacles", "peers", "plant", "ukf")
BANNER = "compiling kernels (first run only)"


def _dispatchers():
    import importlib
    for name in MODULES:
        mod = importlib.import_module(f"vehicle.kernels.{name}")
        for obj in vars(mod).values():
            if (hasattr(obj, "py_func") and hasattr(obj, "_cache") and obj.py_func.__module__ == mod.__name__
                    and getattr(obj, "targetoptions", {}).get("inline", "never") == "never"):
                yield obj                                    # (an inline="always" helper has no cache of its own)


def cold() -> bool:
    """True when some kernel has no usable machine code in the numba cache (a fresh clone, an
    edited kernel source, a new numba). False with the numpy backend (nothing to compile)."""
    from vehicle import kernels
    if not kernels.compiled():
        return False
    try:
        for d in _dispatchers():
            if not d._cache._cache_file._load_index():      # numba's index: {} when absent or stale
                return True
    except AttributeError:                                   # another numba's cache internals: assume warm
        return False
    return False


class _Counter:
    """Counts numba's finished compilations (``numba:compile`` events) of this process."""

    def __init__(self) -> None:
        from numba.core import event
        self.n = 0
        self._event = event
        counter = self

        class _L(event.Listener):
            def on_start(self, ev) -> None:
                pass

            def on_end(self, ev) -> None:
                counter.n += 1

        self._listener = _L()

    def __enter__(self) -> _Counter:
        self._event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc) -> None:
        self._event.unregister("numba:compile", self._listener)


def compile_all(scenario=None, stream=sys.stderr, every_s: float = 1.0) -> dict:
    """Compile (cold) or load (warm) every kernel with the run's argument types, showing one
    progress line on ``stream`` while it compiles. Returns ``{"cold", "seconds", "functions"}``."""
    from vehicle import kernels
    was_cold = cold()
    if not kernels.compiled():
        return {"cold": False, "seconds": 0.0, "functions": 0}
    t0 = time.monotonic()
    done = threading.Event()
    with _Counter() as count:
        ticker = None
        if was_cold and stream is not None:
            tty = getattr(stream, "isatty", lambda: False)()

            def show() -> None:
                while not done.wait(every_s if tty else 5.0 * every_s):
                    line = f"{BANNER}: {count.n} functions, {time.monotonic() - t0:.0f} s"
                    stream.write(f"\r{line}" if tty else f"{line}\n")
                    stream.flush()
            stream.write(f"{BANNER} ...\n")
            stream.flush()
            ticker = threading.Thread(target=show, name="kernel-compile-progress", daemon=True)
            ticker.start()
        try:
            kernels.warm_up(scenario)
        finally:
            done.set()
            if ticker is not None:
                ticker.join()
        n = count.n
    seconds = time.monotonic() - t0
    if was_cold and stream is not None:
        stream.write(f"\r{BANNER}: {n} functions compiled in {seconds:.1f} s (cached for later runs)\n")
        stream.flush()
    return {"cold": was_cold, "seconds": seconds, "functions": n}


def wait_line(stream=sys.stderr):
    """For a process that waits while ANOTHER one compiles (the launcher waiting for the fork
    server): prints the banner now and returns ``tick()``, which shows the seconds waited
    (at most every 5 s) and ``close()``."""
    t0 = time.monotonic()
    last = [t0]
    stream.write(f"{BANNER} ...\n")
    stream.flush()

    def tick() -> None:
        now = time.monotonic()
        if now - last[0] >= 5.0:
            last[0] = now
            stream.write(f"{BANNER}: {now - t0:.0f} s\n")
            stream.flush()

    def close() -> None:
        stream.write(f"{BANNER}: done in {time.monotonic() - t0:.1f} s (cached for later runs)\n")
        stream.flush()
    return tick, close
