"""auvfleet compare: paired differences by seed, intervals, Wilson rates, baseline pairing, errors."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from world.analysis.compare import (
    compare,
    diff_interval,
    paired,
    seeds_needed,
    table,
    wilson,
)
from world.runtime.cli import main


def write_results(d, rows):
    cols = ["loss_prob", "delay_s", "seed", "status", "error", "run", "key", "stop_reason", "success",
            "formation_error_final", "min_separation_m"]
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})
    return d


def pick(rows, loss, delay, metric):
    return next(r for r in rows if r["loss_prob"] == loss and r["delay_s"] == delay and r["metric"] == metric)


def synthetic(tmp_path, n=20):
    """Cell (0.5, 0) = baseline + 0.1 + per-seed noise shared by the baseline (so the paired
    difference is exactly 0.1 + small noise); success 1 -> 0 on the first 6 seeds."""
    g = np.random.default_rng(7)
    base_fe = g.uniform(0.05, 0.3, n)
    rows = []
    for loss in (0.0, 0.5):
        for delay in (0.0, 2.0):
            for i, seed in enumerate(range(1, n + 1)):
                fe = base_fe[i] + (0.1 if loss else 0.0) + (0.01 * ((i % 3) - 1) if loss else 0.0) + 0.2 * delay
                ok = int(not (loss and i < 6))
                rows.append(dict(loss_prob=loss, delay_s=delay, seed=seed, status="completed", success=ok,
                                 formation_error_final=fe, min_separation_m=28 - delay + 0.1 * i))
    rows.reverse()                                           # order must not matter
    rows.append(dict(loss_prob=0.5, delay_s=2.0, seed=99, status="completed", success=1, formation_error_final=9))
    return write_results(tmp_path / "sw", rows)


@pytest.mark.unit
def test_wilson_matches_scipy():
    from scipy.stats import binomtest
    for k, n in ((16, 20), (0, 20), (20, 20), (3, 5)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


@pytest.mark.unit
def test_paired_difference_intervals():
    d = np.array([1.0, 2.0, 3.0, 4.0])             # symmetric: Student t
    lo, hi = diff_interval("peer_error_mean_m", d)
    assert (lo + hi) / 2 == pytest.approx(2.5) and hi - 2.5 == pytest.approx(3.182446305284263 * d.std(ddof=1) / 2)
    x = np.random.default_rng(3).lognormal(0, 1, 20)
    a = diff_interval("aoi_mean_s", x)
    assert a == diff_interval("aoi_mean_s", x) and a[0] < x.mean() < a[1]          # no randomness
    assert a[1] - x.mean() > x.mean() - a[0]                                        # right skew: longer up
    # a difference of a [0, 1] metric stays in [-1, 1]; pairs that all agree: zero width
    lo, hi = diff_interval("delivered_ratio", np.array([0.9, -0.95, 0.99]))
    assert lo == -1.0 and hi == 1.0                # the t interval reaches past both ends: clipped
    assert diff_interval("delivered_ratio", np.zeros(10)) == (0.0, 0.0)
    # success: every pair agrees, yet the rates' difference is uncertain (Bonett-Price)
    p = paired("success", {s: 1.0 for s in range(10)}, {s: 1.0 for s in range(10)})
    assert p.diff == 0.0 and -0.3 < p.lo < -0.1 and 0.1 < p.hi < 0.3
    assert diff_interval("formation_error_final", np.full(5, 0.3)) == pytest.approx((0.3, 0.3))
    assert all(math.isnan(v) for v in diff_interval("aoi_mean_s", np.array([1.0])))
    assert seeds_needed(0.1, 0.1) == 8 and seeds_needed(0.0, 1.0) == math.inf


@pytest.mark.unit
def test_paired_success_has_wilson_rate_and_mcnemar():
    base = {s: 1.0 for s in range(1, 21)}
    cell = {s: (0.0 if s <= 6 else 1.0) for s in range(1, 21)}
    p = paired("success", base, cell, np.random.default_rng(0))
    assert p.method == "binary" and p.n == 20 and p.diff == pytest.approx(-0.3)
    assert p.rate[:2] == (14, 20) and p.rate[2:] == pytest.approx(wilson(14, 20))
    assert p.lo < -0.3 < p.hi <= 0.0
    assert p.mcnemar_p == pytest.approx(2 * 0.5 ** 6)        # 6 discordant pairs, all one way


@pytest.mark.unit
def test_compare_pairs_by_seed_against_the_baseline_cell(tmp_path):
    d = synthetic(tmp_path)
    axes, rows = compare(d, ["loss_prob=0"])
    assert axes == ["loss_prob", "delay_s"]
    r = pick(rows, 0.5, 0.0, "formation_error_final")
    assert r["pairs"] == 20 and r["method"] == "hall-t"
    assert r["diff"] == pytest.approx(0.1 + 0.01 * np.mean([(i % 3) - 1 for i in range(20)]))
    assert r["diff_lo"] < r["diff"] < r["diff_hi"] and r["diff_hi"] - r["diff_lo"] < 0.02   # pairing removes the spread
    # the baseline of (0.5, 2) is (0, 2): same delay kept; the seed-99 run has no pair
    r2 = pick(rows, 0.5, 2.0, "formation_error_final")
    assert r2["pairs"] == 20 and r2["diff"] == pytest.approx(r["diff"])
    s = pick(rows, 0.5, 0.0, "success")
    assert s["successes"] == 14 and s["diff"] == pytest.approx(-0.3)
    assert next(r for r in rows if r["loss_prob"] == 0.0 and r["metric"] == "success")["is_baseline"] == 1
    # both keys: every cell against the perfect channel
    _, rows2 = compare(d, ["loss_prob=0", "delay_s=0"], metrics=["formation_error_final", "min_separation_m"])
    r3 = pick(rows2, 0.0, 2.0, "formation_error_final")
    assert r3["diff"] == pytest.approx(0.4)
    sep = pick(rows2, 0.0, 2.0, "min_separation_m")
    assert sep["method"] == "hall-t" and sep["diff"] == pytest.approx(-2.0) and sep["diff_lo"] == pytest.approx(-2.0)
    text = table(axes, rows, markdown=True)
    assert text.count("\n") == 1 + 4 and "14/20 [" in text and "baseline" in text
    assert compare(d, ["loss_prob=0"])[1] == rows                                    # seeded: repeats


@pytest.mark.unit
@pytest.mark.parametrize("args, msg", [
    (["--baseline", "loss=0"], "KEY one of the swept parameters"),
    (["--baseline", "loss_prob=0.7"], "takes the values [0.0, 0.5]"),
    (["--baseline", "loss_prob"], "expected KEY=VALUE"),
    (["--baseline", "loss_prob=0", "--metric", "nope"], "unknown metric"),
])
def test_bad_compare_input_is_one_line_exit_2(tmp_path, capsys, args, msg):
    d = synthetic(tmp_path)
    assert main(["compare", str(d), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and msg in err and err.startswith("error: ")
    assert main(["compare", str(tmp_path / "nothing"), "--baseline", "a=1"]) == 2


@pytest.mark.unit
def test_compare_cli_prints_and_writes_csv(tmp_path, capsys):
    d = synthetic(tmp_path)
    assert main(["compare", str(d), "--baseline", "loss_prob=0", "--baseline", "delay_s=0"]) == 0
    out = capsys.readouterr().out
    assert "paired by seed" in out and "Δ final formation error (f) [95 %]" in out
    png = d / "figures" / "compare-loss_prob0_delay_s0.png"
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000
    with open(d / "compare-loss_prob0_delay_s0.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # default metrics present in this results.csv: success and formation error (others are missing)
    assert {r["metric"] for r in rows} == {"success", "formation_error_final"} and len(rows) == 8


@pytest.mark.unit
def test_compare_takes_categorical_axes(tmp_path):
    """Axes with string values (mac, modem, report layout) pair by seed like numeric ones."""
    cols = ["channel.report_layout", "channel.mac", "seed", "status", "success", "formation_error_final"]
    d = tmp_path / "cat"
    d.mkdir()
    with open(d / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for layout, shift in (("wide", 0.0), ("compact", -0.15)):
            for mac, m0 in (("tdma", 0.25), ("event", 0.3)):
                for seed in range(1, 11):
                    w.writerow({"channel.report_layout": layout, "channel.mac": mac, "seed": seed,
                                "status": "completed", "success": int(shift < 0 and mac == "tdma"),
                                "formation_error_final": m0 + shift + 0.01 * seed})
    axes, rows = compare(d, ["channel.report_layout=wide"])
    assert axes == ["channel.report_layout", "channel.mac"]
    r = next(r for r in rows if r["channel.report_layout"] == "compact" and r["channel.mac"] == "tdma"
             and r["metric"] == "formation_error_final")
    assert r["pairs"] == 10 and r["diff"] == pytest.approx(-0.15)
    s = next(r for r in rows if r["channel.report_layout"] == "compact" and r["channel.mac"] == "tdma"
             and r["metric"] == "success")
    assert s["successes"] == 10 and s["diff"] == pytest.approx(1.0)
    text = table(axes, rows, markdown=True)
    assert "| compact | tdma | 10 |" in text
    assert main(["compare", str(d), "--baseline", "channel.report_layout=tiny"]) == 2
