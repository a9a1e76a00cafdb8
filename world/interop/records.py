"""A run folder as typed records: the one reader every exporter (MCAP, ROS 2 bag, Parquet) shares.

Built on :func:`world.analysis.metrics.analyze` (the run's logs, context and metrics) and the
viewer's helpers (:mod:`world.analysis.view.data`: frames in flight, delivered-ratio window), so
no exporter re-reads or re-interprets the msgpack logs itself.

Time: every record carries ``t_ns``, the **simulated** time in integer nanoseconds since the
run's start (t = 0 s). Exporters use it as the message time as is, so the documented epoch of an
exported file is "1970-01-01T00:00:00Z = the run's start": a message at 12.5 s of simulated time
has log time 12 500 000 000 ns.

Frames: positions are the logs' (x north, y east, z down) in metres in the world frame
:data:`WORLD_FRAME` (north-east-down); angles (phi, theta, psi) are the logged Euler angles.

Incomplete folders (a vehicle's log cut by a crash, no world log, ...) are read as far as they go;
:attr:`RunRecords.missing` says, one line each, what is missing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vehicle.state import PHI, PSI, THETA, X, Y, Z

WORLD_FRAME = "world_ned"       # the logs' frame: x north, y east, z down
MAP_FRAME = "map"               # east-north-up, the viewers' convention (REP 103)
NS_PER_S = 1_000_000_000


def t_ns(t: float) -> int:
    """Simulated seconds -> integer ns since the run's start (see the module docstring)."""
    return int(round(float(t) * NS_PER_S))


def vehicle_frame(vid: int) -> str:
    return f"auv_{int(vid)}"


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi) (Fossen's ZYX)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


# the static rotation from MAP_FRAME (ENU) to WORLD_FRAME (NED): swap x/y, flip z
NED_IN_ENU = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)


@dataclass
class VehicleTrack:
    """One vehicle's logged estimator samples (its ``step`` records), in log order."""

    vid: int
    t_ns: np.ndarray          # (n,) int64
    seq: np.ndarray           # (n,) the record's index among that vehicle's step records
    x: np.ndarray             # (n, 12) true state
    xhat: np.ndarray          # (n, 12) estimate
    Pdiag: np.ndarray         # (n, 12) estimate variance
    Pxy: np.ndarray           # (n,) x-y covariance of the estimate
    peers: list[list[list]]   # per sample: [[peer, x, y, Cxx, Cxy, Cyy, age], ...] (the viewer's rows)

    def pose(self, i: int, estimate: bool = False) -> tuple[tuple[float, float, float], tuple]:
        s = self.xhat[i] if estimate else self.x[i]
        return (float(s[X]), float(s[Y]), float(s[Z])), quat_from_euler(float(s[PHI]), float(s[THETA]),
                                                                        float(s[PSI]))


@dataclass
class Event:
    t_ns: int
    level: str                # "info" | "warning" | "error"
    name: str                 # "world", "vehicle-3", ...
    message: str
    vehicle: int | None = None


@dataclass
class RunRecords:
    run_dir: Path
    name: str
    seed: int | None
    ids: list[int]
    f: float
    waypoint: tuple[float, float]
    obstacles: list[list[list[float]]]       # outline polygons [[x, y], ...]
    vehicles: dict[int, VehicleTrack]
    frames: list[list]                       # the viewer's frame rows (world.analysis.view.data)
    events: list[Event]
    scalars: list[dict]                      # per grid time: t_ns, formation_error, aoi_s, delivered_ratio,
    #                                         frames_in_flight
    metrics: dict
    logs: object                             # the RunLogs (world.analysis.rundata), for the tables
    missing: list[str] = field(default_factory=list)


def peer_rows(rec: dict) -> list[list]:
    """A step record's beliefs ``[[peer, x, y, Cxx, Cxy, Cyy, age], ...]``: the viewer's row layout
    (:func:`world.analysis.view.data.peer_rows`) with the values exactly as logged (not rounded).
    A log without ``peer_cov`` gets a circle of the trace ``peer_var``."""
    ids = rec.get("peers") or []
    pos = rec.get("peer_pos") or []
    cov = rec.get("peer_cov")
    var = rec.get("peer_var") or []
    age = rec.get("peer_age") or []
    out = []
    for i, pid in enumerate(ids):
        try:
            if cov is not None and i < len(cov):
                cxx, cxy, cyy = (float(v) for v in cov[i])
            else:
                cxx = cyy = float(var[i]) / 2.0 if i < len(var) else math.nan
                cxy = 0.0
            out.append([int(pid), float(pos[i][0]), float(pos[i][1]), cxx, cxy, cyy,
                        float(age[i]) if i < len(age) and age[i] is not None else math.nan])
        except (TypeError, ValueError, IndexError):
            continue
    return out


def _tracks(a) -> dict[int, VehicleTrack]:
    out = {}
    for vid, s in sorted(a.series.items()):
        rows = s.rows
        pxy = np.asarray([r.get("Pxy") if r.get("Pxy") is not None else np.nan for r in rows], float)
        out[vid] = VehicleTrack(vid=vid, t_ns=np.asarray([t_ns(t) for t in s.t], np.int64),
                                seq=np.arange(len(rows), dtype=np.int64), x=s.x, xhat=s.xhat, Pdiag=s.Pdiag,
                                Pxy=pxy, peers=[peer_rows(r) for r in rows])
    return out


