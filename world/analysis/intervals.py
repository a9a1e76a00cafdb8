"""The 95 % intervals the project prints (sweep summaries and figures, ``auvfleet compare``): one place.

A printed "95 %" interval is a claim, so each method here was chosen by its measured coverage at the
seed counts users run (n = 3 .. 20; tests/test_intervals.py checks >= 0.93 from n = 3 on a normal,
beta(2, 8), a Bernoulli-ish bounded metric and an arrival-time-like skewed metric; docs/statistics.md
has the table):

* a **mean** (any metric, and a paired difference): Hall's skewness-corrected t interval (P. Hall,
  "On the removal of skewness by transformation", JRSS B 54(1), 1992): with T = sqrt(n) (xbar - mu) / s,
  a = g / sqrt(n) (g the sample skewness m3 / m2^1.5), the monotone cubic
  ``h(T) = T + a/6 + a T^2/3 + a^2 T^3/27`` is nearly Student-t, so
  ``[xbar - s/sqrt(n) h^-1(t), xbar - s/sqrt(n) h^-1(-t)]`` with t the 97.5 % Student quantile
  (n - 1 degrees of freedom). A symmetric sample (g = 0, always so at n = 2) gives the plain t
  interval. The interval is then intersected with the metric's **natural range** (e.g. >= 0, or
  [0, 1]), which removes only impossible values and so loses no coverage.
* a metric bounded on both sides whose sample is **all equal** (e.g. three runs that all delivered
  every message): the Wilson score interval of the mean rescaled to [0, 1] (a variable in [0, 1] with
  mean p has variance <= p (1 - p), so a zero spread is no evidence of zero variance). Without it
  such a cell would print a zero-width interval that covers almost never.
* a **rate** of 0/1 outcomes (success): the Wilson score interval (k of n); the paired difference of
  two rates (``auvfleet compare``): the Bonett-Price adjusted Wald interval for paired proportions.
* a paired difference of a continuous metric: Hall's interval within the difference's range, no
  Wilson fallback (differences that all agree give a zero-width interval: nothing in the pairs
  speaks of a difference; each cell's own interval is in ``summary.csv``).
* n < 2 for a mean: no interval (NaN bounds; a CSV shows an empty cell).

No bootstrap: the BCa bootstrap clipped to the data's range (what the sweep summary used before)
measured 0.45 / 0.71 / 0.82 / 0.91 coverage at n = 2 / 3 / 5 / 10 on beta(2, 8) (bench/interval_coverage.py);
percentile-type bootstraps cannot reach beyond the observed values, which is exactly what small
samples of skewed metrics need. Hall's correction does analytically what a bootstrap-t would estimate
by resampling, so one method serves every n (no switch, no discontinuity at some n).

Everything is vectorized over leading axes (``mean_intervals(x)`` with ``x`` of shape (..., n)), so
the coverage test runs thousands of repetitions in milliseconds with the very code the reports use.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

LEVEL = 0.95
Z975 = 1.959963984540054          # the standard normal's 97.5 % quantile

BINARY_METRICS = frozenset({"success", "success_sim1", "success_sim2", "all_arrived"})
# natural ranges of the metrics that have one (every other metric: the whole real line)
_UNIT = (0.0, 1.0)
_NONNEG = (0.0, math.inf)
NATURAL_RANGES: dict[str, tuple[float, float]] = {
    **{m: _UNIT for m in BINARY_METRICS},
    **{m: _UNIT for m in ("delivered_ratio", "peer_in_2sigma_frac", "pos_in_2sigma_frac", "channel_utilization")},
    **{m: _NONNEG for m in (
        "formation_error_final", "formation_error_mean", "peer_error_mean_m", "peer_error_p95_m",
        "peer_error_max_m", "aoi_mean_s", "aoi_max_s", "latency_mean_s", "latency_p95_s",
        "arrival_time_max_s", "arrival_time_mean_s", "messages_per_vehicle_minute", "peer_nees_mean",
        "min_separation_m")},
}


@dataclass(frozen=True)
class Interval:
    mean: float
    lo: float
    hi: float
    n: int
    method: str          # "hall-t", "wilson" (a rate), "wilson-mean" (bounded, all equal), "none"

    def as_tuple(self) -> tuple[float, float, float, int]:
        return self.mean, self.lo, self.hi, self.n

    def text(self, digits: int = 2) -> str:
        """``mean [lo, hi] (n = k)``; ``-`` for a missing bound."""
        def f(x: float) -> str:
            return f"{x:.{digits}f}" if math.isfinite(x) else "-"
        return f"{f(self.mean)} [{f(self.lo)}, {f(self.hi)}] (n = {self.n})"


def natural_range(metric: str) -> tuple[float, float]:
    """The values ``metric`` can take (``(-inf, inf)`` if nothing is known)."""
    return NATURAL_RANGES.get(metric, (-math.inf, math.inf))


def difference_range(metric: str) -> tuple[float, float]:
    """The values a paired difference of ``metric`` can take: [lo - hi, hi - lo]."""
    lo, hi = natural_range(metric)
    return lo - hi, hi - lo


def _t975(dof: np.ndarray | int) -> np.ndarray:
    from scipy.stats import t as student_t
    return np.asarray(student_t.ppf(0.5 + LEVEL / 2, dof), float)


def wilson_intervals(k: np.ndarray | float, n: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
    """95 % Wilson score interval of a proportion k / n (k may be fractional: a mean in [0, 1] times n)."""
    k, n = np.asarray(k, float), np.asarray(n, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        z2 = Z975 * Z975
        den = 1.0 + z2 / n
        c = (p + z2 / (2 * n)) / den
        h = Z975 * np.sqrt(np.clip(p * (1 - p), 0.0, None) / n + z2 / (4 * n * n)) / den
    return np.clip(c - h, 0.0, 1.0), np.clip(c + h, 0.0, 1.0)


def mean_intervals(x: np.ndarray, lower: float = -math.inf, upper: float = math.inf,
                   wilson_if_equal: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, lo, hi) over the last axis of ``x`` (finite values, n = x.shape[-1]): Hall's
    skewness-corrected t interval within [lower, upper], and (``wilson_if_equal``) the Wilson
    fallback for an all-equal sample of a metric bounded on both sides (see the module doc). NaN
    bounds when n < 2 (unless that fallback applies)."""
    x = np.asarray(x, float)
    n = x.shape[-1]
    m = x.mean(axis=-1)
    lo = np.full_like(m, np.nan)
    hi = np.full_like(m, np.nan)
    if n >= 2:
        d = x - m[..., None]
        m2 = np.mean(d * d, axis=-1)
        m3 = np.mean(d * d * d, axis=-1)
        s = np.sqrt(m2 * n / (n - 1))
        # the spread relative to the values: below float resolution the sample is "all equal"
        flat = m2 <= (1e-12 * np.maximum(np.abs(m), 1e-300)) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.where(flat, 0.0, m3 / np.where(flat, 1.0, m2) ** 1.5)
        a = g / math.sqrt(n)
        t = float(_t975(n - 1))

        def h_inv(v: float) -> np.ndarray:      # inverse of h(T) = T + a/6 + a T^2/3 + a^2 T^3/27
            small = np.abs(a) < 1e-9
            safe = np.where(small, 1.0, a)
            return np.where(small, v - a / 6, (3.0 / safe) * (np.cbrt(1.0 + safe * (v - safe / 6)) - 1.0))
        se = s / math.sqrt(n)
        lo = np.where(flat, m, m - se * h_inv(t))
        hi = np.where(flat, m, m - se * h_inv(-t))
    lo = np.maximum(lo, lower)
    hi = np.minimum(hi, upper)
    if wilson_if_equal and math.isfinite(lower) and math.isfinite(upper) and upper > lower:
        flat_all = np.all(x == x[..., :1], axis=-1)
        if np.any(flat_all):
            wl, wh = wilson_intervals((m - lower) / (upper - lower) * n, n)
            lo = np.where(flat_all, lower + (upper - lower) * wl, lo)
            hi = np.where(flat_all, lower + (upper - lower) * wh, hi)
    return m, lo, hi


