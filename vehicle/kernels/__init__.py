"""Compiled hot path (issue 13): numba kernels behind the readable numpy functions.

The numpy implementations stay where they are (``vehicle.dynamics``, ``vehicle.guidance``,
``comms.obstacles`` ...) as the test oracle; the kernels here replace their inner math behind the
same public functions, so callers do not change. Every kernel is ``njit(cache=True)`` and takes
only floats and float arrays (no Python objects inside).

Switch: the environment variable ``AUVFLEET_KERNELS`` selects the path for the whole process (and
its children, which inherit the environment): ``numba`` (default) or ``numpy`` (the oracle, for
comparisons and debugging). Tests flip it in-process with :func:`set_backend`.

Cache: numba writes the compiled machine code next to the sources (``vehicle/kernels/__pycache__``,
``*.nbi``/``*.nbc``); a fresh clone compiles each kernel on its first call (seconds, once) and later
processes load it from there. ``NUMBA_CACHE_DIR`` moves it (e.g. for a read-only install).
"""
from __future__ import annotations

import os

ENV_VAR = "AUVFLEET_KERNELS"
BACKENDS = ("numba", "numpy")


def _from_env() -> str:
    value = os.environ.get(ENV_VAR, "numba").strip().lower() or "numba"
    if value not in BACKENDS:
        raise ValueError(f"{ENV_VAR} must be one of {BACKENDS}, got {value!r}")
    return value


_backend = _from_env()


def backend() -> str:
    """The active path: ``"numba"`` (compiled kernels) or ``"numpy"`` (the readable oracle)."""
    return _backend


def compiled() -> bool:
    """True when the compiled kernels are in use."""
    return _backend == "numba"


def set_backend(name: str) -> str:
    """Select the path in this process (tests, benchmarks); returns the previous one."""
    global _backend
    if name not in BACKENDS:
        raise ValueError(f"kernel backend must be one of {BACKENDS}, got {name!r}")
    previous, _backend = _backend, name
    return previous


__all__ = ["ENV_VAR", "BACKENDS", "backend", "compiled", "set_backend"]
