"""Versioned msgpack messages of the fleet, with strict validation on decode.

Wire format (one msgpack array)::

    [version: int, type: str, body: map, tag: bytes | nil]

``tag`` is the HMAC-SHA256 (:mod:`comms.auth`) of ``msgpack([version, type, body])`` under the
per-run secret; it is nil when the run has no secret. :func:`decode` raises :class:`MessageError`
(and nothing else) for every bad input; its ``reason`` is one of :data:`REASONS`:

- ``"oversize"``  more than :data:`MAX_BYTES` bytes (checked before unpacking)
- ``"malformed"`` not msgpack, trailing bytes, duplicate map keys, not a 4-element envelope
- ``"version"``   envelope version is not :data:`SCHEMA_VERSION`
- ``"auth"``      key given and the tag is missing or wrong
- ``"type"``      unknown message type, or not one of ``expect``
- ``"schema"``    missing/extra fields, wrong field types, lengths or ranges
- ``"nonfinite"`` NaN or infinity in a number that must be finite

Messages are frozen dataclasses holding plain Python values (floats, ints, tuples; dicts for the
map fields). Constructing one normalizes numpy arrays and scalars to plain values and validates
every field, so a message instance is always encodable; construction errors are
:class:`MessageError` too (it subclasses ``ValueError``).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import msgpack
import numpy as np

from comms import auth
from comms.obstacles import WIRE_FIELDS

SCHEMA_VERSION = 1
MAX_BYTES = 65536
MAX_VID = 1023
MAX_COUNT = 2**40
MAX_OBSTACLES = 256
MAX_TELEMETRY_FIELDS = 64
MAX_TELEMETRY_KEY = 64
MAX_STATUS = 32
MAX_FRAME_PAYLOAD = 2048
MAX_CONTACTS = 512        # sonar contacts of one vehicle in one Sensing message (the largest fits MAX_BYTES)
MAX_RELAY = 4096          # peer messages bundled in one Tick (the Tick's MAX_BYTES binds first)
COV_SYMMETRY_RTOL = 1e-6
COV_SYMMETRY_ATOL = 1e-9
REASONS = frozenset({"malformed", "version", "schema", "nonfinite", "oversize", "auth", "type"})


class MessageError(ValueError):
    """A message that cannot be encoded or decoded; ``reason`` is a short machine-usable code."""

    def __init__(self, reason: str, detail: str = "") -> None:
        if reason not in REASONS:
            reason = "malformed"
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


# --- field specifications ----------------------------------------------------------------------
# Each spec normalizes one field value. ``strict`` is True on the decode path: the value comes from
# msgpack and must already have the exact wire type (a float field must hold a float, a sequence
# must be a msgpack array). On the construction path numpy arrays / scalars and ints are accepted.

def _is_int(v: Any, strict: bool) -> bool:
    if isinstance(v, bool) or isinstance(v, np.bool_):
        return False
    return type(v) is int if strict else isinstance(v, (int, np.integer))


def _int(v: Any, lo: int, hi: int, name: str, strict: bool) -> int:
    if not _is_int(v, strict):
        raise MessageError("schema", f"{name} must be an int")
    v = int(v)
    if not lo <= v <= hi:
        raise MessageError("schema", f"{name}={v} outside [{lo}, {hi}]")
    return v


def _float(v: Any, name: str, strict: bool, lo: float | None = None, lo_open: bool = False) -> float:
    if strict:
        if type(v) is not float:
            raise MessageError("schema", f"{name} must be a float")
    elif isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise MessageError("schema", f"{name} must be a number")
    v = float(v)
    if not math.isfinite(v):
        raise MessageError("nonfinite", f"{name} is not finite")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise MessageError("schema", f"{name}={v!r} must be {'>' if lo_open else '>='} {lo}")
    return v


def _seq(v: Any, name: str, strict: bool) -> list:
    if strict:
        if type(v) is not list:
            raise MessageError("schema", f"{name} must be an array")
        return v
    if isinstance(v, np.ndarray):
        return list(v.reshape(-1))
    if isinstance(v, (list, tuple)):
        return list(v)
    raise MessageError("schema", f"{name} must be a sequence")


def _map(v: Any, name: str, strict: bool) -> Mapping:
    if strict:
        if type(v) is not dict:
            raise MessageError("schema", f"{name} must be a map")
    elif not isinstance(v, Mapping):
        raise MessageError("schema", f"{name} must be a mapping")
    return v


def _all_finite_floats(items: list | tuple) -> bool:
    """Every item is exactly a float and finite (a sum of floats is finite only if each one is; an
    overflowing sum of finite floats answers False and leaves the item-by-item check to decide)."""
    if not all(type(x) is float for x in items):
        return False
    total = sum(items)
    return total - total == 0.0


def _all_ints_in(items, lo: int, hi: int) -> bool:
    return all(type(x) is int and lo <= x <= hi for x in items)


@dataclasses.dataclass(frozen=True)
class _Int:
    lo: int
    hi: int

    def __call__(self, v: Any, name: str, strict: bool) -> int:
        return _int(v, self.lo, self.hi, name, strict)


@dataclasses.dataclass(frozen=True)
class _Float:
    lo: float | None = None
    lo_open: bool = False

    def __call__(self, v: Any, name: str, strict: bool) -> float:
        return _float(v, name, strict, self.lo, self.lo_open)


@dataclasses.dataclass(frozen=True)
class _Vec:
    n: int

    def __call__(self, v: Any, name: str, strict: bool) -> tuple[float, ...]:
        if (type(v) is list or (not strict and type(v) is tuple)) and len(v) == self.n \
                and _all_finite_floats(v):
            return tuple(v)           # the common case, decided in bulk; anything else below
        items = _seq(v, name, strict)
        if len(items) != self.n:
            raise MessageError("schema", f"{name} must have {self.n} elements, got {len(items)}")
        return tuple(_float(x, f"{name}[{i}]", strict) for i, x in enumerate(items))


@dataclasses.dataclass(frozen=True)
class _Cov4:
    def __call__(self, v: Any, name: str, strict: bool) -> tuple[float, ...]:
        flat = _Vec(16)(v, name, strict)
        tol = COV_SYMMETRY_ATOL + COV_SYMMETRY_RTOL * max(abs(x) for x in flat)
        for i in range(4):  # 16 numbers: plain Python is faster than numpy here
            if flat[5 * i] < -tol:
                raise MessageError("schema", f"{name} has a negative variance")
            for j in range(i + 1, 4):
                if abs(flat[4 * i + j] - flat[4 * j + i]) > tol:
                    raise MessageError("schema", f"{name} is not symmetric")
        return flat


@dataclasses.dataclass(frozen=True)
class _VecOrEmpty:
    """Either no element or exactly ``n`` floats (an optional block)."""
    n: int

    def __call__(self, v: Any, name: str, strict: bool) -> tuple[float, ...]:
        items = _seq(v, name, strict)
        if len(items) not in (0, self.n):
            raise MessageError("schema", f"{name} must have 0 or {self.n} elements, got {len(items)}")
        return tuple(_float(x, f"{name}[{i}]", strict) for i, x in enumerate(items))


@dataclasses.dataclass(frozen=True)
class _IntTuple:
    max_len: int
    lo: int
    hi: int

    def __call__(self, v: Any, name: str, strict: bool) -> tuple[int, ...]:
        if ((type(v) is list or (not strict and type(v) is tuple)) and len(v) <= self.max_len
                and _all_ints_in(v, self.lo, self.hi) and len(set(v)) == len(v)):
            return tuple(v)           # the common case, decided in bulk; anything else below
        items = _seq(v, name, strict)
        if len(items) > self.max_len:
            raise MessageError("schema", f"{name} has more than {self.max_len} elements")
        out = tuple(_int(x, self.lo, self.hi, f"{name}[{i}]", strict) for i, x in enumerate(items))
        if len(set(out)) != len(out):
            raise MessageError("schema", f"{name} has duplicate elements")
        return out


@dataclasses.dataclass(frozen=True)
class _IntMap:
    max_len: int

    def __call__(self, v: Any, name: str, strict: bool) -> dict[int, int]:
        if (type(v) is dict and len(v) <= self.max_len and _all_ints_in(v.keys(), 0, MAX_VID)
                and _all_ints_in(v.values(), 0, MAX_COUNT)):
            return dict(sorted(v.items()))   # the common case, decided in bulk; anything else below
        m = _map(v, name, strict)
        if len(m) > self.max_len:
            raise MessageError("schema", f"{name} has more than {self.max_len} entries")
        out = {}
        for key, val in m.items():
            k = _int(key, 0, MAX_VID, f"{name} key", strict)
            out[k] = _int(val, 0, MAX_COUNT, f"{name}[{k}]", strict)
        if len(out) != len(m):
            raise MessageError("schema", f"{name} has duplicate keys")
        return dict(sorted(out.items()))


@dataclasses.dataclass(frozen=True)
class _StrFloatMap:
    max_len: int
    max_key: int

    def __call__(self, v: Any, name: str, strict: bool) -> dict[str, float]:
        m = _map(v, name, strict)
        if len(m) > self.max_len:
            raise MessageError("schema", f"{name} has more than {self.max_len} entries")
        out = {}
        for key, val in m.items():
            if type(key) is not str or not 0 < len(key) <= self.max_key:
                raise MessageError("schema", f"{name} keys must be strings of 1..{self.max_key} chars")
            out[key] = _float(val, f"{name}[{key!r}]", strict)
        return out


@dataclasses.dataclass(frozen=True)
class _Str:
    max_len: int

    def __call__(self, v: Any, name: str, strict: bool) -> str:
        if type(v) is not str or not 0 < len(v) <= self.max_len:
            raise MessageError("schema", f"{name} must be a string of 1..{self.max_len} chars")
        return v


@dataclasses.dataclass(frozen=True)
class _Bytes:
    max_len: int

    def __call__(self, v: Any, name: str, strict: bool) -> bytes:
        if strict:
            if type(v) is not bytes:
                raise MessageError("schema", f"{name} must be bytes")
        elif isinstance(v, (bytearray, memoryview)):
            v = bytes(v)
        elif not isinstance(v, bytes):
            raise MessageError("schema", f"{name} must be bytes")
        if not 0 < len(v) <= self.max_len:
            raise MessageError("schema", f"{name} must hold 1..{self.max_len} bytes")
        return v


@dataclasses.dataclass(frozen=True)
class _BytesTuple:
    """Up to ``max_len`` byte strings of 1..``max_each`` bytes (relayed wire messages)."""
    max_len: int
    max_each: int

    def __call__(self, v: Any, name: str, strict: bool) -> tuple[bytes, ...]:
        items = _seq(v, name, strict)
        if len(items) > self.max_len:
            raise MessageError("schema", f"{name} has more than {self.max_len} elements")
        return tuple(_Bytes(self.max_each)(x, f"{name}[{i}]", strict) for i, x in enumerate(items))


@dataclasses.dataclass(frozen=True)
class _Bool:
    def __call__(self, v: Any, name: str, strict: bool) -> bool:
        if type(v) is bool or (not strict and isinstance(v, np.bool_)):
            return bool(v)
        raise MessageError("schema", f"{name} must be a bool")


def _obstacle(v: Any, name: str, strict: bool) -> dict[str, Any]:
    if not strict and not isinstance(v, Mapping) and hasattr(v, "to_dict"):
        v = v.to_dict()
    m = _map(v, name, strict)
    kind = m.get("kind")
    if type(kind) is not str or kind not in WIRE_FIELDS:
        raise MessageError("schema", f"{name}.kind must be one of {sorted(WIRE_FIELDS)}")
    spec = WIRE_FIELDS[kind]
    allowed = {"kind", "id"} | {f for f, _ in spec}
    extra = set(m) - allowed
    if extra:
        raise MessageError("schema", f"{name} ({kind}) has unknown fields {sorted(map(str, extra))}")
    out: dict[str, Any] = {"kind": kind}
    for field, positive in spec:
        if field not in m:
            raise MessageError("schema", f"{name} ({kind}) misses field {field!r}")
        out[field] = _float(m[field], f"{name}.{field}", strict, 0.0 if positive else None, positive)
    if "id" in m:
        out["id"] = _int(m["id"], 0, MAX_COUNT, f"{name}.id", strict)
    return out


@dataclasses.dataclass(frozen=True)
class _Obstacles:
    max_len: int

    def __call__(self, v: Any, name: str, strict: bool) -> tuple[dict[str, Any], ...]:
        items = _seq(v, name, strict)
        if len(items) > self.max_len:
            raise MessageError("schema", f"{name} has more than {self.max_len} obstacles")
        return tuple(_obstacle(x, f"{name}[{i}]", strict) for i, x in enumerate(items))


@dataclasses.dataclass(frozen=True)
class _Contacts:
    """Sonar contacts: up to ``max_len`` arrays of 5 finite floats
    ``(t >= 0, range >= 0, bearing, elevation, intensity)`` (world/sonar.py)."""
    max_len: int

    def __call__(self, v: Any, name: str, strict: bool) -> tuple[tuple[float, ...], ...]:
        items = _seq(v, name, strict)
        if len(items) > self.max_len:
            raise MessageError("schema", f"{name} has more than {self.max_len} contacts")
        out = []
        for i, c in enumerate(items):
            t, r, b, e, a = _Vec(5)(c, f"{name}[{i}]", strict)
            if t < 0 or r < 0:
                raise MessageError("schema", f"{name}[{i}] has a negative time or range")
            if abs(b) > 4.0 or abs(e) > 2.0:
                raise MessageError("schema", f"{name}[{i}] bearing/elevation outside [-pi, pi] / [-pi/2, pi/2]")
            out.append((t, r, b, e, a))
        return tuple(out)


VID = _Int(0, MAX_VID)
COUNT = _Int(0, MAX_COUNT)
TIME = _Float(lo=0.0)
FLOAT = _Float()


# --- message types -----------------------------------------------------------------------------

class Message:
    """Base of all message types. Subclasses are frozen dataclasses with ``TYPE`` and ``SPEC``."""

    TYPE: ClassVar[str] = ""
    SPEC: ClassVar[dict[str, Any]] = {}

    def __post_init__(self) -> None:
        for name, spec in self.SPEC.items():
            object.__setattr__(self, name, spec(getattr(self, name), name, False))

    def body(self) -> dict[str, Any]:
        """The wire body: field name -> plain msgpack-able value."""
        return {name: getattr(self, name) for name in self.SPEC}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Estimate(Message):
    """A vehicle's broadcast estimate of its own planar state.

    ``tx_pos`` is the sender's TRUE (x, y) at transmission: physical-medium metadata used only by
    the channel model to compute range. Guidance must never read it.
    """

    TYPE: ClassVar[str] = "estimate"
    sender: int
    seq: int                       # per-sender count, starts at 1
    t: float                       # sim time of the estimate, s
    pos: tuple[float, float, float]  # NED x, y, z, m
    vel: tuple[float, float]       # over-ground NED (vx, vy), m/s
    heading: float                 # rad
    speed: float                   # m/s
    cov: tuple[float, ...]         # row-major 4x4 covariance of [x, y, vx, vy]
    tx_pos: tuple[float, float]    # sender's true (x, y) at transmission (channel model only)
    intent: tuple[float, ...] = ()  # () or (u_c m/s, psi_c rad, r_c rad/s, parking 0/1): the command
    poll: int = -1                 # -1: an own-state report; else a poll request to vehicle `poll`
    SPEC: ClassVar[dict[str, Any]] = {
        "sender": VID, "seq": _Int(1, MAX_COUNT), "t": TIME, "pos": _Vec(3), "vel": _Vec(2),
        "heading": FLOAT, "speed": FLOAT, "cov": _Cov4(), "tx_pos": _Vec(2),
        "intent": _VecOrEmpty(4), "poll": _Int(-1, MAX_VID),
    }

    def cov_matrix(self) -> np.ndarray:
        """The covariance as a (4, 4) array."""
        return np.asarray(self.cov, dtype=float).reshape(4, 4)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Frame(Message):
    """One acoustic frame a vehicle's modem put on the water (physical modems, issue 12).

    ``payload`` is the frame's bytes (comms/acoustic/payload.py): the only thing the receiver's
    vehicle may use. ``t`` (send time), ``tx_pos`` (the sender's TRUE x, y, z at transmission) and
    ``kind`` are medium metadata for the receiver's medium model (propagation, collisions,
    half-duplex); guidance never reads them. ``seq`` counts every frame of the sender (1, 2, ...):
    the lockstep protocol's per-sender count, shared with :class:`Estimate`.
    """

    TYPE: ClassVar[str] = "frame"
    sender: int
    seq: int
    t: float
    kind: str
    payload: bytes
    tx_pos: tuple[float, float, float]
    SPEC: ClassVar[dict[str, Any]] = {
        "sender": VID, "seq": _Int(1, MAX_COUNT), "t": TIME, "kind": _Str(16),
        "payload": _Bytes(MAX_FRAME_PAYLOAD), "tx_pos": _Vec(3),
    }


PEER_TYPES = frozenset({"estimate", "frame"})   # what travels on fleet/estimate/{vid}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Sensing(Message):
    """Obstacles the world reports to one vehicle at tick ``k`` (wire form of comms.obstacles), and
    the contacts of its sonar's pings during tick ``k - 1`` (world/sonar.py; empty without sonar)."""

    TYPE: ClassVar[str] = "sensing"
    k: int
    vehicle: int
    t: float
    obstacles: tuple[dict[str, Any], ...] = ()
    contacts: tuple[tuple[float, ...], ...] = ()   # sonar: (t, range, bearing, elevation, intensity), no ids
    SPEC: ClassVar[dict[str, Any]] = {"k": COUNT, "vehicle": VID, "t": TIME,
                                      "obstacles": _Obstacles(MAX_OBSTACLES), "contacts": _Contacts(MAX_CONTACTS)}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Truth(Message):
    """A vehicle's result of tick ``k``: its true 12-state at the tick's end (for the world's logs
    and sensing) and ``sent``, its cumulative Estimate count after the tick (what closes the tick)."""

    TYPE: ClassVar[str] = "truth"
    sender: int
    k: int
    t: float
    x: tuple[float, ...]
    sent: int
    SPEC: ClassVar[dict[str, Any]] = {"sender": VID, "k": COUNT, "t": TIME, "x": _Vec(12), "sent": COUNT}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Tick(Message):
    """The coordinator's tick. ``counts[s]`` = cumulative Estimate messages sender ``s`` has
    published up to the end of the previous tick. ``relay``: the peer messages (Estimate or Frame
    wire bytes, as their senders encoded them) the live vehicles broadcast during the previous
    tick, in (sender, seq) order: the world collects them and hands every vehicle one bundle
    (covered by this message's tag; the world checked each one's own on receipt).
    ``same_sensing``: the vehicles that get no ``Sensing(k)`` because their sensed obstacle set
    is the one of their last Sensing (issue 22: the world sends sensing only when it changes)."""

    TYPE: ClassVar[str] = "tick"
    k: int
    t: float
    dt: float
    counts: dict[int, int] = dataclasses.field(default_factory=dict)
    stop: bool = False
    alive: tuple[int, ...] = ()
    relay: tuple[bytes, ...] = ()
    same_sensing: tuple[int, ...] = ()
    SPEC: ClassVar[dict[str, Any]] = {"k": COUNT, "t": TIME, "dt": _Float(lo=0.0, lo_open=True),
                                      "counts": _IntMap(MAX_VID + 1), "stop": _Bool(),
                                      "alive": _IntTuple(MAX_VID + 1, 0, MAX_VID),
                                      "relay": _BytesTuple(MAX_RELAY, MAX_BYTES),
                                      "same_sensing": _IntTuple(MAX_VID + 1, 0, MAX_VID)}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Ack(Message):
    """A vehicle's acknowledgement of tick ``k``; ``sent`` = cumulative Estimate count after it.
    Sent for the stop tick (``status="done"``); a normal tick's result is its :class:`Truth`."""

    TYPE: ClassVar[str] = "ack"
    sender: int
    k: int
    sent: int
    status: str = "ok"             # "ok" / "done" / "error:..." (<= 32 chars)
    SPEC: ClassVar[dict[str, Any]] = {"sender": VID, "k": COUNT, "sent": COUNT,
                                      "status": _Str(MAX_STATUS)}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Telemetry(Message):
    """Free-form scalar telemetry of one vehicle (<= 64 finite floats)."""

    TYPE: ClassVar[str] = "telemetry"
    sender: int
    k: int
    t: float
    fields: dict[str, float] = dataclasses.field(default_factory=dict)
    SPEC: ClassVar[dict[str, Any]] = {"sender": VID, "k": COUNT, "t": TIME,
                                      "fields": _StrFloatMap(MAX_TELEMETRY_FIELDS, MAX_TELEMETRY_KEY)}


