"""The viewer's data, page, live feed and video, without a browser (tests/test_viewer_browser.py
drives the page in chromium)."""
from __future__ import annotations

import json
import math
import re
import shutil

import numpy as np
import pytest
from viewer_util import IPSI, IX, IY, make_run, step_records

from comms.runlog import LogWriter, vehicle_log_path
from world.analysis.rundata import load_run
from world.analysis.view.data import build_view, frames_from_logs
from world.analysis.view.live import LiveServer, LogTail, ViewFeed
from world.analysis.view.page import render_page


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("viewer"))


def _page_doc(html: str) -> dict:
    m = re.search(r'<script id="view-data" type="application/json">(.*?)</script>', html, re.DOTALL)
    assert m, "no data block"
    return json.loads(m.group(1))


@pytest.mark.integration
def test_run_writes_view_beside_report(run_dir):
    html = (run_dir / "view.html").read_text()
    assert (run_dir / "report.md").exists()
    assert "http://" not in html and "https://" not in html      # nothing fetched from a network
    assert "<script src" not in html and "<link" not in html     # self-contained
    doc = _page_doc(html)
    assert doc["meta"]["name"] == "sim1" and doc["meta"]["seed"] == 1
    assert doc["meta"]["channel"]["loss_prob"] == 0.3


@pytest.mark.integration
def test_view_document_holds_the_logged_values(run_dir):
    doc = build_view(run_dir)
    steps = step_records(run_dir)
    assert [s["t"] for s in doc["samples"]] == [float(k) for k in range(len(doc["samples"]))]  # dt = 1 s
    checked = 0
    for smp in doc["samples"]:
        for vid, recs in steps.items():
            rec = recs[round(smp["t"], 6)]
            row = smp["v"][str(vid)]
            assert row[0] == pytest.approx(rec["x"][IX], abs=1e-3)
            assert row[1] == pytest.approx(rec["x"][IY], abs=1e-3)
            assert row[2] == pytest.approx(rec["x"][IPSI], abs=1e-4)
            assert row[3] == pytest.approx(rec["xhat"][IX], abs=1e-3)
            assert row[6] == pytest.approx(rec["Pdiag"][IX], abs=1e-4)
            assert row[7] == pytest.approx(rec["Pxy"], abs=1e-4)
            peers = smp["p"][str(vid)]
            assert [p[0] for p in peers] == rec["peers"]
            for p, pos, cov in zip(peers, rec["peer_pos"], rec["peer_cov"]):
                assert p[1:3] == pytest.approx(pos, abs=1e-3)
                assert p[3:6] == pytest.approx(cov, abs=1e-4)
            checked += 1
    assert checked >= 4 * 35
    logs = load_run(run_dir)
    rx = [r for pl in logs.vehicles.values() for r in pl.by_kind.get("rx", [])]
    assert len(doc["frames"]) == len(rx) > 0
    assert {f[4] for f in doc["frames"]} == {r["reason"] for r in rx}
    assert sum(f[5] for f in doc["frames"]) == sum(bool(r["delivered"]) for r in rx)
    lost = [f for f in doc["frames"] if not f[5]]
    assert lost, "the lossy channel lost nothing"
    for f in doc["frames"]:
        assert f[1] >= f[0]
        assert all(v is not None and math.isfinite(v) for v in f[6:10])


@pytest.mark.integration
def test_any_new_drop_reason_is_kept(run_dir, tmp_path):
    """Reasons are read generically: a medium's 'half_duplex' (t_arrive inf) becomes a lost frame that
    ends after the propagation time."""
    d = tmp_path / "copy"
    shutil.copytree(run_dir, d)
    with LogWriter(vehicle_log_path(d, 1)) as w:
        w.write("rx", t=10.0, sender=0, seq=99, t_send=9.0, delivered=False, t_arrive=math.inf,
                reason="half_duplex")
    logs = load_run(d)
    from world.analysis.metrics import vehicle_series
    frames = frames_from_logs(logs, vehicle_series(logs), 1500.0)
    f = [f for f in frames if f[4] == "half_duplex"]
    assert len(f) == 1 and f[0][5] == 0 and f[0][2:4] == [0, 1]
    dist = math.hypot(f[0][8] - f[0][6], f[0][9] - f[0][7])
    assert f[0][1] - f[0][0] == pytest.approx(dist / 1500.0, abs=2e-3)


