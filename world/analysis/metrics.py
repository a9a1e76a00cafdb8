"""Run metrics: what a finished (or killed) run folder says about the mission, the estimator and the comms.

``compute_metrics(run_dir)`` reads the process logs (``world.analysis.rundata.load_run``), the resolved
``scenario.toml`` and ``run.json``/``summary.json``, and writes ``RUN_DIR/metrics.json`` (plain
JSON: NaN and infinities become ``null``). Definitions are in ``docs/report.md``; in short:

- truth: the world's ``truth`` records (one per tick) with the vehicles' ``start`` states at t = 0;
  a dead vehicle's position is NaN after its last report;
- arrival time of a vehicle: the first truth time from which it stays within the arrival radius of
  the way-point up to its last truth sample (``None`` if its last sample is outside);
- obstacle clearance: ``world.model.clearances`` of every true position logged (world ticks and the
  vehicles' estimator samples); pairwise separation on the world ticks;
- formation error at time t: for each vehicle i, the true distance from x_i to the nearest of the
  four cell vertices ``x_j + f (+-1, 0), x_j + f (0, +-1)`` of its nearest peer j, over f, averaged
  over the live vehicles that have a live peer; "final" is its mean over the last 60 s;
- own-state estimation: RMSE of the horizontal position, heading (wrapped) and surge speed
  estimates, and the fraction of samples whose x and y errors lie within 2 sqrt(P);
- peer beliefs: distance between the position vehicle i believes peer j at and j's true position at
  the same sample time, and the age of information of that belief;
- comms: per link sender->receiver, messages considered by the receiver's channel model ("rx"
  records), delivered/sent ratio, latency t_arrive - t_send of the delivered ones (mean, p95);
  the medium's load (``medium_stats``): channel utilization (airtime fraction of the run), messages
  per vehicle-minute, drops by reason, decision lag (sample time - physical end of reception).
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from collections import Counter
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np

from comms.runfolder import RunFolder
from config.angles import wrap_angle
from world.analysis.tracking_metrics import sonar_stats, tracking_stats
from world.analysis.rundata import RunLogs, load_run
from world.model import CollisionBook, clearances

METRICS_VERSION = 1
FORMATION_FINAL_WINDOW_S = 60.0     # "final" formation error: mean over the last 60 s (issue 7)
SIM1_FORMATION_MAX = 0.15           # sim1 outcome: final formation error < 0.15 f (issue 7)
REGION_CELLS = 3.0                  # "way-point region": within 3 f of the way-point (sec. 6 outcomes)
CELL_OFFSETS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])   # sec. 3 square cell
IX, IY, IPSI, IU = 6, 7, 11, 0
DROP_REASONS = ("range", "loss", "burst", "snr", "collision", "half_duplex", "outage", "partition")      # state indices [u v w p q r x y z phi theta psi]


# --------------------------------------------------------------------------------------------------
# what a run folder holds
# --------------------------------------------------------------------------------------------------

@dataclass
class RunContext:
    """The few scenario facts the metrics need."""

    name: str = "scenario"
    seed: int | None = None
    f: float = 30.0
    waypoint: np.ndarray = field(default_factory=lambda: np.zeros(2))
    arrival_radius: float = 90.0
    collision_distance: float = 5.3
    obstacles: list = field(default_factory=list)
    obstacle_dicts: list = field(default_factory=list)
    channel: dict = field(default_factory=dict)
    t_max: float | None = None
    criteria: Any = None            # config.scenario.Criteria of the run ([criteria] table)
    warnings: list = field(default_factory=list)


def _default_f() -> float:
    try:
        from vehicle.guidance.params import GuidanceParams
        return float(GuidanceParams().f)
    except Exception:      # pragma: no cover - the guidance package is being finished
        return 30.0


def load_context(run_dir: Path, logs: RunLogs) -> RunContext:
    """Scenario facts from ``scenario.toml`` (via ``config.scenario.load_scenario``; if that fails,
    the resolved TOML is read as plain data) and the world's ``world_start`` record."""
    from comms.obstacles import obstacle_from_dict
    ctx = RunContext()
    path = RunFolder(run_dir).scenario
    doc: dict = {}
    scenario = None
    if path.exists():
        try:
            from config.scenario import load_scenario
            scenario = load_scenario(path)
        except Exception as exc:   # keep reporting old runs when the loader changed
            ctx.warnings.append(f"scenario.toml not loadable ({type(exc).__name__}: {exc}); read as plain TOML")
            try:
                doc = tomllib.loads(path.read_text())
            except Exception as exc2:
                ctx.warnings.append(f"scenario.toml unreadable: {exc2}")
    else:
        ctx.warnings.append("no scenario.toml in the run folder: defaults used")
    if scenario is not None:
        ctx.name, ctx.seed = scenario.run.name, scenario.seed
        ctx.f = float(scenario.guidance.f)
        ctx.waypoint = np.asarray(scenario.mission.waypoint, float)
        ctx.arrival_radius = float(scenario.world.arrival_radius_m or REGION_CELLS * ctx.f)
        ctx.collision_distance = float(scenario.world.collision_distance_m)
        ctx.obstacles = list(scenario.obstacles)
        ctx.obstacle_dicts = [ob.to_dict() for ob in ctx.obstacles]
        ctx.t_max = float(scenario.world.t_max_s)
        ctx.criteria = scenario.criteria
        try:
            from config.schema import resolve_dataclass
            ctx.channel = resolve_dataclass(scenario.channel)
        except Exception:
            ctx.channel = {}
    else:
        run = doc.get("run", {})
        ctx.name = str(run.get("name", ctx.name))
        ctx.seed = run.get("seed")
        ctx.f = float(doc.get("guidance", {}).get("f", _default_f()))
        wp = doc.get("mission", {}).get("waypoint")
        ctx.waypoint = np.asarray(wp if wp is not None else (np.nan, np.nan), float)
        if wp is None:
            ctx.warnings.append("no [mission] waypoint in scenario.toml (the world_start record is used)")
        try:
            from config.scenario import Criteria
            from config.schema import build
            ctx.criteria = build(Criteria, doc.get("criteria", {}), file=str(path), where="criteria")
        except Exception as exc:
            ctx.warnings.append(f"[criteria] unreadable ({exc}); defaults used")
        w = doc.get("world", {})
        ctx.arrival_radius = float(w.get("arrival_radius_m", 0.0) or REGION_CELLS * ctx.f)
        ctx.collision_distance = float(w.get("collision_distance_m", 5.3))
        ctx.t_max = w.get("t_max_s")
        ctx.obstacle_dicts = list(doc.get("obstacles", []))
        ctx.channel = dict(doc.get("channel", {}))
        ctx.obstacles = [obstacle_from_dict(d) for d in ctx.obstacle_dicts]
    ws = logs.world.first("world_start") if logs.world else None
    if ws is not None:          # what the world actually used
        if ws.get("waypoint") is not None:
            ctx.waypoint = np.asarray(ws["waypoint"], float)
        if ws.get("arrival_radius") is not None:
            ctx.arrival_radius = float(ws["arrival_radius"])
        if ws.get("obstacles") is not None:
            ctx.obstacle_dicts = [{k: v for k, v in d.items() if k != "id"} for d in ws["obstacles"]]
            ctx.obstacles = [obstacle_from_dict(d) for d in ctx.obstacle_dicts]
    return ctx


