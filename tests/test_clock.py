"""The real-time pacer, on a fake clock (no wall-clock asserts)."""
from __future__ import annotations

import pytest

from world import clock as clock_mod
from world.clock import ClockParams, Pacer, tick_time

pytestmark = pytest.mark.unit


class FakeTime:
    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def test_realtime_pacer_starts_tick_k_at_k_tick_over_warp(monkeypatch):
    fake = FakeTime()
    monkeypatch.setattr(clock_mod, "time", fake)
    params = ClockParams(mode="realtime", tick_s=1.0, time_warp=8.0)
    pacer = Pacer(params)
    for k in range(20):
        pacer.wait_for(k)
        assert fake.now == pytest.approx(100.0 + k / 8.0)
        fake.now += 0.01                      # the tick's own work takes 10 ms
    fake.now += 5.0                           # a late tick: no sleep, no catch-up burst beyond due
    n = len(fake.slept)
    pacer.wait_for(20)
    assert len(fake.slept) == n


def test_lockstep_never_sleeps(monkeypatch):
    fake = FakeTime()
    monkeypatch.setattr(clock_mod, "time", fake)
    pacer = Pacer(ClockParams())
    for k in range(5):
        pacer.wait_for(k)
    assert fake.slept == [] and tick_time(7, ClockParams(tick_s=0.4)) == pytest.approx(2.8)
