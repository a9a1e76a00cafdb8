"""``auvfleet export RUN_DIR --rosbag2 DIR``: a run folder as a ROS 2 bag, written by rosbags
(no ROS install needed), MCAP storage by default (``storage="sqlite3"`` for the older plugin).

Topics (messages of :mod:`world.interop.ros_messages`, times = simulated ns since the run's start):

- ``/auv_<id>/odom``            nav_msgs/msg/Odometry, the true state, every logged sample
- ``/auv_<id>/odom/estimate``   nav_msgs/msg/Odometry, the estimate with its covariance
- ``/auv_<id>/peers``           geometry_msgs/msg/PoseArray, its beliefs of its peers
- ``/obstacles``                visualization_msgs/msg/MarkerArray, once at t = 0
"""
from __future__ import annotations

from pathlib import Path

from world.interop import ros_messages as rm
from world.interop.parquet_export import prepare_out
from vehicle.state import Z
from world.interop.records import RunRecords


def topics(vid: int) -> dict[str, str]:
    return {"odom": f"/auv_{vid}/odom", "estimate": f"/auv_{vid}/odom/estimate", "peers": f"/auv_{vid}/peers"}


def write_rosbag(records: RunRecords, out_dir: Path, *, force: bool = False, storage: str = "mcap") -> dict:
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}.get(storage)
    if plugin is None:
        raise ValueError(f"storage must be mcap or sqlite3, got {storage!r}")
    out_dir = Path(out_dir)
    prepare_out(out_dir, force)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    ts = rm.typestore()
    counts: dict[str, int] = {}
    with Writer(out_dir, version=9, storage_plugin=plugin) as w:
        conns = {"/obstacles": w.add_connection("/obstacles", rm.MARKER_ARRAY, typestore=ts)}
        for vid in records.vehicles:
            tp = topics(vid)
            conns[tp["odom"]] = w.add_connection(tp["odom"], rm.ODOM, typestore=ts)
            conns[tp["estimate"]] = w.add_connection(tp["estimate"], rm.ODOM, typestore=ts)
            conns[tp["peers"]] = w.add_connection(tp["peers"], rm.POSE_ARRAY, typestore=ts)

        def put(topic: str, tn: int, msg, typ: str) -> None:
            w.write(conns[topic], int(tn), rm.cdr(msg, typ))
            counts[topic] = counts.get(topic, 0) + 1

        put("/obstacles", 0, rm.obstacle_markers(0, records.obstacles), rm.MARKER_ARRAY)
        for vid, tr in records.vehicles.items():
            tp = topics(vid)
            for i, tn in enumerate(tr.t_ns):
                put(tp["odom"], tn, rm.odometry(int(tn), vid, tr.x[i]), rm.ODOM)
                put(tp["estimate"], tn, rm.odometry(int(tn), vid, tr.xhat[i], pdiag=tr.Pdiag[i], pxy=tr.Pxy[i],
                                                    child_suffix="_est"), rm.ODOM)
                put(tp["peers"], tn, rm.peer_poses(int(tn), tr.peers[i], z=float(tr.x[i][Z])), rm.POSE_ARRAY)
    if records.missing:
        (out_dir / "missing.txt").write_text("\n".join(records.missing) + "\n")
    return {"topics": counts, "missing": list(records.missing)}
