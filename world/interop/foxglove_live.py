"""The live Foxglove view: foxglove-sdk's WebSocket server (``foxglove.start_server``) on a
loopback port, fed by :mod:`world.interop.live_feed` with the topics of
:mod:`world.interop.foxglove_scene` (open "Foxglove WebSocket" ``ws://127.0.0.1:PORT`` in the
Foxglove app): ``/tf``, ``/vehicles``, ``/beliefs``, ``/obstacles``, ``/log`` and ``/metrics``
(formation error and age of information per world tick; the recorded files also have the paths,
the frames in flight and the delivered ratio). The server runs on the SDK's own threads and drops the oldest message for a
slow client, so neither a client nor its absence slows the fleet.
"""
from __future__ import annotations

import math

from vehicle.state import PHI, PSI, THETA, X, Y, Z
from world.interop.records import quat_from_euler

LOOPBACK = "127.0.0.1"
REPEAT_NS = 5_000_000_000


class FoxgloveLiveError(RuntimeError):
    """The server cannot start (e.g. the port is taken)."""


def _pose(s):
    return (s[X], s[Y], s[Z]), quat_from_euler(s[PHI], s[THETA], s[PSI])


class FoxgloveLiveSink:
    def __init__(self, ids: list[int], *, port: int = 8765, host: str = LOOPBACK, name: str = "auvfleet") -> None:
        import foxglove

        from world.interop.foxglove_scene import FoxgloveScene
        self.ctx = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.ctx)
        except Exception as exc:
            raise FoxgloveLiveError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        self.port = self.server.port
        self.url = f"ws://{host}:{self.port}"
        self.scene = FoxgloveScene(self.ctx, ids)
        self.scene.log_static(0)
        self.depth: dict[int, float] = {}
        self.polys: list = []
        self.last_static = 0      # ns: the map frame and the obstacles are re-sent every REPEAT_NS for late clients

    def truth(self, tn: int, vid: int, x) -> None:
        if not all(math.isfinite(v) for v in (x[X], x[Y])):
            return
        if tn >= self.last_static + REPEAT_NS:
            self.last_static = tn
            self.scene.log_static(tn)
            self.scene.log_obstacles(tn, self.polys)
        pos, q = _pose([0.0 if not math.isfinite(v) else v for v in x])
        self.depth[vid] = pos[2]
        self.scene.log_transform(tn, vid, pos, q)
        self.scene.log_vehicle(tn, vid, pos, q)

    def estimate(self, tn: int, vid: int, xhat, pdiag, pxy, rows) -> None:
        if all(math.isfinite(v) for v in xhat):
            pos, q = _pose(xhat)
            self.scene.log_transform(tn, vid, pos, q, estimate=True)
        self.scene.log_beliefs(tn, vid, rows, z=self.depth.get(vid, 0.0))

    def scalars(self, tn: int, values: dict) -> None:
        self.scene.log_scalars(tn, values)

    def obstacles(self, polys) -> None:
        self.polys = list(polys)
        self.scene.log_obstacles(0, polys)

    def event(self, tn: int, level: str, name: str, message: str) -> None:
        self.scene.log_event(tn, level, name, message)

    def close(self) -> None:
        self.server.stop()
