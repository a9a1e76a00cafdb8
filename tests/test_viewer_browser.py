"""The replay page in a real (headless) chromium: renders without console errors, the slider puts the
vehicles at their logged positions, the selected vehicle's ghosts are its logged peer beliefs, the
page's time series equal the Python ones, playing advances time, and the screenshot is a drawing."""
from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest
from browser_util import chrome, console_errors, wait_until
from viewer_util import IPSI, IX, IY, make_run, step_records

from world.analysis.view.data import build_view

pytestmark = [pytest.mark.integration, pytest.mark.browser]
SHOTS = Path(os.environ.get("AUVFLEET_SHOTS", "/tmp/auvfleet-shots"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("viewer-browser"))


@pytest.fixture(scope="module")
def page(run_dir):
    driver = chrome()
    try:
        driver.get((run_dir / "view.html").resolve().as_uri())
        wait_until(driver, "window.viewer && window.viewer.state().n > 0")
        yield driver
    finally:
        driver.quit()


def set_slider(driver, k: int) -> None:
    """Move the page's own slider element (its input handler does the rest)."""
    driver.execute_script("const s = document.getElementById('slider'); s.value = arguments[0];"
                          "s.dispatchEvent(new Event('input', {bubbles: true}));", k)


def check_vehicles(drawn: dict, steps: dict, t: float, estimate: bool = True) -> int:
    n = 0
    for vid, recs in steps.items():
        rec = recs.get(round(t, 6))
        if rec is None:
            continue
        v = drawn["vehicles"][str(vid)]
        assert v["x"] == pytest.approx(rec["x"][IX], abs=1e-3), (vid, t)
        assert v["y"] == pytest.approx(rec["x"][IY], abs=1e-3), (vid, t)
        assert v["psi"] == pytest.approx(rec["x"][IPSI], abs=1e-4), (vid, t)
        if estimate:
            assert v["xh"] == pytest.approx(rec["xhat"][IX], abs=1e-3), (vid, t)
        n += 1
    return n


def check_ghosts(drawn: dict, rec: dict, observer: int) -> int:
    ghosts = sorted(drawn["ghosts"], key=lambda g: g["peer"])
    assert [g["peer"] for g in ghosts] == rec["peers"]
    for g, pos, cov in zip(ghosts, rec["peer_pos"], rec["peer_cov"]):
        assert g["observer"] == observer
        assert [g["x"], g["y"]] == pytest.approx(pos, abs=1e-3)
        assert [g["cxx"], g["cxy"], g["cyy"]] == pytest.approx(cov, abs=1e-4)
        # the drawn 2-sigma ellipse: semi-axes 2 sqrt(eigenvalues), major axis along the eigenvector
        lam, vec = np.linalg.eigh(np.array([[cov[0], cov[1]], [cov[1], cov[2]]]))
        ell = g["ellipse"]
        assert [ell["a"], ell["b"]] == pytest.approx([2 * np.sqrt(lam[1]), 2 * np.sqrt(lam[0])], rel=2e-3, abs=1e-3)
        if lam[1] - lam[0] > 1e-3 * lam[1]:
            major = np.array([np.cos(ell["ang"]), np.sin(ell["ang"])])    # (north, east)
            assert abs(abs(major @ vec[:, 1]) - 1.0) < 1e-3
    # four lattice vertices per ghost, one marked as the one it steers to
    assert len(drawn["vertices"]) == 4 * len(ghosts)
    if ghosts:
        assert sum(1 for v in drawn["vertices"] if v.get("target")) == 1
    return len(ghosts)


def assert_drawing(driver, name: str) -> None:
    """Screenshot (saved to $AUVFLEET_SHOTS/name): the map canvas is a drawing, not blank, and each
    vehicle's colour is painted where the page says it drew that vehicle."""
    from PIL import Image
    png = driver.get_screenshot_as_png()
    SHOTS.mkdir(parents=True, exist_ok=True)
    (SHOTS / name).write_bytes(png)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    r = driver.find_element("id", "map").rect
    crop = img[int(r["y"]):int(r["y"] + r["height"]), int(r["x"]):int(r["x"] + r["width"])]
    assert crop.size and len(np.unique(crop.reshape(-1, 3), axis=0)) > 50     # not blank
    drawn = driver.execute_script("return window.viewer.drawn()")
    meta = driver.execute_script("return window.viewer.meta()")
    assert drawn["vehicles"]
    for vid, v in drawn["vehicles"].items():
        i = [str(x) for x in meta["ids"]].index(vid)
        want = np.array([int(meta["style"]["palette"][i][j:j + 2], 16) for j in (1, 3, 5)])
        px, py = round(v["px"]), round(v["py"])
        patch = crop[max(py - 4, 0):py + 5, max(px - 4, 0):px + 5].reshape(-1, 3).astype(int)
        assert np.min(np.abs(patch - want).sum(axis=1)) < 60, (vid, want, patch[:3])


def test_page_renders_without_console_errors(page, run_dir):
    assert console_errors(page) == []
    st = page.execute_script("return window.viewer.state()")
    assert st["n"] == len(build_view(run_dir)["samples"])
    assert page.find_element("id", "title").text == "sim1"
    assert "loss_prob=0.3" in page.find_element("id", "chan").text


def test_slider_moves_vehicles_to_logged_positions(page, run_dir):
    steps = step_records(run_dir)
    n = page.execute_script("return window.viewer.state().n")
    checked = 0
    for k in (0, 1, n // 3, n // 2, n - 1):
        set_slider(page, k)
        st = page.execute_script("return window.viewer.state()")
        assert st["k"] == k
        drawn = page.execute_script("return window.viewer.drawn()")
        assert drawn["t"] == st["t"] and drawn["cursor_t"] == st["t"]   # series cursor follows
        checked += check_vehicles(drawn, steps, st["t"])
    assert checked == 5 * len(steps)
    # the step buttons
    set_slider(page, 5)
    page.find_element("id", "fwd").click()
    assert page.execute_script("return window.viewer.state().k") == 6
    page.find_element("id", "back").click()
    page.find_element("id", "back").click()
    assert page.execute_script("return window.viewer.state().k") == 4
    assert console_errors(page) == []


def test_selected_vehicles_ghosts_are_its_logged_beliefs(page, run_dir):
    from selenium.webdriver.support.ui import Select
    steps = step_records(run_dir)
    n = page.execute_script("return window.viewer.state().n")
    total = 0
    for observer in (2, 0):
        Select(page.find_element("id", "sel")).select_by_value(str(observer))
        for k in (n // 4, n - 2):
            set_slider(page, k)
            t = page.execute_script("return window.viewer.state().t")
            total += check_ghosts(page.execute_script("return window.viewer.drawn()"),
                                  steps[observer][round(t, 6)], observer)
    assert total >= 4 * 3          # every peer believed at those times
    assert console_errors(page) == []


def test_page_series_equal_the_python_series(page, run_dir):
    doc = build_view(run_dir)
    js = page.execute_script("return window.viewer.series()")
    assert js["t"] == doc["series"]["t"]
    for key in ("formation", "aoi", "delivered"):
        a = np.array([np.nan if v is None else v for v in js[key]], float)
        b = np.array([np.nan if v is None else v for v in doc["series"][key]], float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), key
        assert np.nanmax(np.abs(a - b)) < 2e-3, key


def test_play_advances_time(page):
    set_slider(page, 0)
    page.find_element("id", "play").click()
    wait_until(page, "window.viewer.state().k >= 3", 20.0)
    page.find_element("id", "play").click()
    st = page.execute_script("return window.viewer.state()")
    assert not st["playing"] and st["k"] >= 3
    assert console_errors(page) == []


def test_screenshot_is_a_drawing(page, run_dir):
    n = page.execute_script("return window.viewer.state().n")
    page.execute_script("window.viewer.select(0)")
    set_slider(page, int(n * 0.8))
    assert_drawing(page, "replay.png")


def test_a_lost_vehicle_is_marked_where_it_was_last_seen(run_dir, tmp_path):
    """A vehicle whose log ends early and that the world declared dead: a cross and 'lost' at its
    last logged position after its death, nothing before."""
    import shutil

    from comms.runlog import LogWriter
    from world.analysis.view import write_view
    d = tmp_path / "lost"
    shutil.copytree(run_dir, d)
    p = d / "logs" / "vehicle-3.msgpack"
    keep = [r for r in _records(p) if r.get("kind") != "step" or r["t"] <= 12.0]
    p.unlink()
    with LogWriter(p) as w:
        for r in keep:
            w.write(r.pop("kind"), **r)
    with LogWriter(d / "logs" / "world.msgpack") as w:
        w.write("death", vehicle=3, k=12, t=13.0, reason="liveliness lost")
    out = write_view(d)
    driver = chrome()
    try:
        driver.get(out.resolve().as_uri())
        wait_until(driver, "window.viewer && window.viewer.state().n > 0")
        driver.execute_script("window.viewer.setTime(10.0)")
        assert driver.execute_script("return window.viewer.drawn().lost") == []
        driver.execute_script("window.viewer.setTime(30.0)")
        drawn = driver.execute_script("return window.viewer.drawn()")
        assert drawn["lost"] == ["3"] and "3" not in drawn["vehicles"]
        assert console_errors(driver) == []
    finally:
        driver.quit()


def _records(path):
    from comms.runlog import read_records
    return read_records(path).records
