"""Benchmark: the bare lockstep protocol's ticks per second at several fleet sizes (issue 13).

The real world process and real vehicle processes over zenoh (the same shells, inbox, encoding,
HMAC, lockstep bookkeeping), but every vehicle's model is a stand-in (:class:`NullAgent`) that does
no physics, no estimation and no guidance: it keeps its initial state and broadcasts an estimate on
the real agent's schedule (every ``channel.min_interval_s``), so the traffic per tick is the real
one (a tick carrying the peers' estimates of the previous tick, relayed by the world, and a sensing
message into every vehicle; a truth with its send count and its own estimates out). What is left is the
protocol's own cost, and how it grows with the fleet.

    python bench/bench_lockstep.py [--sizes 4,16,32] [--ticks 200] [--tick-s 1.0] [--inprocess]
                                   [--profile DIR]

Prints per size: ticks/s of the world loop (tick 0 to the last tick; start-up excluded), the CPU
seconds per tick of the world and of the mean vehicle (from /proc, over the same span), and the
start-up time (launch -> the world's first tick). ``--inprocess`` adds the same protocol over the
in-memory bus of the in-process runner (encode/decode and bookkeeping, no zenoh). ``--profile DIR``
writes cProfile statistics of the world and of vehicle 0 per size (``DIR/world-N.pstats``...).
No asserts: a benchmark prints numbers.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import queue
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CLK = os.sysconf("SC_CLK_TCK")


class NullAgent:
    """The vehicle agent's interface with no model behind it (see the module docstring)."""

    def __init__(self, scenario, vid: int, log=None) -> None:
        from vehicle.agent import initial_state
        spec = next(v for v in scenario.vehicles if v.id == vid)
        self.sc, self.id = scenario, vid
        self.T = scenario.guidance.T
        self.samples_per_tick = max(1, int(round(scenario.clock.tick_s / self.T)))
        self.x = initial_state(spec)
        self.t = 0.0
        self.k_sample = 0
        self.seq = 0
        self.heard = 0
        self.alive = list(scenario.ids)
        self.min_interval = scenario.channel.min_interval_s
        self._last_tx = -math.inf
        self.log = log or (lambda kind, **f: None)
        self.counts = {"tx": 0, "rx": 0, "rx_delivered": 0}
        self.ukf = type("NullFilter", (), {"x": self.x.copy(), "P": np.eye(12)})()
        from vehicle.peers import PeerTable
        self.peers = PeerTable(vid, scenario.peers)          # stays empty

    def start_tick(self, obstacles, alive) -> None:
        self.alive = sorted(alive)

    def sense(self, obstacles) -> None:
        pass

    def hear(self, msg) -> None:
        self.heard += 1
        self.counts["rx"] += 1

    def forget_peer(self, peer: int) -> None:
        pass

    def advance(self, n_samples: int | None = None) -> list:
        from comms.messages import Estimate
        out = []
        for _ in range(self.samples_per_tick if n_samples is None else n_samples):
            t = self.t
            if t - self._last_tx >= self.min_interval - 1e-9:
                self._last_tx = t
                self.seq += 1
                out.append(Estimate(sender=self.id, seq=self.seq, t=t, pos=(self.x[6], self.x[7], self.x[8]),
                                    vel=(0.0, 0.0), heading=0.0, speed=0.0,
                                    cov=tuple(np.eye(4).ravel()), tx_pos=(self.x[6], self.x[7])))
            self.k_sample += 1
            self.t = self.k_sample * self.T
        return out

    @property
    def truth(self) -> np.ndarray:
        return self.x.copy()

    def telemetry(self) -> dict[str, float]:
        return {"heard": float(self.heard)}

    def finish(self) -> None:
        self.log("end", t=self.t, heard=self.heard)


def scenario_for(n: int, ticks: int, tick_s: float):
    """Simulation 1's scene with ``n`` vehicles on a grid of spacing f, ``ticks`` ticks long."""
    from bench_fleet import fleet
    sc = fleet(n, ticks * tick_s)
    sc = sc.replace_block("clock", tick_s=tick_s)
    return sc.replace_block("world", t_max_s=ticks * tick_s, settle_time_s=1e9)


def _cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK
    except (OSError, IndexError, ValueError):
        return float("nan")


