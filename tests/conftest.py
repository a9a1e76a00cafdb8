"""Shared fixtures: short scenarios for fleet tests, a run-folder helper."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))   # tests import helpers from each other


@pytest.fixture
def short_sim1():
    """Simulation 1, cut to a short run (60 s simulated) for fleet tests."""
    from config.scenario import builtin_scenario, load_scenario
    sc = load_scenario(builtin_scenario("sim1"))
    return sc.replace_block("world", t_max_s=60.0)
