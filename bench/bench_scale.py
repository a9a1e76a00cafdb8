"""Issue 22 benchmark: the cost of a fleet against its size N.

    python bench/bench_scale.py [--inprocess 4,16,32,64,128] [--zenoh 4,32,64,128] [--sim-s 60]
                                [--zenoh-sim-s 60] [--radius 90] [--out docs/results]

Fleets are ``config/scenarios/swarm128.toml`` cut to N vehicles (the same generated grid and obstacle
field, the first N ids), ``[peers] interaction_radius_m`` = ``--radius`` (0: every peer).

Rows:
1. in-process CPU ms per vehicle-sample in the steady state: the CPU between the tick at a quarter
   of the run and the last tick (the first reports, when every vehicle meets every peer, are
   start-up), with the radius and, for comparison, without it (``--compare-all-peers``);
2. over zenoh (one process per vehicle, fork server): x real time (simulated / wall from tick 0),
   CPU ms per vehicle-sample of all processes, start-up (launch -> world ticking, warm cache), and
   the largest vehicle process's resident set and unique set size (USS: its private pages; the
   fork server's shared pages are not counted), read from /proc at mid-run.
Writes ``scale_table.md`` and ``scale_cost_curve.png`` into ``--out``. No asserts: it prints numbers
and the load average (the machine may be shared: say so next to any figure).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from config.scenario import builtin_scenario, load_scenario, parse_scenario  # noqa: E402

CLK = os.sysconf("SC_CLK_TCK")
TARGET_RTF = {4: 200.0, 32: 25.0, 64: 10.0, 128: 4.0}


def swarm(n: int, sim_s: float, radius: float):
    """swarm128.toml with its first ``n`` vehicles, ``sim_s`` simulated, the given interaction radius."""
    doc = tomllib.loads(load_scenario(builtin_scenario("swarm128")).to_toml())
    doc["vehicles"] = doc["vehicles"][:n]
    doc["peers"]["interaction_radius_m"] = radius
    doc["world"]["t_max_s"] = sim_s
    return parse_scenario(doc, file=f"swarm128[:{n}]")


def inprocess(n: int, sim_s: float, radius: float) -> dict:
    from world.runtime.inprocess import run_inprocess
    sc = swarm(n, sim_s, radius)
    marks: list[tuple[float, float]] = []

    def progress(k, t, alive, wall):
        marks.append((float(t), time.process_time()))
    with tempfile.TemporaryDirectory() as tmp:
        run_inprocess(swarm(2, 2.0, radius), Path(tmp) / "warm")
        t0 = time.perf_counter()
        run_inprocess(sc, Path(tmp) / "run", progress=progress)
        wall = time.perf_counter() - t0
    q = marks[len(marks) // 4]
    (ta, ca), (tb, cb) = q, marks[-1]
    return {"n": n, "radius": radius, "cpu_ms_per_vs": (cb - ca) / (n * (tb - ta) / sc.guidance.T) * 1e3,
            "rtf": sim_s / wall}


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLK


def _mem_mb(pid: int) -> tuple[float, float] | None:
    """(RSS, USS) of ``pid`` in MB from /proc/PID/smaps_rollup."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return None
    kb = {}
    for line in text.splitlines()[1:]:
        parts = line.split()
        if len(parts) >= 2 and parts[1].isdigit():
            kb[parts[0].rstrip(":")] = int(parts[1])
    return kb.get("Rss", 0) / 1024, (kb.get("Private_Clean", 0) + kb.get("Private_Dirty", 0)) / 1024


