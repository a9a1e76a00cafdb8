"""The interop parts of the ``auvfleet`` command line (kept here so world/runtime/cli.py only wires them):

  auvfleet export RUN_DIR [--mcap FILE.mcap] [--rosbag2 DIR] [--parquet DIR] [--force] [--dt S]
                  [--storage mcap|sqlite3]
  auvfleet run ... [--foxglove [--port P]] [--ros2 [--domain N] [--ros2-router ENDPOINT]]
  auvfleet view RUN_DIR --foxglove [--port P] [--speed X] [--hold S]

Exit codes: 0 written (an incomplete run folder is exported as far as it was logged, with one
``auvfleet: export: missing: ...`` line per gap), 2 bad input (not a run folder, an output that
exists without --force, the interop extra not installed, a port or router that cannot be used).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

EXTRA_HINT = "pip install 'auvfleet[interop]'"
FOXGLOVE_PORT = 8765


def _say(msg: str) -> None:
    print(f"auvfleet: {msg}", file=sys.stderr, flush=True)


def _need(module: str) -> str | None:
    import importlib.util
    if importlib.util.find_spec(module) is None:
        return f"error: {module} is not installed (the 'interop' extra: {EXTRA_HINT})"
    return None


def add_export_parser(sub) -> None:
    p = sub.add_parser("export", help="write a run as MCAP (Foxglove), a ROS 2 bag and/or Parquet tables")
    p.add_argument("run_dir")
    p.add_argument("--mcap", default=None, metavar="FILE.mcap", help="MCAP file for Foxglove (foxglove-sdk)")
    p.add_argument("--rosbag2", default=None, metavar="DIR", help="ROS 2 bag folder (rosbags)")
    p.add_argument("--parquet", default=None, metavar="DIR", help="one Parquet table per log kind (pyarrow)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="--rosbag2 storage plugin")
    p.add_argument("--dt", type=float, default=0.0,
                   help="--mcap: simulated s between vehicle/belief messages (0 = every logged sample)")
    p.add_argument("--force", action="store_true", help="replace outputs that exist")
    p.set_defaults(fn=cmd_export)


def cmd_export(args) -> int:
    run_dir = Path(args.run_dir)
    if not (run_dir / "logs").is_dir():
        print(f"error: {run_dir}: not a run folder (no logs/)", file=sys.stderr)
        return 2
    outs = [(args.mcap, "foxglove"), (args.rosbag2, "rosbags"), (args.parquet, "pyarrow")]
    if not any(o for o, _ in outs):
        print("error: export: give at least one of --mcap FILE, --rosbag2 DIR, --parquet DIR", file=sys.stderr)
        return 2
    if args.dt < 0:
        print(f"error: --dt must be >= 0 (got {args.dt})", file=sys.stderr)
        return 2
    for out, mod in outs:
        if out and (err := _need(mod)):
            print(err, file=sys.stderr)
            return 2
        if out and Path(out).exists() and not args.force:
            print(f"error: {out}: exists (use --force to replace it)", file=sys.stderr)
            return 2
    from world.interop.parquet_export import ExportError
    from world.interop.records import read_run
    t0 = time.perf_counter()
    records = read_run(run_dir)
    _say(f"export: read {run_dir} in {time.perf_counter() - t0:.1f} s")
    for m in records.missing:
        _say(f"export: missing: {m}")
    try:
        if args.mcap:
            from world.interop.mcap_export import write_mcap
            t0 = time.perf_counter()
            write_mcap(records, Path(args.mcap), force=args.force, dt=args.dt)
            _say(f"export: MCAP written to {args.mcap} ({Path(args.mcap).stat().st_size / 1e6:.2f} MB, "
                 f"{time.perf_counter() - t0:.1f} s)")
        if args.rosbag2:
            from world.interop.rosbag_export import write_rosbag
            t0 = time.perf_counter()
            write_rosbag(records, Path(args.rosbag2), force=args.force, storage=args.storage)
            _say(f"export: ROS 2 bag written to {args.rosbag2} ({_size(Path(args.rosbag2)) / 1e6:.2f} MB, "
                 f"{time.perf_counter() - t0:.1f} s)")
        if args.parquet:
            from world.interop.parquet_export import write_parquet
            t0 = time.perf_counter()
            files = write_parquet(records, Path(args.parquet), force=args.force)
            _say(f"export: {len(files)} Parquet tables written to {args.parquet} "
                 f"({_size(Path(args.parquet)) / 1e6:.2f} MB, {time.perf_counter() - t0:.1f} s)")
    except (ExportError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _size(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() else p.stat().st_size


# -- auvfleet run --foxglove / --ros2 ----------------------------------------------------------------

def add_run_args(p) -> None:
    p.add_argument("--foxglove", action="store_true",
                   help="serve the run live to the Foxglove app (ws://127.0.0.1:PORT; --port, default 8765)")
    p.add_argument("--ros2", action="store_true",
                   help="republish the run live on ROS 2 topics over rmw_zenoh (best effort)")
    p.add_argument("--domain", type=int, default=0, help="--ros2: ROS_DOMAIN_ID (default 0)")
    p.add_argument("--ros2-router", default="tcp/localhost:7447", metavar="ENDPOINT",
                   help="--ros2: the ROS 2 zenoh router to connect to (client mode)")


def live_sinks(args, scenario) -> list:
    """The sinks ``run --foxglove/--ros2`` asked for (raises SystemExit(2) with a message on bad input)."""
    sinks: list = []
    ids = list(scenario.ids)
    try:
        if args.foxglove:
            if err := _need("foxglove"):
                raise _Bad(err)
            from world.interop.foxglove_live import FoxgloveLiveError, FoxgloveLiveSink
            try:
                port = FOXGLOVE_PORT if args.port is None or getattr(args, "live", False) else args.port
                fx = FoxgloveLiveSink(ids, port=port)
            except FoxgloveLiveError as exc:
                raise _Bad(f"error: {exc}") from None
            _say(f"Foxglove live view at {fx.url} (Foxglove app: Open connection > Foxglove WebSocket)")
            sinks.append(fx)
        if args.ros2:
            if err := _need("rosbags"):
                raise _Bad(err)
            from world.interop.ros2_live import Ros2LiveError, Ros2LiveSink
            try:
                ros = Ros2LiveSink(ids, domain=args.domain, router=args.ros2_router)
            except (Ros2LiveError, ValueError) as exc:
                raise _Bad(f"error: {exc}") from None
            _say(f"ROS 2 topics /auv_<id>/odom ... on domain {args.domain} via {args.ros2_router} "
                 f"(RMW_IMPLEMENTATION=rmw_zenoh_cpp ros2 topic list)")
            sinks.append(ros)
    except _Bad:
        for s in sinks:
            s.close()
        raise
    return sinks


class _Bad(Exception):
    pass


def wrap_runner(args, scenario, runner):
    """``runner`` with the --foxglove / --ros2 views around it, or ``runner`` itself; returns
    (runner, error message or None)."""
    if not (getattr(args, "foxglove", False) or getattr(args, "ros2", False)):
        return runner, None
    try:
        sinks = live_sinks(args, scenario)
    except _Bad as exc:
        return None, str(exc)
    from world.interop.live_feed import live_run
    source = "logs" if args.inprocess else "monitor"

    def wrapped(sc, rd):
        record, feed = live_run(sc, rd, runner, sinks, source=source)
        for e in feed.errors:
            _say(f"live view: dropped a sink: {e}")
        return record
    return wrapped, None


# -- auvfleet view RUN_DIR --foxglove -------------------------------------------------------------

def add_view_args(p) -> None:
    p.add_argument("--foxglove", action="store_true",
                   help="serve the recorded run to the Foxglove app over WebSocket (then wait for Ctrl-C)")
    p.add_argument("--port", type=int, default=FOXGLOVE_PORT, help="--foxglove: loopback port (0 = a free one)")
    p.add_argument("--replay-speed", type=float, default=10.0,
                   help="--foxglove: simulated s per wall s of the replay (0 = all at once)")
    p.add_argument("--hold", type=float, default=None, help="--foxglove: seconds to serve after the replay "
                   "(default: until Ctrl-C)")


def cmd_view_foxglove(args) -> int:
    if err := _need("foxglove"):
        print(err, file=sys.stderr)
        return 2
    from world.interop.foxglove_live import FoxgloveLiveError, FoxgloveLiveSink
    from world.interop.live_feed import replay
    from world.interop.records import read_run
    records = read_run(Path(args.run_dir))
    for m in records.missing:
        _say(f"view: missing: {m}")
    try:
        sink = FoxgloveLiveSink(records.ids, port=args.port)
    except FoxgloveLiveError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _say(f"Foxglove live view at {sink.url} (Foxglove app: Open connection > Foxglove WebSocket)")
    try:
        replay(records, [sink], speed=args.replay_speed)
        _say("view: replay done" + (f"; serving {args.hold:.0f} s more" if args.hold is not None else
                                    "; Ctrl-C to stop"))
        if args.hold is not None:
            time.sleep(max(args.hold, 0.0))
        else:
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        sink.close()
    return 0
