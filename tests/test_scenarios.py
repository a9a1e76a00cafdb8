"""End to end: the chapter's two scenarios with the default (full-fidelity) fleet, seed 1, in one
process; the success criteria of world.analysis.metrics (sec. 6 outcomes) computed from logged ground truth.
One run per scenario (module-scoped fixture)."""
from __future__ import annotations

import pytest

from config.scenario import builtin_scenario, load_scenario
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import prepare_run_dir
from world.analysis.metrics import compute_metrics


def _run(name: str, run_dir):
    sc = load_scenario(builtin_scenario(name))
    prepare_run_dir(sc, run_dir, "test")
    run_inprocess(sc, run_dir)
    return compute_metrics(run_dir)


@pytest.fixture(scope="module")
def sim1(tmp_path_factory):
    return _run("sim1", tmp_path_factory.mktemp("sim1"))


@pytest.mark.slow
def test_sim1_safe_and_in_region(sim1):
    s = sim1["success"]["sim1"]
    assert s["no_collision"] and s["clearance_positive"], (s, sim1["collisions"])
    assert s["all_end_within_3f"], s


@pytest.mark.slow
def test_sim1_formation_forms_and_settles_at_the_waypoint(sim1):
    assert sim1["run"]["stop_reason"] == "settled", sim1["run"]
    assert sim1["success"]["sim1"]["formation_final_below_0.15"], sim1["scalars"]["formation_error_final"]
    assert sim1["scalars"]["success_sim1"]


@pytest.mark.slow
def test_sim2_succeeds(tmp_path):
    m = _run("sim2", tmp_path)
    s = m["success"]["sim2"]
    assert s["all_reached_within_3f"], s
    assert s["no_collision"], (s, m["collisions"])
    assert m["scalars"]["min_clearance_m"] > 0.0
