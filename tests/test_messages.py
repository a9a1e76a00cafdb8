"""Strict message schemas: round trips, every rejection reason, and fuzzing (only MessageError)."""
from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comms import auth
from comms.messages import (MAX_BYTES, MAX_COUNT, MAX_CONTACTS, MAX_OBSTACLES, SCHEMA_VERSION, TYPES, Ack,
                            Estimate, Frame, MessageError, Sensing, Telemetry, Tick, Truth, decode, encode)

KEY = bytes(range(32))


def estimate(**kw):
    base = dict(sender=3, seq=1, t=12.5, pos=np.array([10.0, -4.0, 20.0]), vel=np.array([1.2, 0.3]),
                heading=0.25, speed=1.24, cov=np.diag([4.0, 4.0, 0.1, 0.1]) + 0.01,
                tx_pos=np.array([10.5, -4.2]))
    base.update(kw)
    return Estimate(**base)


def samples():
    return [
        estimate(),
        Sensing(k=7, vehicle=2, t=0.7, obstacles=(
            {"kind": "circle", "cx": 1.0, "cy": 2.0, "radius": 5.0, "id": 4},
            {"kind": "rectangle", "cx": 0.0, "cy": 0.0, "half_length": 3.0, "half_breadth": 1.0,
             "heading": 0.5},
            {"kind": "ellipse", "cx": -1.0, "cy": 9.0, "semi_major": 4.0, "semi_minor": 2.0,
             "heading": -1.0})),
        Sensing(k=0, vehicle=0, t=0.0),
        Truth(sender=1, k=10, t=1.0, x=np.arange(12, dtype=float), sent=3),
        Tick(k=5, t=0.5, dt=0.1, counts={2: 3, 0: 1}, stop=False, alive=(0, 2)),
        Tick(k=6, t=0.6, dt=0.1, stop=True),
        Tick(k=7, t=0.7, dt=0.1, counts={0: 2}, alive=(0,), relay=(encode(estimate(), KEY), b"\x01")),
        Ack(sender=2, k=5, sent=3, status="ok"),
        Ack(sender=2, k=6, sent=3, status="error:ukf diverged"),
        Telemetry(sender=4, k=9, t=0.9, fields={"d_min": 3.5, "f_par": -0.2}),
        Frame(sender=2, seq=4, t=16.0, kind="report", payload=bytes(range(25)),
              tx_pos=np.array([1.0, 2.0, 10.0])),
    ]


def test_frame_payload_must_be_bytes_of_bounded_size():
    f = dict(sender=2, seq=1, t=0.0, kind="poll", tx_pos=(0.0, 0.0, 0.0))
    assert Frame(**f, payload=bytearray(b"abc")).payload == b"abc"
    for bad in (b"", bytes(2049), "abc", [1, 2]):
        with pytest.raises(MessageError):
            Frame(**f, payload=bad)
    body = {**f, "tx_pos": [0.0, 0.0, 0.0], "payload": "not-bytes"}
    assert reason(raw(SCHEMA_VERSION, "frame", body)) == "schema"


def raw(version, type_, body, tag=None, key=None):
    """Hand-made wire bytes (tagged under key when given)."""
    if key is not None:
        tag = auth.tag(key, msgpack.packb([version, type_, body], use_bin_type=True))
    return msgpack.packb([version, type_, body, tag], use_bin_type=True)


def reason(data, key=None, **kw):
    with pytest.raises(MessageError) as info:
        decode(data, key, **kw)
    return info.value.reason


# --- round trips -------------------------------------------------------------------------------

@pytest.mark.parametrize("key", [None, KEY])
def test_round_trip_every_type(key):
    seen = set()
    for msg in samples():
        data = encode(msg, key)
        assert len(data) <= MAX_BYTES
        back = decode(data, key)
        assert back == msg and type(back) is type(msg)
        seen.add(msg.TYPE)
    assert seen == set(TYPES)


def test_numpy_is_converted_to_plain_python():
    m = estimate()
    assert type(m.pos) is tuple and all(type(v) is float for v in m.pos)
    assert type(m.sender) is int and len(m.cov) == 16
    np.testing.assert_array_equal(m.cov_matrix(), np.diag([4.0, 4.0, 0.1, 0.1]) + 0.01)
    t = Tick(k=np.int64(3), t=np.float32(0.5), dt=0.1, counts={np.int64(1): np.int64(2)}, alive=np.array([1]))
    assert t.counts == {1: 2} and type(next(iter(t.counts))) is int and t.alive == (1,)


