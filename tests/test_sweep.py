"""Sweeps: experiment validation, grid expansion, run keys, resume logic, failures, CSV
aggregation, summary plots, progress, common random numbers, Dask executors.

Unit tests inject a fake runner that writes a synthetic run folder (tests/test_metrics.make_run)
whose formation error is a known function of the swept loss probability; integration tests run short
in-process fleets (also on a 2-worker Dask LocalCluster); system tests run the smoke experiment as
real multi-process fleets, one of them killing a Dask worker mid-run.
"""
from __future__ import annotations

import csv
import io
import json
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_metrics import make_run

from config.schema import ConfigError
from world.runtime.sweep import (
    SweepProgress,
    grid_points,
    interval,
    load_experiment,
    plan,
    run_key,
    run_sweep,
    scenario_from_text,
    slug_of,
)


def _dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "config" / "experiments"


def write_exp(tmp_path: Path, body: str, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    p.write_text(body)
    return p


BASE = """
[experiment]
name = "t"
scenario = "sim1"
seeds = [1, 2]
mode = "inprocess"
[grid]
loss_prob = [0.0, 0.3, 0.6]
delay_s = [0.0, 2.0]
[overrides]
world.t_max_s = 60.0
"channel.jitter_s" = 0.0
"""


class FakeRunner:
    """Writes a synthetic run whose vehicle 2 sits 10*loss_prob m north of its lattice vertex, so
    the formation error is 10 * loss / 60 (see test_metrics geometry); fails on request."""

    def __init__(self, fail=()):
        self.calls = []
        self.fail = set(fail)
        self.lock = threading.Lock()

    def __call__(self, scenario, run_dir):
        ch = scenario.channel
        with self.lock:
            self.calls.append((ch.loss_prob, ch.delay_s, ch.jitter_s, scenario.seed, scenario.world.t_max_s))
        shift = 10.0 * ch.loss_prob
        key = (ch.loss_prob, ch.delay_s, scenario.seed)
        status = "failed" if key in self.fail else "completed"
        make_run(Path(run_dir), t_end=60.0,
                 path_shift=lambda vid, t: np.array([shift, 0.0]) if vid == 2 else np.zeros(2),
                 status=status)
        return {"status": status, "wall_s": 0.1}


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.unit
def test_grid_expansion_and_slugs(tmp_path):
    exp = load_experiment(write_exp(tmp_path, BASE))
    pts = grid_points(exp.grid)
    assert len(pts) == 6 and pts[0] == {"loss_prob": 0.0, "delay_s": 0.0}
    assert pts[-1] == {"loss_prob": 0.6, "delay_s": 2.0}
    specs = plan(exp)
    assert len(specs) == 12 and len({s.slug for s in specs}) == 12
    assert slug_of({"loss_prob": 0.3, "delay_s": 2.0}) == "loss0.3_delay2"
    s = next(s for s in specs if s.slug == "loss0.3_delay2-s2")
    assert s.scenario.channel.loss_prob == 0.3 and s.scenario.channel.delay_s == 2.0
    assert s.scenario.seed == 2 and s.scenario.world.t_max_s == 60.0
    assert s.scenario.channel.jitter_s == 0.0          # quoted dotted override key
    assert slug_of({}) == "base"


@pytest.mark.unit
@pytest.mark.parametrize("body, where", [
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\nmode='fast'\n", "experiment"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseedz=[1]\n", "experiment.seedz"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1, 1]\n", "experiment"),
    ("[experiment]\nname='t'\nscenario='nope'\nseeds=[1]\n", "experiment.scenario"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[grid]\nloss=[0.1]\n", "grid.loss"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[grid]\nloss_prob=['a']\n", "grid.loss_prob"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[grid]\nloss_prob=[1.5]\n", "grid (loss1.5)"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[grid]\nloss_prob=[0.9]\nburst_length=[2.0]\n",
     "grid (loss0.9_burst2)"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[overrides]\nworld.t_max=5.0\n", "overrides.world.t_max"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[overrides]\nworld.t_max_s=-5.0\n", "overrides.world"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[overrides]\nwarp.x=1\n", "overrides.warp.x"),
    ("[experiment]\nname='t'\nscenario='sim1'\nseeds=[1]\n[extra]\na=1\n", "extra"),
])
def test_bad_experiments_are_one_line_config_errors(tmp_path, body, where):
    p = write_exp(tmp_path, body)
    with pytest.raises(ConfigError) as ei:
        plan(load_experiment(p))
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"{p}: {where}"), msg


