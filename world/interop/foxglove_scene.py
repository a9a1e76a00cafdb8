"""The Foxglove channels of a run and the messages on them (foxglove-sdk's well-known schemas).

One :class:`FoxgloveScene` is bound to one ``foxglove.Context``; whatever sink that context has
(an MCAP file, :mod:`world.interop.mcap_export`; the live WebSocket server,
:mod:`world.interop.foxglove_live`) receives the same topics:

==========================  =====================  ==============================================
topic                       schema                 content
==========================  =====================  ==============================================
``/tf``                     foxglove.FrameTransform ``map`` (ENU) -> ``world_ned`` once, then
                                                   ``world_ned`` -> ``auv_<id>`` (true pose) and
                                                   ``world_ned`` -> ``auv_<id>_est`` (estimate)
``/vehicles``               foxglove.SceneUpdate   a box per vehicle at its true pose, a
                                                   translucent one at its estimate, a label
``/beliefs``                foxglove.SceneUpdate   every vehicle's 2-sigma ellipses of its peers
``/frames``                 foxglove.SceneUpdate   each acoustic frame as a line sender ->
                                                   receiver for its time in flight (lifetime)
``/obstacles``              foxglove.SceneUpdate   obstacle outlines
``/auv_<id>/path/true``     foxglove.PosesInFrame  the true path so far
``/auv_<id>/path/estimate`` foxglove.PosesInFrame  the estimated path so far
``/log``                    foxglove.Log           deaths and run events
``/metrics``                JSON                   formation_error (units of f), aoi_s (mean age of
                                                   information), delivered_ratio and frames_in_flight
                                                   (channel use), on a 1 s grid
==========================  =====================  ==============================================

Positions are the logs' (north, east, down) metres in ``world_ned``; the static ``map`` ->
``world_ned`` transform turns them to the viewer's east-north-up, so set the 3-D panel's display
frame to ``map``. Message times are simulated ns since the run's start
(:mod:`world.interop.records`).
"""
from __future__ import annotations

import math

from world.interop.records import MAP_FRAME, NED_IN_ENU, WORLD_FRAME, vehicle_frame

METRICS_SCHEMA = {
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "simulated time, s"},
        "formation_error": {"type": ["number", "null"], "description": "fleet-mean formation error / f"},
        "aoi_s": {"type": ["number", "null"], "description": "mean age of information of the peer beliefs, s"},
        "delivered_ratio": {"type": ["number", "null"],
                            "description": "delivered / heard acoustic frames over the last window"},
        "frames_in_flight": {"type": ["integer", "null"], "description": "acoustic frames in the water now"},
    },
}
PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74),
           (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]
REASON_RGB = {"ok": (0.18, 0.62, 0.23), "loss": (0.84, 0.15, 0.16), "burst": (1.0, 0.5, 0.05),
              "range": (0.58, 0.4, 0.74), "collision": (0.9, 0.0, 0.49)}
HULL = (5.3, 0.8, 0.8)          # m, the NPS AUV II's length and diameter (box stand-in)


def _ts(t_ns: int):
    from foxglove.messages import Timestamp
    return Timestamp(int(t_ns) // 1_000_000_000, int(t_ns) % 1_000_000_000)


def _dur(ns: int):
    from foxglove.messages import Duration
    ns = max(int(ns), 0)
    return Duration(ns // 1_000_000_000, ns % 1_000_000_000)


def _color(rgb, a: float = 1.0):
    from foxglove.messages import Color
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _pose(pos, quat=(0.0, 0.0, 0.0, 1.0)):
    from foxglove.messages import Pose, Quaternion, Vector3
    return Pose(position=Vector3(x=pos[0], y=pos[1], z=pos[2]),
                orientation=Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3]))


