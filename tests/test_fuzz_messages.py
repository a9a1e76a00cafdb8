"""Every message type through the one inbox, generated (issue 25, item 4).

Valid messages of every type (tests/message_strategies.py, drawn from each type's wire spec) are
accepted on their key and come out equal to what was sent; mutated ones (truncated, bit-flipped,
garbage, re-typed, a field replaced by a wrong type / NaN / out-of-range value, a field dropped or
added, untagged, tagged with another key, another schema version, oversized, claiming another
sender, on another key family, replayed) never raise: each is either dropped and counted under
exactly one reason, or accepted and equal to the body its sender signed.
"""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from message_strategies import mutations, valid_messages, wire_key

from comms import messages as M
from comms.inbox import Inbox

pytestmark = pytest.mark.unit

KEY = b"fuzz-run-secret-0123456789abcdef"
ALL_REASONS = set(M.REASONS) | {"forged", "key"}
FAST = settings(max_examples=40, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])


def _norm(v):
    if isinstance(v, (list, tuple)):
        return tuple(_norm(x) for x in v)
    if isinstance(v, dict):
        return {k: _norm(x) for k, x in v.items()}
    return v


def _one_more(before: dict, after: dict) -> str:
    """The one reason whose count went up by one (and nothing else moved)."""
    diff = {r: after.get(r, 0) - before.get(r, 0) for r in set(before) | set(after)}
    moved = {r: d for r, d in diff.items() if d}
    assert len(moved) == 1 and next(iter(moved.values())) == 1, moved
    return next(iter(moved))


@FAST
@given(valid_messages())
def test_every_valid_message_is_accepted_equal_to_what_was_sent(msg):
    box = Inbox(KEY)
    got = box.accept(wire_key(msg), M.encode(msg, KEY))
    assert got == msg and type(got) is type(msg)
    assert _norm(got.body()) == _norm(msg.body())
    assert box.stats()["dropped_total"] == 0 and sum(box.accepted.values()) == 1


@FAST
@given(st.data())
def test_a_mutated_message_is_dropped_by_reason_or_equal_to_what_its_sender_signed(data):
    msg = data.draw(valid_messages())
    what, key, raw, reasons, body = data.draw(mutations(msg, KEY))
    box = Inbox(KEY)
    before_acc, before_drop = dict(box.accepted), dict(box.dropped)
    got = box.accept(key, raw)                    # never raises
    if got is None:
        reason = _one_more(before_drop, dict(box.dropped))
        assert reason in (reasons if reasons is not None else ALL_REASONS), (what, reason)
        assert dict(box.accepted) == before_acc
    else:
        assert reasons is None, (what, got)
        assert body is not None and _norm(got.body()) == _norm(body), what
        assert sum(box.accepted.values()) == 1 and box.stats()["dropped_total"] == 0


@FAST
@given(st.data())
def test_relayed_bytes_are_validated_and_every_drop_counted(data):
    msg = data.draw(valid_messages())
    what, _key, raw, _reasons, body = data.draw(mutations(msg, KEY))
    box = Inbox(KEY)
    got = box.accept_relayed(raw)                 # never raises (the Tick's tag covered these bytes)
    if got is None:
        reason = _one_more({}, dict(box.dropped))
        assert reason.startswith("relayed_") and reason[len("relayed_"):] in M.REASONS
    else:
        assert got.TYPE in M.PEER_TYPES and box.accepted["relayed"] == 1
        # a relayed message's tag is not checked (the Tick's covers it): a flipped or random byte
        # string may decode to another valid message; any other mutation carries a known body
        if what not in ("flip", "garbage"):
            assert _norm(got.body()) == _norm(body if body is not None else msg.body()), what
        assert M.decode(M.encode(got)) == got


@pytest.mark.slow
@settings(max_examples=5000, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_messages_long(data):
    test_a_mutated_message_is_dropped_by_reason_or_equal_to_what_its_sender_signed.hypothesis.inner_test(data)
