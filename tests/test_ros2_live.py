"""The live ROS 2 republisher (world/interop/ros2_live.py) against a zenoh router this test starts:
samples on rmw_zenoh's key expressions with the 33-byte attachment, CDR that rosbags decodes to the
monitor record's values, the node and publisher liveliness tokens; and with a real ROS 2 install,
``ros2 topic list`` / ``ros2 topic echo``."""
from __future__ import annotations

import os
import shutil
import subprocess
import time

import pytest

pytest.importorskip("rosbags", reason="the interop extra (rosbags) is not installed")

from ros2_util import Recorder, TestRouter, free_port   # noqa: E402

from world.interop import ros2_formats as rf   # noqa: E402
from world.interop import ros_messages as rm   # noqa: E402
from world.interop.live_feed import LiveRecords   # noqa: E402
from world.interop.ros2_live import QOS, Ros2LiveError, Ros2LiveSink   # noqa: E402

pytestmark = pytest.mark.integration

X12 = [1.4, 0.0, 0.0, 0.0, 0.0, 0.01, 12.0, -3.0, 5.0, 0.0, 0.0, 0.3]


def truth_rec(k: int) -> dict:
    return {"v": 1, "kind": "truth", "k": k, "t": 0.5 * (k + 1), "ids": [0, 1],
            "x": [X12, [v + 1.0 for v in X12]]}


def vehicle_rec(k: int) -> dict:
    return {"v": 1, "kind": "vehicle", "vehicle": 1, "k": k, "t": 0.5 * (k + 1),
            "xhat": [v + 0.5 for v in X12], "P_diag": [0.01 * (i + 1) for i in range(12)],
            "P_xy": [0.07, 0.02, 0.02, 0.08],
            "peers": [{"id": 0, "pos": [12.2, -2.9], "var": 0.3, "age": 1.0, "cov": [0.1, 0.0, 0.2]}]}


@pytest.fixture()
def graph():
    router = TestRouter()
    rec = Recorder(router.endpoint)
    yield router, rec
    rec.close()
    router.close()