@dataclass
class Truth:
    t: np.ndarray          # (K,)
    ids: list[int]         # column order
    xy: np.ndarray         # (K, N, 2), NaN where the vehicle is not alive / not reported


@dataclass
class VehicleSeries:
    """One vehicle's estimator-sample records stacked (fixed-shape fields only)."""

    t: np.ndarray
    x: np.ndarray          # (n, 12) true state
    xhat: np.ndarray       # (n, 12)
    Pdiag: np.ndarray      # (n, 12)
    u_c: np.ndarray        # (n,) commanded speed
    rows: list[dict]       # the raw records (ragged peer fields)


def _arr(rows: list[dict], key: str, width: int) -> np.ndarray:
    if not rows:
        return np.zeros((0, width))
    return np.asarray([r.get(key) if r.get(key) is not None else [np.nan] * width for r in rows], float)


def vehicle_series(logs: RunLogs) -> dict[int, VehicleSeries]:
    out = {}
    for vid, plog in logs.vehicles.items():
        rows = plog.by_kind.get("step", [])
        t = np.asarray([r["t"] for r in rows], float)
        cmd = _arr(rows, "cmd", 4)
        out[vid] = VehicleSeries(t=t, x=_arr(rows, "x", 12), xhat=_arr(rows, "xhat", 12),
                                 Pdiag=_arr(rows, "Pdiag", 12),
                                 u_c=cmd[:, 1] if len(cmd) else np.zeros(0), rows=rows)
    return out


