"""The one place that builds zenoh configurations.

Topology: the world process is a zenoh *router* listening on one per-run endpoint (a unix socket by
default, or a loopback TCP/TLS port); every vehicle is a *client* connected to it. Safety defaults,
whatever zenoh's own defaults are: multicast scouting off, gossip off, listening only on the given
endpoint, loopback only (unless ``allow_remote``), a per-run ``namespace`` (``auvfleet/<run_id>``),
a short lease so a frozen process is noticed within about a second, and a client that fails at
once when the router is not there.
"""
from __future__ import annotations

import dataclasses
import hashlib
import ipaddress
import json
import os
import re
import socket
from pathlib import Path
from typing import Any

from config.fields import param

ROLES = ("router", "client")
TRANSPORTS = ("unix", "tcp")
UNIX_PATH_MAX = 100  # sun_path is 108 bytes on Linux (104 on BSDs); keep a margin
_RUN_ID = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
_NAMESPACE = re.compile(r"^[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*$")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ZenohParams:
    """How the processes of one run reach each other. Empty strings mean "off" / "derive"."""

    transport: str = param("unix", "", "design", "'unix' (socket file, default) or 'tcp' (loopback port)",
                           choices=TRANSPORTS)
    socket_dir: str = param("", "", "design", "directory of the unix socket; '' = the run directory")
    host: str = param("127.0.0.1", "", "design", "tcp host to listen on / connect to")
    port: int = param(0, "", "design", "tcp port; 0 = pick a free port per run")
    namespace: str = param("", "", "design", "zenoh namespace; '' = 'auvfleet/<run_id>'")
    lease_ms: int = param(1000, "ms", "ZENOH-NOTES (500 ms lease -> 0.45 s detection)",
                          "transport lease: a silent (frozen) peer is dropped after about this long")
    connect_timeout_ms: int = param(1000, "ms", "measured (zenoh 1.10)",
                                    "client: keep retrying the router this long, then raise; 0 = raise at once")
    allow_remote: bool = param(False, "", "design", "allow non-loopback tcp endpoints (multi-host)")
    tls_root_ca: str = param("", "", "design", "CA certificate file (PEM) that verifies the peer")
    tls_cert: str = param("", "", "design", "this side's certificate (PEM): router listen cert; client cert for mTLS")
    tls_key: str = param("", "", "design", "private key (PEM) of tls_cert")
    mtls: bool = param(False, "", "design", "mutual TLS: the router also verifies client certificates")
    user: str = param("", "", "design", "usrpwd user name (client side)")
    password_env: str = param("", "", "design", "name of the environment variable holding the password")
    dictionary_file: str = param("", "", "design", "router side 'user:password' lines file")
    endpoint: str = param("", "", "design",
                          "the fleet's router endpoint, for processes started by hand (python -m world / "
                          "python -m vehicle); '' = the launcher picks one per run")
    run_id: str = param("", "", "design", "run id of a fleet joined by hand; '' = the launcher's")
    insecure: bool = param(False, "", "issue 10",
                           "allow processes without the run secret (AUVFLEET_SECRET): messages untagged "
                           "and unchecked; only for experiments on a trusted machine")

    def __post_init__(self) -> None:
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got {self.transport!r}")
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not 0 <= self.port <= 65535:
            raise ValueError(f"port must be an int in 0..65535, got {self.port!r}")
        for name, lo in (("lease_ms", 1), ("connect_timeout_ms", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"{name} must be an int >= {lo} (ms), got {v!r}")
        if self.namespace and not _NAMESPACE.match(self.namespace):
            raise ValueError(f"namespace must be '/'-separated [A-Za-z0-9_.-] chunks, got {self.namespace!r}")
        if bool(self.tls_cert) != bool(self.tls_key):
            raise ValueError("tls_cert and tls_key must be given together")
        if self.tls and self.transport != "tcp":
            raise ValueError("TLS needs transport = 'tcp'")
        if self.mtls and not (self.tls_cert and self.tls_root_ca):
            raise ValueError("mtls needs tls_cert, tls_key and tls_root_ca")
        if self.user and not self.password_env:
            raise ValueError("user needs password_env (the password is never stored in the config)")
        if not self.allow_remote and self.transport == "tcp" and not _is_loopback(self.host):
            raise ValueError(f"host {self.host!r} is not loopback; set allow_remote = true for multi-host runs")

    @property
    def tls(self) -> bool:
        """True when TLS is configured (any certificate given)."""
        return bool(self.tls_root_ca or self.tls_cert)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _check_endpoint(endpoint: str, params: ZenohParams) -> None:
    if not isinstance(endpoint, str) or "/" not in endpoint:
        raise ValueError(f"bad zenoh endpoint {endpoint!r}")
    if any(c in endpoint for c in "?#"):
        raise ValueError(f"endpoint metadata/config suffixes are not supported: {endpoint!r}")
    proto, _, addr = endpoint.partition("/")
    if proto == "unixsock-stream":
        if params.transport != "unix":
            raise ValueError(f"unix endpoint {endpoint!r} but transport is {params.transport!r}")
        if not addr or len(os.fsencode(addr)) > UNIX_PATH_MAX:
            raise ValueError(f"unix socket path empty or longer than {UNIX_PATH_MAX} bytes: {addr!r}")
        return
    if proto not in ("tcp", "tls"):
        raise ValueError(f"endpoint protocol {proto!r} not supported (unixsock-stream, tcp, tls)")
    if params.transport != "tcp":
        raise ValueError(f"{proto} endpoint {endpoint!r} but transport is {params.transport!r}")
    if (proto == "tls") != params.tls:
        raise ValueError(f"endpoint {endpoint!r} does not match the TLS setting (tls={params.tls})")
    host, sep, port = addr.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) <= 65535:
        raise ValueError(f"endpoint {endpoint!r} needs host:port with a port in 1..65535")
    if not params.allow_remote and not _is_loopback(host):
        raise ValueError(f"endpoint {endpoint!r} is not loopback; set allow_remote for multi-host runs")