@pytest.mark.slow
def test_republished_samples_tokens_and_cdr(graph):
    router, rec = graph
    t_wall = time.time_ns()
    sink = Ros2LiveSink([0, 1], domain=0, router=router.endpoint)
    feed = LiveRecords([sink])
    feed.record({"v": 1, "kind": "info", "obstacles": [{"kind": "circle", "center": [50.0, 0.0], "radius": 5.0}]})
    odom_key = rf.topic_key(0, "/auv_0/odom", rm.ODOM, rm.typestore().hash_rihs01(rm.ODOM))
    k = 0
    # the subscription reaches the publisher's session through the router: publish until it arrives
    deadline = time.monotonic() + 20.0
    while not rec.wait_for(lambda s: any(key == odom_key for key, _, _ in s), 0.2):
        assert time.monotonic() < deadline, "no sample reached the subscriber"
        feed.record(truth_rec(k))
        feed.record(vehicle_rec(k))
        k += 1
    feed.record(truth_rec(k))
    feed.record(vehicle_rec(k))
    assert rec.wait_for(lambda s: sum(key.startswith("0/auv_1/peers/") for key, _, _ in s) >= 1, 10.0)
    ts = rm.typestore()
    seqs: dict[str, list[int]] = {}
    gids: dict[str, bytes] = {}
    for key, payload, att in list(rec.samples):
        assert att is not None and len(att) == 33, key
        seq, stamp, gid = rf.parse_attachment(att)
        assert t_wall <= stamp <= time.time_ns()
        seqs.setdefault(key, []).append(seq)
        assert gids.setdefault(key, gid) == gid
        assert payload[:4] == b"\x00\x01\x00\x00"
        typ = {"Odometry_": rm.ODOM, "PoseArray_": rm.POSE_ARRAY, "MarkerArray_": rm.MARKER_ARRAY}[
            key.split("::")[-1].split("/")[0]]
        assert key.endswith("/" + ts.hash_rihs01(typ))
        msg = ts.deserialize_cdr(payload, typ)
        if key == odom_key:
            p = msg.pose.pose.position
            assert (p.x, p.y, p.z) == (12.0, -3.0, 5.0) and msg.child_frame_id == "auv_0"
            assert msg.twist.twist.linear.x == 1.4
        elif key.startswith("0/auv_1/odom/estimate/"):
            assert msg.pose.pose.position.x == 12.0 + 0.5
            cov = msg.pose.covariance.reshape(6, 6)
            assert cov[0, 0] == pytest.approx(0.07) and cov[0, 1] == pytest.approx(0.02)
        elif key.startswith("0/auv_1/peers/"):
            assert [(q.position.x, q.position.y) for q in msg.poses] == [(12.2, -2.9)]
        elif key.startswith("0/obstacles/"):
            assert len(msg.markers) == 1 and len(msg.markers[0].points) > 10
    for key, s in seqs.items():
        assert s == sorted(s) and len(set(s)) == len(s), key          # one publisher, increasing
    assert len(set(gids.values())) == len(gids)                       # a GID per publisher
    assert {key.split("/")[1] for key in seqs} >= {"auv_0", "auv_1", "obstacles"}
    # the graph: one node token and an MP token per publisher, on the sink's session id
    tokens = rec.tokens()
    sid = sink.session_id
    assert rf.node_token(0, sid, 0, "auvfleet") in tokens
    h = ts.hash_rihs01(rm.ODOM)
    assert rf.entity_token(0, sid, 0, 1, "MP", "auvfleet", "/auv_0/odom", rm.ODOM, h, QOS) in tokens
    mp = [t for t in tokens if f"/{sid}/0/" in t and "/MP/" in t]
    assert len(mp) == 3 * 2 + 1 and all(t.endswith("/2::,10:,:,:,,") for t in mp)
    assert all("%auv_" in t or "%obstacles" in t for t in mp)
    sink.close()
    assert [t for t in rec.tokens() if f"/{sid}/" in t] == []         # tokens go with the session


def test_an_unreachable_router_is_a_clear_error():
    with pytest.raises(Ros2LiveError, match="cannot reach the ROS 2 zenoh router at tcp/127.0.0.1:"):
        Ros2LiveSink([0], router=f"tcp/127.0.0.1:{free_port()}", timeout_ms=200)
    with pytest.raises(ValueError):
        Ros2LiveSink([0], domain=-1)


@pytest.mark.system
@pytest.mark.slow
@pytest.mark.skipif(shutil.which("ros2") is None, reason="ros2 is not on PATH (no ROS 2 install with rmw_zenoh_cpp)")
def test_real_ros2_lists_and_echoes_the_topics(graph):
    router, _ = graph
    sink = Ros2LiveSink([0], domain=0, router=router.endpoint)
    feed = LiveRecords([sink])
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_zenoh_cpp", ROS_DOMAIN_ID="0",
               ZENOH_CONFIG_OVERRIDE=f'mode="client";connect/endpoints=["{router.endpoint}"]')
    echo = subprocess.Popen(["ros2", "topic", "echo", "--once", "/auv_0/odom", "nav_msgs/msg/Odometry"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        deadline = time.monotonic() + 60.0
        k = 0
        while echo.poll() is None:
            assert time.monotonic() < deadline, "ros2 topic echo received nothing"
            feed.record(truth_rec(k))
            k += 1
            time.sleep(0.1)      # a publishing rate for the external tool, not a wait for an event
        out = echo.stdout.read()   # type: ignore[union-attr]
        assert "x: 12.0" in out and "auv_0" in out, out
        listed = subprocess.run(["ros2", "topic", "list", "--no-daemon"], capture_output=True, text=True, env=env,
                                timeout=60)
        assert "/auv_0/odom" in listed.stdout.split()
    finally:
        if echo.poll() is None:
            echo.kill()
        sink.close()
