"""``auvfleet export``: MCAP read back with the ``mcap`` reader (every message decoded with the schema
it names), the ROS 2 bag with rosbags' reader, the Parquet tables with pyarrow, all compared with
the run's own logs; an incomplete folder exports what was logged and says what is missing; an
existing output is refused without --force."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove", reason="the interop extra (foxglove-sdk) is not installed")
pytest.importorskip("mcap", reason="the interop extra (mcap) is not installed")
pytest.importorskip("rosbags", reason="the interop extra (rosbags) is not installed")
pytest.importorskip("pyarrow", reason="the interop extra (pyarrow) is not installed")

from viewer_util import short_scenario, step_records   # noqa: E402

from world.interop.records import quat_from_euler, read_run, t_ns   # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]
X, Y, Z, PHI, THETA, PSI = 6, 7, 8, 9, 10, 11


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    from config.scenario import load_scenario
    from world.runtime.inprocess import run_inprocess
    tmp = tmp_path_factory.mktemp("interop")
    scen = short_scenario(tmp / "short.toml", t_max_s=20.0, loss_prob=0.3)
    run_dir = tmp / "run"
    (run_dir / "logs").mkdir(parents=True)
    run_inprocess(load_scenario(scen), run_dir)
    return run_dir


@pytest.fixture(scope="module")
def exported(run, tmp_path_factory) -> Path:
    from world.runtime.cli import main
    out = tmp_path_factory.mktemp("out")
    assert main(["export", str(run), "--mcap", str(out / "run.mcap"), "--rosbag2", str(out / "bag"),
                 "--parquet", str(out / "pq")]) == 0
    return out


def _decoders():
    from mcap_protobuf.decoder import DecoderFactory
    return DecoderFactory()


def decode_all(path: Path):
    from mcap.reader import make_reader
    msgs = []
    factory = _decoders()
    cache: dict[int, object] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        total = summary.statistics.message_count
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema is not None, f"{channel.topic}: no schema"
            if schema.encoding == "protobuf":
                assert channel.message_encoding == "protobuf"
                dec = cache.get(channel.id)
                if dec is None:
                    dec = cache[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                assert dec is not None, f"{channel.topic}: schema {schema.name} does not decode"
                obj = dec(message.data)   # type: ignore[operator]
                assert obj.DESCRIPTOR.full_name == schema.name
            else:
                assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
                props = json.loads(schema.data)["properties"]
                obj = json.loads(message.data)
                assert set(obj) == set(props)
            msgs.append((channel.topic, schema.name, message.log_time, obj))
    return total, msgs


def test_mcap_every_message_decodes_with_its_schema_and_matches_the_logs(run, exported):
    from mcap.reader import make_reader
    with open(exported / "run.mcap", "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert "simulated ns since the run's start" in meta["auvfleet"]["time"]
    assert meta["auvfleet"]["vehicles"] == "0,1,2,3" and meta["auvfleet"]["missing"] == ""
    total, msgs = decode_all(exported / "run.mcap")
    assert total == len(msgs) > 0
    by_topic: dict[str, list] = {}
    for topic, schema, lt, obj in msgs:
        by_topic.setdefault(topic, []).append((schema, lt, obj))
    names = {t: {s for s, _, _ in v} for t, v in by_topic.items()}
    assert names["/tf"] == {"foxglove.FrameTransform"}
    for t in ("/vehicles", "/beliefs", "/frames", "/obstacles"):
        assert names[t] == {"foxglove.SceneUpdate"}
    assert names["/log"] == {"foxglove.Log"} and names["/metrics"] == {"auvfleet.Metrics"}
    assert names["/auv_0/path/true"] == {"foxglove.PosesInFrame"}

    steps = step_records(run)
    # every vehicle's true transform at every logged sample, exactly the logged pose; times in ns
    # since the run's start (the message's own timestamp equals its log time)
    seen = {vid: 0 for vid in steps}
    for _, lt, tf in by_topic["/tf"]:
        assert tf.timestamp.seconds * 1_000_000_000 + tf.timestamp.nanos == lt
        if tf.parent_frame_id != "world_ned" or tf.child_frame_id.endswith("_est"):
            continue
        vid = int(tf.child_frame_id.split("_")[1])
        rec = steps[vid][round(lt / 1e9, 6)]
        assert t_ns(rec["t"]) == lt
        x = rec["x"]
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == (x[X], x[Y], x[Z])
        q = quat_from_euler(x[PHI], x[THETA], x[PSI])
        assert (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w) == pytest.approx(q, abs=1e-12)
        seen[vid] += 1
    assert seen == {vid: len(s) for vid, s in steps.items()}
    static = [tf for _, _, tf in by_topic["/tf"] if tf.parent_frame_id == "map"]
    assert len(static) == 1 and static[0].child_frame_id == "world_ned"

    # vehicles: one entity at the true pose per sample, one at the estimate
    _, lt, upd = by_topic["/vehicles"][-1]
    ids = {e.id for e in upd.entities}
    assert any(i.endswith("_est") for i in ids)
    # frames in flight: one entity per rx record, living from send to arrival or decision
    from world.analysis.rundata import load_run
    logs = load_run(run)
    n_rx = sum(len(pl.by_kind.get("rx", [])) for pl in logs.vehicles.values())
    assert len(by_topic["/frames"]) == n_rx > 0
    for _, lt, upd in by_topic["/frames"]:
        (ent,) = upd.entities
        assert ent.lifetime.seconds * 1e9 + ent.lifetime.nanos > 0
    # beliefs: an ellipse per believed peer
    last = {}
    for _, lt, upd in by_topic["/beliefs"]:
        (ent,) = upd.entities
        last[ent.id] = (lt, ent)
    lt, ent = last["beliefs_of_0"]
    rec = steps[0][round(lt / 1e9, 6)]
    assert len(ent.lines) == len(rec["peers"]) > 0
    # obstacles once; paths end at each vehicle's last sample
    assert len(by_topic["/obstacles"]) == 1 and len(by_topic["/obstacles"][0][2].entities) == 2
    _, lt, path = by_topic["/auv_1/path/true"][-1]
    last1 = max(steps[1])
    assert lt == t_ns(last1)
    assert (path.poses[-1].position.x, path.poses[-1].position.y) == (steps[1][last1]["x"][X], steps[1][last1]["x"][Y])
    # scalars: the per-step JSON channel
    rr = read_run(run)
    assert [m for _, _, m in by_topic["/metrics"]] == [
        {"t": s["t_ns"] / 1e9, "formation_error": s["formation_error"], "aoi_s": s["aoi_s"],
         "delivered_ratio": s["delivered_ratio"], "frames_in_flight": s["frames_in_flight"]} for s in rr.scalars]
    assert max(s["frames_in_flight"] for s in rr.scalars) > 0
    assert len(by_topic["/log"]) == len(rr.events) >= 2


def test_rosbag_reads_back_with_rosbags_and_matches_the_logs(run, exported):
    from rosbags.rosbag2 import Reader

    from world.interop.ros_messages import typestore
    steps = step_records(run)
    ts = typestore()
    bag = exported / "bag"
    assert (bag / "metadata.yaml").exists() and list(bag.glob("*.mcap"))        # MCAP storage by default
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/auv_0/odom"] == types["/auv_0/odom/estimate"] == "nav_msgs/msg/Odometry"
        assert types["/auv_0/peers"] == "geometry_msgs/msg/PoseArray"
        assert types["/obstacles"] == "visualization_msgs/msg/MarkerArray"
        for conn, tn, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/obstacles":
                assert len(msg.markers) == 2 and all(len(m.points) > 3 for m in msg.markers)
                continue
            vid = int(conn.topic.split("/")[1].split("_")[1])
            rec = steps[vid][round(tn / 1e9, 6)]
            assert msg_stamp(msg) == tn
            if conn.topic.endswith("/odom"):
                p = msg.pose.pose.position
                assert (p.x, p.y, p.z) == tuple(rec["x"][i] for i in (X, Y, Z))
                assert msg.twist.twist.linear.x == rec["x"][0]
                assert not msg.pose.covariance.any()
            elif conn.topic.endswith("/estimate"):
                p = msg.pose.pose.position
                assert (p.x, p.y) == (rec["xhat"][X], rec["xhat"][Y])
                cov = msg.pose.covariance.reshape(6, 6)
                assert np.diag(cov).tolist() == [rec["Pdiag"][i] for i in (X, Y, Z, PHI, THETA, PSI)]
                assert cov[0, 1] == rec["Pxy"]
            else:
                assert [(q.position.x, q.position.y) for q in msg.poses] == [tuple(p) for p in rec["peer_pos"]]
    for vid, s in steps.items():
        for suffix in ("odom", "odom/estimate", "peers"):
            assert counts[f"/auv_{vid}/{suffix}"] == len(s)


def msg_stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_parquet_tables_and_load_run_to_pandas(run, exported):
    import pyarrow.parquet as pq

    from world.analysis.rundata import load_run
    logs = load_run(run)
    files = sorted(p.stem for p in (exported / "pq").glob("*.parquet"))
    assert files == logs.kinds() and {"step", "truth", "rx", "world_start"} <= set(files)
    step = pq.read_table(exported / "pq" / "step.parquet")
    assert str(step.schema.field("t_ns").type) == "int64"
    rows = [(vid, i, r) for vid, pl in sorted(logs.vehicles.items()) for i, r in enumerate(pl.by_kind["step"])]
    assert step.num_rows == len(rows)
    d = step.to_pydict()
    for k, (vid, i, r) in enumerate(rows):
        assert (d["vehicle_id"][k], d["seq"][k], d["t_ns"][k]) == (vid, i, t_ns(r["t"]))
        assert [d[f"x_{j}"][k] for j in range(12)] == r["x"]
        assert d["Pxy"][k] == r["Pxy"]
        assert d["peers"][k] == r["peers"]
    truth = pq.read_table(exported / "pq" / "truth.parquet").to_pydict()
    recs = logs.world.by_kind["truth"]
    assert len(truth["k"]) == sum(len(r["ids"]) for r in recs)
    assert truth["x_7"][:len(recs[0]["ids"])] == [x[Y] for x in recs[0]["x"]]
    rx = pq.read_table(exported / "pq" / "rx.parquet").to_pydict()
    assert "msg_seq" in rx and "seq" in rx
    df = logs.to_pandas("step")
    assert len(df) == len(rows) and df["x_6"].tolist() == [r["x"][X] for _, _, r in rows]
    with pytest.raises(KeyError, match="no 'nope' records"):
        logs.to_arrow("nope")


def test_to_polars(run):
    pytest.importorskip("polars", reason="polars is optional (pip install polars)")
    from world.analysis.rundata import load_run
    logs = load_run(run)
    df = logs.to_polars("step")
    assert df.height == sum(len(pl.by_kind["step"]) for pl in logs.vehicles.values())
    assert df["t_ns"].dtype.is_integer()


def test_an_incomplete_run_folder_exports_what_was_logged_and_says_what_is_missing(run, tmp_path, capsys):
    from world.runtime.cli import main
    cut = tmp_path / "cut"
    shutil.copytree(run, cut)
    log = cut / "logs" / "vehicle-2.msgpack"
    data = log.read_bytes()
    log.write_bytes(data[: len(data) // 2])            # a crash mid-record
    (cut / "logs" / "vehicle-3.msgpack").unlink()      # and a vehicle whose log is gone
    code = main(["export", str(cut), "--mcap", str(tmp_path / "c.mcap"), "--rosbag2", str(tmp_path / "bag"),
                 "--parquet", str(tmp_path / "pq")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "missing: logs/vehicle-2.msgpack: " in err and "truncated" in err
    assert "missing: logs/vehicle-3.msgpack: missing" in err
    rr = read_run(cut)
    n2 = len(rr.vehicles[2].t_ns)
    assert 0 < n2 < len(step_records(run)[2])
    _, msgs = decode_all(tmp_path / "c.mcap")
    tf2 = [m for t, _, _, m in msgs if t == "/tf" and m.child_frame_id == "auv_2"]
    assert len(tf2) == n2
    warnings = [m.message for t, _, _, m in msgs if t == "/log" and "incomplete run folder" in m.message]
    assert len(warnings) == len(rr.missing) >= 2
    assert (tmp_path / "pq" / "missing.txt").read_text().splitlines() == rr.missing
    assert (tmp_path / "bag" / "missing.txt").exists()


def test_existing_outputs_are_refused_unless_force(run, tmp_path, capsys):
    from world.runtime.cli import main
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep me")
    assert main(["export", str(run), "--mcap", str(out)]) == 2
    assert "exists (use --force" in capsys.readouterr().err
    assert out.read_bytes() == b"keep me"
    (tmp_path / "pq").mkdir()
    assert main(["export", str(run), "--parquet", str(tmp_path / "pq")]) == 2
    assert main(["export", str(run), "--mcap", str(out), "--force", "--dt", "1"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert main(["export", str(tmp_path), "--mcap", str(tmp_path / "y.mcap")]) == 2      # not a run folder
    assert main(["export", str(run)]) == 2                                               # nothing asked


@pytest.mark.filterwarnings("ignore:connect\\(\\) must be used:DeprecationWarning")
def test_view_foxglove_replays_a_recorded_run_over_websocket(run):
    """``auvfleet view RUN_DIR --foxglove``'s pieces: the recorded run replayed to the SDK's server; a
    Foxglove-protocol client gets every sample's true transform."""
    pytest.importorskip("websockets", reason="the interop extra (websockets) is not installed")
    from foxglove_util import FoxgloveClient

    from world.interop.foxglove_live import FoxgloveLiveSink
    from world.interop.live_feed import replay
    rr = read_run(run)
    sink = FoxgloveLiveSink(rr.ids, port=0)
    client = FoxgloveClient(sink.url, "/tf")
    try:
        import time
        deadline = time.monotonic() + 20
        while not sink.scene.tf.has_sinks():           # the client's subscription reached the server
            assert time.monotonic() < deadline
            client.done.wait(0.05)
        replay(rr, [sink], speed=0.0)
        n = sum(len(tr.t_ns) for tr in rr.vehicles.values())
        deadline = time.monotonic() + 20
        while sum(1 for _, m in client.messages if m.parent_frame_id == "world_ned"
                  and not m.child_frame_id.endswith("_est")) < n:
            assert time.monotonic() < deadline, f"{len(client.messages)} messages"
            client.done.wait(0.05)
    finally:
        client.close()
        sink.close()
    steps = step_records(run)
    for lt, tf in client.messages:
        if tf.parent_frame_id == "world_ned" and not tf.child_frame_id.endswith("_est"):
            x = steps[int(tf.child_frame_id.split("_")[1])][round(lt / 1e9, 6)]["x"]
            assert (tf.translation.x, tf.translation.y) == (x[X], x[Y])


def test_cli_wiring_of_the_live_views(run, tmp_path, capsys):
    from ros2_util import free_port

    from world.runtime.cli import main
    assert main(["view", str(run), "--foxglove", "--port", "0", "--replay-speed", "0", "--hold", "0"]) == 0
    err = capsys.readouterr().err
    assert re_search(r"Foxglove live view at ws://127\.0\.0\.1:\d+", err) and "replay done" in err
    port = free_port()
    code = main(["run", "sim1", "--inprocess", "--ros2", "--ros2-router", f"tcp/127.0.0.1:{port}",
                 "--out", str(tmp_path / "r"), "--quiet"])
    assert code == 2 and f"cannot reach the ROS 2 zenoh router at tcp/127.0.0.1:{port}" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()                 # refused before anything ran


def re_search(pattern: str, text: str):
    import re
    return re.search(pattern, text)