TYPES: dict[str, type[Message]] = {c.TYPE: c for c in (Estimate, Frame, Sensing, Truth, Tick, Ack,
                                                       Telemetry)}


# --- encode / decode ---------------------------------------------------------------------------

def _signed_part(version: Any, type_: Any, body: Any) -> bytes:
    return msgpack.packb([version, type_, body], use_bin_type=True)


def encode(msg: Message, key: bytes | None = None) -> bytes:
    """The wire bytes of ``msg``; tagged with HMAC-SHA256 under ``key`` when it is given."""
    if not isinstance(msg, Message) or type(msg).TYPE not in TYPES:
        raise MessageError("type", f"not a message: {type(msg).__name__}")
    body = msg.body()
    if key is None:
        data = msgpack.packb([SCHEMA_VERSION, msg.TYPE, body, None], use_bin_type=True)
    else:   # the envelope is the signed 3-array with a 4th element: the same bytes, packed once
        signed = _signed_part(SCHEMA_VERSION, msg.TYPE, body)
        data = b"\x94" + signed[1:] + msgpack.packb(auth.tag(key, signed), use_bin_type=True)
    if len(data) > MAX_BYTES:
        raise MessageError("oversize", f"{len(data)} bytes > {MAX_BYTES}")
    return data


def _signed_bytes(data, version: Any, type_: Any, body: Any, tag: bytes) -> bytes:
    """The bytes the tag must cover: ``[version, type, body]`` as a 3-array. Taken from the wire
    bytes themselves when the envelope is a fixarray of 4 that ends with the tag packed as the
    encoder packs it (no re-packing of the body); re-packed otherwise."""
    packed_tag = msgpack.packb(tag, use_bin_type=True)
    raw = bytes(data)
    if raw[:1] == b"\x94" and raw.endswith(packed_tag):
        return b"\x93" + raw[1:len(raw) - len(packed_tag)]
    return _signed_part(version, type_, body)