def zenoh(n: int, sim_s: float, radius: float) -> dict:
    from world.runtime.launcher import launch
    sc = swarm(n, sim_s, radius)
    marks: dict = {"cpu": [], "mem": None}

    def on_event(ev, sup):
        kind = ev.get("event")
        if kind == "started":
            marks["started"] = time.monotonic()
        elif kind == "end":
            marks["end"] = time.monotonic()
        elif kind == "progress":
            marks["progress"] = ev
            kids = list(sup.children.values())
            cpus = [_cpu_s(c.proc.pid) for c in kids]
            if len(cpus) == n + 1 and all(c is not None for c in cpus):
                marks["cpu"].append((float(ev["t"]), sum(cpus)))   # type: ignore[arg-type]
            if marks["mem"] is None and float(ev["t"]) >= sim_s / 2:
                mems = [_mem_mb(c.proc.pid) for c in kids if c.name != "world"]
                mems = [m for m in mems if m is not None]
                if mems:
                    marks["mem"] = (max(m[0] for m in mems), max(m[1] for m in mems))

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        rec = launch(sc, Path(tmp) / f"zenoh-{n}", quiet=True, inherit_signals=False, on_event=on_event,
                     join_timeout_s=120.0)
    out: dict = {"n": n, "status": rec["status"]}
    if rec["status"] != "completed" or "progress" not in marks:
        out["error"] = rec.get("error") or rec["status"]
        return out
    out["rtf"] = sim_s / marks["progress"]["wall"]
    out["startup_s"] = marks["started"] - t0 if "started" in marks else float("nan")
    cpu = marks["cpu"]
    if len(cpu) >= 2 and cpu[-1][0] > cpu[0][0]:
        (ta, ca), (tb, cb) = cpu[len(cpu) // 4], cpu[-1]
        out["cpu_ms_per_vs"] = (cb - ca) / (n * (tb - ta) / sc.guidance.T) * 1e3
    if marks["mem"]:
        out["rss_mb"], out["uss_mb"] = marks["mem"]
    return out


def figure(path: Path, inproc: list[dict], allpeers: list[dict], zen: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for rows, label, style in ((inproc, "in-process, neighbourhood only", "o-"),
                               (allpeers, "in-process, every peer (radius 0)", "s--"),
                               (zen, "zenoh, all processes", "^-")):
        rows = [r for r in rows if "cpu_ms_per_vs" in r]
        if rows:
            ax.plot([r["n"] for r in rows], [r["cpu_ms_per_vs"] for r in rows], style, label=label)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("vehicles N")
    ax.set_ylabel("CPU ms per vehicle-sample")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(f"cost per vehicle-sample against fleet size (load avg {os.getloadavg()[0]:.1f})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inprocess", default="4,16,32,64,128")
    ap.add_argument("--zenoh", default="4,32,64,128")
    ap.add_argument("--sim-s", type=float, default=60.0, help="simulated seconds per in-process run")
    ap.add_argument("--zenoh-sim-s", type=float, default=60.0, help="simulated seconds per zenoh run")
    ap.add_argument("--radius", type=float, default=90.0, help="[peers] interaction_radius_m")
    ap.add_argument("--compare-all-peers", default="4,32,128", help="in-process sizes also run with radius 0")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results"))
    args = ap.parse_args(argv)
    sizes = lambda s: [int(x) for x in s.split(",") if x]          # noqa: E731
    load0 = os.getloadavg()
    t_start = time.monotonic()
    rows: list[str] = []
    inproc = [inprocess(n, args.sim_s, args.radius) for n in sizes(args.inprocess)]
    allpeers = [inprocess(n, args.sim_s, 0.0) for n in sizes(args.compare_all_peers)]
    print("in-process done", inproc, allpeers, flush=True)
    zen = []
    for n in sizes(args.zenoh):
        zen.append(zenoh(n, args.zenoh_sim_s, args.radius))
        print(zen[-1], f"load {os.getloadavg()[0]:.1f}", flush=True)
    base = next((r["cpu_ms_per_vs"] for r in inproc if r["n"] == 4), None)
    rows.append("| N | in-process CPU ms/vehicle-sample (ratio to N=4) | ... every peer | zenoh x real time "
                "(target) | zenoh CPU ms/vehicle-sample | start-up warm (s) | largest vehicle RSS / USS (MB) |")
    rows.append("|---|---|---|---|---|---|---|")
    ns = sorted({r["n"] for r in inproc} | {r["n"] for r in zen})
    for n in ns:
        ip = next((r for r in inproc if r["n"] == n), {})
        ap0 = next((r for r in allpeers if r["n"] == n), {})
        z = next((r for r in zen if r["n"] == n), {})
        c = f"{ip['cpu_ms_per_vs']:.3f} ({ip['cpu_ms_per_vs'] / base:.2f}x)" if ip and base else ""
        a = f"{ap0['cpu_ms_per_vs']:.3f}" if ap0 else ""
        tgt = TARGET_RTF.get(n)
        if z and "rtf" in z:
            zr = f"{z['rtf']:.1f}" + (f" (>= {tgt:.0f}: {'met' if z['rtf'] >= tgt else 'not met'})" if tgt else "")
            zc = f"{z.get('cpu_ms_per_vs', float('nan')):.3f}"
            st = f"{z['startup_s']:.1f}"
            mem = f"{z['rss_mb']:.0f} / {z['uss_mb']:.0f}" if "rss_mb" in z else ""
        elif z:
            zr, zc, st, mem = f"failed: {z.get('error')}", "", "", ""
        else:
            zr = zc = st = mem = ""
        rows.append(f"| {n} | {c} | {a} | {zr} | {zc} | {st} | {mem} |")
    load1 = os.getloadavg()
    head = (f"bench_scale: {os.cpu_count()} cores; in-process {args.sim_s:.0f} s and zenoh "
            f"{args.zenoh_sim_s:.0f} s simulated per run; interaction radius {args.radius:.0f} m; load average "
            f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
            f"wall {time.monotonic() - t_start:.0f} s")
    text = head + "\n\n" + "\n".join(rows) + "\n"
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scale_table.md").write_text(text)
    figure(out / "scale_cost_curve.png", inproc, allpeers, zen)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
