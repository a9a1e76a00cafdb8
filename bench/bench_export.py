"""Sizes and wall times of ``auvfleet export`` (issue 23) for one run folder.

    python bench/bench_export.py [RUN_DIR]          # default: Simulation 1, seed 1, run in-process first

Prints the run folder's log size, then for the shared reader and each exporter (MCAP, ROS 2 bag,
Parquet) the wall and CPU time of this process and the output's size. No asserts: a benchmark
prints numbers.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def size(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() else p.stat().st_size


def timed(label: str, fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    print(f"{label:<22} wall {time.perf_counter() - w:7.2f} s   cpu {time.process_time() - c:7.2f} s", end="")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", nargs="?", default=None)
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench-export-"))
    if args.run_dir is None:
        import auvfleet
        w = time.perf_counter()
        run = auvfleet.run("sim1", seed=1, inprocess=True, out=tmp / "sim1-s1")
        print(f"Simulation 1, seed 1, in-process: {run.status} in {time.perf_counter() - w:.1f} s wall")
        run_dir = run.run_dir
    else:
        run_dir = Path(args.run_dir)
    from world.interop.mcap_export import write_mcap
    from world.interop.parquet_export import write_parquet
    from world.interop.records import read_run
    from world.interop.rosbag_export import write_rosbag
    print(f"run folder {run_dir}: logs {size(run_dir / 'logs') / 1e6:.2f} MB")
    rec = timed("read_run", lambda: read_run(run_dir))
    n = sum(len(t.t_ns) for t in rec.vehicles.values())
    print(f"   {len(rec.vehicles)} vehicles, {n} samples, {len(rec.frames)} frames")
    for label, fn, out in (("MCAP (foxglove-sdk)", write_mcap, tmp / "run.mcap"),
                           ("ROS 2 bag (rosbags)", write_rosbag, tmp / "bag"),
                           ("Parquet (pyarrow)", write_parquet, tmp / "tables")):
        timed(label, lambda fn=fn, out=out: fn(rec, out))
        print(f"   {size(out) / 1e6:7.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
