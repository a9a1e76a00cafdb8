"""The fleet's router-to-router link over mutual TLS (auvfleet certs + world/runtime/hostrouter.py),
with real zenoh sessions on loopback: member traffic and liveliness cross two routers; a router or a
client without a certificate of the fleet's CA is refused and receives nothing."""
from __future__ import annotations

import queue

import pytest
import zenoh

from comms import keys
from comms.monitor import member_zid
from comms.zenoh_config import ZenohParams, _free_tcp_port, build_config
from world.runtime.certs import CertsError, host_files, make_certs
from world.runtime.hostrouter import fleet_members, router_config

pytest.importorskip("cryptography")
WAIT = 5.0
SECRET = b"k" * 32
RUN = "tlsrun"
IDS = (0, 1)


def tls_params(folder, **kw) -> ZenohParams:
    ca, cert, key = host_files(folder)
    return ZenohParams(transport="tcp", tls_root_ca=ca, tls_cert=cert, tls_key=key, mtls=True,
                       connect_timeout_ms=kw.pop("connect_timeout_ms", 500), **kw)


@pytest.mark.unit
def test_certs_layout_and_refusals(tmp_path):
    made = make_certs(tmp_path / "c", ["10.231.7.1", "node-b"])
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["10.231.7.1", "ca.key", "ca.pem", "node-b"]
    for d in made.values():
        assert all(open(f).read().startswith("-----BEGIN") for f in host_files(d))
        assert (d / "host.key").stat().st_mode & 0o077 == 0      # private keys are not world-readable
    with pytest.raises(CertsError, match="already holds a CA"):
        make_certs(tmp_path / "c", ["10.231.7.1"])
    with pytest.raises(CertsError, match="no fleet certificate"):
        host_files(tmp_path)
    with pytest.raises(CertsError, match="--host"):
        make_certs(tmp_path / "d", [])


@pytest.mark.integration
@pytest.mark.slow
def test_member_traffic_crosses_the_mtls_router_link_and_a_foreign_cert_is_refused(tmp_path):
    good = make_certs(tmp_path / "fleet", ["127.0.0.1"])["127.0.0.1"]
    bad = make_certs(tmp_path / "other", ["127.0.0.1"])["127.0.0.1"]
    params = tls_params(good)
    world_ep = f"tls/127.0.0.1:{_free_tcp_port('127.0.0.1')}"
    host_ep = f"tls/127.0.0.1:{_free_tcp_port('127.0.0.1')}"
    world = zenoh.open(build_config(params, role="router", endpoint=world_ep, run_id=RUN,
                                    zid=member_zid(SECRET, RUN, "world", 0),
                                    members=fleet_members(SECRET, RUN, IDS, 1)))
    with world:
        got: queue.Queue = queue.Queue()
        alive: queue.Queue = queue.Queue()
        world.declare_subscriber(keys.ESTIMATE_ALL, lambda s: got.put(str(s.key_expr)))
        world.liveliness().declare_subscriber("fleet/alive/vehicle/*",
                                              lambda s: alive.put((str(s.key_expr), s.kind)), history=True)
        token = world.liveliness().declare_token(keys.alive("world", 0))
        router = zenoh.open(router_config(params, listen=host_ep, connect=world_ep, run_id=RUN,
                                          secret=SECRET, index=1, ids=IDS, routers=1))
        with router:
            vehicle = zenoh.open(build_config(params, role="client", endpoint=host_ep, run_id=RUN,
                                              zid=member_zid(SECRET, RUN, "vehicle", 1)))
            seen_world: queue.Queue = queue.Queue()
            vehicle.liveliness().declare_subscriber(keys.alive("world", 0), lambda s: seen_world.put(s.kind),
                                                    history=True)
            assert seen_world.get(timeout=WAIT) == zenoh.SampleKind.PUT     # the world, through two routers
            vtoken = vehicle.liveliness().declare_token(keys.alive("vehicle", 1))
            assert alive.get(timeout=WAIT) == (keys.alive("vehicle", 1), zenoh.SampleKind.PUT)
            pub = vehicle.declare_publisher(keys.estimate(1))
            for _ in range(50):                       # until the route is in place (event, not a sleep)
                pub.put(b"x")
                try:
                    assert got.get(timeout=0.1) == keys.estimate(1)
                    break
                except queue.Empty:
                    continue
            else:
                pytest.fail("the vehicle's estimate never reached the world through the host router")
            # a non-member (valid certificate, wrong zenoh id) reaches no fleet key
            stranger = zenoh.open(build_config(params, role="client", endpoint=host_ep, run_id=RUN))
            with stranger:
                stranger.declare_publisher(keys.estimate(0)).put(b"forged")
                vehicle.declare_publisher(keys.estimate(1)).put(b"y")
                assert got.get(timeout=WAIT) == keys.estimate(1)
                with pytest.raises(queue.Empty):
                    got.get(timeout=0.3)
            # a vehicle that dies is seen going away by the world, across the link
            vtoken.undeclare()
            vehicle.close()
            assert alive.get(timeout=WAIT) == (keys.alive("vehicle", 1), zenoh.SampleKind.DELETE)
            # a router whose certificate comes from another CA cannot link to the world
            wrong = tls_params(bad)
            with pytest.raises(zenoh.ZError):
                zenoh.open(router_config(wrong, listen=f"tls/127.0.0.1:{_free_tcp_port('127.0.0.1')}",
                                         connect=world_ep, run_id=RUN, secret=SECRET, index=1, ids=IDS,
                                         routers=1))
            # nor a client of the foreign CA, at either router
            for ep in (world_ep, host_ep):
                with pytest.raises(zenoh.ZError):
                    zenoh.open(build_config(wrong, role="client", endpoint=ep, run_id=RUN))
        token.undeclare()
