"""Command-line arguments shared by the process entry points (``python -m world``, ``-m vehicle``):
the scenario, the run folder and how to reach the fleet's router."""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from comms.auth import ENV_NAME, secret_from_env
from config.scenario import Scenario, load_scenario
from config.schema import ConfigError


def add_common(ap: argparse.ArgumentParser, endpoint_help: str) -> None:
    ap.add_argument("--scenario", required=True, type=Path, help="scenario TOML")
    ap.add_argument("--run-dir", required=True, type=Path, help="run folder (logs go to RUN_DIR/logs)")
    ap.add_argument("--endpoint", default=None, help=f"{endpoint_help} (default: [zenoh] endpoint)")
    ap.add_argument("--run-id", default=None,
                    help="run id, zenoh namespace auvfleet/<run-id> (default: [zenoh] run_id)")
    ap.add_argument("--seed", type=int, default=None, help="override the scenario's seed")


@dataclass(frozen=True)
class ProcessSetup:
    scenario: Scenario
    endpoint: str
    run_id: str
    secret: bytes | None


def resolve(args: argparse.Namespace) -> ProcessSetup | None:
    """Load the scenario, find the endpoint and run id and read the run secret (``AUVFLEET_SECRET``,
    required unless ``[zenoh] insecure = true``); prints one error line and returns None on bad
    input (the caller exits with code 2)."""
    try:
        scenario = load_scenario(args.scenario, seed=args.seed)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    endpoint = args.endpoint or scenario.zenoh.endpoint
    run_id = args.run_id or scenario.zenoh.run_id
    if not endpoint or not run_id:
        print(f"error: {args.scenario}: zenoh: need --endpoint and --run-id "
              "(or [zenoh] endpoint and run_id in the scenario)", file=sys.stderr)
        return None
    try:
        secret = secret_from_env()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    if secret is None and not scenario.zenoh.insecure:
        print(f"error: {ENV_NAME} is not set: export the run's secret (hex) before starting a fleet "
              "process, or set [zenoh] insecure = true in the scenario", file=sys.stderr)
        return None
    return ProcessSetup(scenario, endpoint, run_id, secret)
