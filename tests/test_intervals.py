"""Coverage of the intervals the project prints (world.analysis.intervals): seeded, vectorized
Monte Carlo with the very functions the sweep summary, its figures and ``auvfleet compare`` call.

The claim under test: a printed 95 % interval of a mean covers the true mean in >= 93 % of
repetitions from n = 3 seeds up, on the four kinds of metric the sweeps produce (normal-ish,
skewed bounded like beta(2, 8), Bernoulli-ish bounded like a delivered ratio, and skewed like the
last vehicle's arrival time). docs/statistics.md has the full table (bench/interval_coverage.py).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from world.analysis.intervals import (
    mean_interval,
    mean_intervals,
    metric_interval,
    rate_interval,
    wilson_intervals,
)

REPS = 6000
EULER = 0.5772156649015329


def _bern_ish(g, size):
    """A metric in [0, 1] that is exactly 1 in 85 % of runs, else uniform (like delivered / sent)."""
    return np.where(g.random(size) < 0.85, 1.0, g.random(size))


# name -> (draw(g, size), true mean, natural range)
CASES = {
    "normal": (lambda g, size: g.normal(5.0, 1.0, size), 5.0, (0.0, math.inf)),
    "beta(2,8)": (lambda g, size: g.beta(2.0, 8.0, size), 0.2, (0.0, 1.0)),
    "bernoulli-ish": (_bern_ish, 0.85 + 0.15 * 0.5, (0.0, 1.0)),
    "arrival (gumbel)": (lambda g, size: g.gumbel(300.0, 30.0, size), 300.0 + 30.0 * EULER, (0.0, math.inf)),
}


def coverage(case: str, n: int, reps: int = REPS, seed: int = 0) -> float:
    draw, mu, (lo_b, hi_b) = CASES[case]
    g = np.random.default_rng([seed, n, len(case)])
    _, lo, hi = mean_intervals(draw(g, (reps, n)), lo_b, hi_b)
    return float(np.mean((lo <= mu) & (mu <= hi)))


@pytest.mark.unit
@pytest.mark.parametrize("case", sorted(CASES))
def test_mean_intervals_cover_95_percent_from_three_seeds(case):
    got = {n: coverage(case, n) for n in (3, 5, 10, 20)}
    assert all(c >= 0.93 for c in got.values()), got
    assert all(c <= 0.995 for c in got.values()) or case == "bernoulli-ish", got   # not uselessly wide


@pytest.mark.unit
def test_the_coverage_check_catches_an_interval_that_undercovers():
    # the old summary's failure mode: a t interval clipped to the data's range, beta(2, 8), n = 3
    draw, mu, _ = CASES["beta(2,8)"]
    x = draw(np.random.default_rng(1), (REPS, 3))
    _, lo, hi = mean_intervals(x)
    lo, hi = np.maximum(lo, x.min(-1)), np.minimum(hi, x.max(-1))
    assert np.mean((lo <= mu) & (mu <= hi)) < 0.85


@pytest.mark.unit
def test_wilson_rates_match_scipy_and_cover_on_average():
    from scipy.stats import binomtest
    for k, n in ((0, 3), (3, 4), (7, 10), (20, 20)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        lo, hi = wilson_intervals(k, n)
        assert (float(lo), float(hi)) == pytest.approx((ci.low, ci.high), abs=1e-12)
    # exact coverage (binomial sum, no Monte Carlo): Wilson oscillates with p, but averaged over
    # p in [0.05, 0.95] it is >= 0.93 from n = 3 (the minimum is reported in docs/statistics.md)
    from scipy.stats import binom
    ps = np.linspace(0.05, 0.95, 91)
    for n in (3, 5, 10, 20):
        k = np.arange(n + 1)
        lo, hi = wilson_intervals(k, n)
        cover = [(binom.pmf(k, n, p) * ((lo <= p) & (p <= hi))).sum() for p in ps]
        assert np.mean(cover) >= 0.93, (n, np.mean(cover))


@pytest.mark.unit
def test_interval_shapes_and_edges():
    # symmetric sample: exactly Student t (Hall's correction vanishes with the skewness)
    iv = mean_interval([1.0, 2.0, 3.0])
    assert iv.n == 3 and iv.mean == 2.0 and iv.hi - 2.0 == pytest.approx(4.302652729911275 / math.sqrt(3))
    assert iv.method == "hall-t" and iv.lo == pytest.approx(4.0 - iv.hi)
    # right-skewed sample: the interval reaches further up than down
    iv = mean_interval([0.0, 0.0, 0.0, 0.1, 0.9])
    assert iv.hi - iv.mean > iv.mean - iv.lo
    assert iv.lo < 0.0 and mean_interval([0.0, 0.0, 0.0, 0.1, 0.9], 0.0).lo == 0.0   # natural range
    # one value: no interval; nothing finite: n = 0
    assert math.isnan(mean_interval([5.0]).lo) and mean_interval([5.0]).n == 1
    assert mean_interval([None, float("nan")]).n == 0
    # all equal, bounded on both sides: Wilson of the mean, not a zero-width interval
    iv = metric_interval("delivered_ratio", [1.0, 1.0, 1.0])
    assert iv.method == "wilson-mean" and iv.hi == 1.0 and iv.lo == pytest.approx(wilson_intervals(3, 3)[0])
    # all equal, bounded on one side only: zero width (nothing better is known)
    iv = metric_interval("formation_error_final", [0.2, 0.2, 0.2])
    assert (iv.lo, iv.hi) == pytest.approx((0.2, 0.2), abs=1e-15)
    # rates: Wilson of k / n
    iv = rate_interval([1, 1, 0, 1])
    assert iv.mean == 0.75 and (iv.lo, iv.hi) == pytest.approx((0.3006418, 0.9544127), abs=1e-6)
    assert metric_interval("success", [1, 0]).method == "wilson"
    assert iv.text() == "0.75 [0.30, 0.95] (n = 4)"


@pytest.mark.unit
def test_hall_inverse_is_the_inverse():
    # h(T) = T + a/6 + a T^2/3 + a^2 T^3/27 is monotone; the interval inverts it in closed form
    x = np.random.default_rng(3).gamma(2.0, 1.0, (200, 6))
    m, lo, hi = mean_intervals(x)
    n = x.shape[-1]
    d = x - m[:, None]
    g = np.mean(d ** 3, -1) / np.mean(d ** 2, -1) ** 1.5
    a = g / math.sqrt(n)
    se = x.std(-1, ddof=1) / math.sqrt(n)
    from scipy.stats import t as student_t
    t = student_t.ppf(0.975, n - 1)
    for bound, target in ((lo, t), (hi, -t)):
        T = (m - bound) / se
        assert np.allclose(T + a / 6 + a * T ** 2 / 3 + a ** 2 * T ** 3 / 27, target)


def _paired_success(g, reps, n, p_base, p_keep, p_gain):
    """Paired 0/1 outcomes: the baseline succeeds with p_base; the cell keeps a success with
    p_keep and turns a failure into one with p_gain (common random numbers make pairs agree)."""
    base = (g.random((reps, n)) < p_base).astype(float)
    u = g.random((reps, n))
    cell = np.where(base == 1.0, u < p_keep, u < p_gain).astype(float)
    true = p_base * p_keep + (1 - p_base) * p_gain - p_base
    return cell, base, true


@pytest.mark.unit
@pytest.mark.parametrize("p_base, p_keep, p_gain", [(0.9, 0.8, 0.3), (0.5, 0.7, 0.2), (0.95, 1.0, 0.0),
                                                    (0.7, 0.9, 0.5), (0.5, 0.5, 0.5)])
def test_paired_success_difference_covers(p_base, p_keep, p_gain):
    from world.analysis.intervals import paired_rate_difference
    got = {}
    for n in (3, 5, 10, 20):
        cell, base, true = _paired_success(np.random.default_rng([4, n]), REPS, n, p_base, p_keep, p_gain)
        _, lo, hi = paired_rate_difference(cell, base)
        assert np.all((-1.0 <= lo) & (lo <= hi) & (hi <= 1.0))
        got[n] = float(np.mean((lo <= true + 1e-12) & (true - 1e-12 <= hi)))
    assert all(c >= 0.93 for c in got.values()), got


@pytest.mark.unit
def test_paired_difference_of_a_skewed_metric_covers():
    # arrival times of a cell and its baseline sharing the seed's randomness: d is skewed too
    g = np.random.default_rng(5)
    for n in (3, 5, 10, 20):
        common = g.gumbel(300.0, 30.0, (REPS, n))
        d = (common + g.gamma(4.0, 5.0, (REPS, n))) - common         # the cell is slower by gamma(4, 5)
        _, lo, hi = mean_intervals(d, -math.inf, math.inf, wilson_if_equal=False)
        assert np.mean((lo <= 20.0) & (20.0 <= hi)) >= 0.93, n
