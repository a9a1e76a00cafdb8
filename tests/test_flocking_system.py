"""System test of the flocking law (issue 24): real vehicle processes over zenoh in lockstep give
the in-process run bit for bit, and the law really steers (it is not the chapter's field)."""
from __future__ import annotations

import pytest

from fleet_util import max_difference, trajectories
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch

pytestmark = pytest.mark.system


def test_flocking_zenoh_lockstep_equals_inprocess(short_sim1, tmp_path):
    sc = short_sim1.replace_block("world", t_max_s=30.0).replace_block("guidance", law="flocking")
    rec = launch(sc, tmp_path / "zenoh", quiet=True, inherit_signals=False)
    assert rec["status"] == "completed", rec
    assert set(rec["exit_codes"].values()) == {0}, rec["exit_codes"]
    run_inprocess(sc, tmp_path / "inproc")
    run_inprocess(sc.replace_block("guidance", law="potentials"), tmp_path / "potentials")
    a, c = trajectories(tmp_path / "zenoh"), trajectories(tmp_path / "inproc")
    assert len(a[0]["t"]) == 150                       # 30 s at T = 0.2 s
    assert max_difference(a, c) == 0.0                 # zenoh lockstep == in-process
    assert max_difference(a, trajectories(tmp_path / "potentials")) > 1e-3   # another law
