"""A fleet run in a current end to end (issue 21): in-process, 30 s of sim1_current; the step
records carry the true and estimated current, the report draws currents.png, the replay document
has the field's arrows and each vehicle's estimated current; a still-water run has none of them."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from config.scenario import builtin_scenario, load_scenario
from world.analysis.report import write_report
from world.analysis.rundata import load_run
from world.analysis.view.data import build_view
from world.runtime.launcher import prepare_run_dir
from world.runtime.inprocess import run_inprocess

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _run(name, tmp_path):
    sc = load_scenario(builtin_scenario(name))
    sc = dataclasses.replace(sc, world=dataclasses.replace(sc.world, t_max_s=30.0))
    d = tmp_path / name
    prepare_run_dir(sc, d, "test")
    run_inprocess(sc, d)
    return d


def test_current_run_logs_reports_and_replays_the_current(tmp_path):
    d = _run("sim1_current", tmp_path)
    steps = load_run(d).vehicles[0].by_kind["step"]
    assert all("cur_hat" in r and "cur" in r for r in steps)
    np.testing.assert_allclose(steps[-1]["cur"], [0.0, 0.3], atol=1e-12)
    assert abs(steps[-1]["cur_hat"][1] - 0.3) < 0.1              # the cross component is found quickly
    write_report(d)
    assert (d / "figures" / "currents.png").stat().st_size > 10_000
    assert "currents.png" in (d / "report.md").read_text()
    doc = build_view(d)
    cur = doc["currents"]
    assert cur["kind"] == "uniform" and len(cur["t"]) == 1 and len(cur["arrows"][0]) > 50
    assert all(a[2:] == [0.0, 0.3] for a in cur["arrows"][0])
    assert set(doc["samples"][-1]["c"]) == {"0", "1", "2", "3"}


def test_still_water_run_has_no_current_layer(tmp_path):
    d = _run("sim1", tmp_path)
    steps = load_run(d).vehicles[0].by_kind["step"]
    assert not any("cur" in r for r in steps)
    write_report(d)
    assert not (d / "figures" / "currents.png").exists()
    doc = build_view(d)
    assert "currents" not in doc and not any("c" in s for s in doc["samples"])

