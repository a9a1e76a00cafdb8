"""Live interop views (Foxglove WebSocket, ROS 2 over rmw_zenoh) fed while the fleet runs.

The input is what the HTML live view reads (:mod:`world.analysis.view.live`): the zenoh monitor
key space through :class:`~world.analysis.view.live.MonitorSource` (a process fleet; best effort,
its callback only enqueues, so the fleet never waits for a viewer) or the run folder's growing logs
through :class:`~world.analysis.view.live.LogTail` (any runner). :class:`LiveRecords` turns either
record stream into calls on *sinks*::

    sink.truth(t_ns, vid, x12)                                       true 12-state after a tick / sample
    sink.estimate(t_ns, vid, xhat12, pdiag12, pxy, peer_rows)        the estimate and the peer beliefs
    sink.obstacles(polys)                                            outline polygons (once)
    sink.event(t_ns, level, name, message)                           deaths, the end
    sink.scalars(t_ns, {"formation_error", "aoi_s"})                 per world tick (when ``f`` is given)
    sink.close()

A sink may leave out a method it has no use for. A sink that raises is dropped (counted in
``LiveRecords.errors``); the fleet goes on. ``formation_error`` is the fleet mean of
:func:`world.analysis.metrics.formation_errors` on the world's truth of the tick, ``aoi_s`` the mean
age of every vehicle's latest peer beliefs.
"""
from __future__ import annotations

import math
import threading
from pathlib import Path

from world.interop.records import t_ns


def _num(v) -> float:
    return math.nan if v is None else float(v)


class LiveRecords:
    """Monitor records (``record(rec)``) or log records (``record(source, rec)``) in, sink calls out."""

    def __init__(self, sinks: list, *, f: float | None = None) -> None:
        self.sinks = list(sinks)
        self.f = f
        self.ages: dict[int, list[float]] = {}
        self.last_tn = 0
        self.errors: list[str] = []
        self.obstacles_sent = False
        self.ended = False
        self.lock = threading.Lock()

    # -- the view feeds' interface (LogTail calls emit("meta", ...) once; ignored) -----------------
    def emit(self, event: str, data) -> None:
        pass

    def _call(self, name: str, *args) -> None:
        for s in list(self.sinks):
            fn = getattr(s, name, None)
            if fn is None:
                continue
            try:
                fn(*args)
            except Exception as exc:      # a broken viewer never stops the run
                self.errors.append(f"{type(s).__name__}.{name}: {exc}")
                self.sinks.remove(s)

    def _obstacles(self, dicts) -> None:
        if self.obstacles_sent or dicts is None:
            return
        from world.analysis.view.data import obstacle_polys
        self.obstacles_sent = True
        self._call("obstacles", obstacle_polys([{k: v for k, v in d.items() if k != "id"} for d in dicts]))

    def record(self, *args) -> None:
        with self.lock:
            try:
                if len(args) == 1:
                    self._monitor(args[0])
                else:
                    self._log(*args)
            except (KeyError, TypeError, ValueError, IndexError):
                return        # malformed: dropped (the monitor is best effort)

    def _monitor(self, rec: dict) -> None:
        kind = rec.get("kind")
        if kind == "info":
            self._obstacles(rec.get("obstacles"))
        elif kind == "truth":
            tn = t_ns(rec["t"])
            self.last_tn = max(self.last_tn, tn)
            for vid, x in zip(rec["ids"], rec["x"]):
                self._call("truth", tn, int(vid), [_num(v) for v in x])
            self._scalars(tn, rec)
        elif kind == "vehicle":
            est = self._estimate_from_monitor(rec)
            self._ages(est[1], est[5])
            self._call("estimate", *est)
        elif kind == "death":
            self._call("event", t_ns(rec.get("t") or 0.0), "error", "world",
                       f"vehicle {rec.get('vehicle')} died: {rec.get('reason')}")
        elif kind == "status" and rec.get("event") == "end":
            self._end(t_ns(rec.get("t") or 0.0), f"run end: {rec.get('status')} ({rec.get('reason')})")

    @staticmethod
    def _estimate_from_monitor(rec: dict):
        pxy = rec.get("P_xy")
        cross = pxy[1] if isinstance(pxy, (list, tuple)) and len(pxy) == 4 else pxy
        rows = []
        for p in rec.get("peers") or []:
            cov = p.get("cov")
            if cov is None:
                var = _num(p.get("var"))
                cov = (var / 2.0, 0.0, var / 2.0)
            rows.append([int(p["id"]), _num(p["pos"][0]), _num(p["pos"][1]), _num(cov[0]), _num(cov[1]),
                         _num(cov[2]), _num(p.get("age"))])
        return (t_ns(rec["t"]), int(rec["vehicle"]), [_num(v) for v in rec.get("xhat") or [None] * 12],
                [_num(v) for v in rec.get("P_diag") or [None] * 12], _num(cross), rows)

    def _log(self, source, rec: dict) -> None:
        kind = rec.get("kind")
        if source == "world":
            if kind == "world_start":
                self._obstacles(rec.get("obstacles"))
            elif kind == "truth":
                self._scalars(t_ns(rec["t"]), rec)
            elif kind == "death":
                self._call("event", t_ns(rec.get("t") or 0.0), "error", "world",
                           f"vehicle {rec.get('vehicle')} died: {rec.get('reason')}")
            elif kind == "world_end":
                self._end(t_ns(rec.get("t_end") or 0.0), f"world end: {rec.get('stop_reason')}")
            return
        if kind != "step":
            return
        from world.interop.records import peer_rows
        vid, tn = int(source), t_ns(rec["t"])
        self.last_tn = max(self.last_tn, tn)
        rows = peer_rows(rec)
        self._ages(vid, rows)
        self._call("truth", tn, vid, [_num(v) for v in rec["x"]])
        self._call("estimate", tn, vid, [_num(v) for v in rec.get("xhat") or [None] * 12],
                   [_num(v) for v in rec.get("Pdiag") or [None] * 12], _num(rec.get("Pxy")), rows)

    def _ages(self, vid: int, rows: list) -> None:
        self.ages[vid] = [float(r[6]) for r in rows if r[6] is not None and math.isfinite(float(r[6]))]

    def _scalars(self, tn: int, rec: dict) -> None:
        """The per-tick scalars from a world truth record (monitor or log: same fields)."""
        if not self.f:
            return
        import numpy as np

        from world.analysis.metrics import formation_errors
        xy = np.asarray([[_num(x[6]), _num(x[7])] for x in rec["x"]], float).reshape(1, -1, 2)
        fe = formation_errors(xy, self.f)[0] if xy.shape[1] else np.zeros(0)
        ok = fe[np.isfinite(fe)]
        ages = [a for v in self.ages.values() for a in v]
        self._call("scalars", tn, {"formation_error": float(ok.mean()) if len(ok) else None,
                                   "aoi_s": (sum(ages) / len(ages)) if ages else None})

    def _end(self, tn: int, message: str) -> None:
        if not self.ended:
            self.ended = True
            self._call("event", tn, "info", "world", message)

    def close(self) -> None:
        self._call("close")


