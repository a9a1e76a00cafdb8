"""``python -m world``: run the world process of a fleet (normally started by ``auvfleet run``)."""
from __future__ import annotations

import argparse
import sys

from comms.process_args import add_common, resolve


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m world", description=__doc__)
    add_common(ap, "zenoh endpoint to listen on")
    ap.add_argument("--join-timeout", type=float, default=60.0, help="seconds to wait for vehicles")
    ap.add_argument("--routers", type=int, default=0,
                    help="host routers that link to this one (a fleet over several hosts)")
    args = ap.parse_args(argv)
    setup = resolve(args)
    if setup is None:
        return 2
    from world.node import WorldNode
    node = WorldNode(setup.scenario, endpoint=setup.endpoint, run_id=setup.run_id,
                     run_dir=args.run_dir, secret=setup.secret, join_s=args.join_timeout,
                     routers=args.routers)
    return node.run()


if __name__ == "__main__":
    sys.exit(main())