def _events(a) -> list[Event]:
    ev: list[Event] = []
    w = a.logs.world
    if w is not None:
        for r in w.by_kind.get("world_start", []):
            ev.append(Event(0, "info", "world", f"world start: vehicles {r.get('ids')}"))
        for r in w.by_kind.get("death", []):
            ev.append(Event(t_ns(r.get("t") or 0.0), "error", "world",
                            f"vehicle {r.get('vehicle')} died: {r.get('reason')}", vehicle=int(r["vehicle"])))
        for r in w.by_kind.get("world_end", []):
            ev.append(Event(t_ns(r.get("t_end") or 0.0), "info", "world",
                            f"world end: {r.get('stop_reason')} after {r.get('ticks')} ticks"))
    for vid, pl in sorted(a.logs.vehicles.items()):
        for r in pl.by_kind.get("exit", []):
            lvl = "info" if r.get("code") in (0, None) else "warning"
            ev.append(Event(t_ns(r.get("t") or 0.0), lvl, f"vehicle-{vid}",
                            f"vehicle {vid} exit: {r.get('reason')} (code {r.get('code')})", vehicle=vid))
    ev.sort(key=lambda e: e.t_ns)
    return ev


def _missing(a) -> list[str]:
    out = []
    logs = a.logs
    ws = logs.world.first("world_start") if logs.world else None
    expected = sorted({int(i) for i in (ws or {}).get("ids", [])} | set(logs.vehicles))
    if logs.world is None:
        out.append("logs/world.msgpack: missing (no truth ticks, deaths or obstacles)")
    elif logs.world.last("world_end") is None:
        out.append("logs/world.msgpack: no world_end record (the world stopped early)")
    if logs.world is not None and logs.world.unread_bytes:
        out.append(f"logs/world.msgpack: {logs.world.unread_bytes} bytes at the tail unreadable (truncated)")
    for vid in expected:
        pl = logs.vehicles.get(vid)
        if pl is None:
            out.append(f"logs/vehicle-{vid}.msgpack: missing")
            continue
        if pl.unread_bytes:
            out.append(f"logs/vehicle-{vid}.msgpack: {pl.unread_bytes} bytes at the tail unreadable (truncated)")
        if pl.last("end") is None and pl.last("exit") is None:
            steps = pl.by_kind.get("step", [])
            t_last = f"{float(steps[-1]['t']):.1f} s" if steps else "the start"
            out.append(f"logs/vehicle-{vid}.msgpack: cut after {t_last} (no end record)")
    return out


def _scalars(a, frames: list[list], grid: np.ndarray, window_s: float) -> list[dict]:
    from world.analysis.view.data import delivered_window
    fs = a.metrics.get("formation", {}).get("series", {})
    ft = np.asarray(fs.get("t", []), float)
    fm = np.asarray([np.nan if v is None else v for v in fs.get("mean", [])], float)
    delivered = delivered_window(frames, grid, window_s)
    # mean age of information over every (observer, peer) belief at each grid time
    ages: dict[int, list[float]] = {}
    for s in a.series.values():
        for r in s.rows:
            k = int(np.searchsorted(grid, float(r["t"]) - 1e-9))
            if k < len(grid) and abs(grid[k] - float(r["t"])) < 1e-6:
                ages.setdefault(k, []).extend(float(v) for v in (r.get("peer_age") or [])
                                              if v is not None and math.isfinite(float(v)))
    # channel use: acoustic frames in the water at each grid time (send <= t < end, as the viewer draws them)
    ts = np.sort(np.asarray([f[0] for f in frames if f[0] is not None and f[1] is not None], float))
    te = np.sort(np.asarray([f[1] for f in frames if f[0] is not None and f[1] is not None], float))
    in_flight = (np.searchsorted(ts, grid + 1e-9, side="right") - np.searchsorted(te, grid + 1e-9, side="right"))
    out = []
    for k, tg in enumerate(grid):
        j = int(np.searchsorted(ft, tg + 1e-6, side="right")) - 1
        fe = float(fm[j]) if 0 <= j < len(fm) and math.isfinite(fm[j]) else None
        ag = ages.get(k)
        out.append({"t_ns": t_ns(tg), "formation_error": fe, "aoi_s": (sum(ag) / len(ag)) if ag else None,
                    "delivered_ratio": delivered[k], "frames_in_flight": int(in_flight[k])})
    return out


def read_run(run_dir: Path, *, dt: float = 1.0, window_s: float = 30.0) -> RunRecords:
    """Every exporter's input. ``dt``: the grid of the per-step scalars (simulated s)."""
    from world.analysis.metrics import analyze
    from world.analysis.view.data import _sound_speed, frames_from_logs, obstacle_polys

    run_dir = Path(run_dir)
    if not (run_dir / "logs").is_dir():
        raise FileNotFoundError(f"{run_dir}: not a run folder (no logs/)")
    a = analyze(run_dir)
    frames = frames_from_logs(a.logs, a.series, _sound_speed(a.ctx.channel))
    times = sorted({round(float(t), 6) for s in a.series.values() for t in s.t})
    grid: list[float] = []
    for t in times:
        if not grid or t >= grid[-1] + dt - 1e-6:
            grid.append(t)
    return RunRecords(run_dir=run_dir, name=a.ctx.name, seed=a.ctx.seed, ids=list(a.truth.ids), f=float(a.ctx.f),
                      waypoint=(float(a.ctx.waypoint[0]), float(a.ctx.waypoint[1])),
                      obstacles=obstacle_polys(a.ctx.obstacle_dicts), vehicles=_tracks(a), frames=frames,
                      events=_events(a), scalars=_scalars(a, frames, np.asarray(grid, float), window_s),
                      metrics=a.metrics, logs=a.logs, missing=_missing(a))
