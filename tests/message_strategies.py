"""Hypothesis strategies for every fleet message type, generated from the types' wire specs.

``valid_messages()`` draws a message of any type in ``comms.messages.TYPES``; each field's values
come from its ``SPEC`` entry (``_Int`` ranges, ``_Float`` lower bounds, vector lengths, a
symmetric positive semi-definite covariance, bounded strings / bytes / maps, obstacle wire
tables from ``comms.obstacles.WIRE_FIELDS``). ``wire_key(msg)`` is the key a well-behaved sender
publishes it on. ``mutations()`` draws what a broken or hostile sender could do to those bytes,
with the drop reasons the inbox may give for it (None: the mutated message may still be valid).
"""
from __future__ import annotations

import math
from typing import Any

import msgpack
from hypothesis import strategies as st

from comms import auth, keys
from comms import messages as M
from comms.obstacles import WIRE_FIELDS

FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf])


def _float(spec: M._Float) -> st.SearchStrategy:
    if spec.lo is None:
        return FINITE
    return st.floats(spec.lo, spec.lo + 1e6, exclude_min=spec.lo_open, allow_nan=False)


@st.composite
def _cov4(draw) -> list[float]:
    var = [draw(st.floats(0.0, 100.0)) for _ in range(4)]
    c = [[var[i] if i == j else 0.0 for j in range(4)] for i in range(4)]
    i, j = draw(st.sampled_from([(0, 1), (0, 2), (1, 3), (2, 3)]))
    r = draw(st.floats(-1.0, 1.0))
    c[i][j] = c[j][i] = r * math.sqrt(var[i] * var[j])
    return [x for row in c for x in row]


@st.composite
def _obstacle(draw) -> dict[str, Any]:
    kind = draw(st.sampled_from(sorted(WIRE_FIELDS)))
    out: dict[str, Any] = {"kind": kind}
    for name, positive in WIRE_FIELDS[kind]:
        out[name] = draw(st.floats(1e-3, 1e3) if positive else FINITE)
    if draw(st.booleans()):
        out["id"] = draw(st.integers(0, M.MAX_COUNT))
    return out


def _contact() -> st.SearchStrategy:
    """One sonar contact: (t >= 0, range >= 0, bearing in [-pi, pi], elevation, intensity)."""
    return st.tuples(st.floats(0.0, 1e6), st.floats(0.0, 1e3), st.floats(-math.pi, math.pi),
                     st.floats(-math.pi / 2, math.pi / 2), FINITE).map(list)


def value_of(spec: Any) -> st.SearchStrategy:
    """Valid wire values of one field, from its spec object."""
    if isinstance(spec, M._Int):
        return st.integers(spec.lo, spec.hi)
    if isinstance(spec, M._Float):
        return _float(spec)
    if isinstance(spec, M._Cov4):
        return _cov4()
    if isinstance(spec, M._Vec):
        return st.lists(FINITE, min_size=spec.n, max_size=spec.n)
    if isinstance(spec, M._VecOrEmpty):
        return st.one_of(st.just([]), st.lists(FINITE, min_size=spec.n, max_size=spec.n))
    if isinstance(spec, M._IntTuple):
        return st.lists(st.integers(spec.lo, spec.hi), max_size=min(spec.max_len, 8), unique=True)
    if isinstance(spec, M._IntMap):
        return st.dictionaries(st.integers(0, M.MAX_VID), st.integers(0, M.MAX_COUNT), max_size=6)
    if isinstance(spec, M._StrFloatMap):
        return st.dictionaries(st.text(min_size=1, max_size=spec.max_key), FINITE, max_size=6)
    if isinstance(spec, M._Str):
        return st.text(min_size=1, max_size=spec.max_len)
    if isinstance(spec, M._Bytes):
        return st.binary(min_size=1, max_size=min(spec.max_len, 64))
    if isinstance(spec, M._BytesTuple):
        return st.lists(st.binary(min_size=1, max_size=64), max_size=4)
    if isinstance(spec, M._Bool):
        return st.booleans()
    if isinstance(spec, M._Obstacles):
        return st.lists(_obstacle(), max_size=4)
    if isinstance(spec, M._Contacts):
        return st.lists(_contact(), max_size=6)
    raise TypeError(f"no strategy for spec {spec!r}: add one (a new field kind in comms/messages.py)")


def message_of(cls: type) -> st.SearchStrategy:
    return st.fixed_dictionaries({name: value_of(spec) for name, spec in cls.SPEC.items()}) \
        .map(lambda body: cls(**body))


def valid_messages() -> st.SearchStrategy:
    return st.one_of(*[message_of(cls) for _, cls in sorted(M.TYPES.items())])


