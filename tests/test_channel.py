"""Acoustic channel model: loss statistics, Gilbert-Elliott bursts, reproducibility, range, delay."""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.channel import DRAWS_PER_CALL, ChannelParams, Delivery, Link, SendSchedule
from config.seeding import rng

NEAR = ((0.0, 0.0), (100.0, 0.0))


def run(link, n, tx=NEAR[0], rx=NEAR[1]):
    return [link.transmit(i + 1, 4.0 * i, tx, rx) for i in range(n)]


def bursts(outcomes):
    """Lengths of the runs of consecutive losses."""
    lengths, cur = [], 0
    for d in outcomes:
        if not d.delivered:
            cur += 1
        elif cur:
            lengths.append(cur)
            cur = 0
    if cur:
        lengths.append(cur)
    return lengths


@pytest.mark.parametrize("loss", [0.0, 0.05, 0.3])
def test_bernoulli_loss_rate(loss):
    out = run(Link(ChannelParams(loss_prob=loss), seed=11, sender=0, receiver=1), 20000)
    rate = sum(not d.delivered for d in out) / len(out)
    assert abs(rate - loss) < 0.01
    assert {d.reason for d in out if not d.delivered} <= {"loss"}
    if loss > 0:  # independent losses: mean burst 1/(1-p)
        assert abs(np.mean(bursts(out)) - 1.0 / (1.0 - loss)) < 0.05


@pytest.mark.parametrize("burst", [0.0, 1.0, 5.0])
def test_a_perfect_channel_loses_exactly_nothing(burst):
    """loss_prob = 0: every message in range is delivered, independent or bursty chain alike, and the
    physical medium's loss overlay never drops a frame either."""
    p = ChannelParams(loss_prob=0.0, burst_length=burst)
    out = run(Link(p, seed=11, sender=0, receiver=1), 5000)
    assert all(d.delivered and d.reason == "ok" for d in out)
    assert all(4.0 * i + p.delay_s <= d.t_arrive <= 4.0 * i + p.delay_s + p.jitter_s for i, d in enumerate(out))
    overlay = Link(p, seed=11, sender=0, receiver=1)
    assert all(overlay.loss_step() is None for _ in range(5000))


@pytest.mark.parametrize("loss,burst", [(0.2, 5.0), (0.1, 3.0), (0.5, 8.0)])
def test_gilbert_elliott_loss_and_burst_length(loss, burst):
    p = ChannelParams(loss_prob=loss, burst_length=burst)
    out = run(Link(p, seed=5, sender=2, receiver=3), 20000)
    rate = sum(not d.delivered for d in out) / len(out)
    g2b, b2g = p.transition_probs()
    lam = 1.0 - g2b - b2g  # chain correlation: var(rate) = pi(1-pi)(1+lam)/((1-lam) n)
    sd_rate = math.sqrt(loss * (1 - loss) * (1 + lam) / (1 - lam) / len(out))
    assert abs(rate - loss) < max(0.01, 4 * sd_rate)
    lengths = bursts(out)
    sd = math.sqrt((1 - 1 / burst) * burst**2 / len(lengths))   # geometric sojourn, mean = burst
    assert abs(np.mean(lengths) - burst) < 4 * sd
    assert {d.reason for d in out if not d.delivered} == {"burst"}


def test_gilbert_elliott_starts_stationary():
    """The very first message of a fresh link is lost with probability loss_prob (no warm-up)."""
    p = ChannelParams(loss_prob=0.2, burst_length=5.0)
    first = [Link(p, seed=7, sender=0, receiver=r).transmit(1, 0.0, *NEAR) for r in range(4000)]
    rate = sum(not d.delivered for d in first) / len(first)
    assert abs(rate - 0.2) < 4 * math.sqrt(0.2 * 0.8 / len(first))


def test_reproducible_and_stream_named_by_link():
    p = ChannelParams(loss_prob=0.3, burst_length=4.0, jitter_s=0.5)
    a = run(Link(p, seed=9, sender=1, receiver=2), 500)
    b = run(Link(p, seed=9, sender=1, receiver=2), 500)
    assert a == b
    assert run(Link(p, seed=9, sender=1, receiver=3), 500) != a
    assert run(Link(p, seed=9, sender=2, receiver=1), 500) != a
    assert run(Link(p, seed=10, sender=1, receiver=2), 500) != a


