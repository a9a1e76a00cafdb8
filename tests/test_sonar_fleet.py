"""A fleet that sees its peers by sonar (issue 20): in-process and over zenoh."""
from __future__ import annotations

import json

import numpy as np
import pytest

from fleet_util import max_difference, trajectories
from world.analysis.metrics import compute_metrics
from world.analysis.rundata import load_run
from world.runtime.inprocess import run_inprocess
from world.sonar import CLUTTER


def sonar_sim1(t_max_s: float, kind: str = "msis", loss: float = 1.0):
    from config.scenario import builtin_scenario, load_scenario
    sc = load_scenario(builtin_scenario("sim1"))
    return (sc.replace_block("world", t_max_s=t_max_s).replace_block("sonar", kind=kind)
            .replace_block("channel", loss_prob=loss))


@pytest.mark.integration
def test_without_comms_the_fleet_tracks_its_peers_by_sonar(tmp_path):
    """No modem report ever arrives (loss 1): after one turn of the head every vehicle holds an
    anonymous belief next to each true peer, and no contact on the wire names a vehicle."""
    sc = sonar_sim1(40.0)
    run_inprocess(sc, tmp_path / "run")
    logs = load_run(tmp_path / "run")
    for vid, log in logs.vehicles.items():
        end = log.last("end")
        assert end["counts"]["rx_delivered"] == 0             # the modem delivered nothing
        assert end["tracker"]["confirmed"] >= 3
        last = log.by_kind["step"][-1]
        assert all(p >= 1024 for p in last["peers"])          # anonymous beliefs only
        bel = np.asarray(last["peer_pos"], float)
        true = [logs.vehicles[j].by_kind["step"][-1]["x"][6:8] for j in logs.vehicles if j != vid]
        for tp in true:                                      # each true peer has a belief within 5 m
            assert np.min(np.hypot(*(bel - np.asarray(tp)).T)) < 5.0, (vid, bel, tp)
    labels = [lab for r in logs.world.by_kind["sonar"] for lab in r["labels"]]
    assert CLUTTER in labels and any(lab >= 0 for lab in labels)
    m = compute_metrics(tmp_path / "run")["scalars"]
    assert m["ospa_mean_m"] is not None and m["sonar_peer_detections_per_vehicle_min"] > 0
    from world.analysis.report import write_report
    report = write_report(tmp_path / "run").read_text()
    assert (tmp_path / "run" / "figures" / "sonar.png").stat().st_size > 10_000
    assert "sonar.png" in report


@pytest.mark.integration
def test_without_sonar_the_same_run_has_no_peers(tmp_path):
    """The control: sonar off, loss 1: nobody knows anybody (what the sonar adds above)."""
    run_inprocess(sonar_sim1(20.0, kind="none"), tmp_path / "run")
    logs = load_run(tmp_path / "run")
    assert all(not log.by_kind["step"][-1]["peers"] for log in logs.vehicles.values())
    assert "sonar" not in logs.world.by_kind


@pytest.mark.system
def test_sonar_zenoh_lockstep_equals_inprocess(tmp_path):
    from world.runtime.launcher import launch
    sc = sonar_sim1(20.0, kind="fls", loss=0.3)
    rec = launch(sc, tmp_path / "zenoh", quiet=True, inherit_signals=False)
    run_inprocess(sc, tmp_path / "inproc")
    assert rec["status"] == "completed", rec
    assert set(rec["exit_codes"].values()) == {0}, rec["exit_codes"]
    assert max_difference(trajectories(tmp_path / "zenoh"), trajectories(tmp_path / "inproc")) == 0.0
    ends = [{v: pl.last("end")["tracker"] for v, pl in load_run(d).vehicles.items()}
            for d in (tmp_path / "zenoh", tmp_path / "inproc")]
    assert ends[0] == ends[1] and sum(e["contacts"] for e in ends[0].values()) > 0
    summary = json.loads((tmp_path / "zenoh" / "summary.json").read_text())
    assert summary["inbox"]["dropped_total"] == 0
