"""Generated fleets (issue 22): ``[fleet] generate = { n = 128, layout = "grid", spacing_m = 30 }``
instead of 128 ``[[vehicles]]`` tables.

Pure: :func:`start_positions` gives the start positions of a :class:`FleetLayout`; the scenario
loader (``config/scenario.py``) turns them into vehicle specs with ids ``0..n-1`` (front row first,
left to right) and writes them out as ``[[vehicles]]`` in the resolved scenario, so vehicle
processes and a re-loaded run read the same fleet.
Frame: x north, y east (m). A grid's rows trail the front row southwards (like Simulation 1's
square), its columns go east; ``heading_deg`` is every vehicle's start heading (0 = north).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from config.fields import param

LAYOUTS = ("grid", "line")


@dataclass(frozen=True, kw_only=True)
class FleetLayout:
    n: int = param(4, "-", "issue 22", "number of vehicles, ids 0..n-1 (1..1024)")
    layout: str = param("grid", "-", "issue 22",
                        "'grid' (rows of `columns` vehicles) or 'line' (one row abreast)")
    spacing_m: float = param(30.0, "m", "issue 22",
                             "distance between neighbours (the lattice cell f makes a settled formation)")
    columns: int = param(0, "-", "issue 22", "vehicles per grid row; 0 = ceil(sqrt(n))")
    origin: tuple[float, float] = param((0.0, 0.0), "m", "issue 22",
                                        "start of vehicle 0: the front row's west end")
    depth_m: float = param(10.0, "m", "-", "start depth of every vehicle")
    heading_deg: float = param(0.0, "deg", "-", "start heading of every vehicle")
    speed: float = param(0.5, "m/s", "-", "start surge speed of every vehicle")

    def __post_init__(self) -> None:
        if not 1 <= self.n <= 1024:
            raise ValueError("n must be in 1..1024")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {self.layout!r}")
        if not (math.isfinite(self.spacing_m) and self.spacing_m > 0):
            raise ValueError("spacing_m must be a finite number > 0")
        if self.columns < 0:
            raise ValueError("columns must be >= 0")
        if not all(math.isfinite(c) for c in self.origin):
            raise ValueError("origin must be finite")
        if not self.depth_m >= 0:
            raise ValueError("depth_m must be >= 0")
        if not 0 <= self.speed <= 2.5:
            raise ValueError("speed must be in [0, 2.5] m/s")

    @property
    def cols(self) -> int:
        if self.layout == "line":
            return self.n
        return self.columns or math.ceil(math.sqrt(self.n))


def start_positions(fl: FleetLayout) -> list[tuple[float, float]]:
    """``n`` start positions: row ``r`` at ``x0 - r*spacing``, column ``c`` at ``y0 + c*spacing``."""
    x0, y0 = (float(c) for c in fl.origin)
    cols = fl.cols
    return [(x0 - (i // cols) * fl.spacing_m, y0 + (i % cols) * fl.spacing_m) for i in range(fl.n)]
