"""TEST-ONLY fault injection: a fleet member that publishes junk besides its normal traffic (issue 25).

A vehicle process started with the environment variable :data:`JUNK_ENV` set to its own id (only
tests set it: tests/test_member_junk_system.py; nothing in the CLI, the scenario or the launcher
does) keeps running its normal lockstep traffic and, after its result of every
:data:`EVERY`-th tick, publishes on every fleet key (its own and its peers' estimate, truth, ack,
telemetry and sensing keys, and the tick key) a batch of messages that the receivers must drop:
malformed (random bytes, truncated), wrong schema version, NaN-carrying (validly signed),
mistyped (a valid message of a type the key does not carry), oversized, untagged, claiming
another sender (valid tag, the id field disagrees with the key), and replays of its own earlier
messages and of the world's earlier Tick and Sensing. Each item carries the drop reason its
receivers must count, and the batch is logged (``junk`` records) so a test can check every
process's counters against what it was sent.

Pure: this module builds bytes; the vehicle shell (vehicle/node.py) publishes them. It draws no
random number from the run's streams (random bytes come from a generator seeded by the tick and
the vehicle id alone), so the injecting vehicle's own trajectory does not move.

Out of reach, by design: a member holding the run's shared secret can sign a message that is
valid in every respect (right key, right sender id, right tag) in another member's name; no
content check can tell it from the real one (that needs per-member keys, not in this project).
"""
from __future__ import annotations

from typing import NamedTuple

import msgpack
import numpy as np

from comms import auth, keys
from comms.inbox import REPLAYED
from comms.messages import MAX_BYTES, SCHEMA_VERSION, Ack, Estimate, Sensing, Telemetry, Tick, Truth, encode

JUNK_ENV = "AUVFLEET_TEST_MEMBER_JUNK"   # test-only: the id of the vehicle that injects
EVERY = 7                                # inject after ticks k with k % EVERY == FIRST
FIRST = 3


class Junk(NamedTuple):
    key: str          # fleet key (no namespace)
    payload: bytes
    reason: str       # the drop reason every receiver of ``key`` must count


def enabled_for(vid: int, env) -> bool:
    """Whether vehicle ``vid`` injects junk (``env``: the process environment)."""
    value = env.get(JUNK_ENV, "").strip()
    return value != "" and value == str(int(vid))


def receivers(key: str, ids) -> list[str]:
    """Which processes subscribe to fleet key ``key``: "world" or "vehicle-<id>"."""
    fam = key.split("/")[1]
    if fam in ("estimate", "truth", "ack", "telemetry"):
        return ["world"]
    if fam == "tick":
        return [f"vehicle-{i}" for i in ids]
    if fam == "sensing":
        return [f"vehicle-{key.rsplit('/', 1)[1]}"]
    return []


def _signed(secret: bytes | None, type_: str, body: dict, version: int = SCHEMA_VERSION) -> bytes:
    inner = msgpack.packb([version, type_, body], use_bin_type=True)
    tag = auth.tag(secret, inner) if secret else None
    return msgpack.packb([version, type_, body, tag], use_bin_type=True)


def _samples(vid: int, other: int, k: int, t: float) -> dict[str, dict]:
    """A valid message of each type in vehicle ``vid``'s name, as (type, body) per key family."""
    cov = tuple(float(v) for v in np.eye(4).ravel())
    est = Estimate(sender=vid, seq=10**6 + k, t=t, pos=(0.0, 0.0, 10.0), vel=(1.0, 0.0), heading=0.0,
                   speed=1.0, cov=cov, tx_pos=(0.0, 0.0))
    return {
        "estimate": {"msg": est, "nan": ("pos", [float("nan"), 0.0, 10.0])},
        "truth": {"msg": Truth(sender=vid, k=k, t=t, x=(0.0,) * 12, sent=0), "nan": ("x", [float("nan")] * 12)},
        "ack": {"msg": Ack(sender=vid, k=k, sent=0, status="ok"), "nan": None},
        "telemetry": {"msg": Telemetry(sender=vid, k=k, t=t, fields={"a": 1.0}), "nan": ("fields", {"a": float("nan")})},
        "sensing": {"msg": Sensing(k=k, vehicle=vid, t=t), "nan": ("t", float("nan"))},
        "tick": {"msg": Tick(k=k, t=t, dt=1.0), "nan": ("dt", float("nan"))},
    }


def _as(msg, field: str, value: int):
    """``msg`` with its id field set to ``value`` (claiming another sender)."""
    import dataclasses
    return dataclasses.replace(msg, **{field: value})


def batch(secret: bytes | None, vid: int, ids, k: int, t: float,
          replays: dict[str, bytes]) -> list[Junk]:
    """The junk vehicle ``vid`` publishes after tick ``k`` (sim time ``t``). ``replays``: the bytes of
    earlier messages to publish again, by fleet key (its own estimate, truth and telemetry of
    earlier ticks; the world's Tick and its own Sensing of the previous tick)."""
    peers = [i for i in ids if i != vid]
    other = peers[0] if peers else (vid + 1) % 1024
    rnd = np.random.default_rng([k, vid, 25])         # not a run stream: draws of the run do not move
    samples = _samples(vid, other, k, t)
    out: list[Junk] = []
    targets = [keys.estimate(vid), keys.truth(vid), keys.ack(vid), keys.telemetry(vid), keys.TICK,
               keys.sensing(vid)] + ([keys.estimate(other), keys.truth(other), keys.sensing(other)] if peers else [])
    for key in targets:
        fam = key.split("/")[1]
        s = samples[fam]
        msg = s["msg"]
        good = encode(msg, secret)
        body = msg.body()
        out.append(Junk(key, b"\xc1" + rnd.bytes(63), "malformed"))            # 0xc1: never valid msgpack
        out.append(Junk(key, good[: len(good) // 2], "malformed"))              # truncated
        out.append(Junk(key, _signed(secret, msg.TYPE, body, SCHEMA_VERSION + 1), "version"))
        if s["nan"] is not None:
            name, value = s["nan"]
            out.append(Junk(key, _signed(secret, msg.TYPE, {**body, name: value}), "nonfinite"))
        wrong = samples["truth" if fam in ("estimate", "tick") else "estimate"]["msg"]
        out.append(Junk(key, encode(wrong, secret), "type"))                   # mistyped for the key
        out.append(Junk(key, good + b"\x00" * (MAX_BYTES + 1 - len(good)), "oversize"))
        if secret:
            out.append(Junk(key, encode(msg), "auth"))                         # untagged
            out.append(Junk(key, encode(msg, bytes(reversed(secret))), "auth"))  # another key's tag
        key_id = keys.parse_vid(key)
        if key_id is not None:
            field = "vehicle" if fam == "sensing" else "sender"
            claimed = other if key_id == vid else vid
            if claimed != key_id:
                out.append(Junk(key, encode(_as(msg, field, claimed), secret), "forged"))
    for key, payload in sorted(replays.items()):
        out.append(Junk(key, payload, REPLAYED))
    return out


def due(k: int) -> bool:
    return k % EVERY == FIRST
