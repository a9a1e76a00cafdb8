"""Coverage of the project's 95 % intervals, before and after world.analysis.intervals (issue 24 item 6).

    python bench/interval_coverage.py [--reps 20000] [--reps-bootstrap 300] [--markdown]

For each metric shape and n seeds, the fraction of seeded repetitions whose interval covers the
true mean:

* ``before``: what the sweep summary printed until now for a bounded metric, the BCa bootstrap of
  the mean (scipy.stats.bootstrap, 9999 resamples) clipped to the data's range (slow: a loop, so
  fewer repetitions), and the plain Student t interval (the summary's unbounded metrics);
* ``after``: ``world.analysis.intervals.mean_intervals`` (Hall's skewness-corrected t within the
  natural range, the Wilson fallback for an all-equal sample of a two-sided bounded metric);
* Wilson for 0/1 success rates: exact coverage (binomial sums) at a few p, and its minimum and
  mean over p in [0.05, 0.95].

The four shapes of tests/test_intervals.py (normal, beta(2, 8), Bernoulli-ish, arrival-time-like
Gumbel) plus three harder skewed ones shown for honesty (gamma(2), exponential, lognormal(0, 1)).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from world.analysis.intervals import mean_intervals, paired_rate_difference, wilson_intervals  # noqa: E402

NS = (2, 3, 5, 10, 20)
EULER = 0.5772156649015329


def _bern_ish(g, size):
    return np.where(g.random(size) < 0.85, 1.0, g.random(size))


SHAPES = {
    "normal(5, 1), >= 0": (lambda g, s: g.normal(5.0, 1.0, s), 5.0, (0.0, math.inf)),
    "beta(2, 8), [0, 1]": (lambda g, s: g.beta(2.0, 8.0, s), 0.2, (0.0, 1.0)),
    "Bernoulli-ish (1 w.p. 0.85 else U(0,1)), [0, 1]": (_bern_ish, 0.925, (0.0, 1.0)),
    "arrival-like Gumbel(300, 30), >= 0": (lambda g, s: g.gumbel(300.0, 30.0, s), 300.0 + 30.0 * EULER, (0.0, math.inf)),
    "gamma(2) + 200, >= 0 (harder)": (lambda g, s: 200.0 + g.gamma(2.0, 40.0, s), 280.0, (0.0, math.inf)),
    "exponential(1), >= 0 (harder)": (lambda g, s: g.exponential(1.0, s), 1.0, (0.0, math.inf)),
    "lognormal(0, 1), >= 0 (harder)": (lambda g, s: np.exp(g.normal(0.0, 1.0, s)), math.exp(0.5), (0.0, math.inf)),
}


def old_bca_clipped(x: np.ndarray, n_resamples: int = 9999) -> tuple[float, float]:
    """The sweep summary's former bounded-metric interval (world/runtime/sweep.py before this change)."""
    from scipy import stats

    from config.seeding import rng
    n = len(x)
    m = float(x.mean())
    if n == 1 or float(x.max()) == float(x.min()):
        return m, m
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap((x,), np.mean, confidence_level=0.95, n_resamples=n_resamples, method="BCa",
                              rng=rng(0, "sweep", "bootstrap", n))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if math.isfinite(lo) and math.isfinite(hi):
        return max(lo, float(x.min())), min(hi, float(x.max()))
    h = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return m - h, m + h


def old_compare_bootstrap(d: np.ndarray, n_resamples: int = 9999) -> tuple[float, float]:
    """``auvfleet compare``'s former interval of a mean paired difference (BCa, percentile fallback)."""
    from scipy.stats import bootstrap

    from config.seeding import rng
    if len(d) < 2:
        return math.nan, math.nan
    if np.all(d == d[0]):
        return float(d[0]), float(d[0])
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = bootstrap((d,), np.mean, confidence_level=0.95, n_resamples=n_resamples, method=method,
                            rng=rng(0, "compare", "bench"))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return lo, hi
    return math.nan, math.nan


