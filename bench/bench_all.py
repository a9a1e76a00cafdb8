"""`make bench`: one table of the hot path's cost (issue 13), measured side by side in one run.

    python bench/bench_all.py [--sim-s 120] [--sizes 4,8,16,32] [--no-sweep] [--cold-sizes 4]
                              [--before-sizes 4] [--skip-fleets]

Rows (each with the issue's target where it sets one, and whether it is met):
1. per-kernel wall time per call, numpy reference vs compiled (best of several repeats: the machine's
   floor); every public function switched with ``vehicle.kernels.set_backend``;
2. the per vehicle-sample cost in-process (Simulation 1 layout, 4 vehicles), wall and CPU, both paths;
3. real-time factors over zenoh at each fleet size (the world's wall time from tick 0 to the last
   tick) and the CPU of all processes (world + vehicles, read from /proc between the first and the
   last progress event, so start-up is excluded) per vehicle-sample;
4. start-up (launch -> every vehicle joined and the world ticking) with a warm numba cache, and cold
   (a fresh, empty ``NUMBA_CACHE_DIR``: every process compiles), and shut-down (end -> launch returns);
5. peak RSS of this process and of the largest child;
6. the wall time of the ``loss_delay.toml`` sweep (60 fleet runs, ``--jobs 2``) unless ``--no-sweep``.

No asserts: a benchmark prints numbers. Targets are the issue's, for this 2-core machine.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from config.scenario import builtin_scenario, load_scenario  # noqa: E402
from vehicle import kernels  # noqa: E402
from bench_fleet import fleet  # noqa: E402  (Simulation 1 with n vehicles on a grid)

CLK = os.sysconf("SC_CLK_TCK")


@contextlib.contextmanager
def backend(name: str):
    prev = kernels.set_backend(name)
    try:
        yield
    finally:
        kernels.set_backend(prev)


def best_us(fn, number: int, repeat: int = 5) -> float:
    fn()
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


# ----------------------------------------------------------------------------------------------
# 1. kernels

def kernel_rows() -> list[tuple[str, float, float]]:
    """(name, reference us, compiled us) per call of each public function."""
    from comms.obstacles import Circle, Ellipse, Rectangle
    from config.seeding import rng
    from vehicle import state as S
    from vehicle.dynamics import AUVParams, derivative
    from vehicle.estimation import SPUKF, UKFParams
    from vehicle.guidance import condition, total_force
    from vehicle.integrator import rk4_step
    from world.model import clearances

    sc = load_scenario(builtin_scenario("sim1"))
    g = rng(0, "bench_all")
    rows = []

    def both(name, fn, number):
        with backend("numpy"):
            ref = best_us(fn, max(number // 20, 5))
        with backend("numba"):
            comp = best_us(fn, number)
        rows.append((name, ref, comp))

    pt = np.array([250.0, 60.0])
    from vehicle.kernels import obstacles as ko
    for o in (Circle((300.0, 100.0), 40.0), Rectangle((300.0, -70.0), 120.0, 25.0, 0.1),
              Ellipse((300.0, 100.0), 120.0, 25.0, 0.1)):
        arr = ko.pack_obstacle_array([o])
        row = arr[0]
        with backend("numpy"):
            ref = best_us(lambda o=o: o.distance_normal(pt), 200)
        comp = best_us(lambda row=row: ko.obstacle_dn(250.0, 60.0, row), 20000)
        rows.append((f"distance_normal, {type(o).__name__.lower()}, 1 point", ref, comp))
    obs = list(sc.obstacles)
    xy4 = np.array([[200.0, 10.0], [200.0, 40.0], [170.0, 10.0], [170.0, 40.0]])
    both("world clearances, sim1 obstacles, 4 vehicles", lambda: clearances(obs, xy4), 5000)
    p = sc.guidance
    peers = xy4[1:]
    wp = np.asarray(sc.mission.waypoint, float)
    both("total_force, sim1 scene (2 obstacles, 3 peers)",
         lambda: total_force(xy4[0], np.array([1.2, 0.1]), wp, obs, peers, p), 5000)
    f = np.array([0.05, -0.02])
    both("condition (park, turn-around, Table 3 + projection)",
         lambda: condition(f, 1.1, 0.2, 0.01, p), 10000)
    plant = AUVParams()
    x = np.zeros(12)
    x[S.U], x[S.Z], x[S.PSI] = 1.5, 10.0, 0.1
    u = np.array([0.05, -0.02, plant.n_for_speed(1.5)])
    xb = x + g.normal(0.0, 0.01, (25, 12))
    ub = np.broadcast_to(u, (25, 3)).copy()
    both("derivative, 1 state", lambda: derivative(x, u, plant), 5000)
    both("derivative, 25 states (sigma points)", lambda: derivative(xb, ub, plant), 2000)
    both("rk4_step, 1 state, dt 0.2", lambda: rk4_step(lambda a, b: derivative(a, b, plant), x, u, 0.2),
         2000)
    up = UKFParams()
    y = x + g.normal(0.0, 0.01, 12)

    def ukf_step(ukf_box=[]):  # noqa: B006 (one filter per backend, kept between calls)
        key = kernels.backend()
        if not ukf_box or ukf_box[0][0] != key:
            ukf_box[:] = [(key, SPUKF(up, plant, x, dt=0.2))]
        ukf = ukf_box[0][1]
        ukf.predict(u)
        ukf.update(y)
    both("SP-UKF predict + update", ukf_step, 500)
    return rows


# ----------------------------------------------------------------------------------------------
# 2. in-process

def inprocess_row(sim_s: float, name: str) -> tuple[float, float, float]:
    """(wall s, ms per vehicle-sample wall, ms per vehicle-sample CPU) of 4 vehicles in-process."""
    from world.runtime.inprocess import run_inprocess

    sc = fleet(4, sim_s)
    samples = 4 * sim_s / sc.guidance.T
    with backend(name), tempfile.TemporaryDirectory() as tmp:
        run_inprocess(fleet(4, 2.0), Path(tmp) / "warm")
        c0, t0 = time.process_time(), time.perf_counter()
        run_inprocess(sc, Path(tmp) / "run")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, wall / samples * 1e3, cpu / samples * 1e3


def trajectory_diff(sim_s: float | None) -> dict:
    """Simulation 1 in-process on both paths: largest difference of the true trajectories."""
    from vehicle import state as S
    from world.analysis.rundata import load_run
    from world.runtime.inprocess import run_inprocess

    sc = load_scenario(builtin_scenario("sim1"))
    if sim_s:
        sc = sc.replace_block("world", t_max_s=sim_s)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = {}
        for name in ("numba", "numpy"):
            with backend(name):
                run_inprocess(sc.replace_block("world", t_max_s=2.0), Path(tmp) / f"warm-{name}")
                t0 = time.perf_counter()
                summary = run_inprocess(sc, Path(tmp) / name)
                out[f"wall_{name}"] = time.perf_counter() - t0
            runs[name] = load_run(Path(tmp) / name)
            out[f"stop_{name}"] = summary.get("stop_reason")
            out[f"t_end_{name}"] = summary.get("t_end", summary.get("t"))
        pos = full = 0.0
        for vid, log in runs["numba"].vehicles.items():
            a = log.table("step")["x"]
            b = runs["numpy"].vehicles[vid].table("step")["x"]
            n = min(len(a), len(b))
            out.setdefault("samples", 0)
            out["samples"] += n
            out["same_length"] = out.get("same_length", True) and len(a) == len(b)
            pos = max(pos, float(np.max(np.abs(a[:n, S.X:S.Z] - b[:n, S.X:S.Z]))))
            full = max(full, float(np.max(np.abs(a[:n] - b[:n]))))
    out["max_position_m"] = pos
    out["max_state"] = full
    out["t_max_s"] = sc.world.t_max_s
    return out


# ----------------------------------------------------------------------------------------------
# 3.-4. zenoh fleets

def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLK  # utime + stime


def zenoh_run(n: int, sim_s: float, env: dict | None = None, join_timeout_s: float = 60.0) -> dict:
    """One lockstep fleet over zenoh: rtf, start-up, shut-down, CPU per vehicle-sample."""
    from world.runtime.launcher import launch

    sc = fleet(n, sim_s)
    marks: dict = {"cpu": []}

    def on_event(ev, sup):
        kind = ev.get("event")
        now = time.monotonic()
        if kind == "started":
            marks["started"] = now
        elif kind == "end":
            marks["end"] = now
        elif kind == "progress":
            marks["progress"] = ev
            cpus = [_cpu_s(c.proc.pid) for c in sup.children.values()]
            if len(cpus) == n + 1 and all(c is not None for c in cpus):
                marks["cpu"].append((float(ev["t"]), sum(cpus)))

    saved = dict(os.environ)
    os.environ.update(env or {})
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.monotonic()
            rec = launch(sc, Path(tmp) / f"zenoh-{n}", quiet=True, inherit_signals=False, on_event=on_event,
                         join_timeout_s=join_timeout_s)
            t_ret = time.monotonic()
    finally:
        os.environ.clear()
        os.environ.update(saved)
    out = {"n": n, "status": rec["status"]}
    if rec["status"] != "completed" or "progress" not in marks:
        out["error"] = rec.get("error") or rec.get("world_exit") or rec["status"]
        return out
    last = marks["progress"]
    out["rtf"] = sim_s / last["wall"]
    out["startup_s"] = marks["started"] - t0 if "started" in marks else float("nan")
    out["shutdown_s"] = t_ret - marks.get("end", t_ret)
    cpu = marks["cpu"]
    if len(cpu) >= 2 and cpu[-1][0] > cpu[0][0]:
        (ta, ca), (tb, cb) = cpu[0], cpu[-1]
        out["cpu_ms_per_vs"] = (cb - ca) / (n * (tb - ta) / sc.guidance.T) * 1e3
    return out


def protocol_rows(sizes: list[int], ticks: int) -> list[tuple[str, str, str, str, str]]:
    """The bare lockstep protocol (real shells over zenoh, null vehicle models): ticks/s and CPU."""
    try:
        sys.path.insert(0, str(ROOT / "bench"))
        import bench_lockstep
    except ImportError:
        return [("bare lockstep protocol", "", "bench/bench_lockstep.py not present", "", "")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            try:
                r = bench_lockstep.run_zenoh(n, ticks, 1.0, Path(tmp), None)
            except (SystemExit, Exception) as exc:  # noqa: BLE001 (a benchmark reports, never raises)
                rows.append((f"bare lockstep protocol, {n} vehicles", "", f"failed: {exc}", "", ""))
                continue
            label = f"bare lockstep protocol, {n} vehicles: ticks/s (CPU ms per tick: world / mean vehicle)"
            value = (f"{r['ticks_per_s']:.0f} ({r['world_cpu_ms_per_tick']:.2f} / "
                     f"{r['vehicle_cpu_ms_per_tick']:.2f})")
            rows.append((label, "", value, "", ""))
    return rows


def sweep_wall(jobs: int) -> tuple[float, int]:
    """Wall time of the loss_delay sweep cut to its first 5 seeds (the issue's 60 fleet runs; the
    file itself has 20 seeds, 240 runs), in a subprocess with a fresh output folder, and its exit
    code."""
    exp = ROOT / "config" / "experiments" / "loss_delay.toml"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "world.runtime.cli", "sweep", str(exp), "--jobs",
                               str(jobs), "--seeds", "5", "--out", str(Path(tmp) / "sweep")], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
        wall = time.monotonic() - t0
    if proc.returncode:
        print(proc.stderr[-2000:], file=sys.stderr)
    return wall, proc.returncode


# ----------------------------------------------------------------------------------------------

class _Rows(list):
    """The table's rows; each is echoed to stderr when measured (a long run shows its progress)."""

    def append(self, row) -> None:
        print(" | ".join(row), file=sys.stderr, flush=True)
        super().append(row)

    def extend(self, rows) -> None:
        for r in rows:
            self.append(r)