def truth_series(logs: RunLogs, series: dict[int, VehicleSeries]) -> Truth:
    """The world's per-tick truth (with t = 0 from the vehicles' start records)."""
    ws = (logs.world.first("world_start") if logs.world else None) or {}
    ids = sorted(set(logs.vehicles) | {int(i) for i in ws.get("ids", [])})
    col = {vid: i for i, vid in enumerate(ids)}
    recs = logs.world.by_kind.get("truth", []) if logs.world else []
    starts = {vid: pl.first("start") for vid, pl in logs.vehicles.items()}
    if recs:
        t = np.asarray([r["t"] for r in recs], float)
        counts = [len(r["ids"]) for r in recs]
        rid = np.fromiter(chain.from_iterable(r["ids"] for r in recs), int, sum(counts))
        rx = np.asarray(list(chain.from_iterable(r["x"] for r in recs)), float).reshape(-1, 12)
        rows = np.repeat(np.arange(len(recs)), counts)
        lookup = np.full(max([*ids, *rid.tolist(), 0]) + 1, -1)
        lookup[ids] = np.arange(len(ids))
        cols = lookup[rid]
        keep = cols >= 0
        xy = np.full((len(recs), len(ids), 2), np.nan)
        xy[rows[keep], cols[keep], :] = rx[keep][:, IX:IY + 1]
    else:
        # no world log: align the vehicles' own samples (same sample grid for every vehicle)
        alls = [s.t for s in series.values() if len(s.t)]
        t = np.unique(np.round(np.concatenate(alls), 9)) if alls else np.zeros(0)
        xy = np.full((len(t), len(ids), 2), np.nan)
        for vid, s in series.items():
            if len(s.t):
                k = np.searchsorted(t, np.round(s.t, 9))
                xy[k, col[vid], :] = s.x[:, IX:IY + 1]
    if starts and (len(t) == 0 or t[0] > 0.0):
        x0 = np.full((1, len(ids), 2), np.nan)
        for vid, st in starts.items():
            if st is not None and st.get("x") is not None:
                x0[0, col[vid], :] = np.asarray(st["x"], float)[IX:IY + 1]
        t = np.concatenate([[0.0], t])
        xy = np.concatenate([x0, xy], axis=0)
    return Truth(t=t, ids=ids, xy=xy)


# --------------------------------------------------------------------------------------------------
# metric pieces (pure functions of arrays)
# --------------------------------------------------------------------------------------------------

def arrival_time(t: np.ndarray, dist: np.ndarray, radius: float) -> float | None:
    """First time from which ``dist <= radius`` holds up to the last finite sample, or None."""
    ok = np.isfinite(dist)
    if not ok.any():
        return None
    t, d = t[ok], dist[ok]
    inside = d <= radius
    if not inside[-1]:
        return None
    out = np.flatnonzero(~inside)
    return float(t[0] if out.size == 0 else t[out[-1] + 1])


def formation_errors(xy: np.ndarray, f: float) -> np.ndarray:
    """``(K, N)`` true lattice error of each vehicle over f (NaN when it or all its peers are absent).

    For vehicle i: j = its nearest live peer; error = min over the four vertices
    ``x_j + f (+-1, 0), x_j + f (0, +-1)`` of ``|x_i - vertex|`` (sec. 3 cell), divided by f.
    """
    K, N, _ = xy.shape
    if N < 2:
        return np.full((K, N), np.nan)
    d = np.linalg.norm(xy[:, :, None, :] - xy[:, None, :, :], axis=-1)       # (K, N, N)
    d = np.where(np.isfinite(d), d, np.inf)
    d[:, np.arange(N), np.arange(N)] = np.inf
    j = np.argmin(d, axis=2)                                                   # (K, N)
    has_peer = np.isfinite(np.take_along_axis(d, j[..., None], axis=2)[..., 0])
    pj = np.take_along_axis(xy, j[..., None], axis=1)                         # (K, N, 2)
    verts = pj[:, :, None, :] + f * CELL_OFFSETS                               # (K, N, 4, 2)
    e = np.linalg.norm(xy[:, :, None, :] - verts, axis=-1).min(axis=2) / f
    return np.where(has_peer & np.all(np.isfinite(xy), axis=-1), e, np.nan)


def _nanmean(a) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


def _nanmax(a) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def _nanmin(a) -> float | None:
    a = np.asarray(a, float)
    a = a[~np.isnan(a)]
    return float(a.min()) if a.size else None


def _p95(a) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(np.percentile(a, 95)) if a.size else None


def _rms(a) -> float | None:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a ** 2))) if a.size else None


def wrap(a):
    """Kept for callers of the old name: the one angle wrap (config.angles), on arrays."""
    return np.asarray(wrap_angle(np.asarray(a, float)))


def contact_events(t: np.ndarray, ids: list[int], xy: np.ndarray, obstacles,
                   collision_distance: float) -> list[dict]:
    """Collisions recomputed from the truth, counted like the world's tracker: the first time each
    (vehicle, obstacle) pair has clearance <= 0 and each vehicle pair is closer than
    ``collision_distance``."""
    book = CollisionBook()
    order = np.argsort(ids, kind="stable")
    for k in range(xy.shape[0]):
        live = [int(c) for c in order if np.all(np.isfinite(xy[k, c]))]
        if live:
            book.observe(float(t[k]), [ids[c] for c in live], xy[k, live], obstacles, collision_distance)
    return sorted(book.collisions, key=lambda e: (e["t"], e["kind"], e["vehicle"]))


