"""The client side of tests/test_multihost_netns.py, run inside the first namespace: waits for the
Dask workers, runs the fleet over them (optionally SIGKILLing one vehicle once the fleet ticks) and
prints the run record as one JSON line."""
from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path


def _pid_of(run_id: str, vid: int) -> int | None:
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            argv = open(f"/proc/{d}/cmdline", "rb").read().split(b"\0")
        except OSError:
            continue
        if b"vehicle" in argv and run_id.encode() in argv and b"--id" in argv \
                and argv[argv.index(b"--id") + 1] == str(vid).encode():
            return int(d)
    return None


def main() -> int:
    scheduler, scenario, out, workers, kill = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
    from distributed import Client

    from config.scenario import load_scenario
    from world.runtime.placement import run_on_cluster
    with Client(scheduler, timeout="60s") as c:
        deadline = time.monotonic() + 120
        while len(c.scheduler_info()["workers"]) < workers and time.monotonic() < deadline:
            time.sleep(0.2)
    sc = load_scenario(Path(scenario))
    killed: dict = {}

    def on_event(ev):
        if kill >= 0 and not killed and ev.get("event") == "progress" and ev.get("t", 0) >= 5.0:
            rec = json.loads(Path(out, "run.json").read_text())
            pid = _pid_of(rec["run_id"], kill)
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed.update(pid=pid, wall=time.time(), t=ev["t"])
    rec = run_on_cluster(sc, Path(out), scheduler, quiet=True, on_event=on_event)
    rec["killed"] = killed
    print(json.dumps(rec, default=str), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