def test_construction_validates_too():
    with pytest.raises(MessageError) as e:
        estimate(pos=(0.0, math.nan, 0.0))
    assert e.value.reason == "nonfinite"
    with pytest.raises(MessageError):
        estimate(sender=1024)
    with pytest.raises(MessageError):
        estimate(seq=0)  # per-sender count starts at 1
    with pytest.raises(MessageError):
        Ack(sender=1, k=0, sent=0, status="x" * 33)


def test_decode_accepts_zenoh_like_payload_and_expect():
    class Payload:  # zenoh.ZBytes has to_bytes()
        def __init__(self, b):
            self.b = b

        def to_bytes(self):
            return self.b

    data = encode(estimate(), KEY)
    assert decode(Payload(data), KEY, expect="estimate") == estimate()
    assert decode(data, KEY, expect={"estimate", "tick"}).TYPE == "estimate"
    assert reason(data, KEY, expect="tick") == "type"
    assert reason(data, KEY, expect={"ack", "tick"}) == "type"


# --- every rejection reason --------------------------------------------------------------------

def test_envelope_errors():
    body = estimate().body()
    assert reason(b"") == "malformed"
    assert reason(b"\xc1") == "malformed"                              # never-used msgpack byte
    assert reason(encode(estimate())[:-3]) == "malformed"              # truncated
    assert reason(encode(estimate()) + b"\x00") == "malformed"         # trailing bytes
    assert reason(msgpack.packb([SCHEMA_VERSION, "estimate", body])) == "malformed"   # 3 elements
    assert reason(msgpack.packb({"v": 1})) == "malformed"
    assert reason(raw(True, "estimate", body)) == "malformed"          # bool is not a version
    assert reason(raw(1, 5, body)) == "malformed"
    assert reason(raw(1, "estimate", [1, 2])) == "malformed"
    assert reason(raw(1, "estimate", body, tag="str-tag")) == "malformed"
    assert reason("not bytes") == "malformed"
    assert reason(None) == "malformed"
    assert reason(12345678901234567890) == "malformed"


def test_version_and_type():
    body = estimate().body()
    assert reason(raw(2, "estimate", body)) == "version"
    assert reason(raw(0, "estimate", body)) == "version"
    assert reason(raw(1, "bogus", body)) == "type"


def test_oversize_is_checked_before_unpacking():
    assert reason(b"\x00" * (MAX_BYTES + 1)) == "oversize"
    big = raw(1, "telemetry", {"sender": 1, "k": 1, "t": 0.0, "fields": {"a": 1.0}, "pad": "x" * MAX_BYTES})
    assert reason(big) == "oversize"


def test_auth():
    msg = estimate()
    assert reason(encode(msg, None), KEY) == "auth"                    # missing tag
    assert reason(encode(msg, b"other-key-other-key-other-key-00"), KEY) == "auth"
    body = msg.body()
    forged = dict(body, pos=[0.0, 0.0, 0.0])
    good_tag = msgpack.unpackb(encode(msg, KEY))[3]
    assert reason(raw(1, "estimate", forged, tag=good_tag), KEY) == "auth"   # tampered body
    assert reason(raw(1, "estimate", body, tag=good_tag[:-1]), KEY) == "auth"
    assert decode(encode(msg, KEY), None) == msg                       # no key: tag ignored


