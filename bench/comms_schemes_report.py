"""Table and trade-off figure of the comms_schemes experiment (issue 12).

    python bench/comms_schemes_report.py runs/sweep-comms_schemes [--out docs/results/comms_schemes]

Reads every finished run folder of the sweep, writes ``SWEEP/results.csv`` (for ``auvfleet
compare``) and, per cell (mac x modem x predictor):
``table.md`` (Markdown: runs, successes with the Wilson 95 % interval, final formation error,
frames per vehicle-minute, peer error, NEES, collisions; mean and 95 % interval over
seeds, world.analysis.intervals) and ``tradeoff.png``: final formation error against frames per vehicle-minute, each cell a
point with 95 % intervals on both axes (cells above 0.5 f as an arrow at the top), and with
``--curve runs/sweep-event_threshold`` the event MAC's threshold sweep as one dotted curve per modem.
"""
from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

from world.runtime.sweep import interval

AXES = ("channel.mac", "channel.modem", "peers.predictor")
MACS = ("broadcast", "tdma", "poll", "event")


def _f(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


PAIR = re.compile(r"(mac|modem|predictor)-([a-z0-9]+)")
SEED = re.compile(r"-s(\d+)$")
NAMES = {"mac": "channel.mac", "modem": "channel.modem", "predictor": "peers.predictor"}


def load(sweep: Path) -> list[dict]:
    """One row per finished run folder of the sweep (``runs/<slug>/metrics.json``), whatever plan
    each round had: the cell from the folder name, the scalars from the metrics."""
    rows = []
    for d in sorted((sweep / "runs").iterdir()):
        pairs = dict(PAIR.findall(d.name))
        seed = SEED.search(d.name)
        mf = d / "metrics.json"
        if set(pairs) != set(NAMES) or not seed or not mf.exists():
            continue
        met = json.loads(mf.read_text())
        row = {NAMES[k]: v for k, v in pairs.items()}
        row.update(seed=int(seed[1]), status=met.get("status"))
        row.update(met.get("scalars", {}))
        rows.append(row)
    return rows


def write_results(sweep: Path, rows: list[dict]) -> Path:
    """``SWEEP/results.csv`` in the sweep's format (swept parameters, seed, status, then the
    scalars), so that ``auvfleet compare SWEEP --baseline channel.mac=tdma`` pairs the cells."""
    import csv
    scalars = sorted({k for r in rows for k in r} - {*AXES, "seed", "status"})
    path = sweep / "results.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[*AXES, "seed", "status", *scalars])
        w.writeheader()
        for r in sorted(rows, key=lambda r: (*(r[a] for a in AXES), r["seed"])):
            w.writerow({k: ("" if r.get(k) is None else int(r[k]) if isinstance(r.get(k), bool) else r.get(k))
                        for k in w.fieldnames})
    return path


def cells(rows: list[dict]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("status") != "completed":
            continue
        out.setdefault(tuple(r[a] for a in AXES), []).append(r)
    return dict(sorted(out.items(), key=lambda kv: (MACS.index(kv[0][0]) if kv[0][0] in MACS else 9,
                                                    kv[0][1], kv[0][2])))


def stat(rs, key, binary=False):
    """Mean and 95 % interval over seeds: Wilson for rates, otherwise Hall's skewness-corrected t
    within [0, inf) (every metric here is >= 0); world.analysis.intervals."""
    return interval([_f(r.get(key)) for r in rs], binary, bounded=not binary)


def fmt(m, lo, hi, n, digits=2):
    if n == 0 or math.isnan(m):
        return "-"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def table(cs: dict[tuple, list[dict]]) -> str:
    head = ("| mac | modem | predictor | runs | success | final formation error (f) | frames / vehicle-min "
            "| peer error (m) | NEES mean | NEES: steps in band / samples in band | collisions |")
    lines = [head, "|" + "---|" * 11]
    for (mac, modem, pred), rs in cs.items():
        ok = sum(1 for r in rs if _f(r.get("success")) == 1.0)
        _, slo, shi, _ = stat(rs, "success", True)
        coll = sum(1 for r in rs if (_f(r.get("collisions")) or 0) > 0)
        lines.append(
            f"| {mac} | {modem} | {pred} | {len(rs)} | {ok}/{len(rs)} ({slo:.2f}-{shi:.2f}) | "
            f"{fmt(*stat(rs, 'formation_error_final'), 3)} | {fmt(*stat(rs, 'messages_per_vehicle_minute'))} | "
            f"{fmt(*stat(rs, 'peer_error_mean_m'))} | {fmt(*stat(rs, 'peer_nees_mean'))} | "
            f"{fmt(*stat(rs, 'peer_nees_step_in_band_frac'))} / {fmt(*stat(rs, 'peer_nees_sample_in_band_frac'))} | "
            f"{coll}/{len(rs)} runs |")
    return "\n".join(lines) + "\n"


def curve_cells(sweep: Path) -> dict[tuple[str, float], list[dict]]:
    """The event_threshold sweep's cells, keyed (modem, threshold), from its results.csv."""
    import csv
    out: dict[tuple[str, float], list[dict]] = {}
    for r in csv.DictReader((sweep / "results.csv").open()):
        if r.get("status") == "completed":
            out.setdefault((r["channel.modem"], float(r["channel.event_threshold_m"])), []).append(r)
    return dict(sorted(out.items()))


def figure(cs: dict[tuple, list[dict]], path: Path, title: str, curve: dict | None = None,
           y_max: float = 0.5) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    markers = {"broadcast": "o", "tdma": "s", "poll": "^", "event": "D"}
    colors = {"fsk80": "tab:red", "psk1000": "tab:blue", "psk5000": "tab:green", "ideal": "0.3"}
    fig, ax = plt.subplots(figsize=(10.5, 5.5), layout="constrained")
    off: dict[str, list[tuple[float, float]]] = {}
    for (mac, modem, pred), rs in cs.items():
        xm, xlo, xhi, _ = stat(rs, "messages_per_vehicle_minute")
        ym, ylo, yhi, _ = stat(rs, "formation_error_final")
        if math.isnan(xm) or math.isnan(ym):
            continue
        c = colors.get(modem, "k")
        if ym > y_max:      # off the axis (broadcast: every frame lost): one arrow at the top
            off.setdefault(mac, []).append((xm, ym))
            continue
        ax.errorbar([xm], [ym], xerr=[[xm - xlo], [xhi - xm]], yerr=[[ym - ylo], [yhi - ym]],
                    fmt=markers.get(mac, "x"), color=c, mfc=c if pred == "intent" else "white",
                    ms=8, capsize=3, lw=1, label=f"{mac}, {modem}, {pred}")
    for modem in sorted({m for m, _ in (curve or {})}):
        pts = [(th, stat(rs, "messages_per_vehicle_minute")[0], stat(rs, "formation_error_final")[0])
               for (m, th), rs in (curve or {}).items() if m == modem]
        c = colors.get(modem, "k")
        ax.plot([p[1] for p in pts], [p[2] for p in pts], ":", color=c, lw=1.2,
                label=f"event, {modem}, intent: threshold sweep")
        for th, x, y in pts:
            ax.annotate(f"{th:g} m", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, color=c)
    for mac, pts in off.items():
        x = sum(p[0] for p in pts) / len(pts)
        ax.annotate(f"{mac} ({len(pts)} cells): {min(p[1] for p in pts):.2f}-{max(p[1] for p in pts):.2f} f",
                    xy=(x, y_max), xytext=(x, y_max * 0.9), ha="right", fontsize=8, color="0.3",
                    arrowprops={"arrowstyle": "->", "color": "0.3"})
    ax.set_ylim(0.0, y_max)
    ax.axhline(0.15, color="0.5", ls="--", lw=1)
    ax.text(ax.get_xlim()[0], 0.15, " sim1 success needs < 0.15 f", va="bottom", ha="left", color="0.4",
            fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("frames on the water per vehicle-minute (log)")
    ax.set_ylabel("final formation error (f)")
    ax.set_title(title + "\n(mean and 95 % interval over seeds; filled = intent, hollow = cv)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sim2_table(dirs: list[Path]) -> str:
    """Simulation 2 runs of the chosen cells (folders ``OUT_sim2_<label>/runs/base-s<seed>``)."""
    lines = ["| cell | seed | success (sim2) | collisions | min clearance (m) | min separation (m) | "
             "final formation error (f) | frames / vehicle-min |", "|" + "---|" * 8]
    for d in dirs:
        over = re.findall(r'(?m)^(channel\.mac|channel\.modem|peers\.predictor) = "(\w+)"',
                          (d / "experiment.toml").read_text()) if (d / "experiment.toml").exists() else []
        cell = ", ".join(v for _, v in over) or d.name
        for r in sorted((d / "runs").glob("base-s*"), key=lambda p: int(p.name.split("-s")[-1])):
            mf = r / "metrics.json"
            if not mf.exists():
                continue
            sc = json.loads(mf.read_text()).get("scalars", {})
            def f(k, n=2, sc=sc):
                return "-" if sc.get(k) is None else f"{float(sc[k]):.{n}f}"
            lines.append(f"| {cell} | {r.name.split('-s')[-1]} | {'yes' if sc.get('success_sim2') else 'no'} | "
                         f"{sc.get('collisions', '-')} | {f('min_clearance_m', 1)} | {f('min_separation_m', 1)} | "
                         f"{f('formation_error_final', 3)} | {f('messages_per_vehicle_minute')} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep", type=Path)
    p.add_argument("--out", type=Path, default=Path("docs/results/comms_schemes"))
    p.add_argument("--title", default="Simulation 1 over the acoustic medium")
    p.add_argument("--curve", type=Path, help="the event_threshold sweep: drawn as dotted curves")
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = load(a.sweep)
    write_results(a.sweep, rows)
    cs = cells(rows)
    (a.out / "table.md").write_text(table(cs))
    curve = curve_cells(a.curve) if a.curve and (a.curve / "results.csv").exists() else None
    figure(cs, a.out / "tradeoff.png", a.title, curve)
    print(table(cs))
    sim2 = sorted(a.sweep.parent.glob(a.sweep.name + "_sim2_*"))
    if sim2:
        (a.out / "sim2.md").write_text(sim2_table(sim2))
        print(sim2_table(sim2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