def _finite(values: Iterable) -> np.ndarray:
    return np.asarray([float(v) for v in values if v is not None and np.isfinite(v)], float)


def mean_interval(values: Iterable, lower: float = -math.inf, upper: float = math.inf,
                  wilson_if_equal: bool = True) -> Interval:
    """The 95 % interval of the mean of the finite ``values`` (None and NaN dropped)."""
    v = _finite(values)
    n = len(v)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, "none")
    m, lo, hi = mean_intervals(v, lower, upper, wilson_if_equal)
    bounded = wilson_if_equal and math.isfinite(lower) and math.isfinite(upper)
    method = "wilson-mean" if bounded and np.all(v == v[0]) else ("hall-t" if n >= 2 else "none")
    return Interval(float(m), float(lo), float(hi), n, method)


def rate_interval(values: Iterable) -> Interval:
    """The 95 % Wilson interval of the rate of 0/1 ``values`` (None and NaN dropped)."""
    v = _finite(values)
    n = len(v)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, "none")
    lo, hi = wilson_intervals(float(np.round(v.sum())), n)
    return Interval(float(v.mean()), float(lo), float(hi), n, "wilson")


def paired_rate_difference(cell: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(difference, lo, hi) of two paired 0/1 outcomes over the last axis (``cell - base`` of the
    success rates): the Bonett-Price adjusted Wald interval for paired proportions (D. G. Bonett and
    R. M. Price, "Adjusted Wald confidence interval for a difference of binomial proportions based on
    paired data", J. Educ. Behav. Stat. 37(4), 2012): with n12 / n21 the pairs where only the cell /
    only the baseline succeeds, p12 = (n12 + 1) / (n + 2), p21 = (n21 + 1) / (n + 2),
    ``p12 - p21 +- z sqrt((p12 + p21 - (p12 - p21)^2) / (n + 2))`` within [-1, 1]. It has width when
    every pair agrees; measured coverage >= 0.95 from n = 3 (tests/test_intervals.py), where
    Newcombe's hybrid score interval dipped to 0.90."""
    cell = np.asarray(cell, float)
    base = np.asarray(base, float)
    n = cell.shape[-1]
    n12 = np.sum(cell * (1.0 - base), -1)
    n21 = np.sum((1.0 - cell) * base, -1)
    p12, p21 = (n12 + 1.0) / (n + 2.0), (n21 + 1.0) / (n + 2.0)
    d = p12 - p21
    h = Z975 * np.sqrt(np.clip(p12 + p21 - d * d, 0.0, None) / (n + 2.0))
    return cell.mean(-1) - base.mean(-1), np.maximum(d - h, -1.0), np.minimum(d + h, 1.0)


def metric_interval(metric: str, values: Iterable) -> Interval:
    """The interval of ``metric`` over runs: Wilson for a 0/1 metric, else the mean within its natural range."""
    if metric in BINARY_METRICS:
        return rate_interval(values)
    return mean_interval(values, *natural_range(metric))
