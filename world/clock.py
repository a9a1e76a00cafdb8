"""The simulation clock: lockstep ticks or paced real time (with a time-warp factor)."""
from __future__ import annotations

import time
from dataclasses import dataclass

from config.fields import param

CLOCK_MODES = ("lockstep", "realtime")


@dataclass(frozen=True, kw_only=True)
class ClockParams:
    mode: str = param("lockstep", "-", "issue 5",
                      "'lockstep': as fast as the processes allow, deterministic; 'realtime': paced",
                      choices=CLOCK_MODES)
    tick_s: float = param(1.0, "s", "design choice",
                          "simulated time per world tick (vehicles run their samples inside it)")
    time_warp: float = param(1.0, "-", "issue 5", "real-time mode only: simulated seconds per wall second")
    plant_dt_s: float = param(0.1, "s", "design choice",
                              "RK4 step of the true plant (the sample time T is split into such steps)")
    ack_timeout_s: float = param(30.0, "s (wall)", "design choice",
                                 "a live vehicle that does not answer a tick within this is declared dead")

    def __post_init__(self) -> None:
        if self.mode not in CLOCK_MODES:
            raise ValueError(f"mode must be one of {CLOCK_MODES}, got {self.mode!r}")
        if not self.tick_s > 0:
            raise ValueError("tick_s must be > 0")
        if not self.time_warp > 0:
            raise ValueError("time_warp must be > 0")
        if not 0 < self.plant_dt_s <= self.tick_s:
            raise ValueError("plant_dt_s must be in (0, tick_s]")
        if not self.ack_timeout_s > 0:
            raise ValueError("ack_timeout_s must be > 0")


def tick_time(k: int, params: ClockParams) -> float:
    """Simulated time at the start of tick ``k`` (exact multiple, no accumulated rounding)."""
    return k * params.tick_s


class Pacer:
    """Real-time pacing: sleeps so that tick ``k`` starts at wall time ``t0 + k*tick/warp``."""

    def __init__(self, params: ClockParams) -> None:
        self.params = params
        self.t0 = time.monotonic()

    def wait_for(self, k: int) -> None:
        if self.params.mode != "realtime":
            return
        due = self.t0 + tick_time(k, self.params) / self.params.time_warp
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
