"""Real zenoh sessions (in-process, loopback) built by comms.zenoh_config.build_config."""
from __future__ import annotations

import json
import os
import queue
import shutil
import subprocess
import threading
import time

import pytest
import zenoh

from comms import keys
from comms.messages import Tick, decode, encode
from comms.zenoh_config import ZenohParams, build_config, config_dict, endpoint_for_run

WAIT = 5.0  # upper bound of every wait (s); the waits end on events, normally within milliseconds


def router_client(params, endpoint, run_id, client_run_id=None):
    r = zenoh.open(build_config(params, role="router", endpoint=endpoint, run_id=run_id))
    try:
        c = zenoh.open(build_config(params, role="client", endpoint=endpoint,
                                    run_id=client_run_id or run_id))
    except Exception:
        r.close()
        raise
    return r, c


def subscribe(session, key):
    q: queue.Queue = queue.Queue()
    sub = session.declare_subscriber(key, lambda s: q.put((str(s.key_expr), s.payload.to_bytes())))
    return sub, q


def wait_matching(pub):
    ev = threading.Event()
    listener = pub.declare_matching_listener(lambda status: ev.set() if status.matching else None)
    ok = pub.matching_status.matching or ev.wait(WAIT)
    listener.undeclare()
    return ok


def exchange(params, endpoint, run_id="r1"):
    r, c = router_client(params, endpoint, run_id)
    with r, c:
        sub, q = subscribe(r, keys.TICK)
        pub = c.declare_publisher(keys.TICK)
        assert wait_matching(pub)
        msg = Tick(k=1, t=0.1, dt=0.1, counts={0: 1}, alive=(0,))
        pub.put(encode(msg))
        key, data = q.get(timeout=WAIT)
        assert key == keys.TICK          # namespace stripped on the way in
        assert decode(data, expect="tick") == msg
        sub.undeclare()


def test_router_and_client_exchange_over_unix_socket(tmp_path):
    params = ZenohParams()
    ep = endpoint_for_run(params, tmp_path, "r1")
    assert ep == f"unixsock-stream/{tmp_path}/zenoh.sock"
    exchange(params, ep)
    exchange(params, ep)  # the socket path can be reused by the next run in the same directory


def test_router_and_client_exchange_over_loopback_tcp(tmp_path):
    params = ZenohParams(transport="tcp")
    ep = endpoint_for_run(params, tmp_path, "r1")
    assert ep.startswith("tcp/127.0.0.1:") and not ep.endswith(":0")
    exchange(params, ep)


def test_two_runs_are_isolated(tmp_path):
    """Two concurrent runs (own endpoints, own namespaces) never see each other's messages."""
    params = ZenohParams()
    runs = []
    for run_id in ("runA", "runB"):
        d = tmp_path / run_id
        d.mkdir()
        runs.append(router_client(params, endpoint_for_run(params, d, run_id), run_id))
    try:
        subs = [subscribe(r, "**") for r, _ in runs]
        pubs = [c.declare_publisher(keys.TICK) for _, c in runs]
        assert all(wait_matching(p) for p in pubs)
        for i, pub in enumerate(pubs):
            for k in range(20):
                pub.put(f"{i}:{k}".encode())
            pub.put(f"{i}:end".encode())
        for i, (_, q) in enumerate(subs):
            got = []
            while not got or got[-1] != f"{i}:end".encode():
                got.append(q.get(timeout=WAIT)[1])
            assert got == [f"{i}:{k}".encode() for k in range(20)] + [f"{i}:end".encode()]
            assert q.empty()
        for sub, _ in subs:
            sub.undeclare()
    finally:
        for r, c in runs:
            c.close()
            r.close()


def test_namespace_isolates_even_on_a_shared_router(tmp_path):
    """Extra insurance: clients of another run id that reach this run's router see nothing of it."""
    params = ZenohParams()
    ep = endpoint_for_run(params, tmp_path, "runA")
    r, c_same = router_client(params, ep, "runA")
    others = [zenoh.open(build_config(params, role="client", endpoint=ep, run_id="runB")) for _ in range(2)]
    with r, c_same, others[0], others[1]:
        sub_other, q_other = subscribe(others[0], "**")
        sub_same, q_same = subscribe(r, keys.TICK)
        pub = c_same.declare_publisher(keys.TICK)
        probe = others[1].declare_publisher(keys.TICK)
        assert wait_matching(pub) and wait_matching(probe)
        pub.put(b"hello")
        assert q_same.get(timeout=WAIT)[1] == b"hello"
        # Had the router forwarded "hello" to runB, it would precede the later probe on that link.
        probe.put(b"probe")
        assert q_other.get(timeout=WAIT) == (keys.TICK, b"probe")
        assert q_same.empty() and q_other.empty()
        sub_other.undeclare()
        sub_same.undeclare()


