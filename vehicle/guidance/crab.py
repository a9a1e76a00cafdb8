"""The crab angle of a command in a current (issue 21).

The guidance field's force ``f`` is the acceleration the vehicle should have over ground. In a
current ``V_c`` uniform around the vehicle the acceleration over ground equals the acceleration
through the water, so the conditioning (``conditioning.condition``, Table 3) runs unchanged in the
water frame: from the water-relative surge ``u_r`` and heading ``psi`` it shapes the new velocity
through the water ``V_w = u_r e(psi) + T f`` within the envelope, whose direction is the heading
command ``psi_c``. The course over ground it achieves is ``chi_c = angle(V_w + V_c)``: the
heading is the desired course minus the crab angle ``beta = chi_c - psi_c`` (Fossen 2021,
sec. 12.4), and the speed command is through the water, as the propeller sees it.
:func:`course_and_crab` gives ``(chi_c, beta)`` of a command for the logs and the report.
"""
from __future__ import annotations

import math

from config.angles import wrap_angle


def course_and_crab(u_c: float, psi_c: float, current) -> tuple[float, float]:
    """``(chi_c, beta)`` (rad): the course over ground of the water velocity ``u_c e(psi_c)`` in the
    horizontal current (2,), and the crab angle ``chi_c - psi_c`` (0 at rest over ground)."""
    vn = u_c * math.cos(psi_c) + float(current[0])
    ve = u_c * math.sin(psi_c) + float(current[1])
    if math.hypot(vn, ve) == 0.0:
        return float(psi_c), 0.0
    chi = math.atan2(ve, vn)
    return chi, float(wrap_angle(chi - psi_c))


__all__ = ["course_and_crab"]