def run_dir_of(out: Path, slug: str) -> Path:
    (d,) = [p for p in (out / "runs").iterdir() if p.name.rsplit("-", 1)[0] == slug]
    return d


@pytest.mark.unit
@pytest.mark.slow
def test_sweep_runs_resumes_and_aggregates(tmp_path):
    exp = write_exp(tmp_path, BASE)
    out = tmp_path / "out"
    fake = FakeRunner(fail={(0.6, 2.0, 2)})
    err = io.StringIO()
    assert run_sweep(exp, out=out, jobs=2, runner=fake, stream=err, progress_every_s=0) == 1  # one failed
    assert len(fake.calls) == 12
    assert {c[4] for c in fake.calls} == {60.0} and {c[2] for c in fake.calls} == {0.0}
    log = err.getvalue()
    assert "11 done, 0 running, 1 failed, 0 remaining of 12" in log and "runs/min" in log and "ETA" in log
    assert "loss0.6_delay2-s2" in log and "failed" in log          # the failure is reported with its run

    rows = read_csv(out / "results.csv")
    assert len(rows) == 12
    assert list(rows[0])[:8] == ["loss_prob", "delay_s", "seed", "status", "error", "run", "key", "stop_reason"]
    assert "wall_s" not in rows[0]                                  # timing lives in timing.csv
    assert len(read_csv(out / "timing.csv")) == 12
    for r in rows:
        if r["status"] == "completed":
            assert float(r["formation_error_final"]) == pytest.approx(10 * float(r["loss_prob"]) / 60, abs=1e-9)
            assert float(r["delivered_ratio"]) == pytest.approx(25 / 26)
            assert r["success"] in ("0", "1") and r["error"] == ""
            assert (out / r["run"] / "sweep.json").exists() and len(r["key"]) == 64
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and failed[0]["error"]                   # recorded with its reason
    assert not (out / "runs" / ".tmp").exists()                     # attempts moved into place

    summ = read_csv(out / "summary.csv")
    assert len(summ) == 6
    row = next(r for r in summ if float(r["loss_prob"]) == 0.3 and float(r["delay_s"]) == 0.0)
    assert int(row["formation_error_final_n"]) == 2
    assert float(row["formation_error_final_mean"]) == pytest.approx(0.05)
    failed_point = next(r for r in summ if float(r["loss_prob"]) == 0.6 and float(r["delay_s"]) == 2.0)
    assert failed_point["runs"] == "2" and failed_point["completed"] == "1"
    for xp in ("loss_prob", "delay_s"):
        png = out / "figures" / f"summary_vs_{xp}.png"
        assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000

    # resume: only the failed run and a run whose folder is incomplete are redone
    stale = run_dir_of(out, "loss0_delay2-s1")
    (stale / "sweep.json").unlink()
    (stale / "logs" / "junk.txt").write_text("stale")
    before = (out / "results.csv").read_bytes()
    fake2 = FakeRunner()
    assert run_sweep(exp, out=out, jobs=2, runner=fake2, stream=io.StringIO()) == 0
    assert sorted((c[0], c[1], c[3]) for c in fake2.calls) == [(0.0, 2.0, 1), (0.6, 2.0, 2)]
    assert not (stale / "logs" / "junk.txt").exists()
    after = read_csv(out / "results.csv")
    assert [r["status"] for r in after].count("completed") == 12
    # the re-done runs give the same rows; only the formerly failed row changed
    changed = [i for i, (a, b) in enumerate(zip(before.decode().splitlines(), (out / "results.csv")
                                                 .read_text().splitlines())) if a != b]
    assert len(changed) == 1

    fake3 = FakeRunner()
    assert run_sweep(exp, out=out, jobs=1, runner=fake3, stream=io.StringIO()) == 0
    assert fake3.calls == []

    # a changed experiment changes the keys of exactly the runs it changes
    exp2 = write_exp(tmp_path, BASE.replace("world.t_max_s = 60.0", "world.t_max_s = 50.0"), "exp2.toml")
    fake4 = FakeRunner()
    assert run_sweep(exp2, out=out, jobs=2, runner=fake4, stream=io.StringIO(), seeds=1) == 0
    assert len(fake4.calls) == 6 and {c[3] for c in fake4.calls} == {1}
    assert len(read_csv(out / "results.csv")) == 6


