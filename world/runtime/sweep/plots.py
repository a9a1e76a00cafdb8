"""``figures/summary_vs_<param>.png``: the summary metrics against every swept parameter."""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from world.runtime.sweep.plan import _slug_value
from world.runtime.sweep.results import RunResult
from world.analysis.intervals import metric_interval
from world.runtime.sweep.summary import BINARY_METRICS, SUMMARY_METRICS, _value


def _n_range(ns: np.ndarray) -> str:
    """``"10"`` or ``"8-10"``: the number of seeds behind the points of one line."""
    k = [int(v) for v in ns if v > 0]
    if not k:
        return "0"
    return str(min(k)) if min(k) == max(k) else f"{min(k)}-{max(k)}"


def summary_plots(results: list[RunResult], axes_values: dict[str, tuple], figdir: Path,
                  title: str) -> list[Path]:
    """For every swept parameter with > 1 value: one PNG, a panel per summary metric, x = that
    parameter, one line (mean, 95 % interval over seeds; its n in the legend) per combination of the
    other parameters."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figdir.mkdir(parents=True, exist_ok=True)
    done = [r for r in results if r.status == "completed"]
    names = list(axes_values)
    out = []
    for xp in [a for a in names if len(axes_values[a]) > 1]:
        others = [a for a in names if a != xp and len(axes_values[a]) > 1]
        combos = list(itertools.product(*[axes_values[o] for o in others])) or [()]
        ncol = 3
        nrow = math.ceil(len(SUMMARY_METRICS) / ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow), squeeze=False,
                                layout="constrained")
        vals = list(axes_values[xp])
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        xs = np.asarray(vals, float) if numeric else np.arange(len(vals), dtype=float)   # strings: categories
        for ax, (key, label) in zip(axs.ravel(), SUMMARY_METRICS):
            for ci, combo in enumerate(combos):
                sel = [r for r in done if all(r.spec.point[o] == v for o, v in zip(others, combo))]
                stats = [metric_interval(key, [_value(r, key) for r in sel if r.spec.point[xp] == x]).as_tuple()
                         for x in vals]
                m, lo, hi, ns = (np.asarray(c, float) for c in zip(*stats))
                lab = ", ".join(f"{o} = {_slug_value(v)}" for o, v in zip(others, combo)) or "all runs"
                lab += f" (n = {_n_range(ns)})"            # the seeds behind each interval
                line, = ax.plot(xs, m, "o-", ms=4, label=lab)
                ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
            if not any(np.isfinite(_value(r, key) if _value(r, key) is not None else np.nan) for r in done):
                ax.text(0.5, 0.5, "no data (no completed run has it)", ha="center", va="center",
                        transform=ax.transAxes, color="0.4")
            if key in BINARY_METRICS:
                ax.set_ylim(-0.05, 1.05)
            if not numeric:
                ax.set_xticks(xs, [str(v) for v in vals])
            ax.set_xlabel(xp)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        for ax in axs.ravel()[len(SUMMARY_METRICS):]:
            ax.set_visible(False)
        for ax in axs.ravel()[:len(SUMMARY_METRICS)]:         # every panel: its own n per line
            ax.legend(fontsize=6, loc="best")
        fig.suptitle(f"{title}: metrics vs {xp} (mean and 95 % interval over n seeds: Wilson for rates, "
                     f"skewness-corrected t for means)")
        p = figdir / f"summary_vs_{xp}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        out.append(p)
    return out