def bad_bodies():
    """(type, body, expected reason) for field-level violations, built from valid bodies."""
    est = estimate().body()
    cases = [
        ("estimate", {k: v for k, v in est.items() if k != "cov"}, "schema"),        # missing
        ("estimate", dict(est, extra=1.0), "schema"),                                # extra
        ("estimate", dict(est, sender=-1), "schema"),
        ("estimate", dict(est, sender=1024), "schema"),
        ("estimate", dict(est, sender=2**64 - 1), "schema"),
        ("estimate", dict(est, sender=1.0), "schema"),                               # float id
        ("estimate", dict(est, sender=True), "schema"),                              # bool id
        ("estimate", dict(est, seq=0), "schema"),
        ("estimate", dict(est, seq=MAX_COUNT + 1), "schema"),
        ("estimate", dict(est, t=-1.0), "schema"),
        ("estimate", dict(est, t=5), "schema"),                                      # int as float
        ("estimate", dict(est, t="5"), "schema"),
        ("estimate", dict(est, t=math.nan), "nonfinite"),
        ("estimate", dict(est, heading=math.inf), "nonfinite"),
        ("estimate", dict(est, pos=[1.0, 2.0]), "schema"),                           # wrong length
        ("estimate", dict(est, pos=[1.0, 2.0, 3.0, 4.0]), "schema"),
        ("estimate", dict(est, pos={"x": 1.0}), "schema"),
        ("estimate", dict(est, vel=[1.0, -math.inf]), "nonfinite"),
        ("estimate", dict(est, cov=list(est["cov"])[:15]), "schema"),
        ("estimate", dict(est, cov=[0.0] * 15 + [math.nan]), "nonfinite"),
        ("estimate", dict(est, cov=[1.0, 0.5] + [0.0] * 14), "schema"),             # asymmetric
        ("estimate", dict(est, cov=[-1.0] + [0.0] * 15), "schema"),                  # negative variance
        ("estimate", dict(est, tx_pos=None), "schema"),
    ]
    circle = {"kind": "circle", "cx": 0.0, "cy": 0.0, "radius": 1.0}
    sens = {"k": 1, "vehicle": 0, "t": 0.1, "obstacles": [circle], "contacts": [[0.1, 30.0, 0.5, 0.0, 20.0]]}
    cases += [
        ("sensing", dict(sens, obstacles=[dict(circle, kind="square")]), "schema"),
        ("sensing", dict(sens, obstacles=[dict(circle, kind=None)]), "schema"),
        ("sensing", dict(sens, obstacles=[{"kind": "circle", "cx": 0.0, "cy": 0.0}]), "schema"),
        ("sensing", dict(sens, obstacles=[dict(circle, colour=1.0)]), "schema"),
        ("sensing", dict(sens, obstacles=[dict(circle, radius=math.nan)]), "nonfinite"),
        ("sensing", dict(sens, obstacles=[dict(circle, radius=-1.0)]), "schema"),
        ("sensing", dict(sens, obstacles=[dict(circle, id=-3)]), "schema"),
        ("sensing", dict(sens, obstacles=[circle] * (MAX_OBSTACLES + 1)), "schema"),
        ("sensing", dict(sens, obstacles=[[1.0, 2.0]]), "schema"),
        ("sensing", dict(sens, vehicle=5000), "schema"),
        ("sensing", dict(sens, contacts=[[0.1, 30.0, 0.5, 0.0]]), "schema"),          # 4 numbers, not 5
        ("sensing", dict(sens, contacts=[[0.1, -1.0, 0.5, 0.0, 20.0]]), "schema"),     # negative range
        ("sensing", dict(sens, contacts=[[0.1, 30.0, 9.0, 0.0, 20.0]]), "schema"),     # bearing beyond pi
        ("sensing", dict(sens, contacts=[[0.1, 30.0, math.nan, 0.0, 20.0]]), "nonfinite"),
        ("sensing", dict(sens, contacts=[[0.1, 30.0, 0.5, 0.0, 20.0]] * (MAX_CONTACTS + 1)), "schema"),
        ("truth", {"sender": 1, "k": 1, "t": 0.0, "sent": 0, "x": [0.0] * 11}, "schema"),
        ("truth", {"sender": 1, "k": 1, "t": 0.0, "sent": 0, "x": [0.0] * 11 + [math.nan]}, "nonfinite"),
        ("tick", {"k": 1, "t": 0.0, "dt": 0.0, "counts": {}, "stop": False, "alive": []}, "schema"),
        ("tick", {"k": 1, "t": 0.0, "dt": 0.1, "counts": {"1": 2}, "stop": False, "alive": []}, "schema"),
        ("tick", {"k": 1, "t": 0.0, "dt": 0.1, "counts": {1: -2}, "stop": False, "alive": []}, "schema"),
        ("tick", {"k": 1, "t": 0.0, "dt": 0.1, "counts": {}, "stop": 0, "alive": []}, "schema"),
        ("tick", {"k": 1, "t": 0.0, "dt": 0.1, "counts": {}, "stop": False, "alive": [1, 1]}, "schema"),
        ("tick", {"k": -1, "t": 0.0, "dt": 0.1, "counts": {}, "stop": False, "alive": []}, "schema"),
        ("ack", {"sender": 1, "k": 1, "sent": 0, "status": "x" * 33}, "schema"),
        ("ack", {"sender": 1, "k": 1, "sent": 0, "status": ""}, "schema"),
        ("ack", {"sender": 1, "k": 1, "sent": 0, "status": b"ok"}, "schema"),
        ("telemetry", {"sender": 1, "k": 1, "t": 0.0, "fields": {f"f{i}": 0.0 for i in range(65)}}, "schema"),
        ("telemetry", {"sender": 1, "k": 1, "t": 0.0, "fields": {"a": math.nan}}, "nonfinite"),
        ("telemetry", {"sender": 1, "k": 1, "t": 0.0, "fields": {1: 0.0}}, "schema"),
        ("telemetry", {"sender": 1, "k": 1, "t": 0.0, "fields": [0.0]}, "schema"),
    ]
    return cases


