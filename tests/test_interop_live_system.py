"""``auvfleet run --foxglove --ros2`` on a real fleet of processes over zenoh: a WebSocket client
speaking the Foxglove protocol subscribes to ``/tf`` and receives every vehicle's transforms (the
world's truth of the ticks), a ROS 2-style subscriber on a router this test starts receives the
odometry, and the observed run's trajectories equal an unobserved in-process run's."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("foxglove", reason="the interop extra (foxglove-sdk) is not installed")
pytest.importorskip("websockets", reason="the interop extra (websockets) is not installed")
pytest.importorskip("google.protobuf", reason="the interop extra (protobuf) is not installed")

from fleet_util import max_difference, trajectories   # noqa: E402
from foxglove_util import FoxgloveClient   # noqa: E402
from ros2_util import Recorder, TestRouter   # noqa: E402
from viewer_util import short_scenario   # noqa: E402

pytestmark = [pytest.mark.system, pytest.mark.slow,
              pytest.mark.filterwarnings("ignore:connect\\(\\) must be used:DeprecationWarning")]
X, Y, Z = 6, 7, 8


def test_foxglove_and_ros2_live_views_of_a_process_fleet(tmp_path):
    scen = short_scenario(tmp_path / "fx.toml", t_max_s=30.0, loss_prob=0.3, mode="realtime", time_warp=3.0)
    run_dir = tmp_path / "fx"
    router = TestRouter()
    ros = Recorder(router.endpoint, key="0/*/odom/*/*")
    root = str(Path(__file__).parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "world.runtime.cli", "run", str(scen), "--foxglove", "--port", "0",
                             "--ros2", "--ros2-router", router.endpoint, "--out", str(run_dir), "--quiet",
                             "--no-report"], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    lines: list[str] = []
    url: list[str] = []
    got = threading.Event()

    def read():
        for line in proc.stderr:   # type: ignore[union-attr]
            lines.append(line)
            m = re.search(r"Foxglove live view at (ws://127\.0\.0\.1:\d+)", line)
            if m and not url:
                url.append(m.group(1))
                got.set()
        got.set()
    threading.Thread(target=read, daemon=True).start()
    client = None
    try:
        assert got.wait(60.0) and url, "".join(lines)
        client = FoxgloveClient(url[0], "/tf", "/metrics")
        assert proc.wait(timeout=300) == 0, "".join(lines)
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)
        ros.close()
        router.close()
    from world.analysis.rundata import load_run
    truth = {}
    for r in load_run(run_dir).world.by_kind["truth"]:
        for vid, x in zip(r["ids"], r["x"]):
            truth[(int(vid), round(float(r["t"]) * 1e9))] = x
    per_vehicle: dict[str, int] = {}
    for log_time, tf in client.messages:
        if tf.parent_frame_id != "world_ned" or tf.child_frame_id.endswith("_est"):
            continue
        vid = int(tf.child_frame_id.split("_")[1])
        x = truth[(vid, log_time)]                                  # a transform per tick of the world's truth
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == (x[X], x[Y], x[Z])
        per_vehicle[tf.child_frame_id] = per_vehicle.get(tf.child_frame_id, 0) + 1
    ticks = len(load_run(run_dir).world.by_kind["truth"])
    print(f"{ticks} ticks; Foxglove /tf true transforms received per vehicle: {per_vehicle}")
    assert set(per_vehicle) == {"auv_0", "auv_1", "auv_2", "auv_3"}, "".join(lines)
    assert min(per_vehicle.values()) >= 0.5 * ticks                 # best effort: most ticks arrive
    # the per-tick scalars: the fleet-mean formation error of the report's metrics at that tick
    from world.analysis.metrics import analyze
    fs = analyze(run_dir).metrics["formation"]["series"]
    mean = {round(t * 1e9): v for t, v in zip(fs["t"], fs["mean"])}
    scalars = [(lt, m) for topic, lt, m in client.other if topic == "/metrics"]
    assert len(scalars) >= 0.5 * ticks
    for lt, m in scalars:
        assert m["formation_error"] == pytest.approx(mean[lt], rel=1e-9, abs=1e-12)
    assert any(m["aoi_s"] is not None for _, m in scalars)
    print(f"Foxglove /metrics received: {len(scalars)} of {ticks}")
    # the ROS 2 view: odometry samples on rmw_zenoh's keys with the world's truth
    from world.interop import ros2_formats as rf
    from world.interop.ros_messages import ODOM, typestore
    odom = [(k, p, a) for k, p, a in ros.samples if "/odom/nav_msgs" in k]
    assert len(odom) >= 0.5 * 4 * ticks
    print(f"ROS 2 odometry samples received: {len(odom)} of {4 * ticks}")
    for key, payload, att in odom[:50]:
        rf.parse_attachment(att)
        m = typestore().deserialize_cdr(payload, ODOM)
        vid = int(key.split("/")[1].split("_")[1])
        x = truth[(vid, m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)]
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == (x[X], x[Y])
    # observed or not, the same run
    from config.scenario import load_scenario
    from world.runtime.inprocess import run_inprocess
    ref = tmp_path / "ref"
    (ref / "logs").mkdir(parents=True)
    run_inprocess(load_scenario(scen), ref)
    assert max_difference(trajectories(run_dir), trajectories(ref)) == 0.0