def link_stats(rx_rows: list[dict]) -> dict:
    """Delivered/sent and latency of a list of ``rx`` records."""
    n = len(rx_rows)
    delivered = np.asarray([bool(r.get("delivered")) for r in rx_rows], bool)
    lat = np.asarray([r["t_arrive"] - r["t_send"] for r in rx_rows], float)[delivered] if n else np.zeros(0)
    reasons = Counter(str(r.get("reason")) for r in rx_rows)
    return {"sent": n, "delivered": int(delivered.sum()),
            "delivered_ratio": (float(delivered.sum()) / n) if n else None,
            "latency_mean_s": _nanmean(lat), "latency_p95_s": _p95(lat), "latency_max_s": _nanmax(lat),
            "reasons": dict(sorted(reasons.items()))}


def frame_rates(logs: RunLogs, t_end: float) -> dict:
    """Frames each vehicle put on the water (``tx`` records; ``frame`` = report / poll, reports when
    absent), per vehicle-minute of simulated time."""
    n_v = len(logs.vehicles)
    kinds: Counter = Counter()
    for pl in logs.vehicles.values():
        for r in pl.by_kind.get("tx", []):
            kinds[str(r.get("frame") or "report")] += 1
    vm = n_v * t_end / 60.0
    rate = (lambda n: float(n) / vm) if vm > 0 else (lambda n: None)
    return {"frames": sum(kinds.values()), "by_kind": dict(sorted(kinds.items())),
            "per_vehicle_min": rate(sum(kinds.values())),
            "reports_per_vehicle_min": rate(kinds.get("report", 0)),
            "polls_per_vehicle_min": rate(kinds.get("poll", 0))}


def union_length(intervals) -> float:
    """Total length covered by the half-open intervals ``[(a, b), ...]``."""
    total, end = 0.0, -math.inf
    for a, b in sorted(intervals):
        if b <= end:
            continue
        total += b - max(a, end)
        end = b
    return total


def medium_stats(logs: RunLogs, t_end: float) -> dict:
    """Comms load of a run (issue 12): channel utilization (the fraction of the run during which at
    least one modem transmits: union of the airtime intervals), each vehicle's own airtime
    fraction, messages per vehicle-minute, drops by reason, and how long after a reception's
    physical end the vehicle acted on it (``decision_lag``; at most one sample T by design)."""
    span = max(float(t_end), 1e-9)
    tx_iv, per_vehicle, n_tx = [], {}, 0
    for vid, pl in sorted(logs.vehicles.items()):
        rows = pl.by_kind.get("tx", [])
        n_tx += len(rows)
        iv = [(float(r["t"]), float(r["t"]) + float(r.get("airtime") or 0.0)) for r in rows]
        tx_iv += iv
        per_vehicle[str(vid)] = {"frames": len(rows), "airtime_s": sum(b - a for a, b in iv),
                                 "airtime_fraction": sum(b - a for a, b in iv) / span}
    drops: Counter = Counter()
    lag = []
    for pl in logs.vehicles.values():
        for r in pl.by_kind.get("rx", []):
            if not r.get("delivered"):
                drops[str(r.get("reason"))] += 1
            elif r.get("t_end") is not None:
                lag.append(float(r["t"]) - float(r["t_end"]))
    n_veh = max(len(logs.vehicles), 1)
    return {"channel_utilization": union_length(tx_iv) / span,
            "airtime_total_s": sum(b - a for a, b in tx_iv),
            "messages_per_vehicle_minute": n_tx / (n_veh * span / 60.0),
            "drops_by_reason": dict(sorted(drops.items())),
            "decision_lag_mean_s": _nanmean(lag), "decision_lag_max_s": _nanmax(lag),
            "vehicles": per_vehicle}


@dataclass
class PeerSamples:
    """Flattened peer-belief samples of one observer: one row per (sample, believed peer)."""

    t: np.ndarray
    peer: np.ndarray
    err: np.ndarray        # |believed - true| (m)
    age: np.ndarray        # age of information (s)
    sigma: np.ndarray      # sqrt(trace of the believed position covariance) (m)
    nees: np.ndarray | None = None   # e^T P^-1 e of the position (2 dof); NaN without a covariance
    e: np.ndarray | None = None      # (n, 2) believed minus true position (m)
    cov: np.ndarray | None = None    # (n, 3) believed position covariance (Pxx, Pxy, Pyy)


