"""Live view: the replay page served on a loopback port and fed, while the fleet runs, over
Server-Sent Events.

Pieces (each usable alone):

- :class:`ViewFeed` turns process records into view events. Its input is the record schema of the
  run logs (``comms.runlog``): ``(source, record)`` with ``source`` ``"world"`` or a vehicle id and
  ``record`` a dict with a ``kind``; it uses ``step`` and ``rx`` of the vehicles and
  ``world_start`` / ``world_end`` of the world and ignores the rest. Its output is the view document
  of :mod:`world.analysis.view.data` piece by piece: ``("meta", {...})``, ``("obstacles", [...])``,
  ``("sample", {"t", "v": {id: row}, "p": {id: rows}})``, ``("frame", row)``, ``("end", {...})``.
- Sources: :class:`LogTail` reads the run folder's append-only logs as they grow (the process
  shells hand their records to the OS once per tick). It reads files only, so it cannot slow, stall
  or change the fleet: it is the default. :class:`MonitorSource` takes the same records from the
  zenoh monitor key space ``auvfleet/<run_id>/monitor/**`` (see ARCHITECTURE.md) through a
  best-effort subscriber whose callback only enqueues.
- :class:`LiveServer`: ``http.server`` on ``127.0.0.1`` only. ``GET /`` is the page (with
  ``meta.live = true``), ``GET /events`` the event stream; a client that connects late first gets
  every event so far, so the page always holds the whole run up to now.
"""
from __future__ import annotations

import json
import math
import queue
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import msgpack

from world.analysis.view.data import (
    IX,
    IY,
    STYLE,
    VIEW_SCHEMA,
    _r,
    _sound_speed,
    frame_end,
    obstacle_polys,
    peer_rows,
    sample_row,
)
from world.analysis.view.page import render_page

LOOPBACK = "127.0.0.1"


class LiveViewError(RuntimeError):
    """The live view cannot be served (e.g. the port is taken); nothing was started."""


def meta_for_scenario(scenario, *, run_id=None, mode=None, dt: float = 1.0, linger_s: float = 2.0) -> dict:
    """The page header and map facts of a scenario (what the replay reads from the run folder)."""
    try:
        from config.schema import resolve_dataclass
        channel = resolve_dataclass(scenario.channel)
    except Exception:
        channel = {}
    f = float(scenario.guidance.f)
    return {"schema": VIEW_SCHEMA, "name": scenario.run.name, "seed": scenario.seed, "run_id": run_id,
            "mode": mode, "status": "running", "stop_reason": None, "t_end": None, "f": f,
            "waypoint": [float(v) for v in scenario.mission.waypoint],
            "arrival_radius": float(scenario.world.arrival_radius_m or 3.0 * f),
            "sonar_range": float(scenario.world.sonar_range_m), "channel": channel,
            "ids": list(scenario.ids), "dt": dt, "linger_s": linger_s, "live": True,
            "delivered_ratio": None, "style": STYLE}


