"""The fleet does not depend on its observers (issue 10, deliverable 5).

For 30 s of a real multi-process run, two local zenoh clients of the world's router watch it: one
subscribes with a FIFO channel it never reads, the other with a callback that sleeps 50 ms per
sample. Each asks for the fleet's keys (refused by the router's access control: they are not fleet
members) and for the monitor keys (best effort: a slow reader loses samples, not the fleet's time).
The run must complete with every vehicle alive and the trajectories of an unobserved run.
"""
from __future__ import annotations

import json
import threading
import time

import pytest

from comms.session import open_session
from fleet_util import max_difference, trajectories
from world.runtime.inprocess import run_inprocess
from world.runtime.launcher import launch

pytestmark = [pytest.mark.system, pytest.mark.slow]

OBSERVE_S = 30.0


def _observer_config(params, info):
    import zenoh

    from comms.zenoh_config import config_dict
    conf = zenoh.Config()
    for key, value in config_dict(params, role="client", endpoint=info["endpoint"],
                                  run_id=info["run_id"]).items():
        if key != "namespace":
            conf.insert_json5(key, json.dumps(value))
    return conf


def test_a_stuck_and_a_slow_observer_do_not_stall_the_fleet(short_sim1, tmp_path):
    import zenoh
    sc = short_sim1.replace_block("world", t_max_s=200.0)
    stats = {"slow_samples": 0, "attached_wall": None, "detached_wall": None}
    stop = threading.Event()
    attached = threading.Event()
    watchers: list[threading.Thread] = []
    errors: list[str] = []

    def watch(run_dir):
        try:
            info = json.loads((run_dir / "run.json").read_text())
            ns = f"auvfleet/{info['run_id']}"
            conf_a, conf_b = _observer_config(sc.zenoh, info), _observer_config(sc.zenoh, info)
            with open_session(conf_a, retry_s=5.0) as stuck, open_session(conf_b, retry_s=5.0) as slow:
                def sleepy(_sample):
                    stats["slow_samples"] += 1
                    time.sleep(0.05)
                subs = []
                for key in (f"{ns}/fleet/**", f"{ns}/monitor/**", f"{ns}/**"):
                    subs.append(stuck.declare_subscriber(key, zenoh.handlers.FifoChannel(16)))   # never read
                    subs.append(slow.declare_subscriber(key, sleepy))
                stats["attached_wall"] = time.monotonic()
                attached.set()
                stop.wait(OBSERVE_S)
                stats["detached_wall"] = time.monotonic()
                for s in subs:
                    s.undeclare()
        except Exception as exc:     # the test fails below if the observers never attached
            errors.append(f"{type(exc).__name__}: {exc}")
            attached.set()

    progress_during: list[dict] = []

    def hook(ev, sup):
        if ev.get("event") == "started" and not watchers:
            th = threading.Thread(target=watch, args=(tmp_path / "run",), daemon=True)
            th.start()
            watchers.append(th)
        if ev.get("event") == "progress" and attached.is_set() and stats["detached_wall"] is None:
            progress_during.append(ev)

    rec = launch(sc, tmp_path / "run", quiet=True, inherit_signals=False, on_event=hook)
    stop.set()
    watchers[0].join(20)
    assert not errors, errors
    assert stats["attached_wall"] is not None
    observed_s = (stats["detached_wall"] or time.monotonic()) - stats["attached_wall"]
    t_observed = [ev["t"] for ev in progress_during]
    print(f"observers attached {observed_s:.1f} s wall, covering sim t = "
          f"{min(t_observed, default=0):.0f}..{max(t_observed, default=0):.0f} s; the slow callback "
          f"took {stats['slow_samples']} monitor samples; run wall {rec['wall_s']:.1f} s, "
          f"status {rec['status']} ({rec['reason']})")
    assert rec["status"] == "completed", rec
    assert set(rec["exit_codes"].values()) == {0}, rec["exit_codes"]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["alive"] == sorted(sc.ids) and not summary["dead"]
    assert stats["slow_samples"] > 0            # the monitor space did reach the observer
    # the observed run is the unobserved run, bit for bit
    run_inprocess(sc, tmp_path / "clean")
    assert max_difference(trajectories(tmp_path / "run"), trajectories(tmp_path / "clean")) == 0.0
