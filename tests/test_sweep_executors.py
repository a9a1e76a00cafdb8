"""LocalExecutor: a pool whose processes die before they start any run is given up, not looped on."""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import pytest

from world.runtime.sweep import LocalExecutor, RunTask


class DyingPool(LocalExecutor):
    """Every pool process exits at start-up (as when a script without a main guard is re-imported)."""

    def _new_pool(self):
        return ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("fork"),
                                   initializer=os._exit, initargs=(3,))


@pytest.mark.integration
def test_pool_processes_that_die_before_any_run_do_not_loop_for_ever(tmp_path):
    ex = DyingPool(2, "inprocess", tmp_path, max_attempts=1)
    assert ex.use_processes
    for i in range(2):
        ex.submit(RunTask(key=f"k{i}", name=f"r{i}", scenario_toml="", runner="inprocess"))
    got = []
    for _ in range(100):                       # bounded: the executor must give up by itself
        got += ex.poll(10.0)
        if not ex.pending():
            break
    ex.close()
    assert sorted(t.key for t, _ in got) == ["k0", "k1"]
    assert all(o.status == "failed" and "__main__" in (o.error or "") for _, o in got), got
    assert ex.losses == {"k0": ex.LOSSES_PER_ATTEMPT, "k1": ex.LOSSES_PER_ATTEMPT}
    assert not list(tmp_path.iterdir())        # no run was ever started
