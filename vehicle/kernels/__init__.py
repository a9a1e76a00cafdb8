"""Compiled (numba) kernels of the hot path (issue 13).

Every kernel here has a readable numpy twin where the model lives (``vehicle.dynamics.derivative``,
``vehicle.integrator.rk4_step``, ``vehicle.estimation.ukf.SPUKF``...), which is the test oracle:
``tests/test_kernels_*.py`` check compiled == reference to 1e-12 relative on random inputs.
The public functions dispatch to the kernels; callers do not change.

Backend: ``AUVFLEET_KERNELS=numpy`` in the environment selects the numpy reference everywhere
(``numba``, the default, the compiled kernels). The choice is read once, at import; child processes
inherit it. ``set_backend`` switches it at run time (tests, benchmarks).

Kernels are ``njit(cache=True)``: the first use on a fresh clone compiles them (a few seconds) and
writes the machine code to ``__pycache__`` next to this package's sources; later processes load it.
"""
from __future__ import annotations

import os

BACKENDS = ("numba", "numpy")
_backend = os.environ.get("AUVFLEET_KERNELS", "numba").strip().lower() or "numba"
if _backend not in BACKENDS:
    raise ValueError(f"AUVFLEET_KERNELS must be one of {BACKENDS}, got {_backend!r}")


def backend() -> str:
    """The active backend: ``"numba"`` (compiled kernels) or ``"numpy"`` (the reference)."""
    return _backend


def compiled() -> bool:
    """True when the public functions run the compiled kernels."""
    return _backend == "numba"


def set_backend(name: str) -> str:
    """Select the backend for this process; returns the previous one."""
    global _backend
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    prev, _backend = _backend, name
    return prev
