"""Real processes over zenoh in a current (issue 21): every vehicle process builds the field from the
scenario and seed itself; the fleet's trajectories and current estimates equal the in-process run's
bit for bit (nothing about the water crosses the wire, so nothing can differ)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from config.scenario import builtin_scenario, load_scenario
from fleet_util import max_difference, trajectories
from world.analysis.rundata import load_run
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch

pytestmark = [pytest.mark.system, pytest.mark.slow]


def test_zenoh_fleet_in_a_current_equals_inprocess(tmp_path):
    sc = load_scenario(builtin_scenario("sim1_current"))
    sc = dataclasses.replace(sc, world=dataclasses.replace(sc.world, t_max_s=20.0))
    rec = launch(sc, tmp_path / "zenoh", quiet=True, inherit_signals=False)
    assert rec["status"] == "completed", rec
    run_inprocess(sc, tmp_path / "inproc")
    assert max_difference(trajectories(tmp_path / "zenoh"), trajectories(tmp_path / "inproc")) == 0.0
    a, b = load_run(tmp_path / "zenoh"), load_run(tmp_path / "inproc")
    for vid in sc.ids:
        ca = np.array([r["cur_hat"] for r in a.vehicles[vid].by_kind["step"]])
        cb = np.array([r["cur_hat"] for r in b.vehicles[vid].by_kind["step"]])
        assert ca.shape[0] == 100 and np.array_equal(ca, cb)
