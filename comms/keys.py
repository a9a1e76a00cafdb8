"""Key expressions of the fleet.

They are relative: the zenoh ``namespace`` of the run (``auvfleet/<run_id>``, set by
:func:`comms.zenoh_config.build_config`) prefixes them on the way out and strips it on the way in,
so processes of concurrent runs never share a key even if their networks were joined.
"""
from __future__ import annotations

import re

PREFIX = "fleet"
MAX_VID = 1023

ESTIMATE_ALL = f"{PREFIX}/estimate/*"
TRUTH_ALL = f"{PREFIX}/truth/*"
SENSING_ALL = f"{PREFIX}/sensing/*"
TICK = f"{PREFIX}/tick"
ACK_ALL = f"{PREFIX}/ack/*"
TELEMETRY_ALL = f"{PREFIX}/telemetry/*"
ALIVE_ALL = f"{PREFIX}/alive/**"

_ROLE = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
_VID_KEY = re.compile(r"(?:.*/)?fleet/(estimate|truth|sensing|ack|telemetry|alive/[a-z][a-z0-9_]{0,31})/(0|[1-9][0-9]{0,3})")


def _vid(vid: int) -> int:
    if isinstance(vid, bool) or not isinstance(vid, int) or not 0 <= vid <= MAX_VID:
        raise ValueError(f"vehicle id must be an int in 0..{MAX_VID}, got {vid!r}")
    return vid


def estimate(vid: int) -> str:
    """Where vehicle ``vid`` publishes its Estimate broadcasts."""
    return f"{PREFIX}/estimate/{_vid(vid)}"


def truth(vid: int) -> str:
    """Where vehicle ``vid`` publishes its true state (for the world)."""
    return f"{PREFIX}/truth/{_vid(vid)}"


def sensing(vid: int) -> str:
    """Where the world publishes the obstacles sensed by vehicle ``vid``."""
    return f"{PREFIX}/sensing/{_vid(vid)}"


def ack(vid: int) -> str:
    """Where vehicle ``vid`` acknowledges ticks."""
    return f"{PREFIX}/ack/{_vid(vid)}"


def telemetry(vid: int) -> str:
    """Where vehicle ``vid`` publishes telemetry."""
    return f"{PREFIX}/telemetry/{_vid(vid)}"


def alive(role: str, id: int) -> str:  # noqa: A002 (name fixed by the interface)
    """The liveliness token key of process ``role``/``id`` (e.g. ``alive("vehicle", 3)``)."""
    if not isinstance(role, str) or not _ROLE.match(role):
        raise ValueError(f"role must match {_ROLE.pattern}, got {role!r}")
    return f"{PREFIX}/alive/{role}/{_vid(id)}"


def parse_vid(key: object) -> int | None:
    """The vehicle id at the end of a per-vehicle fleet key (with or without a namespace prefix),
    or None for anything else (wildcards, the tick key, garbage, ids out of 0..1023)."""
    if not isinstance(key, str):
        try:
            key = str(key)  # zenoh.KeyExpr
        except Exception:
            return None
    if len(key) > 512:
        return None
    m = _VID_KEY.fullmatch(key)
    if m is None:
        return None
    vid = int(m.group(2))
    return vid if vid <= MAX_VID else None