@pytest.mark.unit
@pytest.mark.slow
def test_results_do_not_depend_on_the_executor(tmp_path):
    exp = write_exp(tmp_path, BASE)
    one = FakeRunner()
    assert run_sweep(exp, out=tmp_path / "a", jobs=1, runner=one, stream=io.StringIO()) == 0
    assert [c[3] for c in one.calls] == [1] * 6 + [2] * 6          # seed by seed: balanced if stopped early
    assert run_sweep(exp, out=tmp_path / "b", jobs=3, runner=FakeRunner(), stream=io.StringIO()) == 0
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


@pytest.mark.unit
def test_run_keys_identify_the_resolved_scenario(tmp_path):
    specs = plan(load_experiment(write_exp(tmp_path, BASE)))
    assert len({s.key for s in specs}) == len(specs)
    s = specs[3]
    again = scenario_from_text(s.scenario.to_toml())
    assert again.to_toml() == s.scenario.to_toml() and run_key(again) == s.key     # round trip
    assert run_key(s.scenario.with_seed(s.seed + 1)) != s.key
    assert run_key(s.scenario.replace_block("channel", loss_prob=0.99)) != s.key
    assert s.name == f"{s.slug}-{s.key[:8]}"
    assert plan(load_experiment(write_exp(tmp_path, BASE)))[3].key == s.key          # stable


@pytest.mark.unit
def test_progress_is_one_line_with_counts_rate_and_eta():
    buf = io.StringIO()
    p = SweepProgress("x", total=10, skipped=2, stream=buf, every_s=0, dashboard="http://127.0.0.1:1/status")
    p.t0 -= 120.0                                   # two minutes in
    from world.runtime.sweep import RunResult, RunSpec
    spec = RunSpec(point={}, seed=1, slug="base-s1", scenario=None, key="0" * 64)
    for _ in range(4):
        p.update(RunResult(spec=spec, status="completed", metrics={}), running=2)
    line = p.line()
    assert line.startswith("sweep x: 6 done, 2 running, 0 failed, 2 remaining of 10 | 2.0 runs/min")
    assert "ETA 0:02:00" in line and "dashboard http://127.0.0.1:1/status" in line
    p.update(RunResult(spec=spec, status="failed", metrics={}, error="boom"), running=1)
    assert "1 failed" in p.line() and "boom" in buf.getvalue()


@pytest.mark.unit
def test_runner_exception_is_a_failed_run_not_a_crash(tmp_path):
    exp = write_exp(tmp_path, BASE.replace("loss_prob = [0.0, 0.3, 0.6]", "loss_prob = [0.0]")
                    .replace("seeds = [1, 2]", "seeds = [1]"))

    def boom(scenario, run_dir):
        raise RuntimeError("no router")
    out = tmp_path / "out"
    assert run_sweep(exp, out=out, jobs=1, runner=boom, stream=io.StringIO()) == 1
    m = json.loads((run_dir_of(out, "loss0_delay0-s1") / "metrics.json").read_text())
    assert m["status"] == "failed" and "no router" in (m["run"]["error"] or "")
    rows = read_csv(out / "results.csv")
    assert len(rows) == 2 and all(r["status"] == "failed" and r["error"] == "RuntimeError: no router" for r in rows)


