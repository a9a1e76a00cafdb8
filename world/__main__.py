"""``python -m world``: run the world process of a fleet (normally started by ``auvfleet run``)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from comms.auth import secret_from_env
from config.schema import ConfigError
from config.scenario import load_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m world", description=__doc__)
    ap.add_argument("--scenario", required=True, type=Path, help="scenario TOML (resolved)")
    ap.add_argument("--run-dir", required=True, type=Path, help="run folder (logs go to RUN_DIR/logs)")
    ap.add_argument("--endpoint", default=None, help="zenoh endpoint to listen on (default: [zenoh] endpoint)")
    ap.add_argument("--run-id", default=None, help="run id, zenoh namespace auvfleet/<run-id> (default: [zenoh] run_id)")
    ap.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    ap.add_argument("--join-timeout", type=float, default=60.0, help="seconds to wait for vehicles")
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, seed=args.seed)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    endpoint = args.endpoint or scenario.zenoh.endpoint or None
    run_id = args.run_id or scenario.zenoh.run_id or None
    if not endpoint or not run_id:
        print("error: need --endpoint and --run-id (or [zenoh] endpoint and run_id in the scenario)",
              file=sys.stderr)
        return 2
    from world.node import WorldNode
    node = WorldNode(scenario, endpoint=endpoint, run_id=run_id, run_dir=args.run_dir,
                     secret=secret_from_env(), join_s=args.join_timeout)
    return node.run()


if __name__ == "__main__":
    sys.exit(main())
