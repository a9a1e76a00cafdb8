"""Run report: ``metrics.json``, PNG figures in ``RUN_DIR/figures/`` and a short ``report.md``.

Figures (matplotlib, Agg backend; chart view: east on the horizontal axis, north up, metres):

- ``paths.png``      true paths over the obstacle map, start/end/way-point markers (chapter Figs. 10, 12)
- ``speeds.png``     true surge speed and commanded speed over time (Figs. 11, 13)
- ``formation.png``  formation error over time (per vehicle and fleet mean, in units of f)
- ``estimation.png`` own position error vs its 2-sigma bound 2 sqrt(Pxx + Pyy), heading error vs +-2 sigma
- ``peers.png``      peer-position belief error and age of information over time
- ``comms.png``      per-link timeline of messages (delivered / dropped by reason) and latency
- ``frames.png``     frames on a time axis per vehicle: airtime bars, collisions visible (issue 12)
- ``currents.png``   runs with moving water only (issue 21): the current field (arrows under the
                     paths, at the start) and each vehicle's estimated current against the truth
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from comms.runfolder import RunFolder
from world.analysis.sonar_figure import CAPTION as SONAR_CAPTION
from world.analysis.sonar_figure import fig_sonar
from world.analysis.metrics import IPSI, IU, IX, IY, Analysis, analyze, plain, wrap, write_metrics

FIG_DPI = 110
REASON_STYLE = {   # rx reason -> (marker, colour, label)
    "ok": ("o", "tab:green", "delivered"),
    "loss": ("x", "tab:red", "lost (random)"),
    "burst": ("x", "tab:orange", "lost (burst)"),
    "range": ("|", "tab:purple", "out of range"),
    "collision": ("x", "crimson", "collision"),
    "half_duplex": ("x", "darkorange", "half-duplex"),
    "snr": ("v", "tab:brown", "SNR"),
    "outage": ("s", "tab:gray", "modem outage"),
    "partition": ("s", "black", "partition"),
}
FRAME_COLORS = {"ok": "tab:green", "collision": "crimson", "half_duplex": "darkorange"}
FRAMES_ZOOM_S = 60.0     # the frame timeline's zoomed panel: the first minute


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def obstacle_outline(d: dict, n: int = 120) -> np.ndarray:
    """``(n, 2)`` boundary points (x north, y east) of an obstacle dict (comms/obstacles.py format)."""
    kind = d["kind"]
    c = np.asarray(d["center"], float)
    h = float(d.get("heading", 0.0))
    th = np.linspace(0.0, 2 * np.pi, n)
    if kind == "circle":
        loc = d["radius"] * np.stack([np.cos(th), np.sin(th)], axis=1)
        h = 0.0
    elif kind == "ellipse":
        loc = np.stack([d["semi_major"] * np.cos(th), d["semi_minor"] * np.sin(th)], axis=1)
    elif kind == "rectangle":
        a, b = d["half_length"], d["half_breadth"]
        loc = np.array([[a, b], [-a, b], [-a, -b], [a, -b], [a, b]], float)
    else:
        raise ValueError(f"cannot draw obstacle kind {kind!r}")
    ch, sh = math.cos(h), math.sin(h)           # obstacle frame -> global (rotation by heading)
    return c + np.stack([ch * loc[:, 0] - sh * loc[:, 1], sh * loc[:, 0] + ch * loc[:, 1]], axis=1)


def _colors(ids):
    plt = _plt()
    cmap = plt.get_cmap("tab10")
    return {vid: cmap(i % 10) for i, vid in enumerate(ids)}


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=FIG_DPI)
    _plt().close(fig)
    return path


def _title(a: Analysis, what: str) -> str:
    return f"{a.ctx.name} (seed {a.ctx.seed}): {what}"


def fig_paths(a: Analysis, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 7.0), layout="constrained")
    for i, d in enumerate(a.ctx.obstacle_dicts):
        o = obstacle_outline(d)
        ax.fill(o[:, 1], o[:, 0], color="0.7", ec="0.3", lw=1.0, label="obstacle" if i == 0 else None)
    col = _colors(a.truth.ids)
    deaths = {int(v) for v, d in a.metrics["vehicles"].items() if d.get("death")}
    for c, vid in enumerate(a.truth.ids):
        s = a.series.get(vid)
        xy = s.x[:, IX:IY + 1] if s is not None and len(s.t) else a.truth.xy[:, c]
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if not len(xy):
            continue
        ax.plot(xy[:, 1], xy[:, 0], color=col[vid], lw=1.2, label=f"vehicle {vid}")
        ax.plot(xy[0, 1], xy[0, 0], "o", color=col[vid], ms=6, mec="k")
        ax.plot(xy[-1, 1], xy[-1, 0], "X" if vid in deaths else "s", color=col[vid], ms=7, mec="k")
    wp = a.ctx.waypoint
    ax.plot(wp[1], wp[0], "*", color="gold", mec="k", ms=16, label="way-point")
    th = np.linspace(0, 2 * np.pi, 200)
    r = a.ctx.arrival_radius
    ax.plot(wp[1] + r * np.sin(th), wp[0] + r * np.cos(th), "k--", lw=0.8,
            label=f"arrival radius {r:.0f} m")
    ax.plot([], [], "o", color="0.5", mec="k", label="start")
    ax.plot([], [], "s", color="0.5", mec="k", label="end")
    if deaths:
        ax.plot([], [], "X", color="0.5", mec="k", label="lost")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title(_title(a, "true paths"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def fig_speeds(a: Analysis, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
    col = _colors(a.truth.ids)
    for vid in a.truth.ids:
        s = a.series.get(vid)
        if s is None or not len(s.t):
            continue
        ax.plot(s.t, s.x[:, IU], color=col[vid], lw=1.2, label=f"vehicle {vid}")
        ax.plot(s.t, s.u_c, color=col[vid], lw=0.7, ls=":", alpha=0.8)
    ax.plot([], [], "k:", lw=0.7, label="commanded u_c")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("surge speed u (m/s)")
    ax.set_title(_title(a, "speeds"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)
    return _save(fig, path)


def fig_formation(a: Analysis, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
    col = _colors(a.truth.ids)
    t = a.truth.t
    for c, vid in enumerate(a.truth.ids):
        ax.plot(t, a.formation[:, c], color=col[vid], lw=0.8, alpha=0.7, label=f"vehicle {vid}")
    series = a.metrics["formation"]["series"]
    ax.plot(series["t"], np.asarray(series["mean"], float), "k", lw=2.0, label="fleet mean")
    ax.axhline(0.15, color="tab:red", ls="--", lw=1.0, label="sim1 threshold 0.15")
    if len(t):
        ax.axvspan(max(t[-1] - a.metrics["formation"]["final_window_s"], t[0]), t[-1], color="0.9",
                   label="final window")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"formation error (units of f = {a.ctx.f:g} m)")
    fin = a.metrics["formation"]["final"]
    ax.set_title(_title(a, "formation error" + (f" (final {fin:.3f})" if fin is not None else "")))
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)
    return _save(fig, path)


def fig_estimation(a: Analysis, path: Path) -> Path:
    plt = _plt()
    ids = [v for v in a.truth.ids if v in a.series and len(a.series[v].t)]
    n = max(len(ids), 1)
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 1.0), sharex=True, squeeze=False,
                             layout="constrained")
    for r, vid in enumerate(ids):
        s = a.series[vid]
        e = np.linalg.norm(s.xhat[:, IX:IY + 1] - s.x[:, IX:IY + 1], axis=1)
        sig = 2 * np.sqrt(np.maximum(s.Pdiag[:, IX] + s.Pdiag[:, IY], 0.0))
        ax = axes[r, 0]
        ax.fill_between(s.t, 0, sig, color="tab:blue", alpha=0.2, lw=0, label="2 sqrt(Pxx+Pyy)")
        ax.plot(s.t, e, color="tab:blue", lw=0.8, label="|position error|")
        ax.set_ylabel(f"veh {vid}\nerror (m)")
        ax.grid(True, alpha=0.3)
        ax = axes[r, 1]
        ep = np.degrees(wrap(s.xhat[:, IPSI] - s.x[:, IPSI]))
        sp = 2 * np.degrees(np.sqrt(np.maximum(s.Pdiag[:, IPSI], 0.0)))
        ax.fill_between(s.t, -sp, sp, color="tab:orange", alpha=0.2, lw=0, label="+-2 sigma")
        ax.plot(s.t, ep, color="tab:orange", lw=0.8, label="heading error")
        ax.set_ylabel("error (deg)")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("own horizontal position error vs 2-sigma bound")
    axes[0, 1].set_title("own heading error vs +-2 sigma")
    axes[0, 0].legend(loc="upper right", fontsize=7)
    axes[0, 1].legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    fig.suptitle(_title(a, "own-state estimation"))
    return _save(fig, path)


def fig_peers(a: Analysis, path: Path) -> Path:
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
    col = _colors(a.truth.ids)
    for vid, ps in sorted(a.peers.items()):
        if not len(ps.t):
            continue
        # mean over the observer's peers at each sample time (t is sorted by construction)
        tu, inv = np.unique(ps.t, return_inverse=True)
        cnt = np.bincount(inv)
        ok = np.isfinite(ps.err)
        err = np.bincount(inv, np.where(ok, ps.err, 0.0)) / np.maximum(np.bincount(inv, ok), 1)
        age = np.bincount(inv, np.nan_to_num(ps.age)) / cnt
        ax1.plot(tu, err, color=col.get(vid), lw=0.8, label=f"vehicle {vid}'s beliefs")
        ax2.plot(tu, age, color=col.get(vid), lw=0.8, label=f"vehicle {vid}")
    ax1.set_ylabel("belief error (m)")
    ax1.set_title(_title(a, "peer-position beliefs (mean over each vehicle's peers)"))
    ax2.set_ylabel("age of information (s)")
    ax2.set_xlabel("time (s)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.set_ylim(bottom=0.0)
    if a.peers and any(len(p.t) for p in a.peers.values()):
        ax1.legend(loc="best", fontsize=8)
    return _save(fig, path)


def fig_comms(a: Analysis, path: Path) -> Path:
    plt = _plt()
    links = []
    for vid, pl in sorted(a.logs.vehicles.items()):
        rows = pl.by_kind.get("rx", [])
        for snd in sorted({int(r["sender"]) for r in rows}):
            links.append((snd, vid, [r for r in rows if int(r["sender"]) == snd]))
    n = max(len(links), 1)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 2.5 + 0.28 * n + 3.0), sharex=True,
                                   height_ratios=[max(1.0, 0.28 * n), 3.0], layout="constrained")
    seen = set()
    cmap = plt.get_cmap("tab20")
    for i, (snd, rcv, rows) in enumerate(links):
        ts = np.asarray([r["t_send"] for r in rows], float)
        reason = np.asarray([str(r.get("reason")) for r in rows])
        for why in np.unique(reason):
            m = reason == why
            marker, color, label = REASON_STYLE.get(why, ("s", "k", why))
            ax1.plot(ts[m], np.full(m.sum(), i), marker, color=color, ms=3.5, ls="none",
                     label=None if why in seen else label)
            seen.add(why)
        ok = np.asarray([bool(r.get("delivered")) for r in rows], bool)
        lat = np.asarray([r["t_arrive"] - r["t_send"] for r in rows], float)
        ax2.plot(ts[ok], lat[ok], ".", ms=3, color=cmap(i % 20), label=f"{snd}->{rcv}")
    ax1.set_yticks(range(len(links)), [f"{s}->{r}" for s, r, _ in links], fontsize=7)
    ax1.set_ylabel("link (sender->receiver)")
    ratio = a.metrics["comms"]["overall"]["delivered_ratio"]
    ax1.set_title(_title(a, "messages by link" + (f" (delivered {ratio:.0%})" if ratio is not None else "")))
    if seen:
        ax1.legend(loc="upper right", fontsize=7, ncol=len(seen))
    ax2.set_ylabel("latency t_arrive - t_send (s)")
    ax2.set_xlabel("send time (s)")
    ax2.grid(True, alpha=0.3)
    if links and len(links) <= 20:
        ax2.legend(loc="upper right", fontsize=6, ncol=4)
    return _save(fig, path)


def _frame_rows(a: Analysis):
    """Per vehicle: its transmissions (t, airtime, outcome over its receivers) and its receptions
    (t_start, t_end, reason)."""
    outcome: dict[tuple[int, int], set] = {}
    rx_by: dict[int, list] = {}
    for vid, pl in a.logs.vehicles.items():
        for r in pl.by_kind.get("rx", []):
            outcome.setdefault((int(r["sender"]), int(r["seq"])), set()).add(str(r.get("reason")))
            if r.get("t_start") is not None:
                rx_by.setdefault(vid, []).append((float(r["t_start"]), float(r["t_end"]), str(r["reason"])))
    tx_by = {}
    for vid, pl in a.logs.vehicles.items():
        rows = []
        for r in pl.by_kind.get("tx", []):
            got = outcome.get((vid, int(r["seq"])), set())
            why = "collision" if "collision" in got else "half_duplex" if "half_duplex" in got else \
                "ok" if got == {"ok"} else "other"
            rows.append((float(r["t"]), float(r.get("airtime") or 0.0), why))
        tx_by[vid] = rows
    return tx_by, rx_by


def fig_frames(a: Analysis, path: Path) -> Path:
    """Frames on a time axis per vehicle: its transmissions as airtime bars (coloured by what its
    receivers made of them) and, below, what it received (reception intervals by outcome). Two
    frames that overlap at a receiver show as two red bars on its reception lane."""
    plt = _plt()
    tx_by, rx_by = _frame_rows(a)
    ids = sorted(a.logs.vehicles)
    span = float(a.truth.t[-1]) if len(a.truth.t) else 1.0
    fig, axes = plt.subplots(2, 1, figsize=(11, 1.6 + 1.1 * len(ids) * 2), layout="constrained")
    for ax, (lo, hi) in zip(axes, ((0.0, span), (0.0, min(span, FRAMES_ZOOM_S)))):
        w_min = 0.002 * (hi - lo)
        for i, vid in enumerate(ids):
            y = 2 * (len(ids) - 1 - i)
            for why in ("ok", "collision", "half_duplex", "other"):
                bars = [(t, max(air, w_min)) for t, air, w in tx_by.get(vid, []) if w == why]
                if bars:
                    ax.broken_barh(bars, (y + 1.05, 0.7), color=FRAME_COLORS.get(why, "tab:gray"))
            for why in sorted({r for _, _, r in rx_by.get(vid, [])}):
                bars = [(t0, max(t1 - t0, w_min)) for t0, t1, r in rx_by[vid] if r == why]
                ax.broken_barh(bars, (y + 0.15, 0.7), color=FRAME_COLORS.get(why, REASON_STYLE.get(
                    why, ("", "tab:gray", ""))[1]), alpha=0.8)
        ax.set_yticks([2 * (len(ids) - 1 - i) + off for i in range(len(ids)) for off in (1.4, 0.5)],
                      [f"{vid} {lane}" for vid in ids for lane in ("tx", "rx")], fontsize=7)
        ax.set_xlim(lo, hi)
        ax.grid(True, axis="x", alpha=0.3)
    axes[1].set_xlabel("time (s)")
    med = a.metrics["comms"].get("medium", {})
    util = med.get("channel_utilization")
    axes[0].set_title(_title(a, "frames on the water" + (f" (channel utilization {util:.0%})"
                                                          if util is not None else "")))
    axes[1].set_title(f"first {min(span, FRAMES_ZOOM_S):.0f} s", fontsize=9)
    from matplotlib.patches import Patch
    handles = [Patch(color=c, label=lab) for c, lab in (
        ("tab:green", "delivered"), ("crimson", "collision"), ("darkorange", "half-duplex"),
        ("tab:gray", "other loss / mixed"))]
    axes[0].legend(handles=handles, loc="upper right", fontsize=7, ncol=4)
    return _save(fig, path)


def fig_currents(a: Analysis, path: Path) -> Path | None:
    """The field under the paths and the estimated currents; None (no file) in still water."""
    from world.analysis.currents_view import arrow_grid, current_series, run_field
    field, sc = run_field(a.run_dir)
    cs = {vid: current_series(s.rows) for vid, s in a.series.items()}
    if field is None and not any(v is not None for v in cs.values()):
        return None
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.8), layout="constrained", width_ratios=(1.0, 1.2))
    col = _colors(a.truth.ids)
    pts = [s.x[:, IX:IY + 1] for s in a.series.values() if len(s.t)]
    allxy = np.vstack(pts + [np.asarray(a.ctx.waypoint, float)[None, :]])
    allxy = allxy[np.all(np.isfinite(allxy), axis=1)]
    span = max(float(np.ptp(allxy[:, 0])), float(np.ptp(allxy[:, 1])), 50.0)
    cx, cy = float(allxy[:, 0].mean()), float(allxy[:, 1].mean())
    h = 0.6 * span                                  # a square around the paths: arrows fill the map
    bounds = (cx - h, cx + h, cy - h, cy + h)
    for d in a.ctx.obstacle_dicts:
        o = obstacle_outline(d)
        ax.fill(o[:, 1], o[:, 0], color="0.8", ec="0.4", lw=0.8)
    if field is not None and sc is not None:
        g = arrow_grid(field, bounds, sc.mission.depth_m, 0.0)
        q = ax.quiver(g[:, 1], g[:, 0], g[:, 3], g[:, 2], color="tab:blue", alpha=0.55, angles="uv", width=0.003)
        ax.quiverkey(q, 0.08, 0.03, 0.3, "0.3 m/s", labelpos="E", fontproperties={"size": 8})
    for vid, s in a.series.items():
        if len(s.t):
            ax.plot(s.x[:, IY], s.x[:, IX], color=col[vid], lw=1.1, label=f"vehicle {vid}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title(_title(a, f"current ({sc.ocean.current if sc else '?'}) under the paths, t = 0"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    for vid, c in cs.items():
        if c is None:
            continue
        for k, ls, name in ((0, "-", "north"), (1, "--", "east")):
            bx.plot(c["t"], c["cur_hat"][:, k], color=col[vid], ls=ls, lw=1.0,
                    label=f"{vid} {name}" if vid == a.truth.ids[0] else None)
            bx.plot(c["t"], c["cur"][:, k], color="k", ls=ls, lw=0.7, alpha=0.6)
    bx.plot([], [], "k-", lw=0.7, label="truth at the vehicle")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("current (m/s)")
    bx.set_title("estimated current per vehicle (colour; solid north, dashed east)")
    bx.grid(True, alpha=0.3)
    bx.legend(loc="best", fontsize=7)
    return _save(fig, path)


FIGURES = {   # file name -> (builder, caption)
    "paths.png": (fig_paths, "True paths over the obstacle map (east right, north up, metres)."),
    "speeds.png": (fig_speeds, "True surge speed (solid) and commanded speed (dotted)."),
    "formation.png": (fig_formation, "Formation error over time, in units of the cell size f."),
    "estimation.png": (fig_estimation, "Own-state estimation error with its 2-sigma band."),
    "peers.png": (fig_peers, "Peer-position belief error and age of information."),
    "comms.png": (fig_comms, "Messages per link by outcome, and latency of the delivered ones."),
    "frames.png": (fig_frames, ("Frames on a time axis per vehicle: airtime bars of what it sent "
                                "(colour: what its receivers made of them) and of what it received "
                                "(colour: outcome); collisions show as overlapping red bars.")),
}
OPTIONAL_FIGURES = {   # drawn only when their builder has something to draw (it returns None otherwise)
    "sonar.png": (fig_sonar, SONAR_CAPTION),
    "currents.png": (fig_currents, ("The current field under the paths (arrows, at t = 0) and each vehicle's "
                                    "estimated current (north solid, east dashed) against the truth at it.")),
}


def _fmt(v, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"
    return f"{v}{(' ' + unit) if unit else ''}"


def report_markdown(m: dict, figures: list[str]) -> str:
    s, run = m["scalars"], m["run"]
    ok = m["success"]
    crit = ok[ok["criteria"]]
    lines = [f"# Run report: {run['name']} (seed {run['seed']})", "",
             f"Status **{m['status']}**, stop reason: {run.get('stop_reason') or 'n/a'}, "
             f"simulated {_fmt(run['t_end_s'], 's', 5)}, wall {_fmt(run.get('wall_s'), 's')}.", "",
             f"**Outcome (the scenario's [criteria]): {'success' if ok['success'] else 'failure'}** — " +
             ", ".join(f"{k.replace('_', ' ')}: {_fmt(v)}" for k, v in crit.items()), "",
             "| metric | value |", "|---|---|"]
    rows = [
        ("vehicles alive at end", f"{s['n_alive_end']} / {s['n_vehicles']}"),
        ("all arrived (stay within arrival radius)", _fmt(s["all_arrived"])),
        ("arrival time, last vehicle", _fmt(s["arrival_time_max_s"], "s", 5)),
        ("largest final distance to way-point", _fmt(s["final_dist_max_m"], "m")),
        ("final formation error (mean of last 60 s)", _fmt(s["formation_error_final"], "f")),
        ("min obstacle clearance", _fmt(s["min_clearance_m"], "m")),
        ("min pairwise separation", _fmt(s["min_separation_m"], "m")),
        ("collisions (recomputed / world)", f"{s['collisions']} / {s['collisions_world']}"),
        ("own position RMSE", _fmt(s["pos_rmse_m"], "m")),
        ("own heading RMSE", _fmt(s["heading_rmse_deg"], "deg")),
        ("own speed RMSE", _fmt(s["speed_rmse_mps"], "m/s")),
        ("position errors within 2 sigma", _fmt(s["pos_in_2sigma_frac"])),
        ("peer belief error mean / p95", f"{_fmt(s['peer_error_mean_m'], 'm')} / {_fmt(s['peer_error_p95_m'], 'm')}"),
        ("age of information mean / max", f"{_fmt(s['aoi_mean_s'], 's')} / {_fmt(s['aoi_max_s'], 's')}"),
        ("delivered / sent", f"{_fmt(s['delivered_ratio'])} ({s['messages_delivered']} of {s['messages_sent']})"),
        ("latency mean / p95", f"{_fmt(s['latency_mean_s'], 's')} / {_fmt(s['latency_p95_s'], 's')}"),
        ("channel utilization (airtime fraction)", _fmt(s.get("channel_utilization"))),
        ("messages per vehicle-minute", _fmt(s.get("messages_per_vehicle_minute"))),
        ("drops by reason", ", ".join(f"{k} {v}" for k, v in
                                      m["comms"].get("medium", {}).get("drops_by_reason", {}).items()) or "none"),
    ]
    lines += [f"| {k} | {v} |" for k, v in rows]
    lines += ["", "## Per vehicle", "",
              "| vehicle | alive | arrival (s) | final dist (m) | min clearance (m) | formation (f) | pos RMSE (m) |",
              "|---|---|---|---|---|---|---|"]
    for vid, v in m["vehicles"].items():
        lines.append(f"| {vid} | {_fmt(v['alive_at_end'])} | {_fmt(v['arrival_time_s'], '', 5)} | "
                     f"{_fmt(v['final_dist_m'])} | {_fmt(v['min_clearance_m'])} | "
                     f"{_fmt(v['formation_error_final'])} | {_fmt(v.get('pos_rmse_m'))} |")
    lines += ["", "## Figures", ""]
    for name in figures:
        lines += [f"![{name}](figures/{name})", "", {**FIGURES, **OPTIONAL_FIGURES}[name][1], ""]
    if m.get("warnings"):
        lines += ["## Warnings", ""] + [f"- {w}" for w in m["warnings"]] + [""]
    lines += ["Definitions: docs/report.md in the auvfleet repository.", ""]
    return "\n".join(lines)


def write_report(run_dir: Path) -> Path:
    """Write ``metrics.json``, the figures and ``report.md`` of ``run_dir``; returns report.md's path."""
    run_dir = Path(run_dir)
    a = analyze(run_dir)
    metrics = plain(a.metrics)
    write_metrics(run_dir, metrics)
    a.metrics = metrics
    folder = RunFolder(run_dir)
    figdir = folder.figures
    figdir.mkdir(exist_ok=True)
    made = []
    for name, (builder, _) in FIGURES.items():
        builder(a, figdir / name)
        made.append(name)
    for name, (opt, _) in OPTIONAL_FIGURES.items():
        if opt(a, figdir / name) is not None:          # fig_currents draws nothing in still water
            made.append(name)
    out = folder.report
    out.write_text(report_markdown(metrics, made))
    return out
