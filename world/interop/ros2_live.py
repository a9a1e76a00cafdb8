"""The live ROS 2 view: the monitor stream republished on rmw_zenoh's key expressions.

A zenoh session in **client** mode towards the ROS 2 router (``rmw_zenohd`` or any zenohd; default
``tcp/localhost:7447``) declares one node (``/auvfleet``, node id 0) and, per vehicle, best-effort
publishers (each with its ``MP`` liveliness token, so ``ros2 topic list`` shows them):

- ``/auv_<id>/odom``           nav_msgs/msg/Odometry, the world's truth after every tick
- ``/auv_<id>/odom/estimate``  nav_msgs/msg/Odometry, the vehicle's estimate with its covariance
- ``/auv_<id>/peers``          geometry_msgs/msg/PoseArray, its beliefs of its peers
- ``/obstacles``               visualization_msgs/msg/MarkerArray, every few seconds

Payloads are CDR (rosbags), each sample carries rmw_zenoh's 33-byte attachment (sequence number,
wall-clock source timestamp in ns since the Unix epoch, GID); message headers carry simulated time
since the run's start. Formats: :mod:`world.interop.ros2_formats`. Puts are best effort with the
DROP congestion control on the republisher's own session: a slow or absent ROS 2 graph loses
samples, it never slows the fleet (the feed itself is the monitor stream's best-effort copy).
"""
from __future__ import annotations

import json
import math
import time

import zenoh

from vehicle.state import Z
from world.interop import ros2_formats as rf
from world.interop import ros_messages as rm

DEFAULT_ROUTER = "tcp/localhost:7447"
NODE = "auvfleet"
QOS = rf.qos_keyexpr(reliability="best_effort", depth=10)
REPEAT_NS = 5_000_000_000


class Ros2LiveError(RuntimeError):
    """The ROS 2 router cannot be reached; nothing was started."""


def client_config(endpoint: str, timeout_ms: int = 3000) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", json.dumps(timeout_ms))
    return conf


class Ros2LiveSink:
    def __init__(self, ids: list[int], *, domain: int = 0, router: str = DEFAULT_ROUTER,
                 clock=time.time_ns, timeout_ms: int = 3000) -> None:
        if int(domain) < 0 or int(domain) > 232:
            raise ValueError(f"ROS domain id must be 0..232, got {domain}")
        self.domain = int(domain)
        self.clock = clock
        try:
            self.session = zenoh.open(client_config(router, timeout_ms))
        except Exception as exc:
            raise Ros2LiveError(f"cannot reach the ROS 2 zenoh router at {router}: {exc}") from None
        self.session_id = str(self.session.info.zid())
        self.tokens = [self.session.liveliness().declare_token(
            rf.node_token(self.domain, self.session_id, 0, NODE))]
        self.pubs: dict[str, tuple] = {}       # topic -> (publisher, typename, gid, [seq])
        self.n_entities = 0
        self.polys: list = []
        self.last_obstacles = -REPEAT_NS
        self.sent = 0
        for vid in ids:
            self._publisher(f"/auv_{vid}/odom", rm.ODOM)
            self._publisher(f"/auv_{vid}/odom/estimate", rm.ODOM)
            self._publisher(f"/auv_{vid}/peers", rm.POSE_ARRAY)
        self._publisher("/obstacles", rm.MARKER_ARRAY)

    def _publisher(self, topic: str, typename: str):
        if topic in self.pubs:
            return self.pubs[topic]
        self.n_entities += 1
        eid = self.n_entities
        h = rm.typestore().hash_rihs01(typename)
        pub = self.session.declare_publisher(rf.topic_key(self.domain, topic, typename, h),
                                             congestion_control=zenoh.CongestionControl.DROP,
                                             reliability=zenoh.Reliability.BEST_EFFORT)
        self.tokens.append(self.session.liveliness().declare_token(
            rf.entity_token(self.domain, self.session_id, 0, eid, "MP", NODE, topic, typename, h, QOS)))
        entry = (pub, typename, rf.gid_for(self.session_id, 0, eid), [0])
        self.pubs[topic] = entry
        return entry

    def put(self, topic: str, msg) -> None:
        pub, typename, gid, seq = self.pubs[topic]
        seq[0] += 1
        pub.put(rm.cdr(msg, typename), attachment=rf.attachment(seq[0], self.clock(), gid))
        self.sent += 1

    # -- sink interface (world.interop.live_feed) --------------------------------------------------
    def truth(self, tn: int, vid: int, x) -> None:
        if f"/auv_{vid}/odom" not in self.pubs:
            for topic, typ in ((f"/auv_{vid}/odom", rm.ODOM), (f"/auv_{vid}/odom/estimate", rm.ODOM),
                               (f"/auv_{vid}/peers", rm.POSE_ARRAY)):
                self._publisher(topic, typ)
        self.put(f"/auv_{vid}/odom", rm.odometry(tn, vid, x))
        if self.polys and tn >= self.last_obstacles + REPEAT_NS:
            self.last_obstacles = tn
            self.put("/obstacles", rm.obstacle_markers(tn, self.polys))

    def estimate(self, tn: int, vid: int, xhat, pdiag, pxy, rows) -> None:
        if f"/auv_{vid}/odom/estimate" not in self.pubs or not all(math.isfinite(v) for v in xhat):
            return
        self.put(f"/auv_{vid}/odom/estimate", rm.odometry(tn, vid, xhat, pdiag=pdiag, pxy=pxy, child_suffix="_est"))
        self.put(f"/auv_{vid}/peers", rm.peer_poses(tn, rows, z=xhat[Z]))

    def obstacles(self, polys) -> None:
        self.polys = list(polys)

    def event(self, tn: int, level: str, name: str, message: str) -> None:
        pass      # no ROS 2 topic for run events (rosout is a node's own log)

    def close(self) -> None:
        for tok in self.tokens:
            try:
                tok.undeclare()
            except Exception:
                pass
        for pub, *_ in self.pubs.values():
            try:
                pub.undeclare()
            except Exception:
                pass
        self.session.close()
