"""``python -m world.runtime.hostrouter``: the zenoh router of one host of a fleet spread over hosts.

The host's vehicles connect to it on loopback; it links to the world's router (the world process is
the router of its own host) over TCP with mutual TLS: both sides present a certificate of the fleet's
CA (``auvfleet certs``), so a host without one is refused at the handshake and reads nothing. Like the
world, it admits only the fleet's members (zenoh ids derived from the run secret) to the fleet keys.
It prints one JSON line ``{"event": "linked", ...}`` once the link to the world is open, then runs
until SIGTERM/SIGINT or until the world's liveliness token is gone (the run ended, or the world
died); exit 0 then, 5 when the link was refused, 2 for bad input.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from comms import keys
from comms.monitor import member_zid

ROUTER_ROLE = "router"
EXIT_REFUSED = 5


def fleet_members(secret: bytes | None, run_id: str, ids, routers: int) -> list[str]:
    """Every zenoh id of a fleet over hosts: the vehicles, the tool seat, the world and the host routers."""
    return ([member_zid(secret, run_id, "vehicle", vid) for vid in ids]
            + [member_zid(secret, run_id, "tool", 0), member_zid(secret, run_id, "world", 0)]
            + [member_zid(secret, run_id, ROUTER_ROLE, i) for i in range(1, routers + 1)])


def router_config(params, *, listen: str, connect: str, run_id: str, secret: bytes | None, index: int,
                  ids, routers: int):
    from comms.zenoh_config import build_config
    return build_config(params, role="router", endpoint=listen, run_id=run_id,
                        zid=member_zid(secret, run_id, ROUTER_ROLE, index),
                        members=fleet_members(secret, run_id, ids, routers), connect=(connect,))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m world.runtime.hostrouter", description=__doc__)
    ap.add_argument("--scenario", required=True, help="the host's resolved scenario (its [zenoh] TLS files)")
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--listen", required=True, help="endpoint for the host's vehicles (tls/127.0.0.1:P)")
    ap.add_argument("--connect", required=True, help="the world's router (tls/HOST:P)")
    ap.add_argument("--index", type=int, required=True, help="this router's number, 1..routers")
    ap.add_argument("--routers", type=int, required=True, help="host routers in the fleet")
    args = ap.parse_args(argv)
    from comms.auth import secret_from_env
    from config.scenario import load_scenario
    from config.schema import ConfigError
    try:
        scenario = load_scenario(args.scenario)
        secret = secret_from_env()
        conf = router_config(scenario.zenoh, listen=args.listen, connect=args.connect, run_id=args.run_id,
                             secret=secret, index=args.index, ids=scenario.ids, routers=args.routers)
    except (ConfigError, ValueError) as exc:
        print(f"router {args.index}: error: {exc}", file=sys.stderr)
        return 2
    import zenoh
    stop = threading.Event()
    why: list[str] = []

    def on_signal(signum, _frame) -> None:
        why.append(signal.Signals(signum).name)
        stop.set()
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, on_signal)
    try:
        session = zenoh.open(conf)
    except Exception as exc:
        said = str(exc).replace("\n", " ").split(" at /", 1)[0]     # zenoh appends its source location
        print(f"router {args.index}: refused: the link to the world's router {args.connect} did not open "
              f"(certificate not accepted, or nothing listening): {said}", file=sys.stderr)
        return EXIT_REFUSED
    with session:
        world_key = keys.alive("world", 0)

        def on_world(sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                why.append("world gone")
                stop.set()
        sub = session.liveliness().declare_subscriber(world_key, on_world, history=True)
        print(json.dumps({"event": "linked", "index": args.index, "connect": args.connect,
                          "listen": args.listen}), flush=True)
        stop.wait()
        sub.undeclare()
    print(f"router {args.index}: stopped ({why[0] if why else '?'})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