def namespace_for(params: ZenohParams, run_id: str) -> str:
    """The zenoh namespace of run ``run_id``: ``params.namespace`` or ``auvfleet/<run_id>``."""
    if not isinstance(run_id, str) or not _RUN_ID.match(run_id):
        raise ValueError(f"run_id must be 1..64 chars of [A-Za-z0-9_.-], got {run_id!r}")
    return params.namespace or f"auvfleet/{run_id}"


def config_dict(params: ZenohParams, *, role: str, endpoint: str, run_id: str, zid: str | None = None,
                members: list[str] | None = None, connect: tuple[str, ...] = ()) -> dict[str, Any]:
    """The settings :func:`build_config` applies: config key path -> JSON value (for tests/logs;
    contains the password's *environment variable name*, never the password).

    ``zid`` sets the session's zenoh id (fleet members derive theirs from the run secret,
    :func:`comms.monitor.member_zid`); ``members`` (router only) turns on the access control that
    admits only those ids to the fleet keys (:func:`comms.monitor.access_control`); ``connect``
    (router only) the endpoints of other routers this one links to (a fleet over several hosts:
    with mTLS it presents its own certificate, and fails to open when a link is refused)."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    _check_endpoint(endpoint, params)
    s: dict[str, Any] = {
        "mode": role,
        "namespace": namespace_for(params, run_id),
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
        "transport/link/tx/lease": params.lease_ms,
    }
    if zid is not None:
        s["id"] = zid
    if connect and role != "router":
        raise ValueError("only a router links to other routers (connect)")
    if members is not None:
        if role != "router":
            raise ValueError("only the router enforces fleet membership")
        from comms.monitor import access_control
        s["access_control"] = access_control(s["namespace"], list(members))
    tls = "transport/link/tls/"
    if role == "router":
        s["listen/endpoints"] = [endpoint]
        s["connect/endpoints"] = list(connect)
        for other in connect:
            _check_endpoint(other, params)
        if connect:
            s["connect/timeout_ms"] = max(params.connect_timeout_ms, 1)
            s["connect/exit_on_failure"] = True
        s["scouting/delay"] = 0  # nothing to scout: open in ~2 ms instead of 500 ms
        if params.tls_cert:
            s[tls + "listen_certificate"] = params.tls_cert
            s[tls + "listen_private_key"] = params.tls_key
        if params.mtls:
            s[tls + "enable_mtls"] = True
            s[tls + "root_ca_certificate"] = params.tls_root_ca
            if connect:
                s[tls + "connect_certificate"] = params.tls_cert
                s[tls + "connect_private_key"] = params.tls_key
        if params.dictionary_file:
            s["transport/auth/usrpwd/dictionary_file"] = params.dictionary_file
    else:
        s["listen/endpoints"] = []
        s["connect/endpoints"] = [endpoint]
        if params.connect_timeout_ms > 0:  # unset = zenoh's default for clients: raise at once
            s["connect/timeout_ms"] = params.connect_timeout_ms
        s["connect/exit_on_failure"] = True
        if params.tls_root_ca:
            s[tls + "root_ca_certificate"] = params.tls_root_ca
        if params.mtls:
            s[tls + "enable_mtls"] = True
            s[tls + "connect_certificate"] = params.tls_cert
            s[tls + "connect_private_key"] = params.tls_key
        if params.user:
            s["transport/auth/usrpwd/user"] = params.user
            s["transport/auth/usrpwd/password"] = {"env": params.password_env}
    return s


def build_config(params: ZenohParams, *, role: str, endpoint: str, run_id: str, zid: str | None = None,
                 members: list[str] | None = None, connect: tuple[str, ...] = ()):
    """The ``zenoh.Config`` of one process of run ``run_id``.

    ``role`` "router" listens on ``endpoint`` (the world); "client" connects to it (a vehicle).
    Raises ValueError for a bad role, run id or endpoint (non-loopback without ``allow_remote``),
    or when the password environment variable is unset.
    """
    import zenoh  # imported here so that pure modules importing comms do not need zenoh

    settings = config_dict(params, role=role, endpoint=endpoint, run_id=run_id, zid=zid, members=members,
                           connect=connect)
    conf = zenoh.Config()
    for key, value in settings.items():
        if isinstance(value, dict) and "env" in value:
            secret = os.environ.get(value["env"])
            if not secret:
                raise ValueError(f"environment variable {value['env']!r} (zenoh password) is not set")
            value = secret
        conf.insert_json5(key, json.dumps(value))
    return conf


def _free_tcp_port(host: str) -> int:
    family = socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((host.strip("[]"), 0))
        return int(s.getsockname()[1])


def endpoint_for_run(params: ZenohParams, run_dir: str | os.PathLike, run_id: str) -> str:
    """The router endpoint of run ``run_id``.

    unix: ``unixsock-stream/<socket_dir or run_dir>/zenoh.sock``, or
    ``/tmp/auvfleet-<hash>.sock`` when that path is too long for a unix socket. tcp: ``params.port``
    or, when it is 0, a currently free port on ``params.host`` (``tls/`` when TLS is configured).
    """
    namespace_for(params, run_id)  # validates run_id
    if params.transport == "unix":
        base = os.path.abspath(params.socket_dir or os.fspath(run_dir))
        from comms.runfolder import RunFolder
        path = os.fspath(RunFolder(Path(base)).socket_path())
        if len(os.fsencode(path)) > UNIX_PATH_MAX:
            digest = hashlib.sha256(f"{path}\0{run_id}".encode()).hexdigest()[:16]
            path = f"/tmp/auvfleet-{digest}.sock"
        return f"unixsock-stream/{path}"
    host = params.host
    port = params.port or _free_tcp_port(host)
    hostpart = f"[{host.strip('[]')}]" if ":" in host.strip("[]") else host
    return f"{'tls' if params.tls else 'tcp'}/{hostpart}:{port}"