class ViewFeed:
    """Process records in, view events out (``emit(event, data)``); the decimation and frame rules
    are those of :func:`world.analysis.view.data.build_view`, so the live page ends up holding the
    same document as the replay (frames in arrival order instead of send order)."""

    def __init__(self, emit, *, dt: float = 1.0, sound_speed: float | None = None) -> None:
        self.emit = emit
        self.dt = dt
        self.sound_speed = sound_speed
        self.last_kept: dict[int, float] = {}
        self.track: dict[int, tuple[list, list, list]] = {}   # vid -> (t, x, y) of every sample
        self.pending: list[tuple[int, dict]] = []             # rx records waiting for the tracks
        self.n_frames = 0
        self.n_delivered = 0
        self.world_end: dict | None = None
        self.deaths: dict[str, dict] = {}

    def set_channel(self, channel: dict) -> None:
        self.sound_speed = _sound_speed(channel)

    def _pos(self, vid: int, t: float, final: bool):
        tr = self.track.get(vid)
        if not tr or not tr[0]:
            return None
        ts, xs, ys = tr
        if t > ts[-1] + 1e-9:
            return (xs[-1], ys[-1]) if final else None
        if t <= ts[0]:
            return xs[0], ys[0]
        import bisect
        i = bisect.bisect_left(ts, t - 1e-9)
        if abs(ts[i] - t) <= 1e-9:
            return xs[i], ys[i]
        w = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
        return xs[i - 1] + w * (xs[i] - xs[i - 1]), ys[i - 1] + w * (ys[i] - ys[i - 1])

    def _frame(self, rcv: int, r: dict, final: bool) -> bool:
        """Emit the frame of an rx record if both tracks cover it; False to retry later."""
        try:
            snd, t_send = int(r["sender"]), float(r["t_send"])
        except (KeyError, TypeError, ValueError):
            return True     # malformed: dropped
        s = self._pos(snd, t_send, final)
        q0 = self._pos(rcv, t_send, final)
        if s is None or q0 is None:
            return False
        t_end = frame_end(r, math.hypot(q0[0] - s[0], q0[1] - s[1]), self.sound_speed or 1500.0)
        q1 = self._pos(rcv, t_end, final)
        if q1 is None:
            return False
        self.n_frames += 1
        self.n_delivered += int(bool(r.get("delivered")))
        self.emit("frame", [_r(t_send), _r(t_end), snd, rcv, str(r.get("reason")), int(bool(r.get("delivered"))),
                            _r(s[0], 2), _r(s[1], 2), _r(q1[0], 2), _r(q1[1], 2)])
        return True

    def record(self, source, rec: dict) -> None:
        kind = rec.get("kind")
        if source == "world":
            if kind == "world_start" and rec.get("obstacles") is not None:
                self.emit("obstacles", obstacle_polys([{k: v for k, v in d.items() if k != "id"}
                                                       for d in rec["obstacles"]]))
            elif kind == "world_end":
                self.world_end = rec
            elif kind == "death" and rec.get("vehicle") is not None:
                self.deaths[str(rec["vehicle"])] = {"t": rec.get("t"), "reason": rec.get("reason")}
                self.emit("meta", {"deaths": dict(self.deaths)})
            return
        try:
            vid = int(source)
        except (TypeError, ValueError):
            return
        if kind == "step":
            try:
                t = float(rec["t"])
                x = rec["x"]
                tr = self.track.setdefault(vid, ([], [], []))
                tr[0].append(t)
                tr[1].append(float(x[IX]))
                tr[2].append(float(x[IY]))
                last = self.last_kept.get(vid)
                if last is None or t >= last + self.dt - 1e-6:
                    self.last_kept[vid] = t
                    pd = rec.get("Pdiag") or [math.nan] * 12
                    xh = rec.get("xhat") or [math.nan] * 12
                    self.emit("sample", {"t": round(t, 6), "v": {str(vid): sample_row(x, xh, pd, rec.get("Pxy"))},
                                         "p": {str(vid): peer_rows(rec)}})
            except (KeyError, TypeError, ValueError, IndexError):
                return
            self.retry()
        elif kind == "rx":
            if not self._frame(vid, rec, False):
                self.pending.append((vid, rec))

    def retry(self, final: bool = False) -> None:
        if self.pending:
            self.pending = [(v, r) for v, r in self.pending if not self._frame(v, r, final)]

    def finish(self, status: str | None = None) -> None:
        """The run is over: emit what waited for tracks, then ``end`` (the page stops listening)."""
        self.retry(final=True)
        rec = self.world_end or {}
        t_end = max((tr[0][-1] for tr in self.track.values() if tr[0]), default=None)
        self.emit("end", {"status": status or ("completed" if rec else "ended"),
                          "stop_reason": rec.get("stop_reason"), "t_end": t_end,
                          "delivered_ratio": (self.n_delivered / self.n_frames) if self.n_frames else None})