@pytest.mark.unit
def test_intervals():
    # the summary's intervals are world.analysis.intervals' (coverage: tests/test_intervals.py)
    m, lo, hi, n = interval([1.0, 2.0, 3.0])
    assert (m, n) == (2.0, 3) and hi - m == pytest.approx(4.302652729911275 * 1.0 / math.sqrt(3))
    m, lo, hi, n = interval([1, 1, 0, 1], binary=True)
    assert m == 0.75 and 0.0 < lo < 0.75 < hi <= 1.0
    assert interval([None, float("nan")])[3] == 0
    assert interval([5.0])[::3] == (5.0, 1) and all(math.isnan(v) for v in interval([5.0])[1:3])   # no interval
    # Wilson (scipy.stats.binomtest): 3 of 4
    assert interval([1, 1, 0, 1], binary=True)[1:3] == pytest.approx((0.3006418, 0.9544127), abs=1e-6)
    # a bounded metric near its bound: the t-interval leaves the range, the bounded one does not, and
    # it may reach beyond the largest value (the data's range is not the metric's)
    vals = [0.0, 0.0, 0.0, 0.1, 0.9]
    assert interval(vals)[1] < 0.0
    m, lo, hi, n = interval(vals, bounded=True)
    assert 0.0 == lo <= m <= 0.9 < hi and n == 5
    from world.runtime.sweep.summary import summarize
    from world.runtime.sweep import RunResult, RunSpec
    spec = RunSpec(point={"loss_prob": 0.0}, seed=1, slug="loss0-s1", scenario=None, key="0" * 64)
    rs = [RunResult(spec=spec, status="completed", metrics={"scalars": {"delivered_ratio": 1.0}})] * 3
    (row,) = summarize(rs, ["loss_prob"])[1]          # all equal in [0, 1]: Wilson, not zero width
    assert row["delivered_ratio_n"] == 3 and row["delivered_ratio_hi"] == 1.0 and row["delivered_ratio_lo"] < 0.5


@pytest.mark.unit
@pytest.mark.slow
def test_shipped_experiments_are_valid(capsys):
    ld = load_experiment(EXPERIMENTS / "loss_delay.toml")
    assert ld.info.mode == "processes" and ld.info.seeds == tuple(range(1, 21))     # 20 seeds per cell
    assert ld.grid.axes() == {"loss_prob": (0.0, 0.3, 0.6, 0.9), "delay_s": (0.0, 2.0, 8.0)}
    assert len(plan(ld)) == 240
    smoke = plan(load_experiment(EXPERIMENTS / "smoke.toml"))
    assert len(smoke) == 2 and all(s.scenario.world.t_max_s <= 60 for s in smoke)
    # every shipped experiment dry-runs clean (`auvfleet sweep --dry-run`: exit 0, every run's
    # scenario loads and passes every cross-field rule, one line per run, nothing started)
    from world.runtime.cli import main
    sizes = {}
    for p in sorted(EXPERIMENTS.glob("*.toml")):
        capsys.readouterr()
        assert main(["sweep", str(p), "--dry-run", "--out", "/nonexistent/never-written"]) == 0, p
        out, err = capsys.readouterr()
        head, *runs = out.strip().splitlines()
        n = int(head.split(": ", 1)[1].split(" runs ", 1)[0])
        assert "none started" in head and err == "" and len([r for r in runs if r.startswith("  runs/")]) == n
        sizes[p.stem] = n
    assert set(sizes) == {p.stem for p in EXPERIMENTS.glob("*.toml")} and len(sizes) >= 6
    assert sizes["comms_schemes"] == 160 and sizes["comms_layout"] == 120 and sizes["event_threshold"] == 80
    cs = plan(load_experiment(EXPERIMENTS / "comms_schemes.toml"))
    assert {s.scenario.channel.report_layout for s in cs} == {"compact"}
    assert {s.scenario.channel.broadcast_phase for s in cs} == {"random"}
    lay = plan(load_experiment(EXPERIMENTS / "comms_layout.toml"))
    assert {(s.scenario.channel.report_layout, s.scenario.channel.modem) for s in lay} == {
        ("compact", "fsk80"), ("wide", "fsk80")}


