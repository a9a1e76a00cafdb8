"""A short acoustic Simulation 1 for the fleet tests (psk1000, tick = T, staggered senders)."""
from __future__ import annotations

import dataclasses

from config.scenario import FaultSpec, builtin_scenario, load_scenario


def acoustic_sim1(t_max_s: float = 30.0, modem: str = "psk1000", faults=()):
    """Simulation 1 over a physical modem. Today's broadcast MAC sends from every vehicle at the
    same samples (0, 4, 8 s ...), so every frame would be lost to half-duplex; transmit outages of
    1 s and 2 s on vehicles 0 and 1 shift their first frames, leaving 2 and 3 in step: frames of
    0 and 1 are received, those of 2 and 3 collide at 0 and 1 and are lost to half-duplex at each
    other."""
    sc = load_scenario(builtin_scenario("sim1"))
    sc = sc.replace_block("world", t_max_s=t_max_s).replace_block("clock", tick_s=sc.guidance.T)
    sc = sc.replace_block("channel", modem=modem)
    stagger = (FaultSpec(kind="modem_outage", vehicle=0, direction="tx", start_s=0.0, duration_s=1.0),
               FaultSpec(kind="modem_outage", vehicle=1, direction="tx", start_s=0.0, duration_s=2.0))
    return dataclasses.replace(sc, faults=stagger + tuple(faults))
