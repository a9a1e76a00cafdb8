"""``summary.csv``: per grid point, the mean, 95 % interval and n over seeds of the key metrics
(intervals from :mod:`world.analysis.intervals`, the one place they are made)."""
from __future__ import annotations

import math

import numpy as np

from world.runtime.sweep.results import RunResult, _cell

# scalar metrics plotted against every swept parameter (mean and 95 % interval over seeds)
SUMMARY_METRICS = (
    ("success", "success rate"),
    ("formation_error_final", "final formation error (f)"),
    ("delivered_ratio", "delivered / sent"),
    ("peer_error_mean_m", "peer belief error (m)"),
    ("aoi_mean_s", "age of information (s)"),
    ("arrival_time_max_s", "arrival time, last vehicle (s)"),
)
BINARY_METRICS = {"success", "success_sim1", "success_sim2", "all_arrived"}
# metrics with a natural range (all >= 0; delivered_ratio in [0, 1]): their intervals stay inside it
BOUNDED_METRICS = {"formation_error_final", "delivered_ratio", "peer_error_mean_m", "aoi_mean_s",
                   "arrival_time_max_s"}



def interval(values, binary: bool = False, bounded: bool = False) -> tuple[float, float, float, int]:
    """(mean, low, high, n) over the finite values, a 95 % interval from ``scipy.stats``:

    - ``binary`` (0/1 outcomes): the Wilson score interval of the rate (``binomtest``);
    - ``bounded`` (a metric with a natural range, e.g. >= 0 or in [0, 1]): the BCa bootstrap
      interval of the mean (9999 resamples, seeded), which lies within the range of the data and so
      never leaves the metric's natural range (a t-interval can go below 0);
    - otherwise the Student-t interval of the mean.
    NaNs if there is no value; a single value (or all equal) gives a zero-width interval."""
    from scipy import stats
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    n = len(v)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = float(v.mean())
    if binary:
        ci = stats.binomtest(int(round(v.sum())), n).proportion_ci(confidence_level=0.95, method="wilson")
        return m, float(ci.low), float(ci.high), n
    if n == 1 or float(v.max()) == float(v.min()):
        return m, m, m, n
    if bounded:
        from config.seeding import rng
        res = stats.bootstrap((v,), np.mean, confidence_level=0.95, n_resamples=9999, method="BCa",
                              rng=rng(0, "sweep", "bootstrap", n))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return m, max(lo, float(v.min())), min(hi, float(v.max())), n
    lo, hi = stats.t.interval(0.95, n - 1, loc=m, scale=float(v.std(ddof=1)) / math.sqrt(n))
    return m, float(lo), float(hi), n


def _value(r: RunResult, key: str):
    v = r.metrics.get("scalars", {}).get(key)
    return float(v) if isinstance(v, (int, float)) else None      # bools count as 0/1


def summarize(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    """Per grid point: runs, completed runs and mean/low/high of every summary metric."""
    groups: dict[tuple, list[RunResult]] = {}
    for r in results:
        groups.setdefault(tuple(r.spec.point[a] for a in axes), []).append(r)
    cols = [*axes, "runs", "completed"]
    for key, _ in SUMMARY_METRICS:
        cols += [f"{key}_mean", f"{key}_lo", f"{key}_hi", f"{key}_n"]
    rows = []
    for combo in sorted(groups):
        rs = groups[combo]
        ok = [r for r in rs if r.status == "completed"]
        row = dict(zip(axes, combo), runs=len(rs), completed=len(ok))
        for key, _ in SUMMARY_METRICS:
            m, lo, hi, n = interval([_value(r, key) for r in ok], key in BINARY_METRICS, key in BOUNDED_METRICS)
            row.update({f"{key}_mean": _cell(m), f"{key}_lo": _cell(lo), f"{key}_hi": _cell(hi), f"{key}_n": n})
        rows.append(row)
    return cols, rows