def _met(ok: bool | None) -> str:
    return "" if ok is None else ("met" if ok else "NOT met")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=120.0, help="simulated seconds per fleet run")
    ap.add_argument("--sizes", default="4,8,16,32", help="fleet sizes run over zenoh")
    ap.add_argument("--cold-sizes", default="4", help="fleet sizes started with an empty numba cache")
    ap.add_argument("--before-sizes", default="", help="fleet sizes also run over zenoh with AUVFLEET_KERNELS=numpy")
    ap.add_argument("--sweep", action=argparse.BooleanOptionalAction, default=True,
                    help="time the loss_delay.toml sweep (60 fleet runs, minutes)")
    ap.add_argument("--jobs", type=int, default=2, help="--jobs of the sweep")
    ap.add_argument("--skip-fleets", action="store_true", help="kernels and in-process only")
    ap.add_argument("--protocol-sizes", default="4,16,32",
                    help="fleet sizes of the bare lockstep protocol (bench/bench_lockstep.py, null models)")
    ap.add_argument("--protocol-ticks", type=int, default=200, help="ticks per bare-protocol run")
    ap.add_argument("--trajectory-diff", action="store_true",
                    help="also run a full Simulation 1 in-process on both paths and report the largest "
                         "difference of the true trajectories (minutes)")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    cold = [int(s) for s in args.cold_sizes.split(",") if s]
    before = [int(s) for s in args.before_sizes.split(",") if s]

    t_start = time.monotonic()
    rows: list[tuple[str, str, str, str, str]] = _Rows()  # quantity, reference, compiled, target, met

    for name, ref, comp in kernel_rows():
        rows.append((f"kernel: {name} (us/call)", f"{ref:.1f}", f"{comp:.2f}", f"speed-up {ref / comp:.0f}x", ""))

    w_n, ms_n, cpu_n = inprocess_row(args.sim_s, "numpy")
    w_c, ms_c, cpu_c = inprocess_row(args.sim_s, "numba")
    rows.append(("in-process, 4 vehicles: ms per vehicle-sample (wall)", f"{ms_n:.3f}", f"{ms_c:.3f}",
                 "<= 0.25", _met(ms_c <= 0.25)))
    rows.append(("in-process, 4 vehicles: ms per vehicle-sample (CPU)", f"{cpu_n:.3f}", f"{cpu_c:.3f}", "", ""))
    rows.append(("in-process, 4 vehicles: x real time", f"{args.sim_s / w_n:.1f}", f"{args.sim_s / w_c:.1f}",
                 "", ""))

    targets_rtf = {4: 200.0, 16: 30.0, 32: 25.0, 64: 10.0, 128: 4.0}   # issue 22 (16: issue 13); N vs cost:
    # bench/bench_scale.py (swarm128 cut to N, neighbourhood-only guidance)
    runs = {}
    if not args.skip_fleets:
        ref_runs = {n: zenoh_run(n, args.sim_s, {"AUVFLEET_KERNELS": "numpy"}) for n in before}
        for n in sizes:
            runs[n] = zenoh_run(n, args.sim_s)
        for n in sizes:
            r, b = runs[n], ref_runs.get(n, {})
            if "rtf" not in r:
                rows.append((f"zenoh, {n} vehicles", "", f"failed: {r.get('error')}", "", ""))
                continue
            tgt = targets_rtf.get(n)
            rows.append((f"zenoh, {n} vehicles: x real time", f"{b['rtf']:.1f}" if "rtf" in b else "",
                         f"{r['rtf']:.1f}", f">= {tgt:.0f}" if tgt else "",
                         _met(r["rtf"] >= tgt) if tgt else ""))
        for n in sizes:
            r, b = runs[n], ref_runs.get(n, {})
            if "cpu_ms_per_vs" in r:
                rows.append((f"zenoh, {n} vehicles: CPU ms per vehicle-sample (all processes)",
                             f"{b['cpu_ms_per_vs']:.3f}" if "cpu_ms_per_vs" in b else "",
                             f"{r['cpu_ms_per_vs']:.3f}", "", ""))
        if 4 in runs and 32 in runs and "cpu_ms_per_vs" in runs[4] and "cpu_ms_per_vs" in runs[32]:
            ratio = runs[32]["cpu_ms_per_vs"] / runs[4]["cpu_ms_per_vs"]
            rows.append(("CPU per vehicle-sample, 32 / 4 vehicles", "", f"{ratio:.2f}", "<= 1.5", _met(ratio <= 1.5)))
        for n in sizes:
            r = runs[n]
            if "startup_s" in r:
                rows.append((f"start-up, {n} vehicles, warm cache (s)", "", f"{r['startup_s']:.2f}",
                             "<= 3" if n == 16 else "", _met(r["startup_s"] <= 3.0) if n == 16 else ""))
        for n in cold:
            with tempfile.TemporaryDirectory() as cache:
                # the launcher's default join timeout is 60 s; a cold start may need more (it is
                # measured here with 600 s: the number says what a fresh clone's first run takes)
                r = zenoh_run(n, min(args.sim_s, 20.0), {"NUMBA_CACHE_DIR": cache}, join_timeout_s=600.0)
            rows.append((f"start-up, {n} vehicles, cold (empty numba cache, join timeout 600 s) (s)", "",
                         f"{r['startup_s']:.2f}" if "startup_s" in r else f"failed: {r.get('error')}", "", ""))
        proto = [int(s_) for s_ in args.protocol_sizes.split(",") if s_]
        if proto:
            rows.extend(protocol_rows(proto, args.protocol_ticks))
        for n in sizes:
            if "shutdown_s" in runs[n]:
                rows.append((f"shut-down, {n} vehicles (s)", "", f"{runs[n]['shutdown_s']:.2f}", "", ""))

    if args.sweep:
        wall, code = sweep_wall(args.jobs)
        rows.append((f"loss_delay.toml sweep, 60 fleet runs, --jobs {args.jobs} (min)", "",
                     f"{wall / 60:.2f}" + ("" if code == 0 else f" (exit {code})"), "<= 6",
                     _met(code == 0 and wall <= 360.0)))

    if args.trajectory_diff:
        td = trajectory_diff(None)
        rows.append((f"sim1 ({td['t_max_s']:.0f} s) in-process wall (s)", f"{td['wall_numpy']:.1f}",
                     f"{td['wall_numba']:.1f}", "", ""))
        rows.append(("sim1: largest |position| difference, compiled vs numpy (m)", "",
                     f"{td['max_position_m']:.3g}", "", ""))
        rows.append(("sim1: largest state difference (any of the 12 states)", "", f"{td['max_state']:.3g}",
                     "", ""))
        rows.append(("sim1: stop reason numpy / compiled; same sample count", "",
                     f"{td['stop_numpy']} at {td['t_end_numpy']:.0f} s / {td['stop_numba']} at {td['t_end_numba']:.0f} s; {td['same_length']}", "", ""))

    self_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    child_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    rows.append(("peak RSS, this process / largest child (MB)", "", f"{self_mb:.0f} / {child_mb:.0f}", "", ""))

    print(f"\nauvfleet bench: {os.cpu_count()} cores, {args.sim_s:.0f} s simulated per fleet run, "
          f"load average at the end {os.getloadavg()[0]:.1f}, bench wall {time.monotonic() - t_start:.0f} s")
    head = ("quantity", "numpy reference", "compiled", "target", "")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(5)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(head, widths)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print("| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
