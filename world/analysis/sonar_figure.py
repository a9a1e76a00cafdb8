"""The report's sonar figure (issue 20): one vehicle's contacts and tracks, and OSPA over time.

Top: vehicle 0's sonar contacts placed with its TRUE pose at the ping (the truth layer: peer returns
in the peer's colour, obstacle returns grey, false alarms red crosses) and the positions of its
beliefs over time (one line per belief id, modem-labelled or anonymous). Bottom: every vehicle's
OSPA distance to its true peers (world/analysis/tracking_metrics.py). Drawn only for runs with sonar.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from world.analysis.tracking_metrics import OSPA_C_M, ospa, positions_by_time


def _contacts_world(a, vid: int):
    """(xy (K, 2), labels (K,)) of vehicle ``vid``'s contacts, placed with its true pose."""
    rows = [r for r in (a.logs.world.by_kind.get("sonar", []) if a.logs.world else []) if r["vehicle"] == vid]
    s = a.series.get(vid)
    if not rows or s is None or not len(s.t):
        return np.zeros((0, 2)), np.zeros(0, int)
    c = np.asarray([x for r in rows for x in r["contacts"]], float).reshape(-1, 5)
    lab = np.asarray([x for r in rows for x in r["labels"]], int)
    x = np.interp(c[:, 0], s.t, s.x[:, 6])
    y = np.interp(c[:, 0], s.t, s.x[:, 7])
    psi = np.interp(c[:, 0], s.t, np.unwrap(s.x[:, 11]))
    return np.stack([x + c[:, 1] * np.cos(psi + c[:, 2]), y + c[:, 1] * np.sin(psi + c[:, 2])], axis=1), lab


def fig_sonar(a, path: Path) -> Path | None:
    if a.logs.world is None or "sonar" not in a.logs.world.by_kind:
        return None
    from world.analysis.report import _colors, _plt, _save, _title, obstacle_outline
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 9), height_ratios=(2, 1), layout="constrained")
    col = _colors(a.truth.ids)
    vid = min(a.series) if a.series else 0
    for d in a.ctx.obstacle_dicts:
        o = obstacle_outline(d)
        ax1.fill(o[:, 1], o[:, 0], color="0.85", zorder=0)
    xy, lab = _contacts_world(a, vid)
    peer = lab >= 0
    ax1.scatter(xy[peer, 1], xy[peer, 0], s=4, c=[col.get(int(j), "k") for j in lab[peer]],
                label="peer returns (colour: which peer, truth)")
    ax1.scatter(xy[lab == -1, 1], xy[lab == -1, 0], s=3, c="0.5", label="obstacle returns")
    ax1.scatter(xy[lab == -2, 1], xy[lab == -2, 0], s=10, c="crimson", marker="x", label="false alarms")
    s = a.series.get(vid)
    if s is not None:
        tracks: dict[int, list] = {}
        for r in s.rows:
            for pid, pp in zip(r.get("peers") or (), r.get("peer_pos") or ()):
                tracks.setdefault(int(pid), []).append(pp[:2])
        for pid, pts in sorted(tracks.items()):
            path_xy = np.asarray(pts)
            ax1.plot(path_xy[:, 1], path_xy[:, 0], lw=0.8, alpha=0.8,
                     label=f"belief {pid}" + (" (anonymous)" if pid >= 1024 else " (modem)")
                     if len(tracks) <= 12 else None)
        ax1.plot(s.x[:, 7], s.x[:, 6], color=col.get(vid, "k"), lw=1.5, label=f"vehicle {vid} (true path)")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_xlabel("east (m)")
    ax1.set_ylabel("north (m)")
    ax1.set_title(_title(a, f"vehicle {vid}: sonar contacts (truth layer) and its beliefs"))
    ax1.legend(loc="best", fontsize=7, ncol=2)
    at = positions_by_time(a.series)
    for v, sv in sorted(a.series.items()):
        series: list[float] = []
        for t, r in zip(sv.t, sv.rows):
            truth = [p for j, p in at.get(round(float(t), 6), {}).items() if j != v]
            X = np.asarray(r.get("peer_pos") or np.zeros((0, 2)), float).reshape(-1, 2)[:, :2]
            series.append(ospa(X, np.asarray(truth).reshape(-1, 2)))
        ax2.plot(sv.t, series, lw=0.8, color=col.get(v), label=f"vehicle {v}")
    ax2.set_ylim(0, OSPA_C_M * 1.05)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel(f"OSPA (m, c = {OSPA_C_M:g}, p = 2)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="best", fontsize=7)
    return _save(fig, path)


CAPTION = ("Sonar: one vehicle's contacts placed with its true pose (peer returns by peer colour, "
           "obstacle returns grey, false alarms red) and its beliefs' paths; below, each vehicle's "
           f"OSPA distance to its true peers (cut-off {OSPA_C_M:g} m).")
