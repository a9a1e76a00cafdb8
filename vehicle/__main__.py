"""``python -m vehicle``: run one vehicle process of a fleet.

Normally started by ``auvfleet run``; can also be started by hand to join a fleet whose world runs
elsewhere: give the scenario, the vehicle id, and the world's endpoint and run id (or put them in the
scenario's ``[zenoh]`` section as ``endpoint`` and ``run_id``). The run's secret, if any, is read from
the ``AUVFLEET_SECRET`` environment variable, never from the command line.
"""
from __future__ import annotations

import argparse
import sys

from comms.process_args import add_common, resolve


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vehicle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common(ap, "the world's zenoh endpoint")
    ap.add_argument("--id", required=True, type=int, help="vehicle id in the scenario")
    ap.add_argument("--connect-timeout", type=float, default=20.0, help="seconds to keep trying the world")
    args = ap.parse_args(argv)
    setup = resolve(args)
    if setup is None:
        return 2
    if args.id not in setup.scenario.ids:
        print(f"error: {args.scenario}: vehicles: no vehicle with id {args.id} "
              f"(have {setup.scenario.ids})", file=sys.stderr)
        return 2
    from vehicle.node import VehicleNode
    node = VehicleNode(setup.scenario, args.id, endpoint=setup.endpoint, run_id=setup.run_id,
                       run_dir=args.run_dir, secret=setup.secret, connect_s=args.connect_timeout)
    return node.run()


if __name__ == "__main__":
    sys.exit(main())