def run_zenoh(n: int, ticks: int, tick_s: float, tmp: Path, profile: Path | None) -> dict:
    """One bare-protocol fleet over zenoh; numbers from the world's progress events and /proc."""
    from comms.auth import new_secret, secret_to_env
    from comms.zenoh_config import endpoint_for_run
    from world.runtime.launcher import SECRET_ENV, Supervisor, prepare_run_dir

    sc = scenario_for(n, ticks, tick_s)
    run_dir = tmp / f"zenoh-{n}"
    run_id = uuid.uuid4().hex[:12]
    endpoint = endpoint_for_run(sc.zenoh, run_dir, run_id)
    resolved = prepare_run_dir(sc, run_dir, run_id, {"mode": "bench_lockstep", "endpoint": endpoint})
    env = dict(os.environ, PYTHONUNBUFFERED="1", RUST_LOG="error")
    env[SECRET_ENV] = secret_to_env(new_secret())
    sup = Supervisor(run_dir, env)
    common = ["--scenario", str(resolved), "--run-dir", str(run_dir), "--run-id", run_id]
    prof_w = ["-m", "cProfile", "-o", str(profile / f"world-{n}.pstats")] if profile else []
    t0 = time.monotonic()
    out: dict = {"n": n}
    try:
        world = sup.start("world", [sys.executable, *prof_w, "-m", "world", *common, "--endpoint", endpoint],
                          read_events=True)
        ev = {}
        while ev.get("event") != "listening":
            ev = sup.events.get(timeout=60.0)
        vehicles = []
        for v in sc.vehicles:
            argv = [sys.executable, str(Path(__file__).resolve()), "--null-vehicle", *common, "--id", str(v.id),
                    "--endpoint", endpoint]
            if profile and v.id == 0:
                argv += ["--profile-out", str(profile / f"vehicle0-{n}.pstats")]
            vehicles.append(sup.start(f"vehicle-{v.id}", argv))
        first = last = None
        cpu0 = cpu1 = None
        while True:
            try:
                ev = sup.events.get(timeout=0.5)
            except queue.Empty:
                if world.proc.poll() is not None:
                    break
                continue
            if ev.get("event") == "progress":
                if first is None:
                    first = ev
                    out["startup_s"] = time.monotonic() - t0
                    cpu0 = (_cpu_s(world.proc.pid), [_cpu_s(c.proc.pid) for c in vehicles])
                last = ev
                cpu1 = (_cpu_s(world.proc.pid), [_cpu_s(c.proc.pid) for c in vehicles])
            elif ev.get("event") == "end":
                break
        sup.wait_all(20.0)
    finally:
        sup.stop_all()
    if first is None or last is None or last["k"] <= first["k"]:
        raise SystemExit(f"{n}-vehicle bare run failed; see {run_dir / 'logs'}")
    dk = last["k"] - first["k"]
    dw = last["wall"] - first["wall"]
    out["ticks_per_s"] = dk / dw
    out["world_cpu_ms_per_tick"] = 1e3 * (cpu1[0] - cpu0[0]) / dk
    out["vehicle_cpu_ms_per_tick"] = 1e3 * float(np.mean(np.subtract(cpu1[1], cpu0[1]))) / dk
    return out


def run_inprocess(n: int, ticks: int, tick_s: float, tmp: Path) -> dict:
    """The same protocol over the in-process runner's in-memory bus (no zenoh)."""
    import world.runtime.inprocess as ip
    sc = scenario_for(n, ticks, tick_s)
    real = ip.VehicleAgent
    ip.VehicleAgent = NullAgent
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        ip.run_inprocess(sc, tmp / f"inproc-{n}")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        ip.VehicleAgent = real
    return {"n": n, "ticks_per_s": ticks / wall, "cpu_ms_per_tick": 1e3 * cpu / ticks}


def null_vehicle(argv: list[str]) -> int:
    """A vehicle process whose agent is a :class:`NullAgent` (the rest is ``python -m vehicle``)."""
    prof_out = None
    if "--profile-out" in argv:
        i = argv.index("--profile-out")
        prof_out = argv[i + 1]
        del argv[i:i + 2]
    from vehicle import node
    node.VehicleAgent = NullAgent
    from vehicle.__main__ import main
    if prof_out is None:
        return main(argv)
    import cProfile
    pr = cProfile.Profile()
    try:
        return pr.runcall(main, argv)
    finally:
        pr.dump_stats(prof_out)


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--null-vehicle":
        return null_vehicle(sys.argv[2:])
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="4,16,32")
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--tick-s", type=float, default=1.0, help="world tick (s); 1.0 = the default scenarios'")
    ap.add_argument("--inprocess", action="store_true", help="also run the protocol over the in-memory bus")
    ap.add_argument("--profile", type=Path, default=None, help="write cProfile stats of world and vehicle 0")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.profile:
        args.profile.mkdir(parents=True, exist_ok=True)
    rows, inrows = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for n in sizes:
            rows.append(run_zenoh(n, args.ticks, args.tick_s, tmp, args.profile))
            if args.inprocess:
                inrows.append(run_inprocess(n, args.ticks, args.tick_s, tmp))
    print(f"bare lockstep protocol over zenoh, {args.ticks} ticks of {args.tick_s} s (null vehicle models)")
    print("| vehicles | ticks/s | world CPU ms/tick | vehicle CPU ms/tick (mean) | start-up s |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']} | {r['ticks_per_s']:.1f} | {r['world_cpu_ms_per_tick']:.2f} | "
              f"{r['vehicle_cpu_ms_per_tick']:.2f} | {r.get('startup_s', float('nan')):.2f} |")
    if inrows:
        print("\nsame protocol in-process (in-memory bus, one process)")
        print("| vehicles | ticks/s | CPU ms/tick (all) |")
        print("|---|---|---|")
        for r in inrows:
            print(f"| {r['n']} | {r['ticks_per_s']:.1f} | {r['cpu_ms_per_tick']:.2f} |")
    print(json.dumps({"zenoh": rows, "inprocess": inrows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