def test_draws_are_aligned_whatever_the_outcome():
    """Same calls -> same outcomes for calls in range, even if other calls were out of range;
    and the stream is exactly config.seeding.rng(seed, 'channel', s, r)."""
    p = ChannelParams(loss_prob=0.3, burst_length=4.0)
    far = (1e4, 0.0)
    a, b = Link(p, seed=3, sender=0, receiver=1), Link(p, seed=3, sender=0, receiver=1)
    out_a, out_b = [], []
    for i in range(400):
        out_a.append(a.transmit(i, float(i), (0.0, 0.0), (10.0, 0.0)))
        out_b.append(b.transmit(i, float(i), (0.0, 0.0), far if i % 3 == 0 else (10.0, 0.0)))
    for i in range(400):
        if i % 3:
            assert out_a[i] == out_b[i]
        else:
            assert out_b[i] == Delivery(False, math.inf, "range")
    g = rng(3, "channel", 0, 1)
    g.random(1 + 400 * DRAWS_PER_CALL)  # initial chain state + 3 per call
    assert a._rng.random() == g.random()


def test_range_drop():
    p = ChannelParams(range_m=1000.0)
    link = Link(p, seed=1, sender=0, receiver=1)
    assert link.transmit(1, 0.0, (0.0, 0.0), (999.0, 0.0)).delivered
    d = link.transmit(2, 0.0, (0.0, 0.0), (800.0, 601.0))  # 1000.6 m in the plane
    assert d == Delivery(False, math.inf, "range")
    assert link.transmit(3, 0.0, (0.0, 0.0, 0.0), (0.0, 999.0, 500.0)).delivered  # depth ignored


def test_delay_and_jitter_bounds():
    p = ChannelParams(delay_s=0.5, jitter_s=0.2)
    out = [Link(p, seed=4, sender=0, receiver=1).transmit(1, 10.0, *NEAR)] + \
        run(Link(p, seed=4, sender=1, receiver=0), 5000)
    lat = np.array([d.t_arrive - 4.0 * max(i - 1, 0) for i, d in enumerate(out)][1:])
    assert out[0].delivered and 10.5 <= out[0].t_arrive <= 10.7
    assert lat.min() >= 0.5 and lat.max() <= 0.7
    assert abs(lat.mean() - 0.6) < 0.005 and lat.max() - lat.min() > 0.19   # uniform over [0, 0.2]
    fixed = run(Link(ChannelParams(delay_s=1.0, jitter_s=0.0), seed=4, sender=0, receiver=1), 10)
    assert [d.t_arrive for d in fixed] == [4.0 * i + 1.0 for i in range(10)]


@pytest.mark.parametrize("kw,match", [
    ({"loss_prob": -0.1}, "loss_prob"), ({"loss_prob": 1.5}, "loss_prob"),
    ({"loss_prob": math.nan}, "finite"), ({"burst_length": 0.5}, "burst_length"),
    ({"burst_length": -1.0}, "burst_length"), ({"loss_prob": 0.9, "burst_length": 2.0}, "reachable"),
    ({"delay_s": -1.0}, "delay_s"), ({"jitter_s": -0.1}, "jitter_s"), ({"range_m": 0.0}, "range_m"),
    ({"min_interval_s": -1.0}, "min_interval_s"), ({"delay_s": "1"}, "delay_s"),
    ({"range_m": math.inf}, "finite"),
])
def test_param_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        ChannelParams(**kw)


def test_ge_parameterization():
    p = ChannelParams(loss_prob=0.2, burst_length=5.0)
    g2b, b2g = p.transition_probs()
    assert b2g == pytest.approx(1 / 5) and g2b / (g2b + b2g) == pytest.approx(0.2)
    # boundary: loss = L/(1+L) is allowed (p = 1)
    assert ChannelParams(loss_prob=2 / 3, burst_length=2.0).transition_probs()[0] == pytest.approx(1.0)
    assert not ChannelParams(loss_prob=0.2, burst_length=1.0).gilbert_elliott


def test_send_schedule():
    s = SendSchedule(4.0)
    assert s.due(0.0)
    s.mark(0.0)
    assert not s.due(0.1) and not s.due(3.9)
    t = sum([0.1] * 40)  # 3.9999999999999996: accumulated float time steps still count as due
    assert s.due(t)
    s.mark(t)
    assert not s.due(t + 3.5) and s.due(t + 4.0)
    sent = []
    s2 = SendSchedule(4.0)
    for k in range(200):
        tk = k * 0.1
        if s2.due(tk):
            s2.mark(tk)
            sent.append(k)
    assert sent == list(range(0, 200, 40))
    with pytest.raises(ValueError):
        SendSchedule(-1.0)