@pytest.mark.parametrize("key", [None, KEY])
def test_field_violations_have_their_reason(key):
    for type_, body, expected in bad_bodies():
        got = reason(raw(1, type_, body, key=key), key)
        assert got == expected, (type_, body, got)


def test_duplicate_map_keys_are_malformed():
    good = msgpack.packb({"k": 1}, use_bin_type=True)                  # \x81 \xa1k \x01
    dup = b"\x82" + good[1:] + good[1:]
    assert reason(b"\x94\x01\xa4tick" + dup + b"\xc0") == "malformed"


def test_largest_sensing_fits():
    rect = {"kind": "rectangle", "cx": 1.0e3, "cy": -2.0e3, "half_length": 50.0, "half_breadth": 10.0,
            "heading": 0.123456789, "id": 2**31}
    contact = (1.0e6 + 0.123456789, 74.987654321, -3.14159, 0.0, 123.456789)
    msg = Sensing(k=MAX_COUNT, vehicle=1023, t=1e6, obstacles=(rect,) * MAX_OBSTACLES,
                  contacts=(contact,) * MAX_CONTACTS)
    assert decode(encode(msg, KEY), KEY) == msg


# --- fuzzing -----------------------------------------------------------------------------------

def _only_message_errors(data, key):
    try:
        decode(data, key)
    except MessageError as err:
        return err.reason
    return "ok"


def test_fuzz_random_bytes():
    rng = np.random.default_rng(1)
    reasons = set()
    for _ in range(5000):
        n = int(rng.integers(0, 400))
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        reasons.add(_only_message_errors(data, None))
        reasons.add(_only_message_errors(b"\x94\x01" + data, KEY))    # plausible envelope prefix
    assert "ok" not in reasons and "malformed" in reasons


def test_fuzz_mutated_valid_messages():
    """Bit flips, byte edits, truncations and splices of valid messages: decode either returns a
    valid message or raises MessageError; with a key, any real change is rejected."""
    rng = np.random.default_rng(2)
    originals = [encode(m, KEY) for m in samples()]
    outcomes = {}
    for i in range(20000):
        data = bytearray(originals[i % len(originals)])
        op = i % 4
        pos = int(rng.integers(0, len(data)))
        if op == 0:
            data[pos] ^= 1 << int(rng.integers(0, 8))
        elif op == 1:
            data[pos] = int(rng.integers(0, 256))
        elif op == 2:
            del data[pos:]
        else:
            data[pos:pos] = rng.integers(0, 256, int(rng.integers(1, 8)), dtype=np.uint8).tobytes()
        data = bytes(data)
        changed = data != originals[i % len(originals)]
        r_key = _only_message_errors(data, KEY)
        r_nokey = _only_message_errors(data, None)
        if changed:
            assert r_key != "ok", data
        outcomes[r_key] = outcomes.get(r_key, 0) + 1
        outcomes[r_nokey] = outcomes.get(r_nokey, 0) + 1
    # the mutations exercise several rejection paths, not just one
    assert {"malformed", "auth"} <= set(outcomes)
    assert {"schema", "nonfinite", "version", "type"} & set(outcomes)


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-2**63, max_value=2**64 - 1)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8) | st.binary(max_size=8),
    lambda children: st.lists(children, max_size=6) | st.dictionaries(
        st.text(max_size=6) | st.integers(-5, 2000), children, max_size=6),
    max_leaves=30)


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(type_=st.sampled_from(sorted(TYPES) + ["x"]), body=msgpack_values,
       version=st.sampled_from([1, 1, 1, 2, -1]))
