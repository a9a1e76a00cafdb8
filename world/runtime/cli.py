"""The ``auvfleet`` command line.

  auvfleet run SCENARIO [--seed N] [--out DIR] [--inprocess] [--no-report] [--quiet]
  auvfleet report RUN_DIR
  auvfleet sweep EXPERIMENT [--jobs N] [--out DIR]
  auvfleet validate SCENARIO
  auvfleet demo [--out DIR]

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
          f"{'in-process' if args.inprocess else 'one process per vehicle over zenoh'} -> {run_dir}",
          file=sys.stderr)
    if args.inprocess:
        record = run_inprocess_cli(scenario, run_dir, quiet=args.quiet)
    else:
        from world.runtime.launcher import launch
        record = launch(scenario, run_dir, quiet=args.quiet)
    from world.runtime.outcome import death_line, exit_code
    for d in record.get("deaths", []):
        print(f"auvfleet: {death_line(d)}", file=sys.stderr)
    print(f"auvfleet: {record['status']}: {record.get('reason')} after {record['wall_s']:.1f} s wall",
          file=sys.stderr)
    ok = record["status"] == "completed"
    if ok and not args.no_report:
        _report(run_dir)
    return exit_code(record["status"])


def run_inprocess_cli(scenario, run_dir: Path, quiet: bool = False) -> dict:
    from world.runtime.inprocess import run_inprocess_record
    from world.runtime.launcher import Progress
    prog = None if quiet else Progress()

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


def cmd_report(args) -> int:
    run_dir = Path(args.run_dir)
    from comms.runfolder import RunFolder
    if not RunFolder(run_dir).is_run():
        print(f"error: {run_dir}: not a run folder (no logs/)", file=sys.stderr)
        return 2
    _report(run_dir)
    return 0


def cmd_sweep(args) -> int:
    from world.runtime.sweep import run_sweep
    return run_sweep(Path(args.experiment), out=Path(args.out) if args.out else None, jobs=args.jobs)


def cmd_validate(args) -> int:
    scenario = _load(args.scenario, None)
    print(f"{scenario.source}: ok ({len(scenario.vehicles)} vehicles, {len(scenario.obstacles)} obstacles)")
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
    p = sub.add_parser("run", help="run a scenario as a fleet of processes (or in-process)")
    p.add_argument("scenario", help="scenario TOML file or built-in name (sim1, sim2)")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--out", default=None, help="run folder (default runs/NAME-sSEED-TIME)")
    p.add_argument("--inprocess", action="store_true", help="run every vehicle in this process")
    p.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(fn=cmd_run)
    p = sub.add_parser("report", help="write metrics.json and figures of a finished run")
    p.add_argument("run_dir")
    p.set_defaults(fn=cmd_report)
    p = sub.add_parser("sweep", help="run a grid of channel parameters x seeds")
    p.add_argument("experiment", help="experiment TOML")
    p.add_argument("--jobs", type=int, default=2, help="runs at the same time")
    p.add_argument("--out", default=None, help="sweep folder")
    p.set_defaults(fn=cmd_sweep)
    p = sub.add_parser("validate", help="check a scenario file")
    p.add_argument("scenario")
    p.set_defaults(fn=cmd_validate)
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
        from world.runtime.launcher import RunDirInUse
        if isinstance(exc, RunDirInUse):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        raise
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
