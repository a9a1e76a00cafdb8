"""The viewer's data model: one run folder -> one plain, JSON-safe dict (the *view document*).

The same document shape feeds the HTML page (inlined as JSON), the live page (sent piecewise over
Server-Sent Events, see :mod:`world.analysis.view.live`) and the video writer
(:mod:`world.analysis.view.video`). Schema (version ``VIEW_SCHEMA``); positions are (x north, y east)
in metres, angles in radians, times in seconds of simulated time::

    meta      {name, seed, run_id, mode, status, stop_reason, t_end, f, waypoint [x, y],
               arrival_radius, sonar_range, channel {...}, ids [...], dt, linger_s, live,
               delivered_ratio, style {palette, reasons, extra}, deaths {"<id>": {t, reason}}}
    obstacles [[[x, y], ...], ...]                 outline polygon of every obstacle
    samples   [{"t": t,
                "v": {"<id>": [x, y, psi, xh, yh, psih, Pxx, Pxy, Pyy]},     truth, estimate, cov
                "p": {"<id>": [[peer, x, y, Cxx, Cxy, Cyy, age], ...]}}]     that vehicle's beliefs
    frames    [[t_send, t_end, sender, receiver, reason, delivered, sx, sy, rx, ry], ...]
    series    {"t": [...], "formation": [...], "aoi": [...], "delivered": [...]}   (null = no value)
    currents  (runs with moving water only, issue 21) {"kind", "t": [t, ...],
               "arrows": [[[x, y, v_n, v_e], ...], ...]}   the field at the mission depth, one grid
               per snapshot time (one for a steady field, every 30 s otherwise); each sample then
               carries "c": {"<id>": [c_n, c_e]}, that vehicle's estimated current

``frames`` are every acoustic frame a receiver's channel/medium considered (its ``rx`` log
records): ``t_end`` is the arrival time when it was delivered; otherwise the record's own ``t_end``
or ``t_decide`` if the medium logs one, else the propagation time ``distance / sound_speed``.
``reason`` is the record's drop reason as logged (``ok``, ``loss``, ``burst``, ``range``, and
whatever the medium adds, e.g. ``collision``, ``half_duplex``, ``snr``): the page colours known
reasons and gives any other one a colour of its own. ``sx, sy`` is the sender's true position at
``t_send``, ``rx, ry`` the receiver's at ``t_end``.

``samples`` are the vehicles' estimator samples decimated to one every ``dt`` seconds (default
1 s, the world tick of the default scenarios), each value exactly as logged (rounded to 1 mm /
1e-4 rad for size). ``series``: fleet-mean formation error (units of f, on the world ticks), mean
age of information over every vehicle's peer beliefs and the delivered ratio of the frames sent in
the last ``window_s`` (default 30 s), both on the sample grid.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from world.analysis.metrics import analyze, plain
from world.analysis.report import obstacle_outline

VIEW_SCHEMA = 1
IX, IY, IPSI = 6, 7, 11
DEFAULT_SOUND_SPEED = 1500.0     # m/s, when the channel settings give none (propagation time only)
# colours shared by the page and the video (meta.style): vehicles in id order, frames by reason;
# a reason not listed gets the next colour of EXTRA_COLORS
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf"]
REASON_COLORS = {"ok": "#2e9d3a", "loss": "#d62728", "burst": "#ff7f0e", "range": "#9467bd",
                 "collision": "#e6007e", "half_duplex": "#8c564b", "snr": "#1f9fbf",
                 "outage": "#555555", "partition": "#000000"}
EXTRA_COLORS = ["#bcbd22", "#17becf", "#7f7f7f", "#aa3377", "#66ccee", "#228833"]
STYLE = {"palette": PALETTE, "reasons": REASON_COLORS, "extra": EXTRA_COLORS}


def _r(v, nd: int = 3):
    """Round for the page (1 mm, 1e-3 s); non-finite -> None."""
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def sample_row(x, xhat, pdiag, pxy) -> list:
    """One vehicle at one sample: ``[x, y, psi, xh, yh, psih, Pxx, Pxy, Pyy]``."""
    return [_r(x[IX]), _r(x[IY]), _r(x[IPSI], 4), _r(xhat[IX]), _r(xhat[IY]), _r(xhat[IPSI], 4),
            _r(pdiag[IX], 4), _r(pxy if pxy is not None else 0.0, 4), _r(pdiag[IY], 4)]


def peer_rows(rec: dict) -> list:
    """A step record's peer beliefs: ``[[peer, x, y, Cxx, Cxy, Cyy, age], ...]``. Runs logged before
    ``peer_cov`` existed get a circular covariance from ``peer_var`` (its trace)."""
    ids = rec.get("peers") or []
    pos = rec.get("peer_pos") or []
    cov = rec.get("peer_cov")
    var = rec.get("peer_var") or [float("nan")] * len(ids)
    age = rec.get("peer_age") or [float("nan")] * len(ids)
    out = []
    for i, pid in enumerate(ids):
        if cov is not None and i < len(cov):
            cxx, cxy, cyy = cov[i]
        else:
            cxx = cyy = float(var[i]) / 2.0 if i < len(var) else float("nan")
            cxy = 0.0
        out.append([int(pid), _r(pos[i][0]), _r(pos[i][1]), _r(cxx, 4), _r(cxy, 4), _r(cyy, 4),
                    _r(age[i])])
    return out


def frame_end(rec: dict, distance: float, sound_speed: float) -> float:
    """When a frame stops being 'in flight' on the page (see the module docstring)."""
    t_send = float(rec["t_send"])
    for key in ("t_arrive", "t_end", "t_decide"):
        v = rec.get(key)
        if v is not None and math.isfinite(float(v)) and float(v) >= t_send:
            return float(v)
    return t_send + (distance / sound_speed if math.isfinite(distance) else 0.0)


def _interp_xy(t: np.ndarray, xy: np.ndarray, tq: float):
    if not len(t):
        return (float("nan"), float("nan"))
    if tq < t[0] - 1e-9 or tq > t[-1] + 1e-9:
        k = 0 if tq < t[0] else len(t) - 1   # outside the vehicle's life: its nearest sample
        return float(xy[k, 0]), float(xy[k, 1])
    return float(np.interp(tq, t, xy[:, 0])), float(np.interp(tq, t, xy[:, 1]))


def frames_from_logs(logs, series, sound_speed: float) -> list[list]:
    """Every ``rx`` record of every receiver as one frame row, sorted by send time."""
    track = {vid: (s.t, s.x[:, IX:IY + 1]) for vid, s in series.items() if len(s.t)}
    out = []
    for rcv, pl in sorted(logs.vehicles.items()):
        for r in pl.by_kind.get("rx", []):
            try:
                snd, t_send = int(r["sender"]), float(r["t_send"])
            except (KeyError, TypeError, ValueError):
                continue
            sx, sy = _interp_xy(*track[snd], t_send) if snd in track else (float("nan"),) * 2
            rx0, ry0 = _interp_xy(*track[rcv], t_send) if rcv in track else (float("nan"),) * 2
            t_end = frame_end(r, math.hypot(rx0 - sx, ry0 - sy), sound_speed)
            rx1, ry1 = _interp_xy(*track[rcv], t_end) if rcv in track else (rx0, ry0)
            out.append([_r(t_send), _r(t_end), snd, rcv, str(r.get("reason")), int(bool(r.get("delivered"))),
                        _r(sx, 2), _r(sy, 2), _r(rx1, 2), _r(ry1, 2)])
    out.sort(key=lambda f: (f[0] if f[0] is not None else 0.0, f[2], f[3]))
    return out


def delivered_window(frames: list[list], t: np.ndarray, window_s: float) -> list:
    """Delivered ratio of the frames sent in ``(t - window_s, t]``, at each grid time."""
    if not frames:
        return [None] * len(t)
    ts = np.asarray([f[0] for f in frames], float)
    ok = np.asarray([f[5] for f in frames], float)
    order = np.argsort(ts, kind="stable")
    ts, ok = ts[order], ok[order]
    c = np.concatenate([[0.0], np.cumsum(ok)])
    hi = np.searchsorted(ts, t + 1e-9, side="right")
    lo = np.searchsorted(ts, t - window_s + 1e-9, side="right")
    n = hi - lo
    return [(_r((c[h] - c[lo_]) / k, 4) if k else None) for h, lo_, k in zip(hi, lo, n)]


def _sound_speed(channel: dict) -> float:
    for key in ("sound_speed_mps", "sound_speed"):
        v = channel.get(key)
        if isinstance(v, (int, float)) and v > 0:
            return float(v)
    return DEFAULT_SOUND_SPEED


def meta_from(a, run_dir: Path, *, dt: float, linger_s: float, live: bool = False) -> dict:
    ctx, m = a.ctx, a.metrics
    sonar = None
    try:
        from config.scenario import load_scenario
        sonar = float(load_scenario(Path(run_dir) / "scenario.toml").world.sonar_range_m)
    except Exception:
        sonar = None
    run = m.get("run", {})
    import json
    rec = {}
    try:
        rec = json.loads((Path(run_dir) / "run.json").read_text())
    except (OSError, ValueError):
        pass
    return plain({"schema": VIEW_SCHEMA, "name": ctx.name, "seed": ctx.seed, "run_id": rec.get("run_id"),
                  "mode": rec.get("mode"), "status": m.get("status"), "stop_reason": run.get("stop_reason"),
                  "t_end": run.get("t_end_s"), "f": ctx.f, "waypoint": [float(v) for v in ctx.waypoint],
                  "arrival_radius": ctx.arrival_radius, "sonar_range": sonar, "channel": ctx.channel,
                  "ids": list(a.truth.ids), "dt": dt, "linger_s": linger_s, "live": live,
                  "delivered_ratio": m.get("scalars", {}).get("delivered_ratio"), "style": STYLE,
                  "deaths": {v: d["death"] for v, d in m.get("vehicles", {}).items() if d.get("death")}})


def obstacle_polys(obstacle_dicts) -> list:
    out = []
    for d in obstacle_dicts:
        try:
            o = obstacle_outline(d, 90 if d.get("kind") != "rectangle" else 5)
        except (ValueError, KeyError):
            continue
        out.append([[_r(p[0], 2), _r(p[1], 2)] for p in o])
    return out


def build_view(run_dir: Path, *, dt: float = 1.0, window_s: float = 30.0, linger_s: float = 2.0) -> dict:
    """The view document of a run folder (see the module docstring)."""
    if not dt > 0:
        raise ValueError("dt must be > 0")
    run_dir = Path(run_dir)
    a = analyze(run_dir)
    ids = list(a.truth.ids)
    # the common sample grid: every logged sample time, decimated to one per dt
    times = sorted({round(float(t), 6) for s in a.series.values() for t in s.t})
    grid: list[float] = []
    for t in times:
        if not grid or t >= grid[-1] + dt - 1e-6:
            grid.append(t)
    index = {t: k for k, t in enumerate(grid)}
    samples: list[dict[str, Any]] = [{"t": t, "v": {}, "p": {}} for t in grid]
    for vid, s in a.series.items():
        for rec in s.rows:
            k = index.get(round(float(rec["t"]), 6))
            if k is None:
                continue
            x = np.asarray(rec["x"], float)
            xh = np.asarray(rec.get("xhat") or [np.nan] * 12, float)
            pd = np.asarray(rec.get("Pdiag") or [np.nan] * 12, float)
            samples[k]["v"][str(vid)] = sample_row(x, xh, pd, rec.get("Pxy"))
            samples[k]["p"][str(vid)] = peer_rows(rec)
            if rec.get("cur_hat") is not None:
                samples[k].setdefault("c", {})[str(vid)] = [_r(rec["cur_hat"][0], 4), _r(rec["cur_hat"][1], 4)]
    frames = frames_from_logs(a.logs, a.series, _sound_speed(a.ctx.channel))
    tg = np.asarray(grid, float)
    # mean age of information over every (observer, peer) belief at each grid time
    aoi = []
    for smp in samples:
        ages = [row[6] for rows in smp["p"].values() for row in rows if row[6] is not None]
        aoi.append(_r(sum(ages) / len(ages)) if ages else None)
    fs = a.metrics["formation"]["series"]
    ft = np.asarray(fs["t"], float)
    fm = np.asarray([np.nan if v is None else v for v in fs["mean"]], float)
    formation = [(_r(fm[k], 4) if 0 <= k < len(fm) else None)
                 for k in (np.searchsorted(ft, tg + 1e-6, side="right") - 1)] if len(ft) else [None] * len(tg)
    doc: dict[str, Any] = {"meta": meta_from(a, run_dir, dt=dt, linger_s=linger_s),
           "obstacles": obstacle_polys(a.ctx.obstacle_dicts),
           "samples": samples, "frames": frames,
           "series": {"t": grid, "formation": formation, "aoi": aoi,
                      "delivered": delivered_window(frames, tg, window_s), "window_s": window_s}}
    doc["meta"]["ids"] = ids
    cur = current_layer(run_dir, samples, a.ctx.waypoint)
    if cur is not None:
        doc["currents"] = cur
    return doc


STEADY_KINDS = ("uniform", "shear")


def current_layer(run_dir: Path, samples: list[dict], waypoint, snapshot_s: float = 30.0) -> dict | None:
    """The ``currents`` entry of the view document (module docstring), None in still water."""
    from world.analysis.currents_view import arrow_grid, run_field
    field, sc = run_field(run_dir)
    if field is None or sc is None:
        return None
    xy = [(r[0], r[1]) for smp in samples for r in smp["v"].values() if r[0] is not None and r[1] is not None]
    xy.append((float(waypoint[0]), float(waypoint[1])))
    P = np.asarray(xy, float)
    pad = 0.15 * max(float(np.ptp(P[:, 0])), float(np.ptp(P[:, 1])), 50.0)
    bounds = (P[:, 0].min() - pad, P[:, 0].max() + pad, P[:, 1].min() - pad, P[:, 1].max() + pad)
    t_end = samples[-1]["t"] if samples else 0.0
    steady = sc.ocean.current in STEADY_KINDS or (sc.ocean.current == "file" and field.packed[5].shape[1] == 1)
    times = [0.0] if steady else [float(t) for t in np.arange(0.0, t_end + 1e-9, snapshot_s)] or [0.0]
    arrows = [[[_r(v, 2) if i < 2 else _r(v, 4) for i, v in enumerate(row)]
               for row in arrow_grid(field, bounds, sc.mission.depth_m, t)] for t in times]
    return {"kind": sc.ocean.current, "t": times, "arrows": arrows}