@pytest.mark.parametrize("timeout_ms", [0, 300])
def test_client_with_wrong_endpoint_fails_instead_of_waiting(tmp_path, timeout_ms):
    params = ZenohParams(connect_timeout_ms=timeout_ms)
    t0 = time.monotonic()
    with pytest.raises(zenoh.ZError):
        zenoh.open(build_config(params, role="client", endpoint=f"unixsock-stream/{tmp_path}/none.sock",
                                run_id="r1"))
    print(f"client open failed after {time.monotonic() - t0:.2f} s (timeout {timeout_ms} ms)")


def test_client_waits_for_a_router_that_comes_up_within_the_timeout(tmp_path):
    params = ZenohParams(connect_timeout_ms=3000)
    ep = endpoint_for_run(params, tmp_path, "r1")
    opened = threading.Event()
    result = {}

    def client():
        try:
            result["session"] = zenoh.open(build_config(params, role="client", endpoint=ep, run_id="r1"))
        except Exception as exc:  # reported below
            result["error"] = exc
        opened.set()

    th = threading.Thread(target=client)
    th.start()
    assert not opened.wait(0.3)  # the client is still retrying: no router yet
    with zenoh.open(build_config(params, role="router", endpoint=ep, run_id="r1")):
        assert opened.wait(WAIT)
        th.join()
        assert "error" not in result
        result["session"].close()


def test_config_json_has_safe_defaults(tmp_path):
    for params in (ZenohParams(), ZenohParams(transport="tcp")):
        ep = endpoint_for_run(params, tmp_path, "r1")
        for role in ("router", "client"):
            conf = build_config(params, role=role, endpoint=ep, run_id="r1")
            assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
            assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
            assert json.loads(conf.get_json("namespace")) == "auvfleet/r1"
            assert json.loads(conf.get_json("mode")) == role
            assert json.loads(conf.get_json("transport/link/tx/lease")) == 1000
            listen = json.loads(conf.get_json("listen/endpoints"))
            connect = json.loads(conf.get_json("connect/endpoints"))
            if role == "router":
                assert listen == [ep] and connect == []
            else:
                assert listen == [] and connect == [ep]
            for e in listen + connect:
                assert e.startswith("unixsock-stream/") or e.startswith("tcp/127.0.0.1:")


def test_endpoint_and_param_validation(tmp_path):
    tcp = ZenohParams(transport="tcp")
    for bad in ("tcp/10.1.2.3:7447", "tcp/0.0.0.0:7447", "tcp/[::]:7447", "udp/127.0.0.1:7447",
                "tcp/127.0.0.1:0", "tcp/127.0.0.1", "tcp/127.0.0.1:7447#iface=eth0", "tls/127.0.0.1:1"):
        with pytest.raises(ValueError):
            build_config(tcp, role="router", endpoint=bad, run_id="r1")
    # loopback variants are fine; a non-loopback address needs allow_remote
    for good in ("tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447"):
        config_dict(tcp, role="client", endpoint=good, run_id="r1")
    remote = ZenohParams(transport="tcp", allow_remote=True, host="0.0.0.0")
    assert config_dict(remote, role="router", endpoint="tcp/0.0.0.0:7447", run_id="r1")["listen/endpoints"]
    with pytest.raises(ValueError, match="allow_remote"):
        ZenohParams(transport="tcp", host="192.168.1.4")
    with pytest.raises(ValueError):
        build_config(ZenohParams(), role="router", endpoint="tcp/127.0.0.1:7447", run_id="r1")  # transport
    with pytest.raises(ValueError, match="role"):
        build_config(ZenohParams(), role="peer", endpoint=endpoint_for_run(ZenohParams(), tmp_path, "r1"),
                     run_id="r1")
    for bad_run in ("", "a/b", "x*", "$y", "a" * 65):
        with pytest.raises(ValueError, match="run_id"):
            endpoint_for_run(ZenohParams(), tmp_path, bad_run)
    for kw in ({"transport": "udp"}, {"port": 70000}, {"lease_ms": 0}, {"connect_timeout_ms": -1},
               {"tls_cert": "c.pem"}, {"tls_root_ca": "ca.pem"}, {"mtls": True, "transport": "tcp"},
               {"user": "u"}, {"namespace": "a//b"}, {"port": True}):
        with pytest.raises(ValueError):
            ZenohParams(**kw)


def test_long_run_dir_gets_a_short_socket_path(tmp_path):
    deep = tmp_path / ("d" * 60) / ("e" * 60)
    params = ZenohParams()
    ep = endpoint_for_run(params, deep, "r1")
    path = ep.removeprefix("unixsock-stream/")
    assert path.startswith("/tmp/auvfleet-") and path.endswith(".sock") and len(path) < 60
    assert endpoint_for_run(params, deep, "r2") != ep      # per run
    assert endpoint_for_run(params, deep, "r1") == ep      # deterministic
    exchange(params, ep)
    assert not os.path.exists(path)