@pytest.mark.unit
def test_page_data_cannot_close_its_script():
    doc = {"meta": {"name": "</script><script>alert(1)</script>", "ids": []}, "samples": [], "frames": [],
           "obstacles": []}
    html = render_page(doc)
    assert html.count("</script>") == 2          # the data block's and the code's, nothing injected
    assert _page_doc(html)["meta"]["name"] == doc["meta"]["name"]


@pytest.mark.unit
def test_build_view_rejects_bad_dt(tmp_path):
    with pytest.raises(ValueError, match="dt"):
        build_view(tmp_path, dt=0.0)


@pytest.mark.unit
def test_view_command_refuses_a_non_run_folder(tmp_path, capsys):
    from world.runtime.cli import main
    assert main(["view", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err


@pytest.mark.unit
def test_live_server_listens_on_loopback_only():
    srv = LiveServer({"name": "x", "ids": []}, port=0)
    try:
        assert srv.httpd.server_address[0] == "127.0.0.1"
        assert srv.url.startswith("http://127.0.0.1:")
    finally:
        srv.httpd.server_close()


@pytest.mark.integration
def test_live_feed_rebuilds_the_replay_document(run_dir):
    """The log tail fed record by record gives the replay's samples and frames."""
    events = []
    feed = ViewFeed(lambda e, d: events.append((e, d)))
    tail = LogTail(run_dir, feed)
    assert tail.poll_once() > 0
    feed.finish("completed")
    doc = build_view(run_dir)
    merged: dict[float, dict] = {}
    for e, d in events:
        if e == "sample":
            s = merged.setdefault(d["t"], {"t": d["t"], "v": {}, "p": {}})
            s["v"].update(d["v"])
            s["p"].update(d["p"])
    assert [merged[t] for t in sorted(merged)] == doc["samples"]
    frames = sorted((d for e, d in events if e == "frame"), key=lambda f: (f[0], f[2], f[3]))
    assert frames == doc["frames"]
    assert events[-1][0] == "end" and events[-1][1]["status"] == "completed"
    obst = [d for e, d in events if e == "obstacles"]
    assert obst and obst[0] == doc["obstacles"]


@pytest.mark.integration
@pytest.mark.slow
def test_gif_from_the_same_document(run_dir, tmp_path):
    from PIL import Image

    from world.analysis.view.video import write_video
    out = write_video(run_dir, tmp_path / "run.gif", fmt="gif", fps=2, speed=10.0, width_px=480)
    im = Image.open(out)
    t_last = build_view(run_dir)["samples"][-1]["t"]
    assert im.n_frames == int(t_last // 5.0) + 1          # one frame per 10 / 2 simulated seconds
    im.seek(im.n_frames - 1)
    px = np.asarray(im.convert("RGB"))
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 20   # drawn, not blank


@pytest.mark.integration
@pytest.mark.slow
def test_mp4_needs_only_registry_packages(run_dir, tmp_path):
    from world.analysis.view.video import ffmpeg_path, write_video
    if ffmpeg_path() is None:
        pytest.skip("no ffmpeg: pip install 'auvfleet[video]' (imageio-ffmpeg)")
    out = write_video(run_dir, tmp_path / "run.mp4", fmt="mp4", fps=2, speed=20.0, width_px=480)
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and out.stat().st_size > 1000


@pytest.mark.unit
def test_monitor_feed_joins_truth_and_vehicle_records():
    """The documented monitor schema (ARCHITECTURE.md, monitor key space) -> view events."""
    from world.analysis.view.live import MonitorFeed
    events = []
    feed = MonitorFeed(lambda e, d: events.append((e, d)))
    x0 = [0.0] * 12
    x0[IX], x0[IY], x0[IPSI] = 10.0, 20.0, 0.5
    feed.record({"v": 1, "kind": "info", "run_id": "r", "ids": [0, 1], "waypoint": [600.0, 15.0],
                 "arrival_radius": 90.0, "f": 30.0,
                 "obstacles": [{"kind": "circle", "center": [100.0, 0.0], "radius": 10.0}]})
    feed.record({"v": 1, "kind": "info", "run_id": "r", "ids": [0, 1], "waypoint": [600.0, 15.0],
                 "arrival_radius": 90.0, "f": 30.0,
                 "obstacles": [{"kind": "circle", "center": [100.0, 0.0], "radius": 10.0}]})   # repeated: no event
    veh = {"v": 1, "kind": "vehicle", "vehicle": 0, "k": 3, "t": 4.0, "xhat": [1.0] * 12,
           "P_diag": [0.25] * 12, "P_xy": [0.25, 0.01, 0.01, 0.25],
           "peers": [{"id": 1, "pos": [5.0, 6.0], "var": 2.0, "age": 1.5}], "rx": 10, "rx_delivered": 7}
    feed.record(veh)
    assert not [e for e, _ in events if e == "sample"]          # waits for the truth of tick 3
    feed.record({"v": 1, "kind": "truth", "k": 3, "t": 4.0, "ids": [0, 1], "x": [x0, x0]})
    feed.record({"v": 1, "kind": "vehicle", "vehicle": 1, "k": "three"})   # dropped, no crash
    feed.record({"v": 1, "kind": "status", "event": "end", "status": "completed", "reason": "time limit"})
    kinds = [e for e, _ in events]
    assert kinds[:2] == ["meta", "obstacles"] and kinds[-1] == "end"
    (smp,) = [d for e, d in events if e == "sample"]
    assert smp["t"] == 4.0
    row = smp["v"]["0"]
    assert row[:3] == [10.0, 20.0, 0.5] and row[3] == 1.0 and row[7] == 0.01
    assert smp["p"]["0"] == [[1, 5.0, 6.0, 1.0, 0.0, 1.0, 1.5]]
    assert events[-1][1]["delivered_ratio"] == pytest.approx(0.7)


@pytest.mark.unit
def test_video_ellipse_matches_the_covariance():
    from world.analysis.view.video import ellipse_params
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = rng.normal(size=(2, 2))
        C = A @ A.T + 1e-3 * np.eye(2)
        a, b, ang = ellipse_params(C[0, 0], C[0, 1], C[1, 1], sigmas=2.0)
        lam, vec = np.linalg.eigh(C)
        assert [a, b] == pytest.approx([2 * np.sqrt(lam[1]), 2 * np.sqrt(lam[0])], rel=1e-9)
        major = np.array([np.cos(ang), np.sin(ang)])
        assert abs(abs(major @ vec[:, 1]) - 1.0) < 1e-9


@pytest.mark.integration
def test_view_of_a_killed_run_without_world_log(run_dir, tmp_path, capsys):
    """A vehicle log cut mid-record and no world log: the replay is still written, up to the cut."""
    from world.runtime.cli import main
    d = tmp_path / "killed"
    shutil.copytree(run_dir, d)
    (d / "logs" / "world.msgpack").unlink()
    (d / "view.html").unlink()
    p = vehicle_log_path(d, 2)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2 + 7])
    assert main(["view", str(d), "--out", str(tmp_path / "k.html")]) == 0
    doc = _page_doc((tmp_path / "k.html").read_text())
    last2 = max(s["t"] for s in doc["samples"] if "2" in s["v"])
    assert 0 < last2 < doc["samples"][-1]["t"]
    assert "replay written" in capsys.readouterr().err


@pytest.mark.unit
def test_browser_tests_say_why_they_skip(monkeypatch):
    import browser_util
    monkeypatch.setenv("AUVFLEET_CHROMIUM", "/nonexistent/chromium")
    monkeypatch.delenv("AUVFLEET_CHROMEDRIVER", raising=False)
    _, _, reason = browser_util.find_browser()
    assert "chromium" in reason and "make browser" in reason


@pytest.mark.unit
def test_live_port_taken_is_a_one_line_error(tmp_path, capsys):
    import socket
    from world.runtime.cli import main
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code = main(["run", "sim1", "--live", "--port", str(port), "--inprocess", "--out", str(tmp_path / "r")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("error: cannot serve the live view on 127.0.0.1:") and str(port) in err
    assert not any((tmp_path / "r" / "logs").glob("*.msgpack"))      # nothing ran
