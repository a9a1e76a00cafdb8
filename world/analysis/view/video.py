"""Videos of a run (``auvfleet view RUN_DIR --mp4 FILE`` / ``--gif FILE``).

Drawn with matplotlib from the same view document as the page (:func:`build_view`), with the
page's rules: chart view (east right, north up), the same colours (``data.STYLE``), frames shown
from their send time to their end and fading for ``linger_s``, the selected vehicle's ghosts with
2-sigma ellipses and its lattice vertices, and the three time series with a cursor. GIF needs only
Pillow (a matplotlib dependency); MP4 needs an ffmpeg binary: the ``video`` extra installs
``imageio-ffmpeg``, which ships one (or an ``ffmpeg`` on PATH is used).
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from world.analysis.view.data import EXTRA_COLORS, PALETTE, REASON_COLORS, build_view

OFFS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])   # cell vertices (sec. 3), units of f


class VideoError(RuntimeError):
    pass


def ffmpeg_path() -> str | None:
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return shutil.which("ffmpeg")


def _reason_color(r: str, extra: dict) -> str:
    if r in REASON_COLORS:
        return REASON_COLORS[r]
    if r not in extra:
        extra[r] = EXTRA_COLORS[len(extra) % len(EXTRA_COLORS)]
    return extra[r]


def ellipse_params(cxx, cxy, cyy, sigmas: float = 2.0):
    """(semi-major a, semi-minor b, angle of a from north towards east) of a position covariance
    (x north, y east), ``sigmas`` standard deviations. In the chart view (east right, north up) a
    patch drawn with height 2a along north and width 2b is rotated by ``-angle``."""
    tr, det = cxx + cyy, cxx * cyy - cxy * cxy
    disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
    l1, l2 = max(tr / 2 + disc, 0.0), max(tr / 2 - disc, 0.0)
    return sigmas * math.sqrt(l1), sigmas * math.sqrt(l2), 0.5 * math.atan2(2 * cxy, cxx - cyy)


def write_video(run_dir: Path, out: Path, *, fmt: str = "gif", fps: int = 15, speed: float = 20.0,
                dt: float = 1.0, select: int | None = None, width_px: int = 960) -> Path:
    """Render the run to ``out`` (``fmt`` "gif" or "mp4"): one video frame per ``speed / fps``
    simulated seconds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.patches import Ellipse, Polygon

    if fmt not in ("gif", "mp4"):
        raise VideoError(f"unknown video format {fmt!r} (gif or mp4)")
    if not (fps > 0 and speed > 0):
        raise VideoError("fps and speed must be > 0")
    if fmt == "mp4":
        exe = ffmpeg_path()
        if exe is None:
            raise VideoError("mp4 needs ffmpeg: pip install 'auvfleet[video]' (imageio-ffmpeg ships one)")
        matplotlib.rcParams["animation.ffmpeg_path"] = exe
    doc = build_view(Path(run_dir), dt=dt)
    meta, samples, frames = doc["meta"], doc["samples"], doc["frames"]
    if not samples:
        raise VideoError(f"{run_dir}: no vehicle samples to draw")
    ids = [str(v) for v in meta["ids"]]
    color = {v: PALETTE[i % len(PALETTE)] for i, v in enumerate(ids)}
    sel = str(select) if select is not None else (ids[0] if ids else None)
    f = float(meta.get("f") or 30.0)
    linger = float(meta.get("linger_s") or 2.0)
    ts = np.asarray([s["t"] for s in samples], float)
    t_frames = np.arange(ts[0], ts[-1] + 1e-9, speed / fps)
    span = max([(fr[1] if fr[1] is not None else fr[0]) - fr[0] for fr in frames] or [0.0])
    f_t0 = np.asarray([fr[0] for fr in frames], float)
    ser = doc["series"]
    extra: dict = {}

    fig = plt.figure(figsize=(width_px / 100, width_px / 100 * 0.75), dpi=100)
    gs = fig.add_gridspec(2, 1, height_ratios=[3.2, 1.0], hspace=0.25, left=0.07, right=0.98, top=0.93, bottom=0.07)
    ax, axs = fig.add_subplot(gs[0]), fig.add_subplot(gs[1])
    ch = meta.get("channel") or {}
    fig.suptitle(f"{meta.get('name')} (seed {meta.get('seed')})   " +
                 "  ".join(f"{k}={v}" for k, v in ch.items()), fontsize=8)
    # time series (static) + a cursor
    st = np.asarray(ser["t"], float)
    for key, label, col in (("formation", "formation error (f)", "#333333"), ("aoi", "AoI / 10 s", "#1f77b4"),
                            ("delivered", "delivered ratio", "#2e9d3a")):
        y = np.asarray([np.nan if v is None else v for v in ser[key]], float)
        axs.plot(st, y / (10.0 if key == "aoi" else 1.0), color=col, lw=1.0, label=label)
    axs.set_xlim(st[0], max(st[-1], st[0] + 1))
    axs.set_ylim(0, 1.05)
    axs.legend(loc="upper right", fontsize=7, ncol=3)
    axs.set_xlabel("time (s)", fontsize=8)
    axs.tick_params(labelsize=7)
    cursor = axs.axvline(st[0], color="#c62828", lw=1.2)
    box = ax.get_window_extent()
    box_ratio = box.width / max(box.height, 1.0)

    def draw(i: int):
        t = float(t_frames[i])
        k = int(np.searchsorted(ts, t + 1e-9, side="right") - 1)
        smp = samples[max(k, 0)]
        ax.clear()
        ax.set_facecolor("#eef4fa")
        for poly in doc["obstacles"]:
            p = np.asarray(poly, float)
            ax.add_patch(Polygon(p[:, ::-1], closed=True, fc="#a9adb3", ec="#555b62", lw=1.0))
        wp = meta.get("waypoint")
        if wp:
            r = float(meta.get("arrival_radius") or 0.0)
            th = np.linspace(0, 2 * np.pi, 100)
            ax.plot(wp[1] + r * np.sin(th), wp[0] + r * np.cos(th), "--", color="#333333", lw=0.8)
            ax.plot(wp[1], wp[0], "*", color="#f5c518", mec="#333333", ms=12)
        pts = []
        for v in ids:
            trail = np.asarray([s["v"][v][:2] for s in samples[:k + 1] if v in s["v"]], float)
            if len(trail):
                ax.plot(trail[:, 1], trail[:, 0], color=color[v], lw=1.2, alpha=0.8)
        for v, r in smp["v"].items():
            pts.append(r[:2])
            if meta.get("sonar_range"):
                ax.add_patch(Ellipse((r[1], r[0]), 2 * meta["sonar_range"], 2 * meta["sonar_range"],
                                     fc=color.get(v, "#777777"), alpha=0.02, ec=color.get(v, "#777777"), ls=":"))
        # frames in flight / fading
        lo = int(np.searchsorted(f_t0, t - span - linger - 1e-9))
        hi = int(np.searchsorted(f_t0, t + 1e-9, side="right"))
        for fr in frames[lo:hi]:
            t1 = max(fr[1] if fr[1] is not None else fr[0], fr[0])
            if t > t1 + linger or fr[6] is None or fr[8] is None:
                continue
            inflight = t <= t1
            alpha = 0.95 if inflight else max(0.12, 0.9 * (1 - (t - t1) / linger))
            ax.plot([fr[7], fr[9]], [fr[6], fr[8]], color=_reason_color(fr[4], extra), alpha=alpha,
                    lw=2.0 if inflight else 1.2, ls="-" if fr[5] else "--")
            if not fr[5]:
                ax.plot(fr[9], fr[8], "x", color=_reason_color(fr[4], extra), alpha=alpha, ms=6)
        # selected vehicle's beliefs and lattice vertices
        own = smp["v"].get(sel) if sel is not None else None
        if own is not None:
            best = None
            for pid, x, y, cxx, cxy, cyy, _age in smp["p"].get(sel, []):
                if x is None or y is None:
                    continue
                col = color.get(str(pid), "#777777")
                tru = smp["v"].get(str(pid))
                if tru is not None:
                    ax.plot([y, tru[1]], [x, tru[0]], ":", color=col, lw=0.8)
                ax.plot(y, x, "o", mfc="none", mec=col, ms=7, alpha=0.8)
                if cxx is not None and cyy is not None:
                    a, b, ang = ellipse_params(cxx, cxy or 0.0, cyy)
                    ax.add_patch(Ellipse((y, x), 2 * b, 2 * a, angle=-math.degrees(ang), fc="none", ec=col, lw=1.0))
                for o in OFFS:
                    vx, vy = x + f * o[0], y + f * o[1]
                    ax.plot(vy, vx, "+", color=col, ms=6)
                    d = math.hypot(own[3] - vx, own[4] - vy)
                    if best is None or d < best[0]:
                        best = (d, vx, vy)
            if best is not None:
                ax.plot([own[4], best[2]], [own[3], best[1]], "-", color="k", lw=0.7, alpha=0.6)
                ax.plot(best[2], best[1], "D", mfc="none", mec="k", ms=7)
        p = np.asarray(pts, float) if pts else np.zeros((1, 2))
        c0 = p.mean(axis=0)
        half = max(np.ptp(p[:, 0]), np.ptp(p[:, 1])) / 2 + 1.6 * f     # the page's "follow fleet"
        for v, r in smp["v"].items():
            c = color.get(v, "#777777")
            psi = r[2] or 0.0
            L = 0.06 * half   # the hull as an arrow along the heading
            ax.annotate("", xy=(r[1] + L * math.sin(psi), r[0] + L * math.cos(psi)),
                        xytext=(r[1] - L * math.sin(psi), r[0] - L * math.cos(psi)),
                        arrowprops={"arrowstyle": "-|>", "color": c, "lw": 2.0, "mutation_scale": 14})
            if r[6] is not None and r[8] is not None:
                a, b, ang = ellipse_params(r[6], r[7] or 0.0, r[8])
                ax.add_patch(Ellipse((r[4], r[3]), 2 * b, 2 * a, angle=-math.degrees(ang), fc="none", ec=c,
                                     ls="--", lw=1.0))
            ax.plot(r[4], r[3], "o", mfc="none", mec="k", ms=4)
            ax.text(r[1] + 3, r[0] + 3, v, fontsize=8)
        ax.set_xlim(c0[1] - half * box_ratio, c0[1] + half * box_ratio)   # equal aspect on this box
        ax.set_ylim(c0[0] - half, c0[0] + half)
        ax.set_title(f"t = {t:6.1f} s   selected: vehicle {sel}", fontsize=9)
        ax.set_xlabel("east y (m)", fontsize=8)
        ax.set_ylabel("north x (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        cursor.set_xdata([t, t])
        return []

    anim = animation.FuncAnimation(fig, draw, frames=len(t_frames), blit=False)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = animation.PillowWriter(fps=fps) if fmt == "gif" else animation.FFMpegWriter(fps=fps, bitrate=1800)
    try:
        anim.save(str(out), writer=writer)
    finally:
        plt.close(fig)
    return out
