"""Shared fixtures: short scenarios for fleet tests, a run-folder helper."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))   # tests import helpers from each other

# Every test has exactly one tier marker: `unit` (pure functions, one component), `integration`
# (several components in one process: in-process fleets, the CLI, zenoh sessions inside the test
# process) or `system` (real OS processes over zenoh). A test or module may mark itself; otherwise
# its file decides here. `slow` is orthogonal (minutes-long runs). `make test-fast` = unit + integration
# without slow.
TIERS = ("unit", "integration", "system")
INTEGRATION_FILES = {
    "test_bad_config.py", "test_estimation_closed_loop.py", "test_report.py", "test_scenarios.py",
    "test_sensor_storm.py", "test_sweep.py", "test_zenoh_config.py",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        tiers = [t for t in TIERS if item.get_closest_marker(t) is not None]
        if not tiers:
            item.add_marker("integration" if item.path.name in INTEGRATION_FILES else "unit")


def pytest_sessionstart(session):
    """A cold numba cache (a fresh clone without ``auvfleet kernels``) is compiled here, once, with a
    line saying so, instead of inside whichever test first meets a kernel (30-50 s charged to it)."""
    from vehicle.kernels.coldstart import BANNER, cold, compile_all
    if cold():
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        r = compile_all(stream=None)
        if tr is not None:
            tr.write_line(f"{BANNER}: {r['functions']} functions compiled in {r['seconds']:.1f} s "
                          "before the tests (auvfleet kernels does this at install)")


@pytest.fixture
def short_sim1():
    """Simulation 1, cut to a short run (60 s simulated) for fleet tests."""
    from config.scenario import builtin_scenario, load_scenario
    sc = load_scenario(builtin_scenario("sim1"))
    return sc.replace_block("world", t_max_s=60.0)