def paired_rows(reps: int, reps_b: int) -> list[list[str]]:
    """Paired differences as ``auvfleet compare`` makes them: success (0/1 pairs sharing the seed's
    randomness) and an arrival-like continuous metric (the cell slower by gamma(4, 5) s)."""
    rows = []
    for label, (p_base, p_keep, p_gain) in (("paired success diff, base 0.9, keep 0.8, gain 0.3", (0.9, 0.8, 0.3)),
                                            ("paired success diff, independent, p = 0.5", (0.5, 0.5, 0.5))):
        after, before = [], []
        for n in NS:
            g = np.random.default_rng([11, n, int(p_base * 100)])
            base = (g.random((reps, n)) < p_base).astype(float)
            u = g.random((reps, n))
            cell = np.where(base == 1.0, u < p_keep, u < p_gain).astype(float)
            true = p_base * p_keep + (1 - p_base) * p_gain - p_base
            _, lo, hi = paired_rate_difference(cell, base)
            after.append(f"{np.mean((lo <= true + 1e-12) & (true - 1e-12 <= hi)):.3f}")
            d = cell[:reps_b] - base[:reps_b]
            ok = [(lambda b: b[0] <= true + 1e-12 and true - 1e-12 <= b[1])(old_compare_bootstrap(v)) for v in d]
            before.append(f"{np.mean(ok):.2f}")
        rows += [[label, "before: compare's BCa bootstrap", *before], [label, "after: Bonett-Price", *after]]
    after, before = [], []
    for n in NS:
        g = np.random.default_rng([12, n])
        common = g.gumbel(300.0, 30.0, (reps, n))
        d = (common + g.gamma(4.0, 5.0, (reps, n))) - common
        _, lo, hi = mean_intervals(d, -math.inf, math.inf, wilson_if_equal=False)
        after.append(f"{np.mean((lo <= 20.0) & (20.0 <= hi)):.3f}")
        ok = [(lambda b: b[0] <= 20.0 <= b[1])(old_compare_bootstrap(v)) for v in d[:reps_b]]
        before.append(f"{np.mean(ok):.2f}")
    label = "paired arrival diff (gamma(4, 5) s slower)"
    rows += [[label, "before: compare's BCa bootstrap", *before], [label, "after: intervals.py", *after]]
    return rows


def student_t(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy import stats
    n = x.shape[-1]
    m = x.mean(-1)
    h = stats.t.ppf(0.975, n - 1) * x.std(-1, ddof=1) / math.sqrt(n)
    return m - h, m + h


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=20000)
    ap.add_argument("--reps-bootstrap", type=int, default=300)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    t0 = time.process_time()
    head = ["metric shape", "interval"] + [f"n = {n}" for n in NS]
    rows = []
    for si, (name, (draw, mu, (lo_b, hi_b))) in enumerate(SHAPES.items()):
        cov: dict[str, list[str]] = {"before: BCa clipped to data": [], "before: Student t": [],
                                     "after: intervals.py": []}
        for n in NS:
            g = np.random.default_rng([7, si, n])
            x = draw(g, (a.reps, n))
            _, lo, hi = mean_intervals(x, lo_b, hi_b)
            cov["after: intervals.py"].append(f"{np.mean((lo <= mu) & (mu <= hi)):.3f}")
            lo, hi = student_t(x)
            cov["before: Student t"].append(f"{np.mean((lo <= mu) & (mu <= hi)):.3f}")
            xb = x[: a.reps_bootstrap]
            ok = [(lambda b: b[0] <= mu <= b[1])(old_bca_clipped(v)) for v in xb]
            cov["before: BCa clipped to data"].append(f"{np.mean(ok):.2f}")
        for k, v in cov.items():
            rows.append([name, k, *v])
    rows += paired_rows(a.reps, a.reps_bootstrap)
    p_grid = (0.5, 0.8, 0.9, 0.95)
    from scipy.stats import binom
    wil = []
    for n in NS:
        k = np.arange(n + 1)
        lo, hi = wilson_intervals(k, n)
        def c(p: float) -> float:
            return float((binom.pmf(k, n, p) * ((lo <= p) & (p <= hi))).sum())
        ps = np.linspace(0.05, 0.95, 91)
        cs = np.array([c(p) for p in ps])
        wil.append((n, [c(p) for p in p_grid], float(cs.min()), float(cs.mean())))
    for i, p in enumerate(p_grid):
        rows.append([f"success rate, p = {p}", "Wilson (exact)", *[f"{w[1][i]:.3f}" for w in wil]])
    rows.append(["success rate, p in [0.05, 0.95]", "Wilson min / mean", *[f"{w[2]:.2f} / {w[3]:.3f}" for w in wil]])
    if a.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print("| " + " | ".join(r) + " |")
    else:
        w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        for r in [head, *rows]:
            print("  ".join(c.ljust(w[i]) for i, c in enumerate(r)))
    print(f"\n{a.reps} repetitions per cell ({a.reps_bootstrap} for the bootstrap), seeded; "
          f"{time.process_time() - t0:.0f} s CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
