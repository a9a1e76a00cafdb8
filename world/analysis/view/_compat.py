"""The few analysis functions the viewer reuses (one import site while the tree is being moved)."""
from __future__ import annotations

try:  # the layered tree (issue 10)
    from world.analysis.metrics import analyze, plain  # type: ignore[import-not-found]
    from world.analysis.report import obstacle_outline  # type: ignore[import-not-found]
except ImportError:  # the flat tree
    from world.metrics import analyze, plain
    from world.report import obstacle_outline

__all__ = ["analyze", "obstacle_outline", "plain"]
