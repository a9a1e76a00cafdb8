"""Conditioning over ground in a current (issue 21): the desired course, then the crab angle.

In still water the conditioning (``conditioning.condition``, Table 3) works in the heading frame:
the velocity it shapes is the vehicle's, ``u e(psi)``. In a current ``V_c`` the velocity over
ground is ``V_g = u_r e(psi) + V_c``, and what the guidance field asks for is a velocity over
ground. So here:

1. the conditioning runs in the course frame: previous speed ``|V_g|`` and course
   ``chi = atan2(V_g)`` (the heading below ``hold_speed``), giving the desired speed ``U_g`` and
   course ``chi_c`` over ground within the envelope (Table 3);
2. the water-relative velocity that achieves it is ``V_w = U_g e(chi_c) - V_c`` (the estimated
   current); the heading command is ``psi_c = atan2(V_w)``: the course minus the crab angle
   ``beta = chi_c - psi_c`` (Fossen 2021, sec. 12.4 "crab angle"), the speed command ``|V_w|``
   (through the water), both bounded again by the envelope (``|u_c| <= u_max``,
   ``|psi_c - psi| <= T r_max``, ``|udot_c| <= udot_max``).

With ``V_c = 0`` and no sideslip this is the still-water conditioning in another frame; it is used
only when the vehicle estimates a current (the still-water path is untouched).
"""
from __future__ import annotations

import math

import numpy as np

from config.angles import wrap_angle
from vehicle.control import Command
from vehicle.guidance.conditioning import condition
from vehicle.guidance.params import GuidanceParams


def condition_over_ground(f, v_ground, u_water: float, psi: float, r: float, current,
                          params: GuidanceParams) -> Command:
    """The command for force ``f`` (2,) given the over-ground velocity ``v_ground`` (2,), the
    water-relative surge ``u_water``, heading ``psi``, yaw rate ``r`` and estimated current (2,)."""
    vg = np.asarray(v_ground, dtype=float)
    c = np.asarray(current, dtype=float)
    U = float(math.hypot(vg[0], vg[1]))
    chi = math.atan2(vg[1], vg[0]) if U > params.hold_speed else float(psi)
    cmd = condition(f, min(U, params.u_max), chi, r, params)          # course over ground
    vn = cmd.u_c * math.cos(cmd.psi_c) - c[0]
    ve = cmd.u_c * math.sin(cmd.psi_c) - c[1]
    Uw = math.hypot(vn, ve)
    T = params.T
    psi_w = math.atan2(ve, vn) if Uw > params.hold_speed else float(psi)   # heading = course - crab
    turn = float(np.clip(wrap_angle(psi_w - psi), -T * params.r_max, T * params.r_max))
    u_prev = max(float(u_water), 0.0)
    u_c = float(np.clip(min(Uw, params.u_max), u_prev - T * params.udot_max, u_prev + T * params.udot_max))
    u_c = max(u_c, 0.0)
    return Command(udot_c=(u_c - u_prev) / T, u_c=u_c, r_c=turn / T, psi_c=float(wrap_angle(psi + turn)))


__all__ = ["condition_over_ground"]