def ellipse_points(cx: float, cy: float, cxx: float, cxy: float, cyy: float, z: float = 0.0,
                   n_sigma: float = 2.0, n: int = 32) -> list[tuple[float, float, float]]:
    """The n-sigma ellipse of a 2-D covariance as a closed polyline (empty if not positive)."""
    tr, det = cxx + cyy, cxx * cyy - cxy * cxy
    if not all(math.isfinite(v) for v in (cx, cy, cxx, cxy, cyy)) or tr <= 0 or det < 0:
        return []
    disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
    l1, l2 = tr / 2 + disc, max(tr / 2 - disc, 0.0)
    ang = 0.5 * math.atan2(2 * cxy, cxx - cyy)
    a, b = n_sigma * math.sqrt(l1), n_sigma * math.sqrt(l2)
    ca, sa = math.cos(ang), math.sin(ang)
    out = []
    for i in range(n + 1):
        th = 2 * math.pi * i / n
        ex, ey = a * math.cos(th), b * math.sin(th)
        out.append((cx + ca * ex - sa * ey, cy + sa * ex + ca * ey, z))
    return out


class FoxgloveScene:
    """The run's channels on one foxglove Context; ``log_*`` methods write one message each."""

    def __init__(self, context, ids: list[int]) -> None:
        import foxglove
        from foxglove.channels import FrameTransformChannel, LogChannel, PosesInFrameChannel, SceneUpdateChannel

        self.ctx = context
        self.tf = FrameTransformChannel("/tf", context=context)
        self.vehicles = SceneUpdateChannel("/vehicles", context=context)
        self.beliefs = SceneUpdateChannel("/beliefs", context=context)
        self.frames = SceneUpdateChannel("/frames", context=context)
        self.obstacles = SceneUpdateChannel("/obstacles", context=context)
        self.log = LogChannel("/log", context=context)
        import json
        self.metrics = foxglove.Channel("/metrics", message_encoding="json", context=context,
                                        schema=foxglove.Schema(name="auvfleet.Metrics", encoding="jsonschema",
                                                               data=json.dumps(METRICS_SCHEMA).encode()))
        self._paths: dict[tuple[int, str], object] = {}
        self._path_ch = PosesInFrameChannel
        self.ids = list(ids)
        self.n_frames = 0

    def color(self, vid: int):
        return PALETTE[self.ids.index(vid) % len(PALETTE)] if vid in self.ids else PALETTE[vid % len(PALETTE)]

    def log_static(self, t_ns: int = 0) -> None:
        from foxglove.messages import FrameTransform, Quaternion, Vector3
        q = NED_IN_ENU
        self.tf.log(FrameTransform(timestamp=_ts(t_ns), parent_frame_id=MAP_FRAME, child_frame_id=WORLD_FRAME,
                                   translation=Vector3(x=0.0, y=0.0, z=0.0),
                                   rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])), log_time=t_ns)

    def log_transform(self, t_ns: int, vid: int, pos, quat, estimate: bool = False) -> None:
        from foxglove.messages import FrameTransform, Quaternion, Vector3
        child = vehicle_frame(vid) + ("_est" if estimate else "")
        self.tf.log(FrameTransform(timestamp=_ts(t_ns), parent_frame_id=WORLD_FRAME, child_frame_id=child,
                                   translation=Vector3(x=pos[0], y=pos[1], z=pos[2]),
                                   rotation=Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3])),
                    log_time=t_ns)

    def log_vehicle(self, t_ns: int, vid: int, pos, quat, est_pos=None, est_quat=None) -> None:
        from foxglove.messages import CubePrimitive, SceneEntity, SceneUpdate, TextPrimitive, Vector3
        rgb = self.color(vid)
        size = Vector3(x=HULL[0], y=HULL[1], z=HULL[2])
        ents = [SceneEntity(timestamp=_ts(t_ns), frame_id=WORLD_FRAME, id=vehicle_frame(vid),
                            cubes=[CubePrimitive(pose=_pose(pos, quat), size=size, color=_color(rgb))],
                            texts=[TextPrimitive(pose=_pose((pos[0], pos[1], pos[2] - 2.0)), billboard=True,
                                                 font_size=14.0, scale_invariant=True, color=_color(rgb),
                                                 text=vehicle_frame(vid))])]
        if est_pos is not None and all(math.isfinite(v) for v in est_pos):
            ents.append(SceneEntity(timestamp=_ts(t_ns), frame_id=WORLD_FRAME, id=vehicle_frame(vid) + "_est",
                                    cubes=[CubePrimitive(pose=_pose(est_pos, est_quat or (0.0, 0.0, 0.0, 1.0)),
                                                         size=size, color=_color(rgb, 0.35))]))
        self.vehicles.log(SceneUpdate(entities=ents), log_time=t_ns)

    def log_beliefs(self, t_ns: int, vid: int, rows: list, z: float = 0.0) -> None:
        """``rows``: the viewer's ``[[peer, x, y, Cxx, Cxy, Cyy, age], ...]`` of observer ``vid``."""
        from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Point3, SceneEntity, SceneUpdate
        lines = []
        for row in rows:
            pid, px, py, cxx, cxy, cyy = row[:6]
            vals = [px, py, cxx, cxy, cyy]
            if any(v is None for v in vals):
                continue
            pts = ellipse_points(px, py, cxx, cxy, cyy, z)
            if pts:
                lines.append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.3,
                                           points=[Point3(x=p[0], y=p[1], z=p[2]) for p in pts],
                                           color=_color(self.color(int(pid)), 0.8)))
        self.beliefs.log(SceneUpdate(entities=[SceneEntity(timestamp=_ts(t_ns), frame_id=WORLD_FRAME,
                                                           id=f"beliefs_of_{vid}", lines=lines)]),
                         log_time=t_ns)

    def log_frame(self, row: list, z: float = 0.0) -> None:
        """One frame row ``[t_send, t_end, sender, receiver, reason, delivered, sx, sy, rx, ry]``."""
        from foxglove.messages import LinePrimitive, Point3, SceneEntity, SceneUpdate
        t_send, t_end, snd, rcv, reason = row[:5]
        if t_send is None or any(v is None for v in row[6:10]):
            return
        t0 = int(round(float(t_send) * 1e9))
        t1 = int(round(float(t_end if t_end is not None else t_send) * 1e9))
        rgb = REASON_RGB.get(str(reason), (0.3, 0.3, 0.3))
        line = LinePrimitive(thickness=0.4, color=_color(rgb, 0.9),
                             points=[Point3(x=row[6], y=row[7], z=z), Point3(x=row[8], y=row[9], z=z)])
        self.n_frames += 1
        ent = SceneEntity(timestamp=_ts(t0), frame_id=WORLD_FRAME, id=f"frame_{self.n_frames}",
                          lifetime=_dur(max(t1 - t0, 1)), lines=[line])
        self.frames.log(SceneUpdate(entities=[ent]), log_time=t0)

    def log_obstacles(self, t_ns: int, polys: list, z: float = 0.0) -> None:
        from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Point3, SceneEntity, SceneUpdate
        ents = [SceneEntity(timestamp=_ts(t_ns), frame_id=WORLD_FRAME, id=f"obstacle_{i}",
                            lines=[LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=0.5,
                                                 points=[Point3(x=p[0], y=p[1], z=z) for p in poly
                                                         if p[0] is not None and p[1] is not None],
                                                 color=_color((0.35, 0.35, 0.35)))])
                for i, poly in enumerate(polys)]
        self.obstacles.log(SceneUpdate(entities=ents), log_time=t_ns)

    def log_path(self, t_ns: int, vid: int, poses: list[tuple], estimate: bool = False) -> None:
        """``poses``: [(pos, quat), ...] of the path so far."""
        from foxglove.messages import PosesInFrame
        key = (vid, "estimate" if estimate else "true")
        ch = self._paths.get(key)
        if ch is None:
            ch = self._paths[key] = self._path_ch(f"/{vehicle_frame(vid)}/path/{key[1]}", context=self.ctx)
        ch.log(PosesInFrame(timestamp=_ts(t_ns), frame_id=WORLD_FRAME,  # type: ignore[attr-defined]
                            poses=[_pose(p, q) for p, q in poses]), log_time=t_ns)

    def log_event(self, t_ns: int, level: str, name: str, message: str) -> None:
        from foxglove.messages import Log, LogLevel
        lvl = {"info": LogLevel.Info, "warning": LogLevel.Warning, "error": LogLevel.Error}.get(level,
                                                                                             LogLevel.Unknown)
        self.log.log(Log(timestamp=_ts(t_ns), level=lvl, message=message, name=name), log_time=t_ns)

    def log_scalars(self, t_ns: int, values: dict) -> None:
        keys = ("formation_error", "aoi_s", "delivered_ratio", "frames_in_flight")
        self.metrics.log({"t": t_ns / 1e9, **{k: values.get(k) for k in keys}}, log_time=t_ns)
