"""``figures/summary_vs_<param>.png``: the summary metrics against every swept parameter."""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from world.runtime.sweep.plan import _slug_value
from world.runtime.sweep.results import RunResult
from world.runtime.sweep.summary import BINARY_METRICS, BOUNDED_METRICS, SUMMARY_METRICS, _value, interval


def summary_plots(results: list[RunResult], axes_values: dict[str, tuple], figdir: Path,
                  title: str) -> list[Path]:
    """For every swept parameter with > 1 value: one PNG, a panel per summary metric, x = that
    parameter, one line (mean, 95 % interval over seeds) per combination of the other parameters."""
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
                stats = [interval([_value(r, key) for r in sel if r.spec.point[xp] == x], key in BINARY_METRICS,
                                  key in BOUNDED_METRICS)
                         for x in vals]
                m, lo, hi, _ = (np.asarray(c, float) for c in zip(*stats))
                lab = ", ".join(f"{o} = {_slug_value(v)}" for o, v in zip(others, combo)) or "all runs"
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
        axs[0, 0].legend(fontsize=7, loc="best")
        fig.suptitle(f"{title}: metrics vs {xp} (mean and 95 % interval over seeds)")
        p = figdir / f"summary_vs_{xp}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        out.append(p)
    return out