def peer_samples(obs: VehicleSeries, series: dict[int, VehicleSeries], truth: Truth) -> PeerSamples:
    rows = obs.rows
    counts = np.asarray([len(r.get("peers") or ()) for r in rows], int)
    total = int(counts.sum())
    if total == 0:
        z = np.zeros(0)
        return PeerSamples(z, z.astype(int), z, z, z, z, np.zeros((0, 2)), np.zeros((0, 3)))
    t = np.repeat(obs.t, counts)
    peer = np.fromiter(chain.from_iterable(r.get("peers") or () for r in rows), int, total)
    pos = np.asarray(list(chain.from_iterable(r.get("peer_pos") or () for r in rows)), float)
    pos = pos.reshape(total, -1)[:, :2]
    age = np.asarray(list(chain.from_iterable(r.get("peer_age") or [np.nan] * c
                                              for r, c in zip(rows, counts))), float)
    var = np.asarray(list(chain.from_iterable(r.get("peer_var") or [np.nan] * c
                                              for r, c in zip(rows, counts))), float)
    true = np.full((total, 2), np.nan)
    for j in np.unique(peer):
        m = peer == j
        s = series.get(int(j))
        if s is not None and len(s.t) > 1:
            tt, xy = s.t, s.x[:, IX:IY + 1]
        elif int(j) in truth.ids:
            c = truth.ids.index(int(j))
            ok = np.all(np.isfinite(truth.xy[:, c]), axis=1)
            tt, xy = truth.t[ok], truth.xy[ok, c]
        else:
            continue
        if len(tt) == 0:
            continue
        inside = (t[m] >= tt[0] - 1e-9) & (t[m] <= tt[-1] + 1e-9)
        est = np.stack([np.interp(t[m], tt, xy[:, 0]), np.interp(t[m], tt, xy[:, 1])], axis=1)
        est[~inside] = np.nan
        true[m] = est
    err = np.linalg.norm(pos - true, axis=1)
    cov = np.asarray(list(chain.from_iterable(r.get("peer_cov") or [(np.nan,) * 3] * c
                                              for r, c in zip(rows, counts))), float).reshape(total, 3)
    return PeerSamples(t=t, peer=peer, err=err, age=age, sigma=np.sqrt(np.maximum(var, 0.0)),
                       nees=position_nees(pos - true, cov), e=pos - true, cov=cov)


NEES_DOF = 2                 # the position of a peer belief (x, y)
NEES_BAND = 0.95             # two-sided probability of the consistency band


