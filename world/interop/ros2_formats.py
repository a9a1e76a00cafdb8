"""rmw_zenoh's wire formats (ros2/rmw_zenoh docs/design.md), as pure functions.

- Topic key expression: ``<domain_id>/<fully qualified name without the leading />/<type_name>/<type_hash>``
  with the DDS type name (``std_msgs/msg/String`` -> ``std_msgs::msg::dds_::String_``) and the
  REP-2016 hash ``RIHS01_<64 hex>`` (rosbags' ``Typestore.hash_rihs01``).
- Liveliness tokens (the graph ``ros2 topic list`` shows), ``/`` in names written as ``%``, an
  empty enclave or namespace as ``%``::

    @ros2_lv/<domain>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node>
    @ros2_lv/<domain>/<session_id>/<node_id>/<entity_id>/MP/<enclave>/<namespace>/<node>/<topic>/<type>/<hash>/<qos>

- QoS in a token: ``reliability:durability:history,depth:deadline_s,ns:lifespan_s,ns:liveliness,lease_s,ns``
  with a policy left empty when it is rmw_zenoh's default (reliable, volatile, keep last; the
  depth always written). Enum values are rmw's: best effort = 2.
- Attachment of every sample (33 bytes): int64 LE sequence number, int64 LE source timestamp (ns
  since the Unix epoch), one byte the GID length (16), the 16-byte publisher GID.
- Payload: CDR with its 4-byte encapsulation header (rosbags' ``serialize_cdr``).
"""
from __future__ import annotations

import hashlib
import struct

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
ATTACHMENT = struct.Struct("<qqB16s")          # 33 bytes
RELIABILITY = {"reliable": 1, "best_effort": 2}
DURABILITY = {"transient_local": 1, "volatile": 2}
HISTORY = {"keep_last": 1, "keep_all": 2}
DEFAULT_QOS = {"reliability": "reliable", "durability": "volatile", "history": "keep_last"}


def dds_type(typename: str) -> str:
    """``pkg/msg/Type`` -> ``pkg::msg::dds_::Type_``."""
    parts = typename.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"type name must be pkg/msg/Type, got {typename!r}")
    pkg, kind, name = parts
    return f"{pkg}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """A name with every ``/`` written as ``%``; empty -> ``%``."""
    return name.replace("/", "%") if name else "%"


def fully_qualified(topic: str, namespace: str = "") -> str:
    ns = namespace.strip("/")
    t = topic.strip("/")
    if not t:
        raise ValueError("empty topic name")
    return f"/{ns}/{t}" if ns else f"/{t}"


def topic_key(domain: int, topic: str, typename: str, type_hash: str, namespace: str = "") -> str:
    """The key expression a publisher of ``topic`` puts its samples on."""
    if int(domain) < 0:
        raise ValueError(f"domain must be >= 0, got {domain}")
    return f"{int(domain)}{fully_qualified(topic, namespace)}/{dds_type(typename)}/{type_hash}"


def qos_keyexpr(*, reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last",
                depth: int = 10) -> str:
    def part(table, value, key):
        return "" if value == DEFAULT_QOS[key] else str(table[value])
    return (f"{part(RELIABILITY, reliability, 'reliability')}:{part(DURABILITY, durability, 'durability')}:"
            f"{part(HISTORY, history, 'history')},{int(depth)}:,:,:,,")


def node_token(domain: int, session_id: str, node_id: int, node: str, *, namespace: str = "",
               enclave: str = "") -> str:
    return (f"{ADMIN_SPACE}/{int(domain)}/{session_id}/{int(node_id)}/{int(node_id)}/NN/"
            f"{mangle(enclave)}/{mangle(namespace)}/{node}")


def entity_token(domain: int, session_id: str, node_id: int, entity_id: int, kind: str, node: str, topic: str,
                 typename: str, type_hash: str, qos: str, *, namespace: str = "", enclave: str = "") -> str:
    """A publisher (``MP``) or subscription (``MS``) liveliness token."""
    if kind not in ("MP", "MS", "SS", "SC"):
        raise ValueError(f"entity kind must be MP, MS, SS or SC, got {kind!r}")
    return (f"{ADMIN_SPACE}/{int(domain)}/{session_id}/{int(node_id)}/{int(entity_id)}/{kind}/"
            f"{mangle(enclave)}/{mangle(namespace)}/{node}/{mangle(fully_qualified(topic, namespace))}/"
            f"{dds_type(typename)}/{type_hash}/{qos}")


def attachment(seq: int, timestamp_ns: int, gid: bytes) -> bytes:
    if len(gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(gid)}")
    return ATTACHMENT.pack(int(seq), int(timestamp_ns), GID_SIZE, bytes(gid))


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, timestamp ns, GID); ValueError for anything but the 33-byte form."""
    if len(data) != ATTACHMENT.size:
        raise ValueError(f"an attachment has {ATTACHMENT.size} bytes, got {len(data)}")
    seq, ts, n, gid = ATTACHMENT.unpack(bytes(data))
    if n != GID_SIZE:
        raise ValueError(f"GID length byte must be {GID_SIZE}, got {n}")
    return seq, ts, gid


def gid_for(session_id: str, node_id: int, entity_id: int) -> bytes:
    """A publisher's 16-byte GID: stable for (session, node, entity), distinct across them."""
    return hashlib.sha256(f"{session_id}/{node_id}/{entity_id}".encode()).digest()[:GID_SIZE]
