"""The ``[channel]`` rules that need the sample period T or the modem preset (pure).

A component checks its own inputs when it is built (the MACs' :class:`TdmaSchedule.check`, the
modem's frame limit in :meth:`ModemPreset.n_frames`); these functions state the same rules on the
parameters alone, so that ``config.scenario.Scenario.check`` refuses a scenario at load time
(``auvfleet validate``) rather than the vehicle at start-up (issue 25). Each returns a list of
``(key, problem)`` pairs, empty when the parameters are fine.
"""
from __future__ import annotations

from comms.acoustic import payload as acoustic_payload
from comms.acoustic.modems import ModemPreset, preset

SCHEDULED_MACS = ("tdma", "poll", "event")   # the MACs that share the TDMA slots (comms/acoustic/mac.py)
_EPS_GUARD = 1e-12


def guard_problem(guard_s: float, T: float) -> str | None:
    """A TDMA slot's frame starts at the first sample in the slot, up to one sample T late: the
    guard must absorb it (``tdma_guard_s >= T``). None when it does."""
    if guard_s + _EPS_GUARD < T:
        return (f"tdma_guard_s ({guard_s} s) must be >= the sample period T ({T} s): a slot's frame "
                "starts at the first sample in the slot, up to T late")
    return None


def frame_problem(modem: ModemPreset, kind: str, nbytes: int) -> str | None:
    """A frame of ``nbytes`` must fit the modem's packet (``frame_bytes * max_frames``)."""
    if modem.physical and nbytes > modem.max_payload_bytes:
        return (f"modem {modem.name!r} carries at most {modem.max_payload_bytes} bytes per packet; "
                f"the {kind} frame needs {nbytes}")
    return None


def channel_problems(channel, T: float, *, intent: bool) -> list[tuple[str, str]]:
    """Every rule of ``channel`` (ChannelParams) against the sample period ``T`` and its modem;
    ``intent``: the reports carry the intent block (``[peers] predictor = "intent"``)."""
    out: list[tuple[str, str]] = []
    if channel.mac in SCHEDULED_MACS:
        problem = guard_problem(channel.tdma_guard_s, T)
        if problem:
            out.append(("channel.tdma_guard_s", problem))
    modem = preset(channel.modem)
    for kind in ("report", "poll"):
        nbytes = acoustic_payload.frame_bytes(kind, intent=intent and kind == "report",
                                              layout=channel.report_layout)
        problem = frame_problem(modem, kind, nbytes)
        if problem:
            out.append(("channel.modem", problem))
    return out
