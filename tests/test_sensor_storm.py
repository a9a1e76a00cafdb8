"""Sensor storms (issue 6): a long forced fault burst on chosen channels of one vehicle."""
from __future__ import annotations

import numpy as np
import pytest

from config.scenario import FaultSpec
from world.runtime.inprocess import run_inprocess
from world.analysis.rundata import load_run


@pytest.mark.slow          # an in-process fleet run of about 15 s CPU: kept out of `make test-fast`
def test_usbl_storm_widens_own_and_peer_beliefs_and_the_fleet_completes(short_sim1, tmp_path):
    storm = FaultSpec(vehicle=0, channels=("x", "y"), start_s=30.0, duration_s=120.0)
    sc = short_sim1.replace_block("world", t_max_s=170.0)
    import dataclasses
    sc = dataclasses.replace(sc, faults=(storm,))
    summary = run_inprocess(sc, tmp_path / "run")
    assert summary["stop_reason"] == "time limit" and summary["alive"] == [0, 1, 2, 3]
    assert not summary["collisions"]
    logs = load_run(tmp_path / "run")
    own = logs.vehicles[0].table("step")
    t = own["t"]
    storm_on = (t >= 30.0) & (t < 150.0)
    assert np.all(np.isnan(own["y"][storm_on][:, 6:8]))          # USBL really out
    assert np.all(np.isfinite(own["xhat"])) and np.all(np.isfinite(own["Pdiag"]))
    var_xy = own["Pdiag"][:, 6] + own["Pdiag"][:, 7]
    before = var_xy[(t > 20) & (t < 30)].mean()
    late = var_xy[(t > 140) & (t < 150)].mean()
    assert late > 5 * before                                      # own covariance grows
    err = np.hypot(*(own["xhat"][:, 6:8] - own["x"][:, 6:8]).T)
    assert err[storm_on].max() < 3 * np.sqrt(var_xy[storm_on]).max() + 1.0   # and honestly so
    # the peers' beliefs about vehicle 0 widen: it broadcasts its growing covariance
    for vid in (1, 2, 3):
        st = logs.vehicles[vid].table("step")
        pv = np.array([dict(zip(p, v)).get(0, np.nan) for p, v in zip(st["peers"], st["peer_var"])])
        tt = st["t"]
        # right after each message the belief is as wide as vehicle 0's own broadcast covariance
        assert np.nanmin(pv[(tt > 130) & (tt < 150)]) > 3 * np.nanmin(pv[(tt > 10) & (tt < 30)])
    # after the storm the USBL is back and the covariance shrinks again
    assert var_xy[t > 165].mean() < 0.5 * late