def test_fuzz_structured_bodies(type_, body, version):
    data = msgpack.packb([version, type_, body, None], use_bin_type=True)
    try:
        msg = decode(data, None)
    except MessageError as err:
        assert err.reason in {"malformed", "version", "schema", "nonfinite", "oversize", "auth", "type"}
    else:  # anything accepted is a fully valid message that survives a round trip
        assert decode(encode(msg)) == msg


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(field=st.sampled_from(sorted(Estimate.SPEC)), value=msgpack_values)
def test_fuzz_one_estimate_field(field, value):
    body = dict(estimate().body())
    body[field] = value
    try:
        msg = decode(raw(1, "estimate", body, key=KEY), KEY)
    except MessageError:
        return
    assert getattr(msg, field) == value or list(getattr(msg, field)) == value


def test_bulk_validation_paths_decide_like_the_item_by_item_ones():
    """The fast paths of the decoder (all floats finite, all ints in range, decided in bulk) accept
    exactly what the item-by-item checks accept and leave every rejection to them."""
    body = estimate().body()
    big = dict(body, pos=[1e308, 1e308, 1e308])                 # a sum that overflows: still valid
    assert decode(raw(1, "estimate", big, key=KEY), KEY).pos == (1e308, 1e308, 1e308)
    assert reason(raw(1, "estimate", dict(body, pos=[0.0, float("inf"), 0.0]), key=KEY), KEY) == "nonfinite"
    assert reason(raw(1, "estimate", dict(body, pos=[0.0, 1, 0.0]), key=KEY), KEY) == "schema"
    tick = Tick(k=3, t=3.0, dt=1.0, counts={0: 1, 1: 2}, alive=(0, 1)).body()
    assert reason(raw(1, "tick", dict(tick, alive=[0, 0]), key=KEY), KEY) == "schema"      # duplicate
    assert reason(raw(1, "tick", dict(tick, alive=[0, True]), key=KEY), KEY) == "schema"   # a bool
    assert reason(raw(1, "tick", dict(tick, counts={0: -1}), key=KEY), KEY) == "schema"
    assert decode(raw(1, "tick", dict(tick, counts={1: 2, 0: 1}), key=KEY), KEY).counts == {0: 1, 1: 2}


def test_the_tag_covers_the_wire_bytes_of_version_type_and_body():
    msg = estimate()
    data = encode(msg, KEY)
    body = msg.body()
    assert data == msgpack.packb([1, "estimate", body, auth.tag(KEY, msgpack.packb([1, "estimate", body],
                                                                                      use_bin_type=True))],
                                 use_bin_type=True)
    # a tag packed as bin16 instead of bin8 (another encoder): checked against the re-packed body
    tag = msgpack.unpackb(data)[3]
    other = data[:-34] + b"\xc5\x00\x20" + tag
    assert decode(other, KEY) == msg


def test_a_tick_relays_peer_messages_as_bytes():
    inner = encode(estimate(), KEY)
    t = decode(encode(Tick(k=1, t=1.0, dt=1.0, relay=[inner]), KEY), KEY)
    assert t.relay == (inner,) and decode(t.relay[0], KEY) == estimate()
    body = Tick(k=1, t=1.0, dt=1.0).body()
    assert reason(raw(1, "tick", dict(body, relay=[b""]), key=KEY), KEY) == "schema"      # empty
    assert reason(raw(1, "tick", dict(body, relay=["x"]), key=KEY), KEY) == "schema"      # not bytes
    assert reason(raw(1, "tick", dict(body, relay=b"x"), key=KEY), KEY) == "schema"       # not an array
