"""`auvfleet run SCENARIO --live`: the live page in chromium while a real multi-process fleet runs
(paced real time, so the run lasts long enough to watch), checked like the replay; and the watched
run's trajectories equal an unobserved run's."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from browser_util import chrome, console_errors, wait_until
from fleet_util import max_difference, trajectories
from test_viewer_browser import assert_drawing, check_ghosts, check_vehicles, set_slider
from viewer_util import short_scenario, step_records

pytestmark = [pytest.mark.system, pytest.mark.browser]


def _start_live(scen: Path, run_dir: Path, source: str = "logs"):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parents[1]), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "world.runtime.cli", "run", str(scen), "--live", "--port", "0",
                             "--out", str(run_dir), "--quiet", "--no-report", "--live-source", source],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    url: list[str] = []
    got = threading.Event()
    lines: list[str] = []

    def read():
        for line in proc.stderr:   # type: ignore[union-attr]
            lines.append(line)
            m = re.search(r"live view at (http://127\.0\.0\.1:\d+/)", line)
            if m and not url:
                url.append(m.group(1))
                got.set()
        got.set()
    threading.Thread(target=read, daemon=True).start()
    assert got.wait(60.0) and url, "".join(lines)
    return proc, url[0], lines


def test_live_page_follows_the_running_fleet_from_its_logs(tmp_path):
    # 30 s simulated at 3x real time: about 10 s of fleet to watch
    scen = short_scenario(tmp_path / "live.toml", t_max_s=30.0, loss_prob=0.3, mode="realtime", time_warp=3.0)
    run_dir = tmp_path / "live"
    driver = chrome()
    proc = None
    try:
        proc, url, lines = _start_live(scen, run_dir, source="logs")
        driver.get(url)
        wait_until(driver, "window.viewer && window.viewer.state().n >= 4", 60.0)
        assert proc.poll() is None, "the run ended before the page showed it"   # watched *during* the run
        st = driver.execute_script("return window.viewer.state()")
        assert not st["ended"]
        assert driver.execute_script("return window.viewer.meta().live") is True
        # the slider on what has arrived so far: the vehicles at their logged positions
        # (at the live edge a sample fills as each vehicle's record arrives: take one that is whole)
        k = st["n"] - 3
        wait_until(driver, f"Object.keys(window.viewer.sample({k}).v).length === 4", 30.0)
        set_slider(driver, k)
        t = driver.execute_script("return window.viewer.state().t")
        steps = step_records(run_dir)                 # the logs on disk hold (at least) that time
        drawn = driver.execute_script("return window.viewer.drawn()")
        assert check_vehicles(drawn, steps, t) == 4
        assert check_ghosts(drawn, steps[0][round(t, 6)], 0) >= 1     # vehicle 0 is selected
        assert_drawing(driver, "live.png")
        assert proc.poll() is None                    # all of the above while the fleet runs
        wait_until(driver, "window.viewer.state().ended", 120.0)
        assert proc.wait(timeout=60) == 0, "".join(lines)
        assert console_errors(driver) == []
        steps = step_records(run_dir)
        n = driver.execute_script("return window.viewer.state().n")
        assert n == 30
        for k in (3, n - 1):
            set_slider(driver, k)
            t = driver.execute_script("return window.viewer.state().t")
            drawn = driver.execute_script("return window.viewer.drawn()")
            assert check_vehicles(drawn, steps, t) == 4
            check_ghosts(drawn, steps[0][round(t, 6)], 0)
        frames = driver.execute_script("return window.viewer.state().frames")
        from world.analysis.rundata import load_run
        n_rx = sum(len(pl.by_kind.get("rx", [])) for pl in load_run(run_dir).vehicles.values())
        assert frames == n_rx > 0
    finally:
        driver.quit()
        if proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=30)
    # the watched run equals an unobserved one (in-process lockstep == zenoh run, bit for bit)
    from config.scenario import load_scenario
    from world.runtime.inprocess import run_inprocess
    ref = tmp_path / "ref"
    (ref / "logs").mkdir(parents=True)
    run_inprocess(load_scenario(scen), ref)
    assert max_difference(trajectories(run_dir), trajectories(ref)) == 0.0


def test_live_page_from_the_monitor_key_space(tmp_path):
    """The default live source of a process fleet: a best-effort zenoh subscriber on monitor/**; the
    vehicles are drawn at the world's truth of each tick, frames come too, and the run equals an
    unobserved one."""
    scen = short_scenario(tmp_path / "mon.toml", t_max_s=30.0, loss_prob=0.3, mode="realtime", time_warp=3.0)
    run_dir = tmp_path / "mon"
    driver = chrome()
    proc = None
    try:
        proc, url, lines = _start_live(scen, run_dir, source="auto")      # a process fleet: monitor
        driver.get(url)
        wait_until(driver, "window.viewer && window.viewer.state().n >= 4", 60.0)
        assert proc.poll() is None, "the run ended before the page showed it"
        wait_until(driver, "window.viewer.state().ended", 120.0)
        assert proc.wait(timeout=60) == 0, "".join(lines)
        assert console_errors(driver) == []
        steps = step_records(run_dir)
        n = driver.execute_script("return window.viewer.state().n")
        assert n >= 20                                   # best effort: most ticks arrive
        checked = 0
        for k in range(n):
            smp = driver.execute_script("return window.viewer.sample(arguments[0])", k)
            if len(smp["v"]) < 4:
                continue
            set_slider(driver, k)
            drawn = driver.execute_script("return window.viewer.drawn()")
            checked += check_vehicles(drawn, steps, drawn["t"], estimate=False)
        assert checked >= 4 * 20
        # frames: the monitor's copies of the rx records (best effort: at most all of them)
        from world.analysis.rundata import load_run
        rx = [r for pl in load_run(run_dir).vehicles.values() for r in pl.by_kind.get("rx", [])]
        frames = driver.execute_script("return window.viewer.state().frames")
        assert 0.8 * len(rx) <= frames <= len(rx)
        assert console_errors(driver) == []
    finally:
        driver.quit()
        if proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=30)
    from config.scenario import load_scenario
    from world.runtime.inprocess import run_inprocess
    ref = tmp_path / "ref"
    (ref / "logs").mkdir(parents=True)
    run_inprocess(load_scenario(scen), ref)
    assert max_difference(trajectories(run_dir), trajectories(ref)) == 0.0