class LogTail:
    """Follows the run folder's logs (``logs/world.msgpack``, ``logs/vehicle-N.msgpack``) as they
    grow and hands every whole record to ``feed.record``. Only reads files."""

    def __init__(self, run_dir: Path, feed: ViewFeed, poll_s: float = 0.2) -> None:
        self.logs = Path(run_dir) / "logs"
        self.feed = feed
        self.poll_s = poll_s
        self.pos: dict[Path, int] = {}
        self.unpackers: dict[Path, msgpack.Unpacker] = {}
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None
        self.world_ended = False
        self.run_info_sent = False

    def poll_once(self) -> int:
        n = 0
        if not self.run_info_sent:
            try:
                rec = json.loads((self.logs.parent / "run.json").read_text())
                self.feed.emit("meta", {"run_id": rec.get("run_id"), "mode": rec.get("mode")})
                self.run_info_sent = True
            except (OSError, ValueError):
                pass
        files = sorted(self.logs.glob("vehicle-*.msgpack")) + sorted(self.logs.glob("world.msgpack"))
        for p in files:
            source = "world" if p.stem == "world" else p.stem.split("-", 1)[1]
            try:
                with open(p, "rb") as fh:
                    fh.seek(self.pos.get(p, 0))
                    data = fh.read()
            except OSError:
                continue
            if not data:
                continue
            self.pos[p] = self.pos.get(p, 0) + len(data)
            up = self.unpackers.setdefault(p, msgpack.Unpacker(raw=False, strict_map_key=False))
            up.feed(data)
            try:
                for rec in up:
                    if isinstance(rec, dict):
                        n += 1
                        if source == "world" and rec.get("kind") == "world_end":
                            self.world_ended = True
                        self.feed.record(source, rec)
            except (msgpack.FormatError, msgpack.StackError, ValueError):
                self.unpackers[p] = msgpack.Unpacker(raw=False, strict_map_key=False)   # damaged: skip it
        return n

    def _run(self) -> None:
        while not self._stop.is_set():
            self.poll_once()
            self._stop.wait(self.poll_s)
        self.poll_once()

    def start(self) -> LogTail:
        self.thread = threading.Thread(target=self._run, name="view-logtail", daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        """Read what is left, then stop (call after the fleet has ended)."""
        self._stop.set()
        if self.thread is not None:
            self.thread.join(timeout=10.0)


class MonitorFeed:
    """Monitor records (ARCHITECTURE.md, *monitor* key space) in, view events out.

    ``info`` gives the header and the map; ``truth`` (world, per tick) and ``vehicle`` (each
    vehicle shell, per tick) are joined on ``(vehicle, k)`` into one sample row (truth pose at the
    end of tick k + the estimate and covariance then) with that vehicle's peer beliefs; the
    ``frames`` of a vehicle record (its tick's ``rx`` log records) become frame rows, placed on the
    truth track of the ticks (interpolated); ``status`` with ``event = "end"`` ends the feed. A peer
    without ``cov`` [xx, xy, yy] gets a circle of its trace ``var``."""

    def __init__(self, emit, *, dt: float = 1.0) -> None:
        self.emit = emit
        self.dt = dt
        self.truth: dict[int, dict[int, tuple]] = {}        # k -> vid -> (t, x12)
        self.est: dict[int, dict[int, dict]] = {}           # k -> vid -> vehicle record
        self.last_kept: dict[int, float] = {}
        self.counts: dict[int, tuple[float, float]] = {}
        self.frames = ViewFeed(emit, dt=dt)                  # positions for optional frames
        self.ended = False
        self.info: tuple | None = None
        self.deaths: dict[str, dict] = {}

    def _join(self, k: int, vid: int) -> None:
        tr = self.truth.get(k, {}).get(vid)
        rec = self.est.get(k, {}).get(vid)
        if tr is None or rec is None:
            return
        t, x = tr
        self.truth[k].pop(vid, None)
        self.est[k].pop(vid, None)
        last = self.last_kept.get(vid)
        if last is not None and t < last + self.dt - 1e-6:
            return
        self.last_kept[vid] = t
        pd = rec.get("P_diag") or [math.nan] * 12
        pxy = rec.get("P_xy")
        cross = pxy[1] if isinstance(pxy, (list, tuple)) and len(pxy) == 4 else pxy
        peers = []
        for p in rec.get("peers") or []:
            try:
                cov = p.get("cov")
                if cov is None:
                    var = float(p["var"]) if p.get("var") is not None else math.nan
                    cov = (var / 2.0, 0.0, var / 2.0)
                peers.append([int(p["id"]), _r(p["pos"][0]), _r(p["pos"][1]), _r(cov[0], 4), _r(cov[1], 4),
                              _r(cov[2], 4), _r(p["age"]) if p.get("age") is not None else None])
            except (KeyError, TypeError, ValueError, IndexError):
                continue
        xh = [math.nan if v is None else v for v in (rec.get("xhat") or [math.nan] * 12)]
        pd = [math.nan if v is None else v for v in pd]
        self.emit("sample", {"t": round(float(t), 6),
                             "v": {str(vid): sample_row([math.nan if v is None else v for v in x], xh, pd, cross)},
                             "p": {str(vid): peers}})
        if rec.get("rx") is not None:
            self.counts[vid] = (float(rec.get("rx") or 0), float(rec.get("rx_delivered") or 0))
        for fr in rec.get("frames") or []:
            if isinstance(fr, dict):
                self.frames.record(vid, dict(fr, kind="rx"))

    def record(self, rec: dict) -> None:
        kind = rec.get("kind")
        try:
            if kind == "death":
                self.deaths[str(int(rec["vehicle"]))] = {"t": rec.get("t"), "reason": rec.get("reason")}
                self.emit("meta", {"deaths": dict(self.deaths)})
            elif kind == "info":          # repeated about once a second: pass on changes only
                meta = {key: rec[key] for key in ("run_id", "ids", "waypoint", "arrival_radius", "f") if key in rec}
                if (meta, rec.get("obstacles")) == self.info:
                    return
                self.info = (meta, rec.get("obstacles"))
                self.emit("meta", meta)
                if rec.get("obstacles") is not None:
                    self.emit("obstacles", obstacle_polys(rec["obstacles"]))
            elif kind == "truth":
                k, t = int(rec["k"]), float(rec["t"])
                for vid, x in zip(rec["ids"], rec["x"]):
                    vid = int(vid)
                    self.truth.setdefault(k, {})[vid] = (t, x)
                    # the frames' positions: the truth track, at tick times
                    tr = self.frames.track.setdefault(vid, ([], [], []))
                    if x[IX] is not None and x[IY] is not None and (not tr[0] or t > tr[0][-1]):
                        tr[0].append(t)
                        tr[1].append(float(x[IX]))
                        tr[2].append(float(x[IY]))
                    self._join(k, vid)
                self.frames.retry()
            elif kind == "vehicle":
                k, vid = int(rec["k"]), int(rec["vehicle"])
                self.est.setdefault(k, {})[vid] = rec
                self._join(k, vid)
            elif kind == "status" and rec.get("event") == "end" and not self.ended:
                self.finish(rec.get("status"), rec.get("reason"))
        except (KeyError, TypeError, ValueError, IndexError):
            return       # a malformed monitor record is dropped (the monitor is best effort)
        for old in [k for k in self.truth if self.truth and k < max(self.truth) - 50]:
            self.truth.pop(old, None)
            self.est.pop(old, None)

    def finish(self, status: str | None = None, reason: str | None = None) -> None:
        if self.ended:
            return
        self.ended = True
        self.frames.retry(final=True)
        rx = sum(c[0] for c in self.counts.values())
        ok = sum(c[1] for c in self.counts.values())
        self.emit("end", {"status": status or "ended", "stop_reason": reason,
                          "delivered_ratio": (ok / rx) if rx else None})


class MonitorSource:
    """A zenoh client of the run's router subscribed to ``monitor/**`` (best effort). The
    callback only decodes and enqueues, never blocks; a thread feeds :class:`MonitorFeed`. Opened
    through ``comms`` (the layer that may touch zenoh)."""

    def __init__(self, zenoh_params, endpoint: str, run_id: str, feed: MonitorFeed,
                 maxsize: int = 100000, retry_s: float = 10.0) -> None:
        from comms.session import open_session
        from comms.zenoh_config import build_config
        self.feed = feed
        self.q: queue.Queue[dict] = queue.Queue(maxsize=maxsize)
        self.dropped = 0
        self.session = open_session(build_config(zenoh_params, role="client", endpoint=endpoint, run_id=run_id),
                                    retry_s=retry_s)
        self.sub = self.session.declare_subscriber("monitor/**", self._cb)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="view-monitor", daemon=True)
        self.thread.start()

    @staticmethod
    def decode(payload: bytes) -> dict | None:
        try:
            from comms.monitor import MonitorError, decode  # type: ignore[import-not-found]
        except ImportError:         # before the house branch's monitor module: same wire form
            try:
                rec = msgpack.unpackb(payload, raw=False)
            except Exception:
                return None
            return rec if isinstance(rec, dict) and "kind" in rec else None
        try:
            return decode(payload)
        except MonitorError:
            return None

    def _cb(self, sample) -> None:
        try:
            rec = self.decode(bytes(sample.payload.to_bytes()))
        except Exception:
            rec = None
        if rec is None:
            return
        try:
            self.q.put_nowait(rec)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while not (self._stop.is_set() and self.q.empty()):
            try:
                rec = self.q.get(timeout=0.2)
            except queue.Empty:
                continue
            self.feed.record(rec)

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        for closer in (self.sub.undeclare, self.session.close):
            try:
                closer()
            except Exception:
                pass