def test_usrpwd_right_password_connects_wrong_is_refused(tmp_path, monkeypatch):
    dictionary = tmp_path / "users.txt"
    dictionary.write_text("vehicle:s3cret\n")
    ep = endpoint_for_run(ZenohParams(), tmp_path, "r1")
    router_params = ZenohParams(dictionary_file=str(dictionary))
    client_params = ZenohParams(user="vehicle", password_env="AUVFLEET_TEST_PW", connect_timeout_ms=0)
    with pytest.raises(ValueError, match="AUVFLEET_TEST_PW"):
        build_config(client_params, role="client", endpoint=ep, run_id="r1")
    monkeypatch.setenv("AUVFLEET_TEST_PW", "s3cret")
    assert "s3cret" not in json.dumps(config_dict(client_params, role="client", endpoint=ep, run_id="r1"))
    with zenoh.open(build_config(router_params, role="router", endpoint=ep, run_id="r1")):
        with zenoh.open(build_config(client_params, role="client", endpoint=ep, run_id="r1")):
            pass
        monkeypatch.setenv("AUVFLEET_TEST_PW", "wrong")
        with pytest.raises(zenoh.ZError):
            zenoh.open(build_config(client_params, role="client", endpoint=ep, run_id="r1"))
        with pytest.raises(zenoh.ZError):  # no credentials at all
            zenoh.open(build_config(ZenohParams(connect_timeout_ms=0), role="client", endpoint=ep,
                                    run_id="r1"))


def _make_certs(d):
    def run(*args):
        subprocess.run(["openssl", *args], check=True, capture_output=True, timeout=30)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=auvfleet-test-ca",
        "-keyout", str(d / "ca.key"), "-out", str(d / "ca.pem"))
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost",
        "-keyout", str(d / "node.key"), "-out", str(d / "node.csr"))
    run("x509", "-req", "-in", str(d / "node.csr"), "-CA", str(d / "ca.pem"), "-CAkey", str(d / "ca.key"),
        "-CAcreateserial", "-days", "1", "-extfile", str(d / "ext.cnf"), "-out", str(d / "node.pem"))


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command to make test certificates")
def test_mutual_tls_exchange(tmp_path):
    _make_certs(tmp_path)
    params = ZenohParams(transport="tcp", tls_root_ca=str(tmp_path / "ca.pem"),
                         tls_cert=str(tmp_path / "node.pem"), tls_key=str(tmp_path / "node.key"), mtls=True)
    ep = endpoint_for_run(params, tmp_path, "r1")
    assert ep.startswith("tls/127.0.0.1:")
    exchange(params, ep)
    # a client without a certificate is refused by the mTLS router
    no_cert = ZenohParams(transport="tcp", tls_root_ca=str(tmp_path / "ca.pem"), connect_timeout_ms=0)
    with zenoh.open(build_config(params, role="router", endpoint=ep, run_id="r1")):
        with pytest.raises(zenoh.ZError):
            zenoh.open(build_config(no_cert, role="client", endpoint=ep, run_id="r1"))


def test_key_expressions_and_parse_vid():
    assert keys.estimate(3) == "fleet/estimate/3" and keys.ESTIMATE_ALL == "fleet/estimate/*"
    assert keys.truth(0) == "fleet/truth/0" and keys.TRUTH_ALL == "fleet/truth/*"
    assert keys.sensing(7) == "fleet/sensing/7" and keys.TICK == "fleet/tick"
    assert keys.ack(1023) == "fleet/ack/1023" and keys.ACK_ALL == "fleet/ack/*"
    assert keys.telemetry(2) == "fleet/telemetry/2" and keys.TELEMETRY_ALL == "fleet/telemetry/*"
    assert keys.alive("vehicle", 4) == "fleet/alive/vehicle/4" and keys.ALIVE_ALL == "fleet/alive/**"
    for f in (keys.estimate, keys.truth, keys.sensing, keys.ack, keys.telemetry):
        assert keys.parse_vid(f(5)) == 5
        assert keys.parse_vid("auvfleet/run1/" + f(12)) == 12   # with a namespace prefix
        for bad in (-1, 1024, True, "3", 2.0):
            with pytest.raises(ValueError):
                f(bad)
    assert keys.parse_vid(keys.alive("world", 0)) == 0
    for garbage in ("", "fleet/tick", keys.ESTIMATE_ALL, "fleet/estimate/", "fleet/estimate/01",
                    "fleet/estimate/1024", "fleet/estimate/99999999999999999999", "fleet/estimate/-1",
                    "fleet/estimate/3/x", "fleet/bogus/3", "xfleet/estimate/3", None, 3, b"fleet/ack/1",
                    "fleet/ack/1\n", "fleet/estimate/" + "9" * 10000):
        assert keys.parse_vid(garbage) is None, garbage
    with pytest.raises(ValueError):
        keys.alive("Bad Role", 1)