def wire_key(msg: M.Message, namespace: str = "auvfleet/fuzz/") -> str:
    """The key a well-behaved sender publishes ``msg`` on."""
    t = msg.TYPE
    if t in M.PEER_TYPES:
        return namespace + keys.estimate(msg.sender)           # type: ignore[attr-defined]
    if t == "tick":
        return namespace + keys.TICK
    if t == "sensing":
        return namespace + keys.sensing(msg.vehicle)           # type: ignore[attr-defined]
    return namespace + {"truth": keys.truth, "ack": keys.ack, "telemetry": keys.telemetry}[t](msg.sender)  # type: ignore[attr-defined]


def signed(version: Any, type_: Any, body: Any, key: bytes | None) -> bytes:
    """An envelope as a sender holding ``key`` would build it (the tag covers whatever is inside)."""
    inner = msgpack.packb([version, type_, body], use_bin_type=True)
    tag = auth.tag(key, inner) if key is not None else None
    return msgpack.packb([version, type_, body, tag], use_bin_type=True)


BAD_VALUES = st.one_of(BAD_NUMBERS, st.text(max_size=3), st.none(), st.booleans(), st.just([]),
                       st.just({"x": 1.0}), st.integers(-(2**63), -1), st.integers(2**41, 2**63 - 1),
                       st.binary(max_size=3), st.floats(-1e6, 1e6))


@st.composite
def mutations(draw, msg: M.Message, key: bytes) -> tuple[str, str, bytes, set[str] | None, dict | None]:
    """``(what, wire key, bytes, reasons, body)``: a mutation of ``msg``'s wire form; ``reasons``
    the drop reasons the inbox may count (None: still possibly valid); ``body`` the body the
    mutated message carries when it is re-signed (what an accepted message must equal)."""
    k = wire_key(msg)
    good = M.encode(msg, key)
    body = msg.body()
    what = draw(st.sampled_from(["truncate", "flip", "garbage", "retype", "field", "drop_field",
                                 "extra_field", "no_tag", "wrong_key", "version", "oversize",
                                 "other_sender", "wrong_key_family", "replay"]))
    if what == "truncate":
        n = draw(st.integers(0, len(good) - 1))
        return what, k, good[:n], {"malformed"}, None
    if what == "flip":
        i = draw(st.integers(0, len(good) - 1))
        b = bytearray(good)
        b[i] ^= draw(st.integers(1, 255))
        return what, k, bytes(b), set(M.REASONS) | {"forged"}, None
    if what == "garbage":
        return what, k, draw(st.binary(max_size=64)), set(M.REASONS), None
    if what == "retype":
        other = draw(st.sampled_from(sorted(set(M.TYPES) - {msg.TYPE}) + ["nope", ""]))
        return what, k, signed(M.SCHEMA_VERSION, other, body, key), {"type", "schema"}, None
    if what == "field":
        name = draw(st.sampled_from(sorted(body)))
        bad = dict(body, **{name: draw(BAD_VALUES)})
        return what, k, signed(M.SCHEMA_VERSION, msg.TYPE, bad, key), None, bad
    if what == "drop_field":
        name = draw(st.sampled_from(sorted(body)))
        return what, k, signed(M.SCHEMA_VERSION, msg.TYPE, {n: v for n, v in body.items() if n != name},
                               key), {"schema"}, None
    if what == "extra_field":
        return what, k, signed(M.SCHEMA_VERSION, msg.TYPE, dict(body, extra=1.0), key), {"schema"}, None
    if what == "no_tag":
        return what, k, M.encode(msg), {"auth"}, None
    if what == "wrong_key":
        return what, k, M.encode(msg, bytes(reversed(key)) + b"!"), {"auth"}, None
    if what == "version":
        v = draw(st.sampled_from([0, 2, -1, 2**40]))
        return what, k, signed(v, msg.TYPE, body, key), {"version"}, None
    if what == "oversize":
        return what, k, good + b"\x00" * (M.MAX_BYTES + 1 - len(good)), {"oversize"}, None
    if what == "other_sender":
        field = "vehicle" if msg.TYPE == "sensing" else "sender"
        if field not in body:       # a tick carries no sender: claim to be on another key family
            return what, k.replace("fleet/tick", "fleet/truth/1"), good, {"type"}, None
        claimed = (body[field] + draw(st.integers(1, M.MAX_VID))) % (M.MAX_VID + 1)
        return what, k.rsplit("/", 1)[0] + f"/{claimed}", good, {"forged"}, None
    if what == "wrong_key_family":
        fam = draw(st.sampled_from(["fleet/estimate/1", "fleet/truth/1", "fleet/ack/1", "fleet/tick",
                                    "fleet/sensing/1", "fleet/telemetry/1", "fleet/bogus/1", "x/y"]))
        return what, "auvfleet/fuzz/" + fam, good, None, body
    # replay: the very same bytes again (the inbox validates; the tick protocol drops duplicates)
    return what, k, good, None, body
