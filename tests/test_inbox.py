import numpy as np

from comms import keys
from comms.inbox import Inbox, family
from comms.messages import Ack, Estimate, encode

KEY = b"k" * 32


def _est(sender):
    return Estimate(sender=sender, seq=1, t=0.0, pos=(0.0, 0.0, 10.0), vel=(1.0, 0.0), heading=0.0,
                    speed=1.0, cov=tuple(np.eye(4).ravel()), tx_pos=(0.0, 0.0))


def test_valid_mail_passes_and_bad_mail_is_counted_by_reason():
    box = Inbox(KEY)
    ns = "auvfleet/run1/"
    assert box.accept(ns + keys.estimate(3), encode(_est(3), KEY)).sender == 3
    assert box.accept(ns + keys.estimate(3), encode(_est(2), KEY)) is None      # forged sender
    assert box.accept(keys.estimate(3), encode(_est(3))) is None                 # untagged
    assert box.accept(keys.estimate(3), encode(_est(3), b"x" * 32)) is None      # mistagged
    assert box.accept(keys.TICK, encode(_est(3), KEY)) is None                   # wrong type for key
    assert box.accept(keys.ack(1), b"\x93\x01") is None                          # garbage
    assert box.accept("other/thing", encode(Ack(sender=1, k=0, sent=0, status="ok"), KEY)) is None
    st = box.stats()
    assert st["accepted"] == {"estimate": 1}
    assert st["dropped"] == {"forged": 1, "auth": 2, "type": 1, "malformed": 1, "key": 1}
    assert st["dropped_total"] == 6


def test_family_of_keys():
    assert family("auvfleet/x/fleet/estimate/7") == "estimate"
    assert family("fleet/tick") == "tick"
    assert family("fleet/estimate") is None and family("fleet/nope/1") is None


def test_relayed_peer_messages_are_validated_and_counted():
    box = Inbox(KEY)
    assert box.accept_relayed(encode(_est(1), KEY)) == _est(1)
    assert box.accept_relayed(b"\x93garbage") is None
    st = box.stats()
    assert st["accepted"]["relayed"] == 1 and st["dropped"] == {"relayed_malformed": 1}
