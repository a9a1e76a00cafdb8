"""``auvfleet compare SWEEP_DIR --baseline KEY=VALUE``: paired differences of a sweep's cells.

Runs of a sweep with the same seed share every random stream outside the channel (common random
numbers, see :mod:`config.seeding`), so a cell is compared with its baseline cell **paired by seed**:
for each seed completed in both, d = metric(cell) - metric(baseline), and we report the mean of d with
a 95 % interval. The baseline of a cell is the same cell with each ``KEY`` set to ``VALUE`` (the
other swept parameters kept), so ``--baseline loss_prob=0 --baseline delay_s=0`` compares every
cell with the perfect channel.

Intervals (all 95 %, two-sided, from :mod:`world.analysis.intervals`, the module the sweep summary
uses too; coverage >= 0.93 from n = 3 pairs, docs/statistics.md):

* a continuous metric: Hall's skewness-corrected t interval of the mean paired difference, within
  the difference's natural range (e.g. [-1, 1] for a ratio);
* success (0/1): the paired difference of the rates with the Bonett-Price adjusted Wald interval
  for paired proportions, each cell's success rate with its Wilson score interval, and the exact
  McNemar p-value from the discordant pairs.

Every printed interval has its n beside it: the ``pairs`` column of the table and the CSV, and the
tick labels of the figure.

``n80`` is the number of seeds a paired comparison needs to detect the observed mean difference with
80 % power at the 5 % level (normal approximation, n = ((z_0.975 + z_0.8) sd_d / mean_d)^2).
"""
from __future__ import annotations

import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from world.analysis.intervals import (
    BINARY_METRICS,
    difference_range,
    mean_interval,
    paired_rate_difference,
    wilson_intervals,
)

Z975 = 1.959963984540054
Z80 = 0.8416212335729143

# (metric, label, interval method)
METRICS = (
    ("success", "success", "binary"),
    ("formation_error_final", "final formation error (f)", "hall-t"),
    ("delivered_ratio", "delivered / sent", "hall-t"),
    ("peer_error_mean_m", "peer belief error (m)", "hall-t"),
    ("aoi_mean_s", "age of information (s)", "hall-t"),
    ("arrival_time_max_s", "last arrival (s)", "hall-t"),
)
LABELS = {m: lab for m, lab, _ in METRICS} | {
    "messages_per_vehicle_minute": "frames / vehicle-min", "channel_utilization": "channel utilization",
    "peer_nees_mean": "peer NEES (mean)", "min_separation_m": "min separation (m)",
    "min_clearance_m": "min clearance (m)"}
BINARY = BINARY_METRICS


class CompareError(ValueError):
    """Bad input to compare (one line)."""


@dataclass
class Paired:
    metric: str
    method: str
    n: int                 # pairs
    base_mean: float
    cell_mean: float
    diff: float
    lo: float
    hi: float
    n80: float             # seeds needed for 80 % power (inf if no difference)
    sd: float = math.nan   # standard deviation of the paired differences over seeds
    rate: tuple[int, int, float, float] | None = None     # success: (k, n, wilson lo, wilson hi)
    mcnemar_p: float | None = None