@pytest.mark.unit
def test_shipped_experiments_load():
    """The fast twin of test_shipped_experiments_are_valid (slow: it plans all 600 cells): every
    shipped experiment loads, and the small ones plan."""
    for p in sorted(EXPERIMENTS.glob("*.toml")):
        load_experiment(p)
    assert len(plan(load_experiment(EXPERIMENTS / "smoke.toml"))) == 2


def _check_smoke(out: Path) -> list[dict]:
    rows = read_csv(out / "results.csv")
    assert len(rows) == 2 and all(r["status"] == "completed" for r in rows)
    by_loss = {float(r["loss_prob"]): r for r in rows}
    assert float(by_loss[0.0]["delivered_ratio"]) == 1.0
    assert float(by_loss[0.5]["delivered_ratio"]) < 0.9
    for r in rows:
        assert float(r["t_end_s"]) == pytest.approx(30.0) and int(r["n_alive_end"]) == 4
    return rows


@pytest.mark.system
def test_smoke_sweep_with_real_fleets(tmp_path):
    out = tmp_path / "smoke"
    assert run_sweep(EXPERIMENTS / "smoke.toml", out=out, jobs=2, stream=io.StringIO()) == 0
    _check_smoke(out)


@pytest.mark.system
@pytest.mark.slow
@pytest.mark.skipif(not _dask_available(), reason="needs the [cluster] extra (dask distributed)")
def test_dask_sweep_survives_a_killed_worker_and_equals_jobs(tmp_path):
    """A 2-worker LocalCluster runs smoke.toml (real multi-process fleets); the worker process that
    holds a run is SIGKILLed once that run's fleet is ticking; the run is retried on a worker, the
    sweep completes, its results.csv equals a --jobs 2 sweep's byte for byte, and the killed
    attempt's orphaned fleet exits by itself."""
    import os
    import signal

    import psutil
    from distributed import Client, LocalCluster

    ref = tmp_path / "jobs"
    assert run_sweep(EXPERIMENTS / "smoke.toml", out=ref, jobs=2, stream=io.StringIO()) == 0
    _check_smoke(ref)

    out = tmp_path / "dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:
        result: dict = {}
        th = threading.Thread(target=lambda: result.update(
            code=run_sweep(EXPERIMENTS / "smoke.toml", out=out, cluster=client, stream=io.StringIO())))
        th.start()
        # wait (event: a worker holds a run whose fleet is ticking), then SIGKILL that worker
        killed = None
        deadline = time.monotonic() + 120.0
        while killed is None and time.monotonic() < deadline and th.is_alive():
            for worker in sorted(w for w, ks in client.processing().items() if ks):
                pid = client.run(os.getpid, workers=[worker])[worker]
                kids = psutil.Process(pid).children(recursive=True)
                dirs = {c.cmdline()[c.cmdline().index("--run-dir") + 1] for c in kids
                        if "--run-dir" in c.cmdline() and "world" in c.cmdline()}
                if any((Path(d) / "logs" / "world.msgpack").exists() and
                       (Path(d) / "logs" / "world.msgpack").stat().st_size > 0 for d in dirs):
                    os.kill(pid, signal.SIGKILL)
                    killed = (worker, {Path(d).name for d in dirs}, kids)
                    break
            else:
                th.join(0.05)
        assert killed is not None, "no run was seen mid-flight"
        th.join(300.0)
        assert not th.is_alive() and result["code"] == 0
    rows = _check_smoke(out)
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    finals = {json.loads((out / r["run"] / "sweep.json").read_text())["attempt"] for r in rows}
    assert len(finals) == 2 and not (finals & killed[1])      # the killed attempt was redone
    # the killed worker's orphaned fleet (world + vehicles) exits by itself
    _, orphans = psutil.wait_procs(killed[2], timeout=30.0)
    assert not orphans, f"orphaned fleet processes still running: {[p.pid for p in orphans]}"


