"""Cold start of the kernels (issue 22): the cache check, the progress line, ``auvfleet kernels``."""
from __future__ import annotations

import io
import types

import pytest

from vehicle import kernels
from vehicle.kernels import coldstart

pytestmark = pytest.mark.unit


def _fake(index: dict):
    cache_file = types.SimpleNamespace(_load_index=lambda: index)
    return types.SimpleNamespace(_cache=types.SimpleNamespace(_cache_file=cache_file))


def test_every_cached_kernel_is_checked_and_inline_helpers_are_not():
    names = {d.py_func.__name__ for d in coldstart._dispatchers()}
    assert {"rk4", "total_force_into", "predict", "update", "distance_normal_points"} <= names
    assert not names & {"_deriv", "wrap", "_rate_limit"}          # inline="always": no cache of their own


def test_cold_reads_numbas_index(monkeypatch):
    monkeypatch.setattr(coldstart, "_dispatchers", lambda: iter([_fake({"sig": 1}), _fake({})]))
    assert coldstart.cold()                                       # one kernel without machine code
    monkeypatch.setattr(coldstart, "_dispatchers", lambda: iter([_fake({"sig": 1})]))
    assert not coldstart.cold()
    prev = kernels.set_backend("numpy")
    try:
        monkeypatch.setattr(coldstart, "_dispatchers", lambda: iter([_fake({})]))
        assert not coldstart.cold()                               # the numpy oracle compiles nothing
    finally:
        kernels.set_backend(prev)


def test_a_cold_cache_says_compiling_kernels_first_run_only(monkeypatch):
    monkeypatch.setattr(coldstart, "cold", lambda: True)
    monkeypatch.setattr(kernels, "warm_up", lambda scenario=None: 0.0)
    out = io.StringIO()
    r = coldstart.compile_all(stream=out)
    assert r["cold"] and out.getvalue().startswith("compiling kernels (first run only) ...\n")
    assert "functions compiled in" in out.getvalue().splitlines()[-1]
    monkeypatch.setattr(coldstart, "cold", lambda: False)
    quiet = io.StringIO()
    assert not coldstart.compile_all(stream=quiet)["cold"] and quiet.getvalue() == ""   # warm: silent


def test_the_launchers_wait_line():
    out = io.StringIO()
    tick, close = coldstart.wait_line(out)
    tick()
    close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "compiling kernels (first run only) ..." and lines[-1].startswith(
        "compiling kernels (first run only): done in")


def test_kernels_command_reports_a_warm_cache(monkeypatch, capsys):
    from world.runtime.cli import main
    monkeypatch.setattr(coldstart, "cold", lambda: False)
    monkeypatch.setattr(kernels, "warm_up", lambda scenario=None: 0.0)
    prev = kernels.set_backend("numba")
    try:
        assert main(["kernels"]) == 0
    finally:
        kernels.set_backend(prev)
    assert capsys.readouterr().err.startswith("kernels: cache warm, loaded in")