def wilson(k: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of k successes in n."""
    if n == 0:
        return math.nan, math.nan
    lo, hi = wilson_intervals(k, n)
    return float(lo), float(hi)


def diff_interval(metric: str, d: np.ndarray) -> tuple[float, float]:
    """95 % interval of the mean paired difference ``d`` of a continuous ``metric`` (NaNs below 2 pairs)."""
    iv = mean_interval(d, *difference_range(metric), wilson_if_equal=False)
    return (iv.lo, iv.hi) if len(d) >= 2 else (math.nan, math.nan)


def rate_diff_interval(cell: np.ndarray, base: np.ndarray) -> tuple[float, float]:
    """95 % interval of the paired difference of two success rates (Bonett-Price; NaNs without pairs)."""
    if len(cell) == 0:
        return math.nan, math.nan
    _, lo, hi = paired_rate_difference(np.round(cell), np.round(base))
    return float(lo), float(hi)


def seeds_needed(diff: float, sd: float) -> float:
    """Seeds for a paired comparison to detect ``diff`` with 80 % power at the 5 % level."""
    if not math.isfinite(diff) or not math.isfinite(sd) or diff == 0:
        return math.inf
    return math.ceil(((Z975 + Z80) * sd / abs(diff)) ** 2)


def method_of(metric: str) -> str:
    if metric in BINARY:
        return "binary"
    return "hall-t"


def paired(metric: str, base: dict[int, float], cell: dict[int, float], gen: np.random.Generator | None = None,
           method: str | None = None) -> Paired:
    """The paired comparison of ``cell`` with ``base`` (seed -> value) over their common seeds.
    (``gen`` is unused since the bootstrap went; kept so existing callers still work.)"""
    method = method or method_of(metric)
    seeds = sorted(set(base) & set(cell))
    b = np.array([base[s] for s in seeds], float)
    c = np.array([cell[s] for s in seeds], float)
    d = c - b
    n = len(d)
    if n == 0:
        return Paired(metric, method, 0, math.nan, math.nan, math.nan, math.nan, math.nan, math.inf)
    lo, hi = rate_diff_interval(c, b) if method == "binary" else diff_interval(metric, d)
    sd = float(d.std(ddof=1)) if n > 1 else math.nan
    out = Paired(metric, method, n, float(b.mean()), float(c.mean()), float(d.mean()), lo, hi,
                 seeds_needed(float(d.mean()), sd), sd)
    if method == "binary":
        k = int(round(c.sum()))
        out.rate = (k, n, *wilson(k, n))
        from scipy.stats import binomtest
        up, down = int(np.sum(d > 0)), int(np.sum(d < 0))        # discordant pairs
        out.mcnemar_p = float(binomtest(up, up + down, 0.5).pvalue) if up + down else 1.0
    return out


# --------------------------------------------------------------------------------------------------
# reading a sweep
# --------------------------------------------------------------------------------------------------

def read_results(sweep_dir: Path) -> tuple[list[str], list[dict]]:
    path = Path(sweep_dir) / "results.csv"
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
            cols = list(rows[0]) if rows else []
    except OSError as exc:
        raise CompareError(f"{path}: cannot read ({exc.strerror or exc}); is {sweep_dir} a sweep folder?") from None
    if not rows or "seed" not in cols:
        raise CompareError(f"{path}: no runs (or not a sweep's results.csv)")
    return cols[:cols.index("seed")], rows


def _num(v: str) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


Value = float | str   # a swept parameter's value: a number, or a name (mac, modem, layout, ...)


def _value(v: str) -> Value:
    """A results.csv cell of a swept parameter: its number, else the text itself."""
    x = _num(v)
    return x if x is not None else str(v).strip()


def _order(v: Value) -> tuple:
    return (1, v, 0.0) if isinstance(v, str) else (0, "", v)


def _show(v: Value) -> str:
    return v if isinstance(v, str) else f"{v:g}"


def parse_baseline(specs: list[str], axes: list[str], values: dict[str, list[Value]]) -> dict[str, Value]:
    out: dict[str, Value] = {}
    for spec in specs:
        key, sep, val = spec.partition("=")
        key = key.strip()
        if not sep or key not in axes:
            raise CompareError(f"--baseline {spec!r}: expected KEY=VALUE with KEY one of the swept "
                               f"parameters {axes}")
        x = _value(val)
        if x not in values[key]:
            raise CompareError(f"--baseline {spec!r}: {key} takes the values {values[key]} in this sweep")
        out[key] = x
    return out


def compare(sweep_dir: Path, baseline: list[str], metrics: list[str] | None = None) -> tuple[list[str], list[dict]]:
    """Per cell and metric, the paired comparison with its baseline cell. Returns (axes, rows)."""
    axes, rows = read_results(sweep_dir)
    values = {a: sorted({_value(r[a]) for r in rows if r[a] != ""}, key=_order) for a in axes}
    base = parse_baseline(baseline, axes, values)
    names = metrics or [m for m, _, _ in METRICS if m in rows[0]]     # the default ones it has
    unknown = [m for m in names if m not in rows[0]]
    if unknown:
        raise CompareError(f"unknown metric(s) {unknown}; results.csv has {list(rows[0])[len(axes) + 6:]}")
    data: dict[tuple, dict[str, dict[int, float]]] = {}
    for r in rows:
        cell = tuple(_value(r[a]) if r[a] != "" else 0.0 for a in axes)
        slot = data.setdefault(cell, {m: {} for m in names})
        if r.get("status") != "completed":
            continue
        for m in names:
            v = _num(r[m])
            if v is not None:
                slot[m][int(r["seed"])] = v
    out = []
    for cell in sorted(data, key=lambda c: tuple(_order(v) for v in c)):
        bcell = tuple(base.get(a, v) for a, v in zip(axes, cell))
        if bcell not in data:
            continue
        for m in names:
            p = paired(m, data[bcell][m], data[cell][m])
            row: dict[str, Any] = dict(zip(axes, cell))
            row.update(metric=m, method=p.method, pairs=p.n, baseline_mean=p.base_mean, cell_mean=p.cell_mean,
                       diff=p.diff, diff_lo=p.lo, diff_hi=p.hi, diff_sd=p.sd, n80=p.n80, is_baseline=int(bcell == cell))
            if p.rate is not None:
                row.update(successes=p.rate[0], rate=p.rate[0] / p.rate[1] if p.rate[1] else math.nan,
                           rate_lo=p.rate[2], rate_hi=p.rate[3], mcnemar_p=p.mcnemar_p)
            out.append(row)
    if not out:
        raise CompareError("no cell has its baseline cell in this sweep")
    return axes, out


# --------------------------------------------------------------------------------------------------
# printing
# --------------------------------------------------------------------------------------------------

def _f(x: float, nd: int = 2) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:+.{nd}f}" if nd >= 0 else f"{x:.0f}"


def _digits(metric: str) -> int:
    return {"arrival_time_max_s": 1, "aoi_mean_s": 1}.get(metric, 2)


def table(axes: list[str], rows: list[dict], markdown: bool = False) -> str:
    """One line per cell: success rate (Wilson) and, per metric, the mean paired difference [95 %];
    n is the ``pairs`` column (and beside an interval of a metric fewer pairs have)."""
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    metrics = ["success", *[m for m in metrics if m != "success"]] if "success" in metrics else metrics
    label = LABELS
    cells: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        cells.setdefault(tuple(r[a] for a in axes), {})[r["metric"]] = r
    head = [*axes, "pairs"]
    if "success" in metrics:
        head += ["success (95 % Wilson)", "Δ success [95 %]", "McNemar p"]
    head += [f"Δ {label.get(m, m)} [95 %]" for m in metrics if m != "success"]
    lines = []
    for cell, by in cells.items():
        any_row = next(iter(by.values()))
        line = [_show(v) for v in cell] + [str(any_row["pairs"])]
        if "success" in by:
            s = by["success"]
            line.append(f"{s['successes']}/{s['pairs']} [{s['rate_lo']:.2f}, {s['rate_hi']:.2f}]"
                        if s["pairs"] else "-")
            line.append("baseline" if s["is_baseline"] else
                        f"{_f(s['diff'])} [{_f(s['diff_lo'])}, {_f(s['diff_hi'])}]")
            line.append("" if s["is_baseline"] or s.get("mcnemar_p") is None else f"{s['mcnemar_p']:.3f}")
        for m in metrics:
            if m == "success":
                continue
            r = by[m]
            nd = _digits(m)
            if r["is_baseline"]:
                line.append(f"{r['cell_mean']:.{nd}f} (baseline mean)" if math.isfinite(r["cell_mean"]) else "-")
            else:
                n_here = "" if r["pairs"] == any_row["pairs"] else f" (n = {r['pairs']})"    # fewer pairs have it
                line.append(f"{_f(r['diff'], nd)} [{_f(r['diff_lo'], nd)}, {_f(r['diff_hi'], nd)}]{n_here}")
        lines.append(line)
    if markdown:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(line) + " |" for line in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))] + [fmt.format(*ln) for ln in lines])


def write_rows(path: Path, axes: list[str], rows: list[dict]) -> Path:
    cols = [*axes, "metric", "method", "pairs", "is_baseline", "baseline_mean", "cell_mean", "diff", "diff_lo",
            "diff_hi", "diff_sd", "n80", "successes", "rate", "rate_lo", "rate_hi", "mcnemar_p"]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: ("" if isinstance(r.get(c), float) and not math.isfinite(r[c]) else r.get(c, ""))
                        for c in cols})
    return path


def plot(axes: list[str], rows: list[dict], path: Path, title: str = "") -> Path:
    """One panel per metric: each non-baseline cell's mean paired difference with its 95 % interval."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    label = LABELS
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    ncol = min(3, len(metrics))
    nrow = math.ceil(len(metrics) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 3.4 * nrow), squeeze=False, layout="constrained")
    for ax, m in zip(axs.ravel(), metrics):
        sel = [r for r in rows if r["metric"] == m and not r["is_baseline"]]
        x = np.arange(len(sel))
        d = np.array([r["diff"] for r in sel], float)
        lo = np.array([r["diff_lo"] for r in sel], float)
        hi = np.array([r["diff_hi"] for r in sel], float)
        ax.errorbar(x, d, yerr=[np.nan_to_num(d - lo), np.nan_to_num(hi - d)], fmt="o", ms=4, capsize=3)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xticks(x, ["/".join(_show(r[a]) for a in axes) + f" (n={r['pairs']})" for r in sel],
                      rotation=60, fontsize=7)
        ax.set_title(f"Δ {label.get(m, m)}", fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axs.ravel()[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f"{title} paired differences vs baseline (95 %, n pairs per cell); cells {'/'.join(axes)}",
                 fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def run_compare(sweep_dir: Path, baseline: list[str], *, metrics: list[str] | None = None,
                out: Path | None = None, markdown: bool = False, stream=None) -> int:
    stream = stream or sys.stdout
    axes, rows = compare(Path(sweep_dir), baseline, metrics)
    tag = "_".join(b.replace("=", "") for b in baseline)
    path = write_rows(Path(out) if out else Path(sweep_dir) / f"compare-{tag}.csv", axes, rows)
    fig = plot(axes, rows, Path(sweep_dir) / "figures" / f"compare-{tag}.png", Path(sweep_dir).name)
    print(f"paired by seed against {', '.join(baseline)} (mean difference cell - baseline, 95 % intervals; "
          f"{', '.join(sorted({r['method'] for r in rows}))}); rows in {path}, figure {fig}", file=stream)
    print(table(axes, rows, markdown), file=stream)
    return 0
