"""Sliding-mode speed, heading and depth autopilot (sec. 4.2, eqs. 41-45; Healey & Lienard 1993).

Three decoupled loops: propeller rate for forward speed (eqs. 41-42), stern rudder for heading
(eq. 43), stern planes for pitch and depth (eqs. 44-45). Sign conventions are this plant's:
``delta_r > 0`` turns to port (r < 0), ``delta_s > 0`` pitches the nose down (dives).
All errors are ``actual - commanded``; the heading error is wrapped to (-pi, pi].
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from config.angles import wrap_angle
from config.fields import param
from vehicle.dynamics import AUVParams
from vehicle.state import PSI, THETA, Q, R, U, V, Z

_CH = "sec. 4.2"


@dataclasses.dataclass(frozen=True)
class Command:
    """Low-level command ``c = [a_c u_c r_c psi_c]`` (sec. 5.4).

    ``udot_c`` m/s^2, ``u_c`` m/s, ``r_c`` rad/s, ``psi_c`` rad (NED heading, clockwise from north).
    """

    udot_c: float
    u_c: float
    r_c: float
    psi_c: float


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerGains:
    """Constants of eqs. 41-45. Printed values unless the ``source`` says otherwise."""

    # forward speed, eqs. 41-42 (the chapter does not print eta_u, phi_u)
    C_d: float = param(0.0034, "-", "eq. 42", "drag coefficient of the speed controller's model")
    eta_u: float = param(0.05, "m/s^2", "design choice (not printed)",
                         "switching gain of the speed loop")
    phi_u: float = param(0.05, "m/s", "design choice (not printed)",
                         "boundary-layer width of the speed loop")
    u_astern: float = param(0.3, "m/s", "ours (issue 11: eq. 41 has no low-speed provision)",
                            "forward speed below which the astern propeller rate is bounded in "
                            "proportion, n >= -n_max max(u, 0)/u_astern: a parked AUV idles, it "
                            "does not run full astern and back up")
    # heading, eq. 43
    s_v: float = param(-0.074, "s/m", "eq. 43", "sliding-surface weight on v error")
    s_r: float = param(0.816, "s", "eq. 43", "sliding-surface weight on r error")
    s_psi: float = param(0.573, "-", "eq. 43", "sliding-surface weight on psi error")
    k_v: float = param(0.033, "rad s/m", "eq. 43", "equivalent control on v")
    k_r: float = param(0.1112, "rad s", "eq. 43", "equivalent control on r")
    eta_r: float = param(2.58, "rad", "eq. 43", "switching gain of the heading loop")
    phi_r: float = param(0.1, "-", "eq. 43", "boundary-layer width of the heading loop")
    # pitch and depth, eqs. 44-45
    s_q: float = param(1.0, "s", "eq. 44", "sliding-surface weight on q error")
    s_theta: float = param(0.520, "-", "eq. 44", "sliding-surface weight on theta error")
    s_z: float = param(-0.011, "rad/m", "eq. 44", "sliding-surface weight on z error")
    k_q: float = param(-5.143, "rad s", "eq. 45", "equivalent control on q")
    k_theta: float = param(1.070, "-", "eq. 45", "equivalent control on theta")
    eta_z: float = param(4.0, "rad", "eq. 45", "switching gain of the depth loop (clamped to delta_max)")
    phi_z: float = param(0.4, "-", "eq. 45", "boundary-layer width of the depth loop")


    def __post_init__(self) -> None:
        if not (isinstance(self.u_astern, (int, float)) and 0.0 < self.u_astern < math.inf):
            raise ValueError(f"ControllerGains.u_astern must be a positive finite speed (m/s), got {self.u_astern!r}")
        # eqs. 41-45 divide by the boundary-layer widths and (eq. 41) by alpha ~ C_d (issue 25)
        for name in ("phi_u", "phi_r", "phi_z", "C_d"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < math.inf):
                raise ValueError(f"ControllerGains.{name} must be a positive finite number, got {v!r}")


def astern_limit(u: float, gains: ControllerGains, plant_params: AUVParams) -> float:
    """Largest astern propeller rate (rad/s, >= 0) allowed at forward speed u (our addition).

    Full astern (n_max) from u_astern up; in proportion below; none at rest or drifting astern.
    Eq. 41 alone asks for full astern at any braking demand near rest, because its equivalent
    control n^2 ~ (udot_c - eta_u tanh((u - u_c)/phi_u))/(alpha beta) does not vanish with u while
    the plant's drag does; on this plant (eq. 38, thrust ~ n|n| - u|u|) that backs the AUV up.
    """
    return plant_params.n_max * min(1.0, max(u, 0.0) / gains.u_astern)


@dataclasses.dataclass(frozen=True)
class ControllerState:
    """The autopilot is static (memoryless); the state is kept for a stable interface."""


def speed_control(u: float, udot_c: float, u_c: float, gains: ControllerGains,
                  plant_params: AUVParams) -> float:
    """Propeller rate n (rad/s, unsaturated) from eqs. 41-42."""
    p = plant_params
    alpha = p.rho * p.L ** 2 * gains.C_d / (2.0 * p.m - p.rho * p.L ** 3 * p.X_udot)  # eq. 42 (X_udot < 0 adds mass)
    beta = p.k_prop ** 2  # eq. 42: beta = (u0/n0)^2 from the plant equilibrium n = u/0.012 (printed n0/u0 is not)
    nn = (alpha * u * abs(u) + udot_c - gains.eta_u * math.tanh((u - u_c) / gains.phi_u)) / (alpha * beta)  # eq. 41
    return math.copysign(math.sqrt(abs(nn)), nn)


def heading_control(v: float, r: float, psi: float, r_c: float, psi_c: float,
                    gains: ControllerGains) -> float:
    """Stern rudder delta_r (rad, unsaturated) from eq. 43 (the printed phi~ is the heading error)."""
    g = gains
    sigma_r = g.s_v * v + g.s_r * (r - r_c) + g.s_psi * wrap_angle(psi - psi_c)  # eq. 43, v_c = 0
    return g.k_v * v + g.k_r * r + g.eta_r * math.tanh(sigma_r / g.phi_r)          # eq. 43


def depth_control(q: float, theta: float, z: float, z_c: float, gains: ControllerGains) -> float:
    """Stern planes delta_s (rad, unsaturated) from eqs. 44-45 (q_c = theta_c = 0)."""
    g = gains
    sigma_z = g.s_q * q + g.s_theta * theta + g.s_z * (z - z_c)                # eq. 44
    return g.k_q * q + g.k_theta * theta + g.eta_z * math.tanh(sigma_z / g.phi_z)  # eq. 45


def autopilot(x, command: Command, z_c: float, state: ControllerState, gains: ControllerGains,
              plant_params: AUVParams) -> tuple[np.ndarray, ControllerState]:
    """Actuator vector ``[delta_r, delta_s, n]`` (saturated to the plant's limits) for state ``x`` (12,)."""
    xs = np.asarray(x, dtype=float).tolist()
    n = speed_control(xs[U], command.udot_c, command.u_c, gains, plant_params)
    d_r = heading_control(xs[V], xs[R], xs[PSI], command.r_c, command.psi_c, gains)
    d_s = depth_control(xs[Q], xs[THETA], xs[Z], z_c, gains)
    dm, nm = plant_params.delta_max, plant_params.n_max
    n_lo = -astern_limit(xs[U], gains, plant_params)  # bounded astern near rest (issue 11)
    u_act = np.array([min(max(d_r, -dm), dm), min(max(d_s, -dm), dm), min(max(n, n_lo), nm)])
    return u_act, state
