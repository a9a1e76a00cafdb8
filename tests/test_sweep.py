"""Sweeps: experiment validation, grid expansion, resume logic, CSV aggregation, summary plots.

Unit tests inject a fake runner that writes a synthetic run folder (tests/test_metrics.make_run)
whose formation error is a known function of the swept loss probability; one system test runs the
smoke experiment as real multi-process fleets.
"""
from __future__ import annotations

import csv
import io
import json
import math
import threading
from pathlib import Path

import numpy as np
import pytest
from test_metrics import make_run

from config.schema import ConfigError
from world.runtime.sweep import (
    grid_points,
    interval,
    load_experiment,
    plan,
    run_sweep,
    slug_of,
)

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


def test_sweep_runs_resumes_and_aggregates(tmp_path):
    exp = write_exp(tmp_path, BASE)
    out = tmp_path / "out"
    fake = FakeRunner(fail={(0.6, 2.0, 2)})
    err = io.StringIO()
    assert run_sweep(exp, out=out, jobs=2, runner=fake, stream=err) == 1     # one run failed
    assert len(fake.calls) == 12
    assert {c[4] for c in fake.calls} == {60.0} and {c[2] for c in fake.calls} == {0.0}
    log = err.getvalue()
    assert "12/12 runs done (0 skipped, 1 failed)" in log and "ETA" in log

    rows = read_csv(out / "results.csv")
    assert len(rows) == 12
    assert list(rows[0])[:6] == ["loss_prob", "delay_s", "seed", "status", "run", "stop_reason"]
    for r in rows:
        if r["status"] == "completed":
            assert float(r["formation_error_final"]) == pytest.approx(10 * float(r["loss_prob"]) / 60, abs=1e-9)
            assert float(r["delivered_ratio"]) == pytest.approx(25 / 26)
            assert r["success"] in ("0", "1")
    assert [r["status"] for r in rows].count("failed") == 1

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

    # resume: only the failed run is redone; a stale partial folder is cleared first
    stale = out / "runs" / "loss0_delay2-s1"
    (stale / "metrics.json").unlink()
    (stale / "logs" / "junk.txt").write_text("stale")
    fake2 = FakeRunner()
    assert run_sweep(exp, out=out, jobs=2, runner=fake2, stream=io.StringIO()) == 0
    assert sorted((c[0], c[1], c[3]) for c in fake2.calls) == [(0.0, 2.0, 1), (0.6, 2.0, 2)]
    assert not (stale / "logs" / "junk.txt").exists()
    assert [r["status"] for r in read_csv(out / "results.csv")].count("completed") == 12

    fake3 = FakeRunner()
    assert run_sweep(exp, out=out, jobs=1, runner=fake3, stream=io.StringIO()) == 0
    assert fake3.calls == []


def test_runner_exception_is_a_failed_run_not_a_crash(tmp_path):
    exp = write_exp(tmp_path, BASE.replace("loss_prob = [0.0, 0.3, 0.6]", "loss_prob = [0.0]")
                    .replace("seeds = [1, 2]", "seeds = [1]"))

    def boom(scenario, run_dir):
        raise RuntimeError("no router")
    out = tmp_path / "out"
    assert run_sweep(exp, out=out, jobs=1, runner=boom, stream=io.StringIO()) == 1
    m = json.loads((out / "runs" / "loss0_delay0-s1" / "metrics.json").read_text())
    assert m["status"] == "failed" and "no router" in (m["run"]["error"] or "")


def test_intervals():
    m, lo, hi, n = interval([1.0, 2.0, 3.0])
    assert (m, n) == (2.0, 3) and hi - m == pytest.approx(4.302652729911275 * 1.0 / math.sqrt(3))
    m, lo, hi, n = interval([1, 1, 0, 1], binary=True)
    assert m == 0.75 and 0.0 < lo < 0.75 < hi <= 1.0
    assert interval([None, float("nan")])[3] == 0
    assert interval([5.0]) == (5.0, 5.0, 5.0, 1)


def test_shipped_experiments_are_valid():
    ld = load_experiment(EXPERIMENTS / "loss_delay.toml")
    assert ld.info.mode == "processes" and ld.info.seeds == (1, 2, 3, 4, 5)
    assert ld.grid.axes() == {"loss_prob": (0.0, 0.3, 0.6, 0.9), "delay_s": (0.0, 2.0, 8.0)}
    assert len(plan(ld)) == 60
    smoke = plan(load_experiment(EXPERIMENTS / "smoke.toml"))
    assert len(smoke) == 2 and all(s.scenario.world.t_max_s <= 60 for s in smoke)


@pytest.mark.system
def test_smoke_sweep_with_real_fleets(tmp_path):
    out = tmp_path / "smoke"
    assert run_sweep(EXPERIMENTS / "smoke.toml", out=out, jobs=2, stream=io.StringIO()) == 0
    rows = read_csv(out / "results.csv")
    assert len(rows) == 2 and all(r["status"] == "completed" for r in rows)
    by_loss = {float(r["loss_prob"]): r for r in rows}
    assert float(by_loss[0.0]["delivered_ratio"]) == 1.0
    assert float(by_loss[0.5]["delivered_ratio"]) < 0.9
    for r in rows:
        assert float(r["t_end_s"]) == pytest.approx(30.0) and int(r["n_alive_end"]) == 4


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
def test_comms_schemes_experiment_is_valid():
    exp = load_experiment(EXPERIMENTS / "comms_schemes.toml")
    specs = plan(exp)
    assert len(specs) == 160 and exp.info.mode == "inprocess"
    assert {s.scenario.clock.tick_s for s in specs} == {0.2}
    assert {(s.scenario.channel.mac, s.scenario.channel.modem, s.scenario.peers.predictor) for s in specs} == {
        (m, mo, p) for m in ("broadcast", "tdma", "poll", "event") for mo in ("fsk80", "psk1000")
        for p in ("cv", "intent")}