def live_run(scenario, run_dir: Path, runner, sinks: list, *, source: str = "monitor") -> tuple[dict, LiveRecords]:
    """Run the fleet with ``runner(scenario, run_dir) -> record`` while feeding ``sinks``;
    ``source`` "monitor" (a process fleet) or "logs" (any runner)."""
    from world.analysis.view.live import LogTail, MonitorSource, _monitor_when_ready
    if source not in ("logs", "monitor"):
        raise ValueError(f"live source must be 'logs' or 'monitor', got {source!r}")
    feed = LiveRecords(sinks, f=float(scenario.guidance.f))
    if scenario.obstacles:
        feed._obstacles([ob.to_dict() for ob in scenario.obstacles])
    stop = threading.Event()
    monitor: list = []
    tail = None
    if source == "logs":
        tail = LogTail(run_dir, feed).start()   # type: ignore[arg-type]
    else:
        threading.Thread(target=_monitor_when_ready, args=(scenario, run_dir, feed, stop, monitor),
                         name="interop-monitor-connect", daemon=True).start()
    record: dict = {}
    try:
        record = runner(scenario, run_dir)
    finally:
        stop.set()
        if tail is not None:
            tail.stop()
        for m in monitor:
            if isinstance(m, MonitorSource):
                m.stop()
        feed._end(feed.last_tn, f"run end: {record.get('status') if record else 'interrupted'}")
        feed.close()
    return record, feed


def replay(records, sinks: list, *, speed: float = 0.0, stop: threading.Event | None = None) -> None:
    """Feed a recorded run (:func:`world.interop.records.read_run`) to ``sinks`` in time order;
    ``speed`` simulated s per wall s (0: as fast as possible)."""
    import time
    feed = LiveRecords(sinks)
    feed._call("obstacles", records.obstacles)
    items: list[tuple[int, int, int]] = []
    for vid, tr in records.vehicles.items():
        items += [(int(tn), vid, i) for i, tn in enumerate(tr.t_ns)]
    items.sort()
    timed = sorted([(e.t_ns, 0, ("event", e.t_ns, e.level, e.name, e.message)) for e in records.events]
                   + [(sc["t_ns"], 1, ("scalars", sc["t_ns"], sc)) for sc in records.scalars],
                   key=lambda item: (item[0], item[1]))
    t0 = time.monotonic()
    ei = 0
    for tn, vid, i in items:
        if stop is not None and stop.is_set():
            break
        if speed > 0:
            wait = tn / 1e9 / speed - (time.monotonic() - t0)
            if wait > 0:
                time.sleep(wait)
        while ei < len(timed) and timed[ei][0] <= tn:
            feed._call(*timed[ei][2])
            ei += 1
        tr = records.vehicles[vid]
        feed._call("truth", tn, vid, [float(v) for v in tr.x[i]])
        feed._call("estimate", tn, vid, [float(v) for v in tr.xhat[i]], [float(v) for v in tr.Pdiag[i]],
                   float(tr.Pxy[i]), tr.peers[i])
    for _, _, call in timed[ei:]:
        feed._call(*call)
