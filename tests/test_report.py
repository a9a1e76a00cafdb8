"""The run report: metrics.json, non-empty PNG figures, report.md, obstacle outlines on the boundary."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

from test_metrics import make_run
from comms.obstacles import obstacle_from_dict
from world.analysis.report import FIGURES, obstacle_outline, write_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_report_writes_figures_metrics_and_markdown(tmp_path):
    obstacles = [{"kind": "circle", "center": [250.0, 200.0], "radius": 20.0},
                 {"kind": "rectangle", "center": [300.0, -150.0], "half_length": 40.0,
                  "half_breadth": 10.0, "heading": 0.5},
                 {"kind": "ellipse", "center": [150.0, 120.0], "semi_major": 30.0,
                  "semi_minor": 10.0, "heading": -0.4}]
    d = make_run(tmp_path / "run", t_end=300.0, dead=(2, 200.0), obstacles=obstacles)
    t0 = time.monotonic()
    out = write_report(d)
    wall = time.monotonic() - t0
    assert out == d / "report.md"
    for name in FIGURES:
        p = d / "figures" / name
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, name
    m = json.loads((d / "metrics.json").read_text())
    assert m["status"] == "completed" and m["vehicles"]["2"]["alive_at_end"] is False
    text = out.read_text()
    for name in FIGURES:
        assert f"](figures/{name})" in text
    assert "failure" in text            # a vehicle was lost: sim1 outcome fails
    print(f"report written in {wall:.1f} s")   # a figure, not a test (no wall-clock asserts)


@pytest.mark.slow
def test_report_of_a_run_without_world_log(tmp_path):
    d = make_run(tmp_path / "run", t_end=60.0)
    (d / "logs" / "world.msgpack").unlink()
    (d / "summary.json").unlink()
    out = write_report(d)
    m = json.loads((d / "metrics.json").read_text())
    assert "no world log" in m["warnings"]
    # truth rebuilt from the vehicles' own samples: still on the lattice
    assert m["scalars"]["formation_error_final"] == pytest.approx(0.0, abs=1e-12)
    assert (d / "figures" / "paths.png").stat().st_size > 10_000 and out.exists()


@pytest.mark.parametrize("d", [
    {"kind": "circle", "center": [10.0, -5.0], "radius": 7.0},
    {"kind": "rectangle", "center": [10.0, -5.0], "half_length": 9.0, "half_breadth": 3.0, "heading": 0.7},
    {"kind": "ellipse", "center": [10.0, -5.0], "semi_major": 9.0, "semi_minor": 3.0, "heading": 2.2},
])
def test_obstacle_outline_lies_on_the_boundary(d):
    pts = obstacle_outline(d)
    dist, _ = obstacle_from_dict(d).distance_normal(pts)
    assert np.max(np.abs(dist)) < 1e-6
