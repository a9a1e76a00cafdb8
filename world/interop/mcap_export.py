"""``auvfleet export RUN_DIR --mcap FILE.mcap``: a run folder as an MCAP file for Foxglove.

Written through foxglove-sdk (``foxglove.open_mcap`` on a private ``foxglove.Context``) with the
topics and schemas of :mod:`world.interop.foxglove_scene`, in log-time order. Message times are
simulated ns since the run's start (the file's epoch is the run's start, see
:mod:`world.interop.records`). Decimation: transforms, vehicles and beliefs every ``dt`` s of
simulated time (``0``: every logged sample), paths every ``path_every_s`` with a pose every
``path_dt`` s.
"""
from __future__ import annotations

import math
from pathlib import Path

from world.interop.parquet_export import prepare_out
from world.interop.records import NS_PER_S, RunRecords, t_ns


def _keep(times, dt: float) -> list[int]:
    """Indices of a sample-time series decimated to one per ``dt`` s (all when dt <= 0)."""
    out, last = [], None
    step = int(round(dt * NS_PER_S))
    for i, tn in enumerate(times):
        if step <= 0 or last is None or tn >= last + step - 1000:
            out.append(i)
            last = tn
    return out


def write_mcap(records: RunRecords, path: Path, *, force: bool = False, dt: float = 0.0,
               path_every_s: float = 10.0, path_dt: float = 1.0) -> dict:
    """Write ``path``; returns counts per topic (plus ``missing``, what the folder lacked)."""
    import foxglove

    from world.interop.foxglove_scene import FoxgloveScene

    path = Path(path)
    prepare_out(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(path, context=ctx)
    counts: dict[str, int] = {}

    def count(topic: str, n: int = 1) -> None:
        counts[topic] = counts.get(topic, 0) + n

    try:
        writer.write_metadata("auvfleet", {
            "run_dir": str(records.run_dir), "scenario": str(records.name), "seed": str(records.seed),
            "vehicles": ",".join(str(v) for v in records.ids),
            "time": "log and header times are simulated ns since the run's start (1970-01-01T00:00:00Z = t 0)",
            "frames": "positions in world_ned (x north, y east, z down, m); map (ENU) -> world_ned on /tf",
            "missing": "; ".join(records.missing)})
        scene = FoxgloveScene(ctx, records.ids)
        jobs: list[tuple[int, int, str | None, object, tuple]] = []    # (t_ns, order, topic, fn, args)
        jobs.append((0, 0, "/tf", scene.log_static, (0,)))
        jobs.append((0, 1, "/obstacles", scene.log_obstacles, (0, records.obstacles)))
        for m in records.missing:
            jobs.append((0, 5, "/log", scene.log_event, (0, "warning", "export", f"incomplete run folder: {m}")))

        def sample(tr, vid: int, i: int) -> None:
            tn = int(tr.t_ns[i])
            pos, q = tr.pose(i)
            epos, eq = tr.pose(i, estimate=True)
            scene.log_transform(tn, vid, pos, q)
            count("/tf")
            if all(math.isfinite(v) for v in epos + eq):
                scene.log_transform(tn, vid, epos, eq, estimate=True)
                count("/tf")
            scene.log_vehicle(tn, vid, pos, q, epos, eq)
            scene.log_beliefs(tn, vid, tr.peers[i], z=pos[2])
            count("/vehicles")
            count("/beliefs")

        def path_msg(tr, vid: int, idx: list[int], j: int) -> None:
            tn = int(tr.t_ns[j])
            scene.log_path(tn, vid, [tr.pose(i) for i in idx])
            est = [tr.pose(i, estimate=True) for i in idx]
            scene.log_path(tn, vid, [p for p in est if all(math.isfinite(v) for v in p[0] + p[1])], estimate=True)
            count(f"/auv_{vid}/path/true")
            count(f"/auv_{vid}/path/estimate")

        for vid, tr in records.vehicles.items():
            for i in _keep(tr.t_ns, dt):
                jobs.append((int(tr.t_ns[i]), 2, None, sample, (tr, vid, i)))
            keep = _keep(tr.t_ns, path_dt)
            every = _keep(tr.t_ns, path_every_s)
            if len(tr.t_ns) and (not every or every[-1] != len(tr.t_ns) - 1):
                every.append(len(tr.t_ns) - 1)
            for j in every:
                idx = [i for i in keep if i <= j] + ([j] if j not in keep else [])
                jobs.append((int(tr.t_ns[j]), 3, None, path_msg, (tr, vid, idx, j)))
        for row in records.frames:
            if row[0] is not None:
                jobs.append((t_ns(row[0]), 4, "/frames", scene.log_frame, (row,)))
        for e in records.events:
            jobs.append((e.t_ns, 5, "/log", scene.log_event, (e.t_ns, e.level, e.name, e.message)))
        for sc in records.scalars:
            jobs.append((sc["t_ns"], 6, "/metrics", scene.log_scalars, (sc["t_ns"], sc)))
        jobs.sort(key=lambda j: (j[0], j[1]))
        for _, _, topic, fn, args in jobs:
            fn(*args)   # type: ignore[operator]
            if topic is not None:
                count(topic)
    finally:
        writer.close()
    return {"topics": counts, "missing": list(records.missing)}
