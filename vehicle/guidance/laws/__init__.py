"""Guidance laws behind one interface (issue 24): ``[guidance] law`` picks one by name.

A law maps what a vehicle knows at a guidance sample -- its own estimate, its beliefs of the peers
(positions and velocities), the obstacles it senses, the way-point -- and its own state (anything it
carries from one sample to the next) to a force (m/s^2, global frame). The conditioning (Table 3),
the autopilot, logging and the viewer are shared by every law.

Adding a law is one module with a ``force(inputs, state, blocks) -> (f, state)`` function and one
line in :data:`LAWS`.
"""
from __future__ import annotations

from vehicle.guidance.laws import flocking, potentials
from vehicle.guidance.laws.base import Law, LawInputs

LAWS: dict[str, Law] = {
    "potentials": potentials.force,   # the chapter's decentralized control functions (eq. 2)
    "flocking": flocking.force,       # Olfati-Saber 2006, Algorithm 3
}


def law(name: str) -> Law:
    """The law registered under ``name`` (KeyError with the known names otherwise)."""
    try:
        return LAWS[name]
    except KeyError:
        raise KeyError(f"unknown guidance law {name!r}; known: {sorted(LAWS)}") from None


__all__ = ["LAWS", "Law", "LawInputs", "law"]
