"""The ``auvfleet`` command line.

  auvfleet run SCENARIO [--seed N] [--out DIR] [--inprocess] [--no-report] [--quiet] [--live [--port P]]
                        [--foxglove] [--ros2 [--domain N] [--ros2-router ENDPOINT]]
  auvfleet run SCENARIO --cluster tcp://SCHEDULER:8786 [--certs DIR] [--ship]   (world/runtime/placement.py)
  auvfleet certs OUTDIR --host ADDRESS [--host ADDRESS ...] [--days N]           (world/runtime/certs.py)
  auvfleet report RUN_DIR
  auvfleet view RUN_DIR [--out FILE.html] [--mp4 FILE] [--gif FILE] [--dt S] [--foxglove [--port P]]
  auvfleet export RUN_DIR [--mcap FILE.mcap] [--rosbag2 DIR] [--parquet DIR] [--force]   (world/interop/cli.py)
  auvfleet sweep EXPERIMENT [--dry-run] [--jobs N | --cluster local:N|tcp://HOST:PORT] [--runner processes|inprocess]
                 [--seeds N] [--ship] [--out DIR]
  auvfleet compare SWEEP_DIR --baseline KEY=VALUE [--baseline KEY=VALUE ...] [--metric M ...]
  auvfleet validate SCENARIO
  auvfleet demo [--out DIR]
  auvfleet kernels [SCENARIO]

SCENARIO is a path to a TOML file or the name of a built-in scenario (``sim1``, ``sim2``).
Exit codes: 0 success, 1 the run failed, 2 bad input (config, arguments), 130 interrupted.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from config.schema import ConfigError


def _scenario_path(name: str) -> Path:
    p = Path(name)
    if p.exists() or p.suffix == ".toml" or "/" in name:
        return p
    from config.scenario import builtin_scenario
    return builtin_scenario(name)


def _load(name: str, seed: int | None):
    from config.scenario import load_scenario
    return load_scenario(_scenario_path(name), seed=seed)


def cmd_run(args) -> int:
    scenario = _load(args.scenario, args.seed)
    from world.runtime.launcher import default_run_dir
    run_dir = Path(args.out) if args.out else default_run_dir(scenario)
    print(f"auvfleet: {scenario.run.name}, seed {scenario.seed}, {len(scenario.vehicles)} vehicles, "
          f"{'in-process' if args.inprocess else 'one process per vehicle over zenoh'}"
          f"{f' on the Dask cluster {args.cluster}' if args.cluster else ''} -> {run_dir}",
          file=sys.stderr)
    def runner(sc, rd):
        if args.cluster:
            from world.runtime.placement import run_on_cluster
            return run_on_cluster(sc, rd, args.cluster, certs=args.certs, quiet=args.quiet)
        if args.inprocess:
            return run_inprocess_cli(sc, rd, quiet=args.quiet)
        from world.runtime.launcher import launch
        return launch(sc, rd, quiet=args.quiet)

    if args.cluster and (args.inprocess or args.live):
        print("error: --cluster runs a process fleet on Dask workers (no --inprocess, no --live)", file=sys.stderr)
        return 2
    if args.live and args.live_source == "monitor" and args.inprocess:
        print("error: --live-source monitor needs a zenoh fleet (not --inprocess)", file=sys.stderr)
        return 2
    from world.interop.cli import wrap_runner      # --foxglove / --ros2 (the interop extra)
    runner, err = wrap_runner(args, scenario, runner)
    if err:
        print(err, file=sys.stderr)
        return 2
    if args.live:
        from world.analysis.view.live import LiveViewError, live_run
        source = args.live_source if args.live_source != "auto" else ("logs" if args.inprocess else "monitor")
        try:
            record = live_run(scenario, run_dir, runner, port=args.port or 0, hold_s=args.live_hold, source=source,
                              announce=lambda url: print(f"auvfleet: live view at {url}", file=sys.stderr,
                                                         flush=True))
        except LiveViewError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    else:
        record = runner(scenario, run_dir)
    from world.runtime.outcome import death_line, exit_code
    for d in record.get("deaths", []):
        print(f"auvfleet: {death_line(d)}", file=sys.stderr)
    print(f"auvfleet: {record['status']}: {record.get('reason')} after {record['wall_s']:.1f} s wall",
          file=sys.stderr)
    ok = record["status"] == "completed"
    if ok and not args.no_report:
        _report(run_dir)
        _view(run_dir)
    return exit_code(record["status"])


def run_inprocess_cli(scenario, run_dir: Path, quiet: bool = False) -> dict:
    from world.runtime.inprocess import run_inprocess_record
    from world.runtime.launcher import Progress
    prog = None if quiet else Progress()
    from vehicle.kernels.coldstart import compile_all
    compile_all(scenario, stream=None if quiet else sys.stderr)   # a cold cache says so, then compiles

    def progress(k, t, alive, wall):
        if prog:
            prog.show({"t": t, "rtf": t / wall if wall > 0 else 0, "alive": alive},
                      scenario.world.t_max_s, len(scenario.vehicles))
    record = run_inprocess_record(scenario, run_dir, progress=progress)
    if prog:
        prog.done()
    return record


def _report(run_dir: Path) -> None:
    from world.analysis.report import write_report   # matplotlib is a core dependency
    out = write_report(run_dir)
    print(f"auvfleet: report written to {out}", file=sys.stderr)


def _view(run_dir: Path) -> None:
    from world.analysis.view import write_view
    out = write_view(run_dir)
    print(f"auvfleet: replay written to {out} ({out.stat().st_size / 1e6:.2f} MB)", file=sys.stderr)


def cmd_view(args) -> int:
    run_dir = Path(args.run_dir)
    if not (run_dir / "logs").is_dir():
        print(f"error: {run_dir}: not a run folder (no logs/)", file=sys.stderr)
        return 2
    if args.foxglove:
        from world.interop.cli import cmd_view_foxglove
        return cmd_view_foxglove(args)
    if not args.dt > 0:
        print(f"error: --dt must be > 0 (got {args.dt})", file=sys.stderr)
        return 2
    from world.analysis.view import write_view
    if args.mp4 or args.gif:
        from world.analysis.view.video import VideoError, write_video
        for path, fmt in ((args.mp4, "mp4"), (args.gif, "gif")):
            if path:
                try:
                    out = write_video(run_dir, Path(path), fmt=fmt, fps=args.fps, speed=args.speed,
                                      dt=args.dt)
                except (VideoError, OSError) as exc:
                    print(f"error: {exc}", file=sys.stderr)
                    return 2
                print(f"auvfleet: {fmt} written to {out} ({out.stat().st_size / 1e6:.2f} MB)", file=sys.stderr)
        if not args.out:
            return 0
    try:
        out = write_view(run_dir, Path(args.out) if args.out else None, dt=args.dt)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"auvfleet: replay written to {out} ({out.stat().st_size / 1e6:.2f} MB)", file=sys.stderr)
    return 0


def cmd_report(args) -> int:
    run_dir = Path(args.run_dir)
    from comms.runfolder import RunFolder
    if not RunFolder(run_dir).is_run():
        print(f"error: {run_dir}: not a run folder (no logs/)", file=sys.stderr)
        return 2
    _report(run_dir)
    return 0


def cmd_sweep(args) -> int:
    from world.runtime.cluster import ClusterUnavailable, parse_cluster
    from world.runtime.sweep import SweepBusy, dry_run, run_sweep
    if args.dry_run:
        return dry_run(Path(args.experiment), runner=args.runner, seeds=args.seeds)
    try:
        if args.cluster is not None:
            parse_cluster(args.cluster)
        return run_sweep(Path(args.experiment), out=Path(args.out) if args.out else None, jobs=args.jobs,
                         runner=args.runner, cluster=args.cluster, ship=args.ship, seeds=args.seeds)
    except (SweepBusy, ClusterUnavailable) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:          # parse_cluster
        print(f"error: {exc}", file=sys.stderr)
        return 2


def cmd_compare(args) -> int:
    from world.analysis.compare import CompareError, run_compare
    try:
        return run_compare(Path(args.sweep_dir), args.baseline, metrics=args.metric or None,
                           out=Path(args.out) if args.out else None, markdown=args.markdown)
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def cmd_validate(args) -> int:
    scenario = _load(args.scenario, None)
    print(f"{scenario.source}: ok ({len(scenario.vehicles)} vehicles, {len(scenario.obstacles)} obstacles)")
    return 0


def cmd_kernels(args) -> int:
    """Compile (or load) every kernel once, with a progress line: the install step, so the first
    ``auvfleet run`` starts warm."""
    from vehicle import kernels
    from vehicle.kernels.coldstart import compile_all
    scenario = _load(args.scenario, None) if args.scenario else None
    r = compile_all(scenario, stream=sys.stderr)
    if not kernels.compiled():
        print("kernels: AUVFLEET_KERNELS=numpy selects the numpy reference: nothing to compile", file=sys.stderr)
    elif not r["cold"]:
        print(f"kernels: cache warm, loaded in {r['seconds']:.1f} s", file=sys.stderr)
    return 0


def cmd_demo(args) -> int:
    from vehicle.demo import run_demo
    out = Path(args.out) if args.out else Path("runs") / "demo"
    out.mkdir(parents=True, exist_ok=True)
    summary = run_demo(out)
    for k, v in summary.items():
        print(f"{k:>28}: {v}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="auvfleet", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    from world.interop.cli import add_export_parser, add_run_args, add_view_args
    p = sub.add_parser("run", help="run a scenario as a fleet of processes (or in-process)")
    p.add_argument("scenario", help="scenario TOML file or built-in name (sim1, sim2)")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--out", default=None, help="run folder (default runs/NAME-sSEED-TIME)")
    p.add_argument("--inprocess", action="store_true", help="run every vehicle in this process")
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--live", action="store_true",
                   help="serve a live view of the run on http://127.0.0.1:PORT/ while it runs")
    p.add_argument("--port", type=int, default=None,
                   help="--live: loopback port (default: a free one); --foxglove alone: its port (default 8765)")
    p.add_argument("--live-source", choices=("auto", "monitor", "logs"), default="auto",
                   help="--live: the zenoh monitor keys (auto for a process fleet) or the run folder's "
                        "logs (auto with --inprocess)")
    p.add_argument("--live-hold", type=float, default=0.0,
                   help="--live: keep serving this many seconds after the run (the page keeps its data anyway)")
    p.add_argument("--cluster", default=None, metavar="tcp://SCHEDULER:8786",
                   help="place the world and the vehicles on the workers of a Dask cluster (mTLS between hosts)")
    p.add_argument("--certs", default=None, metavar="DIR",
                   help="--cluster: the hosts' certificate folder (auvfleet certs), where AUVFLEET_CERTS is unset")
    p.add_argument("--ship", action="store_true", help="--cluster: ship the run folder back (always done)")
    add_run_args(p)
    p.set_defaults(fn=cmd_run)
    from world.runtime.certs import add_certs_parser
    add_certs_parser(sub)
    p = sub.add_parser("view", help="write the interactive replay (HTML) or a video of a run")
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="HTML file (default RUN_DIR/view.html)")
    p.add_argument("--mp4", default=None, help="write an MP4 video (needs the 'video' extra)")
    p.add_argument("--gif", default=None, help="write an animated GIF")
    p.add_argument("--dt", type=float, default=1.0, help="simulated seconds between shown samples")
    p.add_argument("--fps", type=int, default=15, help="video frames per second")
    p.add_argument("--speed", type=float, default=20.0, help="video: simulated seconds per video second")
    add_view_args(p)
    p.set_defaults(fn=cmd_view)
    add_export_parser(sub)
    p = sub.add_parser("report", help="write metrics.json and figures of a finished run")
    p.add_argument("run_dir")
    p.set_defaults(fn=cmd_report)
    p = sub.add_parser("sweep", help="run a grid of channel parameters x seeds")
    p.add_argument("experiment", help="experiment TOML")
    p.add_argument("--jobs", type=int, default=2, help="runs at the same time on this machine (no Dask)")
    p.add_argument("--cluster", default=None, metavar="local:N|tcp://HOST:PORT",
                   help="run on Dask: a LocalCluster of N workers, or a running scheduler")
    p.add_argument("--runner", choices=("processes", "inprocess"), default=None,
                   help="a real multi-process fleet per run, or one process per run "
                        "(identical trajectories; default: the experiment's mode)")
    p.add_argument("--seeds", type=int, default=None, metavar="N", help="only the first N seeds")
    p.add_argument("--ship", action="store_true",
                   help="with --cluster: ship every run folder back to this machine even if the "
                        "workers can see the sweep folder")
    p.add_argument("--out", default=None, help="sweep folder")
    p.add_argument("--dry-run", action="store_true",
                   help="plan and check every run, print the plan, start none (a bad experiment: exit 2)")
    p.set_defaults(fn=cmd_sweep)
    p = sub.add_parser("compare", help="paired differences of a sweep's cells against a baseline cell")
    p.add_argument("sweep_dir")
    p.add_argument("--baseline", action="append", required=True, metavar="KEY=VALUE",
                   help="the baseline value of a swept parameter (repeat for several)")
    p.add_argument("--metric", action="append", default=None, help="metric(s) to compare (default: the key ones)")
    p.add_argument("--out", default=None, help="CSV to write (default SWEEP_DIR/compare-<baseline>.csv)")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.set_defaults(fn=cmd_compare)
    p = sub.add_parser("validate", help="check a scenario file")
    p.add_argument("scenario")
    p.set_defaults(fn=cmd_validate)
    p = sub.add_parser("kernels", help="compile the numba kernels now (once after install)")
    p.add_argument("scenario", nargs="?", default=None, help="compile for this scenario's types (default sim1)")
    p.set_defaults(fn=cmd_kernels)
    p = sub.add_parser("demo", help="single-vehicle manoeuvre demo")
    p.add_argument("--out", default=None)
    p.set_defaults(fn=cmd_demo)
    args = ap.parse_args(argv)
    try:
        return args.fn(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from world.runtime.cluster import ClusterUnavailable
        from world.runtime.launcher import RunDirInUse
        if isinstance(exc, (RunDirInUse, ClusterUnavailable)):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        raise
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