# --------------------------------------------------------------------------------------------------
# common random numbers across cells
# --------------------------------------------------------------------------------------------------

class _Recording:
    """A numpy Generator that records every draw (stream name -> list of arrays)."""

    def __init__(self, gen, log: list):
        self._gen, self._log = gen, log

    def __getattr__(self, name):
        attr = getattr(self._gen, name)
        if not callable(attr):
            return attr

        def draw(*a, **k):
            v = attr(*a, **k)
            self._log.append(np.array(v, copy=True))
            return v
        return draw


def _record_streams(monkeypatch) -> dict:
    """Patch every module's ``rng`` that is ``config.seeding.rng`` with a recording one."""
    import sys

    from config import seeding
    real = seeding.rng
    streams: dict = {}

    def recording_rng(seed, *names):
        log = streams.setdefault((seed, *names), [])
        return _Recording(real(seed, *names), log)
    for mod in list(sys.modules.values()):
        if getattr(mod, "rng", None) is real:
            monkeypatch.setattr(mod, "rng", recording_rng)
    return streams


@pytest.mark.integration
def test_same_seed_shares_every_non_channel_stream_across_cells(tmp_path, monkeypatch):
    """Two cells of a sweep (perfect channel vs heavy loss + delay), same seed: every random stream
    outside config.seeding.CHANNEL_STREAMS draws exactly the same numbers, while the channel (and so
    the trajectories) differ. This is what makes paired comparisons by seed valid."""
    import comms.channel  # noqa: F401
    import vehicle.agent  # noqa: F401  (the modules holding rng must be imported before patching)
    from config.seeding import CHANNEL_STREAMS
    from world.analysis.rundata import load_run
    from world.runtime.inprocess import run_inprocess

    body = BASE.replace("loss_prob = [0.0, 0.3, 0.6]", "loss_prob = [0.0, 0.6]") \
        .replace("delay_s = [0.0, 2.0]", "delay_s = [0.0, 4.0]").replace("world.t_max_s = 60.0", "world.t_max_s = 25.0")
    specs = plan(load_experiment(write_exp(tmp_path, body)))
    a = next(s for s in specs if s.point == {"loss_prob": 0.0, "delay_s": 0.0} and s.seed == 2)
    b = next(s for s in specs if s.point == {"loss_prob": 0.6, "delay_s": 4.0} and s.seed == 2)
    recs, trajs = [], []
    for spec in (a, b):
        streams = _record_streams(monkeypatch)
        run_inprocess(spec.scenario, tmp_path / spec.name)
        monkeypatch.undo()
        recs.append(streams)
        logs = load_run(tmp_path / spec.name)
        trajs.append(np.array([r["x"] for r in logs.vehicles[1].by_kind["step"]]))
    ra, rb = recs
    assert set(ra) == set(rb)
    non_channel = [k for k in ra if k[1] not in CHANNEL_STREAMS]
    assert {k[1:] for k in non_channel} >= {("vehicle", v, s) for v in range(4) for s in ("measurement", "process")}
    for k in non_channel:
        assert len(ra[k]) == len(rb[k]) > 100, k
        assert all(np.array_equal(x, y) for x, y in zip(ra[k], rb[k])), f"stream {k} differs across cells"
    assert trajs[0].shape == trajs[1].shape and not np.array_equal(trajs[0], trajs[1])


# --------------------------------------------------------------------------------------------------
# executors with real fleets: --jobs and Dask give the same results
# --------------------------------------------------------------------------------------------------