def position_nees(e: np.ndarray, cov3: np.ndarray) -> np.ndarray:
    """``e^T P^-1 e`` for errors ``e`` (n, 2) and covariances given as (Pxx, Pxy, Pyy) rows (n, 3);
    NaN where P is missing or not positive definite."""
    a, b, c = cov3[:, 0], cov3[:, 1], cov3[:, 2]
    det = a * c - b * b
    ok = np.isfinite(det) & (det > 0) & (a > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = (c * e[:, 0] ** 2 - 2 * b * e[:, 0] * e[:, 1] + a * e[:, 1] ** 2) / det
    return np.where(ok & np.isfinite(q), q, np.nan)


def nees_consistency(t: np.ndarray, nees: np.ndarray) -> dict:
    """Consistency of peer beliefs (Bar-Shalom's NEES test, 2 dof):

    - ``mean``: mean NEES over every (observer, peer, sample) (2 for a consistent belief);
    - ``sample_in_band_frac``: fraction of samples whose NEES lies in the two-sided 95 % chi2(2) band;
    - ``step_in_band_frac``: at each sample time the NEES averaged over the M beliefs held then,
      inside the 95 % band of chi2(2M)/M, as a fraction of sample times (the issue's target:
      >= 0.8);
    - ``step_above_frac`` / ``step_below_frac``: over- / under-confident sample times."""
    from scipy.stats import chi2
    ok = np.isfinite(nees)
    out = {"samples": int(ok.sum()), "mean": _nanmean(nees), "sample_in_band_frac": None,
           "step_in_band_frac": None, "step_above_frac": None, "step_below_frac": None, "steps": 0}
    if not ok.any():
        return out
    lo1, hi1 = chi2.ppf([(1 - NEES_BAND) / 2, (1 + NEES_BAND) / 2], NEES_DOF)
    v = nees[ok]
    out["sample_in_band_frac"] = float(np.mean((v >= lo1) & (v <= hi1)))
    keys, inv = np.unique(np.round(t[ok], 6), return_inverse=True)
    m = np.bincount(inv).astype(float)
    avg = np.bincount(inv, weights=v) / m
    lo = chi2.ppf((1 - NEES_BAND) / 2, NEES_DOF * m) / m
    hi = chi2.ppf((1 + NEES_BAND) / 2, NEES_DOF * m) / m
    out.update(steps=len(keys), step_in_band_frac=float(np.mean((avg >= lo) & (avg <= hi))),
               step_above_frac=float(np.mean(avg > hi)), step_below_frac=float(np.mean(avg < lo)))
    return out


def _peer_summary(err, age, sigma) -> dict:
    ok = np.isfinite(err) & np.isfinite(sigma)
    return {"samples": int(np.isfinite(err).sum()),
            "error_mean_m": _nanmean(err), "error_rms_m": _rms(err), "error_p95_m": _p95(err),
            "error_max_m": _nanmax(err), "aoi_mean_s": _nanmean(age), "aoi_max_s": _nanmax(age),
            "in_2sigma_frac": float(np.mean(err[ok] <= 2 * sigma[ok])) if ok.any() else None}


# --------------------------------------------------------------------------------------------------
# the whole analysis
# --------------------------------------------------------------------------------------------------

@dataclass
class Analysis:
    """Everything loaded and derived from one run folder (the report plots from it)."""

    run_dir: Path
    ctx: RunContext
    logs: RunLogs
    series: dict[int, VehicleSeries]
    truth: Truth
    formation: np.ndarray            # (K, N) per-vehicle formation error over f
    peers: dict[int, PeerSamples]
    metrics: dict


def analyze(run_dir: Path) -> Analysis:
    run_dir = Path(run_dir)
    logs = load_run(run_dir)
    ctx = load_context(run_dir, logs)
    series = vehicle_series(logs)
    truth = truth_series(logs, series)
    folder = RunFolder(run_dir)
    record = folder.read_json(folder.record)
    summary = folder.read_json(folder.summary)
    world_end = (logs.world.last("world_end") if logs.world else None) or {}
    summary = {**world_end, **summary} if summary else dict(world_end)
    warnings = list(ctx.warnings)
    for name, pl in [("world", logs.world), *[(f"vehicle-{v}", p) for v, p in logs.vehicles.items()]]:
        if pl is not None and pl.unread_bytes:
            warnings.append(f"{name} log: {pl.unread_bytes} bytes at the tail unreadable (truncated)")
    if logs.world is None:
        warnings.append("no world log")

    ids, t, xy = truth.ids, truth.t, truth.xy
    deaths = {}
    truth_recs = logs.world.by_kind.get("truth", []) if logs.world else []
    last_k = truth_recs[-1].get("k") if truth_recs else None
    for r in (logs.world.by_kind.get("death", []) if logs.world else []):
        if last_k is not None and r.get("k") is not None and r["k"] > last_k:
            # reported after the last tick closed: the vehicle left at the stop, it was not lost
            warnings.append(f"vehicle {r['vehicle']}: death ({r.get('reason')}) reported after the "
                            f"last tick (k = {r['k']}): ignored")
            continue
        deaths[int(r["vehicle"])] = r
    f = ctx.f

    # -- mission ---------------------------------------------------------------------------------
    dist = np.linalg.norm(xy - ctx.waypoint[None, None, :], axis=-1)           # (K, N)
    fe = formation_errors(xy, f)
    fe_mean = np.array([_nanmean(r) if np.isfinite(r).any() else np.nan for r in fe]) if len(t) else np.zeros(0)
    t_end = float(t[-1]) if len(t) else 0.0
    if ctx.criteria is None:
        from config.scenario import Criteria
        ctx.criteria = Criteria()
    crit = ctx.criteria
    final_win = t >= t_end - crit.final_window_s - 1e-9
    vehicles: dict[str, dict] = {}
    for c, vid in enumerate(ids):
        ok = np.isfinite(dist[:, c])
        s = series.get(vid)
        pts = [xy[ok, c]]
        if s is not None and len(s.t):
            pts.append(s.x[:, IX:IY + 1])
        allpts = np.concatenate(pts, axis=0)
        allpts = allpts[np.all(np.isfinite(allpts), axis=1)]
        clear = None
        if ctx.obstacles and len(allpts):
            clear = float(clearances(ctx.obstacles, allpts).min())
        vehicles[str(vid)] = {
            "alive_at_end": vid not in deaths and bool(ok.any()),
            "death": ({k: deaths[vid].get(k) for k in ("t", "reason")} if vid in deaths else None),
            "arrival_time_s": arrival_time(t, dist[:, c], ctx.arrival_radius),
            "final_dist_m": float(dist[ok, c][-1]) if ok.any() else None,
            "min_dist_m": _nanmin(dist[:, c]),
            "min_clearance_m": clear,
            "formation_error_final": _nanmean(fe[final_win, c]) if len(t) else None,
        }
    clear_all = [v["min_clearance_m"] for v in vehicles.values() if v["min_clearance_m"] is not None]
    min_clearance = min(clear_all) if clear_all else None
    sep = None
    if len(ids) > 1 and len(t):
        s = np.linalg.norm(xy[:, :, None, :] - xy[:, None, :, :], axis=-1)
        s[:, np.arange(len(ids)), np.arange(len(ids))] = np.nan
        sep = _nanmin(s)
    recomputed = contact_events(t, ids, xy, ctx.obstacles, ctx.collision_distance)
    world_coll = list(summary.get("collisions") or [])
    arrivals = [v["arrival_time_s"] for v in vehicles.values()]
    all_arrived = bool(arrivals) and all(v["arrival_time_s"] is not None and v["alive_at_end"]
                                         for v in vehicles.values())
    fe_final = _nanmean(fe_mean[final_win]) if len(t) else None

    # -- estimation ------------------------------------------------------------------------------
    est_all: dict[str, list] = {"pos": [], "psi": [], "u": [], "in2": []}
    for vid in ids:
        s = series.get(vid)
        v = vehicles[str(vid)]
        if s is None or not len(s.t):
            v.update(pos_rmse_m=None, heading_rmse_deg=None, speed_rmse_mps=None, pos_in_2sigma_frac=None)
            continue
        e_pos = np.linalg.norm(s.xhat[:, IX:IY + 1] - s.x[:, IX:IY + 1], axis=1)
        e_psi = np.degrees(wrap(s.xhat[:, IPSI] - s.x[:, IPSI]))
        e_u = s.xhat[:, IU] - s.x[:, IU]
        sig = np.sqrt(np.maximum(s.Pdiag[:, IX:IY + 1], 0.0))
        in2 = (np.abs(s.xhat[:, IX:IY + 1] - s.x[:, IX:IY + 1]) <= 2 * sig).ravel()
        v.update(pos_rmse_m=_rms(e_pos), heading_rmse_deg=_rms(e_psi), speed_rmse_mps=_rms(e_u),
                 pos_in_2sigma_frac=float(in2.mean()) if in2.size else None)
        for k, a in zip(("pos", "psi", "u", "in2"), (e_pos, e_psi, e_u, in2.astype(float))):
            est_all[k].append(a)
    cat = {k: (np.concatenate(a) if a else np.zeros(0)) for k, a in est_all.items()}
    estimation = {"pos_rmse_m": _rms(cat["pos"]), "heading_rmse_deg": _rms(cat["psi"]),
                  "speed_rmse_mps": _rms(cat["u"]), "pos_in_2sigma_frac": _nanmean(cat["in2"])}

    # -- peer beliefs ----------------------------------------------------------------------------
    peers = {vid: peer_samples(s, series, truth) for vid, s in series.items()}
    plinks = {}
    for vid, ps in sorted(peers.items()):
        for j in np.unique(ps.peer):
            m = ps.peer == j
            plinks[f"{int(j)}->{vid}"] = _peer_summary(ps.err[m], ps.age[m], ps.sigma[m])
    cat_p = [np.concatenate([getattr(ps, k) for ps in peers.values()]) if peers else np.zeros(0)
             for k in ("err", "age", "sigma")]
    peer_overall = _peer_summary(*cat_p)
    nees = nees_consistency(
        np.concatenate([ps.t for ps in peers.values()]) if peers else np.zeros(0),
        np.concatenate([ps.nees for ps in peers.values()]) if peers else np.zeros(0))
    peer_overall["nees"] = nees

    # -- comms -----------------------------------------------------------------------------------
    links, all_rx = {}, []
    for vid, pl in sorted(logs.vehicles.items()):
        rx = pl.by_kind.get("rx", [])
        all_rx.extend(rx)
        by_sender: dict[int, list] = {}
        for r in rx:
            by_sender.setdefault(int(r["sender"]), []).append(r)
        for snd, rows in sorted(by_sender.items()):
            links[f"{snd}->{vid}"] = link_stats(rows)
    comms = {"overall": link_stats(all_rx), "links": links,
             "tx": {str(v): len(pl.by_kind.get("tx", [])) for v, pl in sorted(logs.vehicles.items())},
             "medium": medium_stats(logs, t_end)}
    frames = frame_rates(logs, t_end)
    comms["frames"] = frames

    # -- outcome ---------------------------------------------------------------------------------
    region = REGION_CELLS * f
    alive_all = bool(vehicles) and all(v["alive_at_end"] for v in vehicles.values())
    no_collision = not world_coll and not recomputed
    end_in = alive_all and all(v["final_dist_m"] is not None and v["final_dist_m"] <= region
                               for v in vehicles.values())
    reached = bool(vehicles) and all(v["min_dist_m"] is not None and v["min_dist_m"] <= region
                                     for v in vehicles.values())
    sim1 = {"all_end_within_3f": end_in,
            "formation_final_below_0.15": fe_final is not None and fe_final < SIM1_FORMATION_MAX,
            "no_collision": no_collision,
            "clearance_positive": min_clearance is None or min_clearance > 0.0}
    sim2 = {"all_reached_within_3f": reached, "no_collision": no_collision}
    ok1, ok2 = all(sim1.values()), all(sim2.values())
    # the run's own criteria ([criteria] of its scenario; defaults = Simulation 1's)
    region_c = crit.region_f * f
    checks: dict[str, bool] = {}
    if crit.all_end_in_region:
        checks[f"all_end_within_{crit.region_f:g}f"] = alive_all and all(
            v["final_dist_m"] is not None and v["final_dist_m"] <= region_c for v in vehicles.values())
    if crit.all_reach_region:
        checks[f"all_reached_within_{crit.region_f:g}f"] = bool(vehicles) and all(
            v["min_dist_m"] is not None and v["min_dist_m"] <= region_c for v in vehicles.values())
    if crit.final_formation_max_f > 0:
        checks[f"formation_final_below_{crit.final_formation_max_f:g}"] = \
            fe_final is not None and fe_final < crit.final_formation_max_f
    if crit.no_collision:
        checks["no_collision"] = no_collision
    if crit.clearance_positive:
        checks["clearance_positive"] = min_clearance is None or min_clearance > 0.0
    success = all(checks.values())

    status = record.get("status") or ("completed" if world_end else "incomplete")
    lat = comms["overall"]
    scalars = {
        "success": success, "success_sim1": ok1, "success_sim2": ok2,
        "n_vehicles": len(ids), "n_alive_end": sum(v["alive_at_end"] for v in vehicles.values()),
        "t_end_s": t_end,
        "all_arrived": all_arrived,
        "arrival_time_max_s": max(arrivals) if all_arrived else None,
        "arrival_time_mean_s": _nanmean([a for a in arrivals if a is not None]),
        "final_dist_max_m": _nanmax([v["final_dist_m"] for v in vehicles.values()
                                     if v["final_dist_m"] is not None]),
        "min_clearance_m": min_clearance, "min_separation_m": sep,
        "collisions": len(recomputed), "collisions_world": len(world_coll),
        "formation_error_final": fe_final, "formation_error_mean": _nanmean(fe_mean),
        **estimation,
        "peer_error_mean_m": peer_overall["error_mean_m"], "peer_error_p95_m": peer_overall["error_p95_m"],
        "peer_error_max_m": peer_overall["error_max_m"], "peer_in_2sigma_frac": peer_overall["in_2sigma_frac"],
        "aoi_mean_s": peer_overall["aoi_mean_s"], "aoi_max_s": peer_overall["aoi_max_s"],
        "peer_nees_mean": nees["mean"], "peer_nees_step_in_band_frac": nees["step_in_band_frac"],
        "peer_nees_sample_in_band_frac": nees["sample_in_band_frac"],
        "peer_nees_step_above_frac": nees["step_above_frac"],
        **tracking_stats(series), **sonar_stats(logs.world, len(ids), t_end),
        "reports_per_vehicle_min": frames["reports_per_vehicle_min"],
        "polls_per_vehicle_min": frames["polls_per_vehicle_min"],
        "delivered_ratio": lat["delivered_ratio"], "latency_mean_s": lat["latency_mean_s"],
        "latency_p95_s": lat["latency_p95_s"], "messages_sent": lat["sent"],
        "messages_delivered": lat["delivered"],
        "channel_utilization": comms["medium"]["channel_utilization"],
        "messages_per_vehicle_minute": comms["medium"]["messages_per_vehicle_minute"],
        "decision_lag_max_s": comms["medium"]["decision_lag_max_s"],
        **{f"drops_{why}": comms["medium"]["drops_by_reason"].get(why, 0) for why in DROP_REASONS},
        "wall_s": record.get("wall_s"),
    }
    metrics = {
        "version": METRICS_VERSION,
        "status": status,
        "run": {"name": ctx.name, "seed": ctx.seed, "mode": record.get("mode"),
                "stop_reason": summary.get("stop_reason") or record.get("stop_reason"),
                "t_end_s": t_end, "wall_s": record.get("wall_s"), "error": record.get("error"),
                "f_m": f, "waypoint": ctx.waypoint.tolist(), "arrival_radius_m": ctx.arrival_radius,
                "channel": ctx.channel},
        "scalars": scalars,
        "success": {"criteria": "scenario", "scenario": checks, "table": plain(dataclasses.asdict(crit)),
                    "success": success, "sim1": sim1, "sim2": sim2},
        "vehicles": vehicles,
        "collisions": {"world": world_coll, "recomputed": recomputed,
                       "world_min_clearance_m": summary.get("min_clearance"),
                       "world_min_separation_m": summary.get("min_separation")},
        "formation": {"f_m": f, "final": fe_final, "final_window_s": crit.final_window_s,
                      "series": {"t": t.tolist(), "mean": fe_mean.tolist()}},
        "estimation": estimation,
        "peers": {"overall": peer_overall, "links": plinks},
        "comms": comms,
        "warnings": warnings,
    }
    return Analysis(run_dir=run_dir, ctx=ctx, logs=logs, series=series, truth=truth, formation=fe,
                    peers=peers, metrics=metrics)


def plain(obj: Any) -> Any:
    """JSON-safe copy: numpy scalars/arrays to Python, NaN and infinities to None."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def write_metrics(run_dir: Path, metrics: dict) -> Path:
    folder = RunFolder(run_dir)
    return folder.write_json(folder.metrics, plain(metrics))


def compute_metrics(run_dir: Path) -> dict:
    """Metrics of the run in ``run_dir``; also written to ``RUN_DIR/metrics.json``. Returns the
    JSON-safe dict (as written)."""
    m = plain(analyze(run_dir).metrics)
    write_metrics(run_dir, m)
    return m
