"""ROS 2 messages of a run, built with rosbags' type store (no ROS install): shared by the bag
writer (:mod:`world.interop.rosbag_export`) and the live republisher (:mod:`world.interop.ros2_live`).

- ``nav_msgs/msg/Odometry``: a vehicle's pose in ``world_ned`` (x north, y east, z down; the
  body frame ``auv_<id>`` forward-right-down), its body velocities (u v w, p q r) as the twist.
  The estimate's pose covariance is the estimator's variance of (x, y, z, phi, theta, psi) on the
  diagonal plus its x-y covariance; the truth's covariance is zero.
- ``geometry_msgs/msg/PoseArray``: a vehicle's beliefs of its peers (positions, identity
  orientation), in the peers' order of the viewer's rows.
- ``visualization_msgs/msg/MarkerArray``: obstacle outlines as LINE_STRIP markers.
Times: ``builtin_interfaces/Time`` from simulated ns since the run's start.
"""
from __future__ import annotations

import math

import numpy as np

from vehicle.state import P, PHI, PSI, Q, R, THETA, U, V, W, X, Y, Z
from world.interop.records import WORLD_FRAME, quat_from_euler, vehicle_frame

STORE = "ROS2_JAZZY"
ODOM = "nav_msgs/msg/Odometry"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
COV_INDEX = (X, Y, Z, PHI, THETA, PSI)     # the pose covariance's row order (x y z roll pitch yaw)


_STORE = None


def typestore():
    global _STORE
    if _STORE is None:
        from rosbags.typesys import Stores, get_typestore
        _STORE = get_typestore(getattr(Stores, STORE))
    return _STORE


def T(name: str):
    return typestore().types[name]


def stamp(t_ns: int):
    return T("builtin_interfaces/msg/Time")(sec=int(t_ns) // 1_000_000_000, nanosec=int(t_ns) % 1_000_000_000)


def header(t_ns: int, frame: str = WORLD_FRAME):
    return T("std_msgs/msg/Header")(stamp=stamp(t_ns), frame_id=frame)


def _f(v) -> float:
    v = float(v)
    return v if math.isfinite(v) else float("nan")


def pose(pos, quat):
    return T("geometry_msgs/msg/Pose")(position=T("geometry_msgs/msg/Point")(x=_f(pos[0]), y=_f(pos[1]), z=_f(pos[2])),
                                       orientation=T("geometry_msgs/msg/Quaternion")(x=quat[0], y=quat[1], z=quat[2],
                                                                                     w=quat[3]))


def pose_covariance(pdiag, pxy) -> np.ndarray:
    cov = np.zeros((6, 6))
    for i, s in enumerate(COV_INDEX):
        cov[i, i] = _f(pdiag[s])
    if pxy is not None and math.isfinite(float(pxy)):
        cov[0, 1] = cov[1, 0] = float(pxy)
    return cov.reshape(36)


def odometry(t_ns: int, vid: int, state, *, pdiag=None, pxy=None, child_suffix: str = ""):
    """Odometry of a 12-state (u v w p q r x y z phi theta psi); ``pdiag``: the estimate's variances."""
    s = [_f(v) for v in state]
    q = quat_from_euler(s[PHI], s[THETA], s[PSI])
    cov = pose_covariance(pdiag, pxy) if pdiag is not None else np.zeros(36)
    vec = T("geometry_msgs/msg/Vector3")
    twist = T("geometry_msgs/msg/Twist")(linear=vec(x=s[U], y=s[V], z=s[W]), angular=vec(x=s[P], y=s[Q], z=s[R]))
    return T(ODOM)(header=header(t_ns), child_frame_id=vehicle_frame(vid) + child_suffix,
                   pose=T("geometry_msgs/msg/PoseWithCovariance")(pose=pose((s[X], s[Y], s[Z]), q), covariance=cov),
                   twist=T("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36)))


def planar_state(x: float, y: float, psi: float) -> list[float]:
    """A 12-state with only the planar pose set (what the live monitor rows carry)."""
    s = [0.0] * 12
    s[X], s[Y], s[PSI] = x, y, psi
    return s


def peer_poses(t_ns: int, rows: list, z: float = 0.0):
    """PoseArray of a vehicle's peer beliefs (viewer rows ``[peer, x, y, Cxx, Cxy, Cyy, age]``)."""
    poses = [pose((r[1], r[2], z), (0.0, 0.0, 0.0, 1.0)) for r in rows if r[1] is not None and r[2] is not None]
    return T(POSE_ARRAY)(header=header(t_ns), poses=poses)


def obstacle_markers(t_ns: int, polys: list):
    m = T("visualization_msgs/msg/Marker")
    color = T("std_msgs/msg/ColorRGBA")(r=0.35, g=0.35, b=0.35, a=1.0)
    pt = T("geometry_msgs/msg/Point")
    markers = []
    for i, poly in enumerate(polys):
        pts = [pt(x=float(p[0]), y=float(p[1]), z=0.0) for p in poly if p[0] is not None and p[1] is not None]
        if pts:
            pts.append(pts[0])
        markers.append(m(header=header(t_ns), ns="obstacles", id=i, type=m.LINE_STRIP, action=m.ADD,
                         pose=pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
                         scale=T("geometry_msgs/msg/Vector3")(x=0.5, y=0.0, z=0.0), color=color,
                         lifetime=T("builtin_interfaces/msg/Duration")(sec=0, nanosec=0), frame_locked=False,
                         points=pts, colors=[], texture_resource="",
                         texture=T("sensor_msgs/msg/CompressedImage")(header=header(t_ns), format="",
                                                                        data=np.zeros(0, np.uint8)),
                         uv_coordinates=[], text="", mesh_resource="",
                         mesh_file=T("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8)),
                         mesh_use_embedded_materials=False))
    return T(MARKER_ARRAY)(markers=markers)


def cdr(msg, typename: str) -> bytes:
    """The CDR bytes (with the 4-byte encapsulation header) of a message."""
    return bytes(typestore().serialize_cdr(msg, typename))
