"""The monitor key space and fleet membership (observers cannot stall the fleet).

Two key spaces live under a run's namespace (see ARCHITECTURE.md, *Observers*):

- ``fleet/**``: the lockstep protocol, reliable + BLOCK. The world's router lets only the run's own
  processes reach it (zenoh access control, default deny); members are recognised by a zenoh id
  derived from the run secret (:func:`member_zid`).
- ``monitor/**``: best-effort copies for viewers (truth per tick, deaths, status, each vehicle's
  estimate and peer beliefs). Anyone connected may subscribe; only members may publish.

Payloads are msgpack maps with ``"v"`` (:data:`MONITOR_VERSION`) and ``"kind"``; :func:`encode`
turns numpy values into plain lists and non-finite floats into ``None``; :func:`decode` is strict.
"""
from __future__ import annotations

import hashlib
import hmac
import math
from collections.abc import Mapping
from typing import Any

import msgpack
import numpy as np

PREFIX = "monitor"
MONITOR_VERSION = 1
MAX_BYTES = 1 << 20
KINDS = frozenset({"info", "truth", "death", "status", "vehicle"})

WORLD_INFO = f"{PREFIX}/world/info"
WORLD_TRUTH = f"{PREFIX}/world/truth"
WORLD_DEATH = f"{PREFIX}/world/death"
WORLD_STATUS = f"{PREFIX}/world/status"
ALL = f"{PREFIX}/**"


def vehicle(vid: int) -> str:
    """Where vehicle ``vid``'s shell publishes its per-tick monitor record."""
    if isinstance(vid, bool) or not isinstance(vid, int) or vid < 0:
        raise ValueError(f"vehicle id must be an int >= 0, got {vid!r}")
    return f"{PREFIX}/vehicle/{vid}"


class MonitorError(ValueError):
    """A monitor payload that is not a valid record."""


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def encode(kind: str, **fields: Any) -> bytes:
    """One monitor record as msgpack bytes."""
    if kind not in KINDS:
        raise ValueError(f"monitor kind must be one of {sorted(KINDS)}, got {kind!r}")
    return msgpack.packb({"v": MONITOR_VERSION, "kind": kind, **_plain(fields)}, use_bin_type=True)


def decode(data: bytes) -> dict[str, Any]:
    """A monitor record from bytes; raises :class:`MonitorError` for anything else."""
    if not isinstance(data, (bytes, bytearray)) or len(data) > MAX_BYTES:
        raise MonitorError("not bytes, or oversize")
    try:
        rec = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as exc:
        raise MonitorError(f"not msgpack: {exc}") from None
    if not isinstance(rec, dict) or rec.get("v") != MONITOR_VERSION or rec.get("kind") not in KINDS:
        raise MonitorError("not a monitor record of this version")
    return rec


# --- fleet membership --------------------------------------------------------------------------

def member_zid(secret: bytes | None, run_id: str, role: str, ident: int) -> str:
    """The zenoh id of fleet member ``role``/``ident`` of run ``run_id``: 32 hex digits.

    Keyed by the run secret, so only holders of the secret can present a member's id; without a
    secret (``[zenoh] insecure = true``) derived from the run id alone.
    """
    text = f"zid/{run_id}/{role}/{ident}".encode()
    digest = (hmac.new(secret, text, hashlib.sha256).digest() if secret
              else hashlib.sha256(text).digest())[:16]
    if digest[0] < 0x10:               # zenoh rejects ids whose hex form starts with "0"
        digest = bytes([digest[0] | 0x10]) + digest[1:]
    return digest.hex()


FLEET_MESSAGES = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                  "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def access_control(namespace: str, member_zids: list[str]) -> dict[str, Any]:
    """The router's ``access_control`` config: members reach fleet and monitor keys; anyone else
    may only subscribe to (and receive) monitor keys."""
    fleet = [f"{namespace}/fleet/**", f"{namespace}/{PREFIX}/**"]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {"id": "fleet", "messages": FLEET_MESSAGES, "flows": ["ingress", "egress"],
             "permission": "allow", "key_exprs": fleet},
            {"id": "watch_sub", "messages": ["declare_subscriber"], "flows": ["ingress"],
             "permission": "allow", "key_exprs": [f"{namespace}/{PREFIX}/**"]},
            {"id": "watch_recv", "messages": ["put"], "flows": ["egress"],
             "permission": "allow", "key_exprs": [f"{namespace}/{PREFIX}/**"]},
        ],
        "subjects": [{"id": "members", "zids": list(member_zids)}, {"id": "anyone"}],
        "policies": [{"rules": ["fleet"], "subjects": ["members"]},
                     {"rules": ["watch_sub", "watch_recv"], "subjects": ["anyone"]}],
    }
