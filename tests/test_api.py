"""``import auvfleet``: load_scenario / run / sweep / Run, and the examples/ script, executed."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import auvfleet

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.integration
def test_run_gives_metrics_vehicles_tables_and_a_view(tmp_path):
    pytest.importorskip("pandas", reason="the interop extra (pandas, pyarrow) is not installed")
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 6.0}})
    assert sc.world.t_max_s == 6.0
    run = auvfleet.run(sc, seed=3, out=tmp_path / "r")
    assert run.status == "completed" and run.metrics["status"] == "completed"
    assert run.analysis.ctx.seed == 3
    assert [v.id for v in run.vehicles] == list(sc.ids)
    from world.analysis.rundata import load_run
    logs = load_run(run.run_dir)
    v1 = run.vehicles[1]
    steps = logs.vehicles[1].by_kind["step"]
    assert np.array_equal(v1.x, np.asarray([r["x"] for r in steps])) and v1.death is None
    df = run.to_pandas("step")
    assert len(df) == sum(len(pl.by_kind["step"]) for pl in logs.vehicles.values())
    assert {"t_ns", "vehicle_id", "seq", "x_0", "x_11"} <= set(df.columns)
    page = run.view()
    assert page == run.run_dir / "view.html" and page.stat().st_size > 1000
    again = auvfleet.load(run.run_dir)
    assert again.status == "completed" and np.array_equal(again.vehicles[1].x, v1.x)
    with pytest.raises(FileNotFoundError):
        auvfleet.load(tmp_path)


@pytest.mark.integration
def test_the_same_seed_gives_the_same_run(tmp_path):
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 4.0}})
    a = auvfleet.run(sc, seed=2, out=tmp_path / "a")
    b = auvfleet.run(sc, seed=2, out=tmp_path / "b")
    c = auvfleet.run(sc, seed=5, out=tmp_path / "c")
    assert all(np.array_equal(va.xhat, vb.xhat) for va, vb in zip(a.vehicles, b.vehicles))
    assert not all(np.array_equal(va.xhat, vc.xhat) for va, vc in zip(a.vehicles, c.vehicles))


@pytest.mark.integration
def test_sweep(tmp_path):
    exp = tmp_path / "tiny.toml"
    exp.write_text('[experiment]\nname = "tiny"\nscenario = "sim1"\nseeds = [1]\nmode = "inprocess"\n\n'
                   '[grid]\nloss_prob = [0.0, 0.5]\n\n[overrides]\nworld.t_max_s = 4.0\n')
    res = auvfleet.sweep(exp, out=tmp_path / "sw", jobs=1)
    assert res.code == 0 and (res.out / "results.csv").exists()
    pytest.importorskip("pandas", reason="the interop extra (pandas) is not installed")
    df = res.to_pandas()
    assert len(df) == 2 and set(df["status"]) == {"completed"}


@pytest.mark.integration
def test_the_example_script_runs(tmp_path):
    pytest.importorskip("foxglove", reason="the interop extra is not installed")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "ex"
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "python_api.py"), "--t-max", "5", "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"{out}: completed" in p.stdout and "vehicle 3:" in p.stdout
    assert (out / "run.mcap").stat().st_size > 0 and (out / "tables" / "step.parquet").exists()
    assert (out / "view.html").exists()


@pytest.mark.system
def test_a_process_fleet_through_the_api_equals_the_in_process_run(tmp_path):
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 5.0}})
    procs = auvfleet.run(sc, seed=4, inprocess=False, out=tmp_path / "p")
    inproc = auvfleet.run(sc, seed=4, out=tmp_path / "i")
    assert procs.status == inproc.status == "completed"
    assert procs.record.get("mode") != inproc.record.get("mode")
    assert all(np.array_equal(a.x, b.x) for a, b in zip(procs.vehicles, inproc.vehicles))