class _Hub:
    """Every event so far (late clients replay it) and a condition to wait for new ones."""

    def __init__(self) -> None:
        self.events: list[bytes] = []
        self.cond = threading.Condition()
        self.closed = False
        self.clients: dict[int, int] = {}     # connected stream -> events sent to it

    def emit(self, event: str, data) -> None:
        line = f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'), allow_nan=False)}\n\n"
        with self.cond:
            self.events.append(line.encode())
            self.cond.notify_all()

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()


class LiveServer:
    """The live page on ``http://127.0.0.1:PORT/`` (``port=0``: a free port) and its event stream."""

    def __init__(self, meta: dict, *, port: int = 0, obstacles: list | None = None) -> None:
        self.hub = _Hub()
        self.meta = dict(meta, live=True)
        self.page = render_page({"meta": self.meta, "obstacles": obstacles or [], "samples": [], "frames": [],
                                 "series": {"window_s": 30.0}}).encode("utf-8")
        hub, page = self.hub, self.page

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:   # quiet
                pass

            def do_GET(self) -> None:
                if self.path in ("/", "/index.html", "/view.html"):
                    self.send_response(200)
                    self.send_header("Content-Type", "text/html; charset=utf-8")
                    self.send_header("Content-Length", str(len(page)))
                    self.send_header("Cache-Control", "no-store")
                    self.end_headers()
                    self.wfile.write(page)
                elif self.path == "/events":
                    self.send_response(200)
                    self.send_header("Content-Type", "text/event-stream")
                    self.send_header("Cache-Control", "no-store")
                    self.end_headers()
                    sent, me = 0, id(self)
                    with hub.cond:
                        hub.clients[me] = 0
                    try:
                        while True:
                            with hub.cond:
                                if sent >= len(hub.events) and not hub.closed:
                                    hub.cond.wait(timeout=10.0)
                                batch = hub.events[sent:]
                                closed = hub.closed
                            if batch:
                                self.wfile.write(b"".join(batch))
                                sent += len(batch)
                            else:
                                self.wfile.write(b": keep-alive\n\n")
                            self.wfile.flush()
                            with hub.cond:
                                hub.clients[me] = sent
                                hub.cond.notify_all()
                            if closed and sent >= len(hub.events):
                                return
                    except (BrokenPipeError, ConnectionResetError, OSError):
                        return
                    finally:
                        with hub.cond:
                            hub.clients.pop(me, None)
                            hub.cond.notify_all()
                elif self.path == "/favicon.ico":
                    self.send_response(204)
                    self.end_headers()
                else:
                    self.send_error(404)

        self.httpd = ThreadingHTTPServer((LOOPBACK, port), Handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.url = f"http://{LOOPBACK}:{self.port}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, name="view-http", daemon=True)

    def emit(self, event: str, data) -> None:
        if event == "meta":
            self.meta.update(data)
        self.hub.emit(event, data)

    def start(self) -> LiveServer:
        self.thread.start()
        self.hub.emit("meta", self.meta)
        return self

    def clients_done(self, timeout_s: float) -> None:
        """Wait (at most ``timeout_s``) until every connected page has been sent every event."""
        deadline = time.monotonic() + timeout_s
        with self.hub.cond:
            while any(n < len(self.hub.events) for n in self.hub.clients.values()):
                left = deadline - time.monotonic()
                if left <= 0:
                    return
                self.hub.cond.wait(timeout=left)

    def stop(self) -> None:
        self.hub.close()
        self.httpd.shutdown()
        self.httpd.server_close()


def _monitor_when_ready(scenario, run_dir: Path, feed: MonitorFeed, stop: threading.Event, out: list) -> None:
    """Connect the monitor subscriber once the launcher has written the endpoint to run.json."""
    while not stop.is_set():
        try:
            rec = json.loads((Path(run_dir) / "run.json").read_text())
        except (OSError, ValueError):
            rec = {}
        if rec.get("endpoint") and rec.get("run_id"):
            try:
                out.append(MonitorSource(scenario.zenoh, rec["endpoint"], rec["run_id"], feed))
                feed.emit("meta", {"run_id": rec["run_id"], "mode": rec.get("mode")})
            except Exception as exc:      # the run goes on without its viewer
                out.append(exc)
            return
        stop.wait(0.1)


def live_run(scenario, run_dir: Path, runner, *, port: int = 0, dt: float = 1.0, hold_s: float = 0.0,
             source: str = "logs", announce=None) -> dict:
    """Run the fleet with ``runner(scenario, run_dir) -> record`` while serving its live view.

    ``source`` "monitor" subscribes to the zenoh monitor key space (process runs); "logs" follows
    the run folder's logs (any runner). ``announce(url)`` is called once the page is up; after the run, the
    server stays ``hold_s`` s."""
    if source not in ("logs", "monitor"):
        raise ValueError(f"live source must be 'logs' or 'monitor', got {source!r}")
    meta = meta_for_scenario(scenario, dt=dt)
    obstacles = obstacle_polys([ob.to_dict() for ob in scenario.obstacles])
    try:
        server = LiveServer(dict(meta, source=source), port=port, obstacles=obstacles).start()
    except OSError as exc:
        raise LiveViewError(f"cannot serve the live view on {LOOPBACK}:{port}: {exc.strerror or exc}") from None
    stop = threading.Event()
    monitor: list = []
    feed: ViewFeed | MonitorFeed
    if source == "logs":
        log_feed = ViewFeed(server.emit, dt=dt)
        log_feed.set_channel(meta["channel"])
        tail = LogTail(run_dir, log_feed).start()
        feed = log_feed
    else:
        mon_feed = MonitorFeed(server.emit, dt=dt)
        mon_feed.frames.set_channel(meta["channel"])
        threading.Thread(target=_monitor_when_ready, args=(scenario, run_dir, mon_feed, stop, monitor),
                         name="view-monitor-connect", daemon=True).start()
        feed = mon_feed
    if announce is not None:
        announce(server.url)
    record: dict = {}
    try:
        record = runner(scenario, run_dir)
    finally:
        stop.set()
        if source == "logs":
            tail.stop()
        for m in monitor:
            if isinstance(m, MonitorSource):
                m.stop()
        feed.finish(record.get("status") if record else "interrupted")
        server.clients_done(5.0)
        if hold_s > 0:
            time.sleep(hold_s)
        server.stop()
    return record
