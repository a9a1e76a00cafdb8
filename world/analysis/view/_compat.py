"""The few analysis functions the viewer reuses (one import site)."""
from __future__ import annotations

from world.analysis.metrics import analyze, plain, vehicle_series
from world.analysis.report import obstacle_outline

__all__ = ["analyze", "obstacle_outline", "plain", "vehicle_series"]
