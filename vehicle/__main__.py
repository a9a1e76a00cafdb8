"""``python -m vehicle``: run one vehicle process of a fleet.

Normally started by ``auvfleet run``; can also be started by hand to join a fleet whose world runs
elsewhere: give the scenario, the vehicle id, and the world's endpoint and run id (or put them in the
scenario's ``[zenoh]`` section as ``endpoint`` and ``run_id``). The run's secret, if any, is read from
the ``AUVFLEET_SECRET`` environment variable, never from the command line.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from comms.auth import secret_from_env
from config.schema import ConfigError
from config.scenario import load_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vehicle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", required=True, type=Path, help="scenario TOML")
    ap.add_argument("--id", required=True, type=int, help="vehicle id in the scenario")
    ap.add_argument("--run-dir", required=True, type=Path, help="run folder (log: RUN_DIR/logs/vehicle-ID.msgpack)")
    ap.add_argument("--endpoint", default=None, help="the world's zenoh endpoint (default: [zenoh] connect)")
    ap.add_argument("--run-id", default=None, help="run id of the fleet (default: [zenoh] run_id)")
    ap.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    ap.add_argument("--connect-timeout", type=float, default=20.0, help="seconds to keep trying the world")
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, seed=args.seed)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.id not in scenario.ids:
        print(f"error: {args.scenario}: vehicles: no vehicle with id {args.id} (have {scenario.ids})",
              file=sys.stderr)
        return 2
    endpoint = args.endpoint or scenario.zenoh.endpoint or None
    run_id = args.run_id or scenario.zenoh.run_id or None
    if not endpoint or not run_id:
        print("error: need --endpoint and --run-id (or [zenoh] endpoint and run_id in the scenario)",
              file=sys.stderr)
        return 2
    from vehicle.node import VehicleNode
    node = VehicleNode(scenario, args.id, endpoint=endpoint, run_id=run_id, run_dir=args.run_dir,
                       secret=secret_from_env(), connect_s=args.connect_timeout)
    return node.run()


if __name__ == "__main__":
    sys.exit(main())