TINY = """
[experiment]
name = "tiny"
scenario = "sim1"
seeds = [1, 2]
mode = "inprocess"
[grid]
loss_prob = [0.0, 0.5]
[overrides]
world.t_max_s = 12.0
"""


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.skipif(not _dask_available(), reason="needs the [cluster] extra (dask distributed)")
def test_inprocess_runs_on_a_local_dask_cluster_equal_jobs_runs(tmp_path):
    """--runner inprocess: spawned pool processes (--jobs 2) and a 2-worker Dask LocalCluster
    (run folders shipped back as archives) give byte-identical results.csv; re-running skips."""
    exp = write_exp(tmp_path, TINY)
    assert run_sweep(exp, out=tmp_path / "jobs", jobs=2, stream=io.StringIO()) == 0
    err = io.StringIO()
    assert run_sweep(exp, out=tmp_path / "dask", cluster="local:2", ship=True, stream=err) == 0
    a, b = (tmp_path / "jobs" / "results.csv").read_bytes(), (tmp_path / "dask" / "results.csv").read_bytes()
    assert a == b
    rows = read_csv(tmp_path / "dask" / "results.csv")
    assert len(rows) == 4 and all(r["status"] == "completed" for r in rows)
    assert all((tmp_path / "dask" / r["run"] / "logs" / "world.msgpack").stat().st_size > 0 for r in rows)
    hosts = {r["host"] for r in read_csv(tmp_path / "dask" / "timing.csv")}
    assert all("tcp://127.0.0.1:" in h for h in hosts)                      # ran on Dask workers
    assert not (tmp_path / "dask" / ".sweep-token").exists()
    err2 = io.StringIO()
    assert run_sweep(exp, out=tmp_path / "dask", cluster="local:1", stream=err2) == 0
    assert "4 already completed, 0 to run" in err2.getvalue()


@pytest.mark.integration
@pytest.mark.slow
def test_jobs_sweep_survives_a_killed_pool_process(tmp_path):
    """--jobs 2 --runner inprocess: SIGKILL a pool process while it runs a fleet; the pool is
    rebuilt, the lost runs are redone, results equal an undisturbed sweep's."""
    import os
    import signal

    import psutil
    exp = write_exp(tmp_path, TINY.replace("world.t_max_s = 12.0", "world.t_max_s = 40.0")
                    .replace("seeds = [1, 2]", "seeds = [1]"))
    ref = tmp_path / "ref"
    assert run_sweep(exp, out=ref, jobs=2, stream=io.StringIO()) == 0
    out = tmp_path / "out"
    result: dict = {}
    log = io.StringIO()
    th = threading.Thread(target=lambda: result.update(code=run_sweep(exp, out=out, jobs=2, stream=log)))
    th.start()
    me = psutil.Process()
    killed = None
    deadline = time.monotonic() + 120.0
    while killed is None and time.monotonic() < deadline and th.is_alive():
        logs = [p for p in (out / "runs" / ".tmp").glob("*/logs/world.msgpack") if p.stat().st_size > 0]
        pool = [c for c in me.children() if "spawn" in " ".join(c.cmdline())]
        if logs and pool:
            os.kill(pool[0].pid, signal.SIGKILL)
            killed = pool[0].pid
        else:
            th.join(0.05)
    assert killed is not None
    th.join(300.0)
    assert not th.is_alive() and result["code"] == 0
    assert "a pool process died" in log.getvalue()
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()


