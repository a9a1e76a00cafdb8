"""The one place where every incoming message is decoded and validated.

Process shells hand raw ``(key, payload)`` pairs to :meth:`Inbox.accept`; it returns the decoded
message, or ``None`` after counting why it was dropped (bad encoding, wrong schema version,
non-finite numbers, oversize, missing/wrong authentication tag, wrong type for the key, a sender id
that does not match the key it came on). The shells count one more reason in the same counter:
:data:`REPLAYED`, a valid message of a tick they have already run (or one they already hold). A shell never sees a message that failed validation, and no
bad input can raise out of here.
"""
from __future__ import annotations

from collections import Counter

from comms import keys
from comms.messages import PEER_TYPES, MessageError, decode

REPLAYED = "replayed"   # a valid message its shell had already acted on (counted by the shells)

# the message type each key family must carry, and whether the key's vehicle id must match a field
_FAMILY = {
    "estimate": (PEER_TYPES, "sender"),      # Estimate (ideal modem) or Frame (acoustic modems)
    "truth": ("truth", "sender"),
    "ack": ("ack", "sender"),
    "telemetry": ("telemetry", "sender"),
    "sensing": ("sensing", "vehicle"),
    "tick": ("tick", None),
}


def family(key: str) -> str | None:
    """``"estimate"`` for ``.../fleet/estimate/3`` etc.; None for keys outside the fleet's."""
    parts = str(key).split("/")
    try:
        i = parts.index(keys.PREFIX)
    except ValueError:
        return None
    rest = parts[i + 1:]
    if rest == ["tick"]:
        return "tick"
    if len(rest) == 2 and rest[0] in _FAMILY:
        return rest[0]
    return None


class Inbox:
    def __init__(self, secret: bytes | None) -> None:
        self.secret = secret
        self.accepted: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()        # reason -> count

    def accept(self, key: str, payload: bytes):
        fam = family(key)
        if fam is None:
            self.dropped["key"] += 1
            return None
        expect, id_field = _FAMILY[fam]
        try:
            msg = decode(payload, self.secret, expect=expect)  # type: ignore[arg-type]
        except MessageError as exc:
            self.dropped[exc.reason] += 1
            return None
        except Exception:   # defensive: decode promises MessageError only
            self.dropped["malformed"] += 1
            return None
        if id_field is not None:
            vid = keys.parse_vid(key)
            if vid is None or getattr(msg, id_field) != vid:
                self.dropped["forged"] += 1
                return None
        self.accepted[fam] += 1
        return msg

    def accept_relayed(self, payload: bytes):
        """A peer message relayed inside an accepted Tick (Estimate or Frame wire bytes): decoded
        and validated strictly; its tag is not checked again (the Tick's tag covers these bytes and
        the world checked the sender's own tag when the message reached it). Dropped (counted
        under ``"relayed_" + reason``) when it does not validate."""
        try:
            msg = decode(payload, None, expect=PEER_TYPES)  # type: ignore[arg-type]
        except MessageError as exc:
            self.dropped["relayed_" + exc.reason] += 1
            return None
        except Exception:   # defensive: decode promises MessageError only
            self.dropped["relayed_malformed"] += 1
            return None
        self.accepted["relayed"] += 1
        return msg

    def stats(self) -> dict:
        return {"accepted": dict(self.accepted), "dropped": dict(self.dropped),
                "dropped_total": int(sum(self.dropped.values()))}