def _no_duplicates(pairs: list[tuple[Any, Any]]) -> dict:
    out = dict(pairs)
    if len(out) != len(pairs):
        raise ValueError("duplicate map key")
    return out


def _decode(data: Any, key: bytes | None, expect: str | set | frozenset | None) -> Message:
    if hasattr(data, "to_bytes") and not isinstance(data, (bytes, bytearray, memoryview, int)):
        data = data.to_bytes()  # zenoh.ZBytes
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise MessageError("malformed", f"expected bytes, got {type(data).__name__}")
    if len(data) > MAX_BYTES:
        raise MessageError("oversize", f"{len(data)} bytes > {MAX_BYTES}")
    try:
        obj = msgpack.unpackb(bytes(data), raw=False, strict_map_key=False, use_list=True,
                              object_pairs_hook=_no_duplicates)
    except Exception as exc:  # FormatError, ExtraData, StackError, ValueError, TypeError, ...
        raise MessageError("malformed", f"not msgpack ({type(exc).__name__})") from None
    if type(obj) is not list or len(obj) != 4:
        raise MessageError("malformed", "envelope must be a 4-element array")
    version, type_, body, tag = obj
    if type(version) is not int:
        raise MessageError("malformed", "version must be an int")
    if version != SCHEMA_VERSION:
        raise MessageError("version", f"version {version} != {SCHEMA_VERSION}")
    if type(type_) is not str:
        raise MessageError("malformed", "type must be a string")
    if type(body) is not dict:
        raise MessageError("malformed", "body must be a map")
    if tag is not None and type(tag) is not bytes:
        raise MessageError("malformed", "tag must be bytes or nil")
    if key is not None:
        if tag is None:
            raise MessageError("auth", "missing tag")
        if not auth.verify(key, _signed_bytes(data, version, type_, body, tag), tag):
            raise MessageError("auth", "bad tag")
    cls = TYPES.get(type_)
    if cls is None:
        raise MessageError("type", f"unknown message type {type_[:32]!r}")
    if expect is not None:
        allowed = {expect} if isinstance(expect, str) else set(expect)
        if type_ not in allowed:
            raise MessageError("type", f"unexpected message type {type_!r}")
    names = set(cls.SPEC)
    if set(body) != names:
        missing = sorted(names - set(body))
        extra = sorted(map(repr, set(body) - names))[:4]
        raise MessageError("schema", f"{type_}: missing {missing}, unknown {extra}")
    msg = object.__new__(cls)  # fields validated strictly here; skip the lenient __post_init__
    for name, spec in cls.SPEC.items():
        object.__setattr__(msg, name, spec(body[name], name, True))
    return msg


def decode(data: bytes, key: bytes | None = None, *,
           expect: str | set | frozenset | None = None) -> Message:
    """The message in ``data``; raises :class:`MessageError` (only) for any bad input.

    With ``key`` the tag must be present and valid. ``expect`` restricts the accepted types.
    """
    try:
        return _decode(data, key, expect)
    except MessageError:
        raise
    except Exception as exc:  # defensive: the contract is "MessageError or a valid message"
        raise MessageError("malformed", f"{type(exc).__name__}") from None
