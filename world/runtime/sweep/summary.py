"""``summary.csv``: per grid point, the mean, 95 % interval and n over seeds of the key metrics
(columns ``<metric>_mean, _lo, _hi, _n``). The intervals come from :mod:`world.analysis.intervals`,
the one place they are made: Wilson for rates, Hall's skewness-corrected t within the metric's
natural range for means (coverage >= 0.93 from n = 3; docs/statistics.md)."""
from __future__ import annotations

import math

from world.analysis.intervals import BINARY_METRICS, NATURAL_RANGES, mean_interval, metric_interval, rate_interval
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
# metrics with a natural range (>= 0, or in [0, 1]): their intervals stay inside it
BOUNDED_METRICS = frozenset(m for m in NATURAL_RANGES if m not in BINARY_METRICS)

__all__ = ["BINARY_METRICS", "BOUNDED_METRICS", "SUMMARY_METRICS", "interval", "summarize"]


def interval(values, binary: bool = False, bounded: bool = False) -> tuple[float, float, float, int]:
    """(mean, low, high, n) over the finite values, a 95 % interval (:mod:`world.analysis.intervals`):
    ``binary`` (0/1 outcomes) the Wilson interval of the rate; otherwise Hall's skewness-corrected t
    interval of the mean, within [0, inf) if ``bounded``. NaN bounds for a single value (a mean);
    n = 0 and NaNs if there is no value. (Callers that know the metric: ``metric_interval``.)"""
    if binary:
        return rate_interval(values).as_tuple()
    return mean_interval(values, 0.0 if bounded else -math.inf).as_tuple()


def _value(r: RunResult, key: str):
    v = r.metrics.get("scalars", {}).get(key)
    return float(v) if isinstance(v, (int, float)) else None      # bools count as 0/1


def summarize(results: list[RunResult], axes: list[str]) -> tuple[list[str], list[dict]]:
    """Per grid point: runs, completed runs and mean/low/high/n of every summary metric."""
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
            m, lo, hi, n = metric_interval(key, [_value(r, key) for r in ok]).as_tuple()
            row.update({f"{key}_mean": _cell(m), f"{key}_lo": _cell(lo), f"{key}_hi": _cell(hi), f"{key}_n": n})
        rows.append(row)
    return cols, rows