@pytest.mark.unit
@pytest.mark.parametrize("argv, msg", [
    (["--cluster", "local:0"], "worker count"),
    (["--cluster", "bogus"], "local:N or tcp://HOST:PORT"),
    (["--jobs", "0"], "jobs: must be an integer >= 1"),
    (["--seeds", "0"], "seeds: must be an integer >= 1"),
])
def test_bad_sweep_arguments_are_one_line_exit_2(tmp_path, capsys, argv, msg):
    from world.runtime.cli import main
    assert main(["sweep", str(EXPERIMENTS / "smoke.toml"), "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and msg in err, err
    assert not (tmp_path / "o" / "runs").exists() or not any((tmp_path / "o" / "runs").iterdir())


@pytest.mark.unit
@pytest.mark.slow
def test_a_second_sweep_on_the_same_folder_is_refused(tmp_path):
    from world.runtime.sweep import SweepBusy, _lock
    (tmp_path / "o").mkdir()
    held = _lock(tmp_path / "o")
    try:
        with pytest.raises(SweepBusy):
            run_sweep(write_exp(tmp_path, BASE), out=tmp_path / "o", runner=FakeRunner(), stream=io.StringIO())
    finally:
        held.close()
    assert run_sweep(write_exp(tmp_path, BASE), out=tmp_path / "o", runner=FakeRunner(), stream=io.StringIO()) == 0


@pytest.mark.unit
@pytest.mark.slow
def test_jobs_work_without_dask_and_cluster_says_what_is_missing(tmp_path, monkeypatch, capsys):
    import sys

    from world.runtime.cli import main
    monkeypatch.setitem(sys.modules, "distributed", None)          # import distributed -> ImportError
    assert run_sweep(write_exp(tmp_path, BASE), out=tmp_path / "a", jobs=2, runner=FakeRunner(),
                     stream=io.StringIO()) == 0
    assert main(["sweep", str(EXPERIMENTS / "smoke.toml"), "--out", str(tmp_path / "b"), "--cluster", "local:2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --cluster needs Dask distributed: pip install -e '.[cluster]'"


@pytest.mark.unit
@pytest.mark.skipif(not _dask_available(), reason="needs the [cluster] extra (dask distributed)")
def test_unreachable_scheduler_is_a_one_line_error(tmp_path):
    from world.runtime.cluster import ClusterUnavailable, DaskExecutor
    with pytest.raises(ClusterUnavailable) as ei:
        DaskExecutor("tcp://127.0.0.1:9", tmp_path, connect_timeout_s=1.0)
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in str(ei.value) and "\n" not in str(ei.value)


@pytest.mark.unit
def test_section_key_grid_axes_with_string_values(tmp_path):
    body = BASE.replace("loss_prob = [0.0, 0.3, 0.6]\ndelay_s = [0.0, 2.0]\n",
                        'delay_s = [0.0, 2.0]\nchannel.mac = ["tdma", "event"]\npeers.predictor = ["cv", "intent"]\n')
    exp = load_experiment(write_exp(tmp_path, body))
    assert exp.grid.axes() == {"delay_s": (0.0, 2.0), "channel.mac": ("tdma", "event"),
                               "peers.predictor": ("cv", "intent")}
    specs = plan(exp)
    assert len(specs) == 16
    s = next(s for s in specs if s.slug == "delay2_mac-event_predictor-intent-s1")
    assert s.scenario.channel.mac == "event" and s.scenario.peers.predictor == "intent"
    assert s.scenario.channel.delay_s == 2.0
    for bad, where in (('channel.macc = ["tdma"]', "grid.channel.macc"),
                       ('nope.mac = ["tdma"]', "grid.nope.mac"),
                       ('channel.mac = ["tdma", "tdma"]', "grid.channel.mac"),
                       ('channel.mac = ["aloha"]', "grid (loss0_mac-aloha)")):
        p = write_exp(tmp_path, BASE.replace("delay_s = [0.0, 2.0]\n", bad + "\n"), "bad.toml")
        with pytest.raises(ConfigError) as ei:
            plan(load_experiment(p))
        assert str(ei.value).startswith(f"{p}: {where}"), str(ei.value)


@pytest.mark.unit
@pytest.mark.slow
def test_comms_schemes_experiment_is_valid():
    exp = load_experiment(EXPERIMENTS / "comms_schemes.toml")
    specs = plan(exp)
    assert len(specs) == 160 and exp.info.mode == "inprocess"
    assert {s.scenario.clock.tick_s for s in specs} == {0.2}
    assert {(s.scenario.channel.mac, s.scenario.channel.modem, s.scenario.peers.predictor) for s in specs} == {
        (m, mo, p) for m in ("broadcast", "tdma", "poll", "event") for mo in ("fsk80", "psk1000")
        for p in ("cv", "intent")}
