"""The vehicle's side of an ocean current (issue 21), the one object the agent asks about water.

:class:`VehicleCurrents` holds what one vehicle needs: the true field its plant evaluates
(``comms/ocean``), what its DVL measures (over ground with bottom lock, relative to the water
in water track), which filter it runs (the 14-state current-estimating SP-UKF or today's 12-state
one) and how it commands (the conditioning over ground with the crab angle). In still water with
``estimate_current = "auto"`` every method is the identity of today's code path, so a still-water
run is bit for bit what it was.
"""
from __future__ import annotations

import math

import numpy as np

from comms.ocean import current_kernel as ck
from comms.ocean.currents import CurrentField, build_field
from config.angles import wrap_angle
from vehicle import kernels
from vehicle.estimation.current_ukf import CurrentSPUKF
from vehicle.guidance.conditioning import condition
from vehicle.guidance.crab import course_and_crab
from vehicle.sensors import SensorParams
from vehicle.control import Command
from vehicle.state import PSI, R, U, V


def _body(x, n: float, e: float, d: float) -> np.ndarray:
    """``R(phi, theta, psi)^T (n, e, d)`` for one state (``vehicle.dynamics.body_from_inertial``)."""
    cphi, sphi = math.cos(x[9]), math.sin(x[9])
    cth, sth = math.cos(x[10]), math.sin(x[10])
    cpsi, spsi = math.cos(x[11]), math.sin(x[11])
    b0 = n * cpsi + e * spsi
    a1 = -n * spsi + e * cpsi
    a2 = b0 * sth + d * cth
    return np.array([b0 * cth - d * sth, a1 * cphi + a2 * sphi, -a1 * sphi + a2 * cphi])


def stem_current(current, u: float, psi: float, params) -> Command:
    """Station keeping in a current: head into it at its speed (over ground at rest), within the
    envelope's rate limits (``|psi_c - psi| <= T r_max``, ``|udot_c| <= udot_max``)."""
    T = params.T
    cn, ce = float(current[0]), float(current[1])
    speed = min(math.hypot(cn, ce), params.u_max)
    target = math.atan2(-ce, -cn) if speed > 0 else psi
    turn = max(-T * params.r_max, min(T * params.r_max, float(wrap_angle(target - psi))))
    u_prev = max(u, 0.0)
    u_c = max(0.0, min(max(speed, u_prev - T * params.udot_max), u_prev + T * params.udot_max))
    return Command(udot_c=(u_c - u_prev) / T, u_c=u_c, r_c=turn / T, psi_c=float(wrap_angle(psi + turn)))


class VehicleCurrents:
    """Current, DVL reference, estimator and command mode of one vehicle of ``scenario``."""

    def __init__(self, scenario) -> None:
        ocean = getattr(scenario, "ocean", None)
        ctx = getattr(scenario, "ocean_context", None)
        self.sensors: SensorParams = getattr(scenario, "sensors", None) or SensorParams()
        self.field: CurrentField | None = None
        if ocean is not None and ocean.active and ctx is not None:
            self.field = build_field(ocean, ctx)
        mode = scenario.estimator.estimate_current
        self.estimating = mode == "on" or (mode == "auto" and self.field is not None)
        self.water_dvl = self.sensors.water_track()

    @property
    def moving(self) -> bool:
        """Whether the water moves at all."""
        return self.field is not None

    def truth_at(self, x: np.ndarray, t: float) -> np.ndarray:
        """The true inertial current (3,) at the vehicle (zeros in still water)."""
        if self.field is None:
            return np.zeros(3)
        if kernels.compiled():
            return np.array(ck.velocity(self.field.packed, float(x[6]), float(x[7]), float(x[8]), float(t)))
        return self.field.velocity(np.asarray(x[6:9], float), t)

    def initial(self, x0: np.ndarray) -> np.ndarray:
        """A start state whose ``speed`` is through the water: over ground add ``R^T V_c``."""
        if self.field is None:
            return x0
        x = x0.copy()
        x[0:3] += _body(x, *self.truth_at(x, 0.0))
        return x

    def sensed(self, x: np.ndarray, t: float) -> np.ndarray:
        """The state as the sensors see it: the DVL's velocity is over ground (bottom lock) or
        relative to the water (water track, or bottom lock lost above its altitude)."""
        if not self.water_dvl or self.field is None:
            return x
        xs = x.copy()
        xs[0:3] -= _body(x, *self.truth_at(x, t))
        return xs

    def estimator(self, scenario, plant, x0: np.ndarray, T: float):
        """The 14-state filter when estimating the current, else None (the caller's 12-state one)."""
        if not self.estimating:
            return None
        return CurrentSPUKF(scenario.estimator, plant, x0.copy(), dt=T, water_dvl=self.water_dvl)

    def estimate(self, ukf) -> np.ndarray:
        """The estimated horizontal current (2,) (zeros when not estimating)."""
        return ukf.current if self.estimating else np.zeros(2)

    def relative(self, xh: np.ndarray, ukf) -> np.ndarray:
        """The estimate with its velocities through the water (what the autopilot regulates)."""
        if not self.estimating:
            return xh
        xr = np.array(xh, dtype=float)
        c = ukf.current
        xr[0:3] -= _body(xr, float(c[0]), float(c[1]), 0.0)
        return xr

    def command(self, f, xh: np.ndarray, ukf, params):
        """The conditioned command (Table 3). Estimating a current, the conditioning shapes the
        velocity through the water from the water-relative surge, so the heading command is the
        desired course over ground minus the crab angle (vehicle/guidance/crab.py)."""
        if not self.estimating:
            return condition(f, xh[U], xh[PSI], xh[R], params)
        xr = self.relative(xh, ukf)
        cmd = condition(f, xr[U], xh[PSI], xh[R], params)
        if params.park_against_current and params.park_force > 0 and self._parking(f, xh, xr, ukf, params):
            return stem_current(ukf.current, float(xr[U]), float(xh[PSI]), params)
        return cmd

    @staticmethod
    def _parking(f, xh: np.ndarray, xr: np.ndarray, ukf, params) -> bool:
        """The conditioning's parking test (``conditioning.park``) on the potential force: the
        field's force plus the damping of the over-ground velocity it contains."""
        c, s = math.cos(xh[PSI]), math.sin(xh[PSI])
        vn = xh[U] * c - xh[V] * s
        ve = xh[U] * s + xh[V] * c
        fn, fe = float(f[0]) + params.damping * vn, float(f[1]) + params.damping * ve
        u = max(float(xr[U]), 0.0)
        threshold = params.park_force * params.unpark_factor if u < params.rest_speed else params.park_force
        return math.hypot(fn, fe) < threshold

    def over_ground(self, cmd, ukf) -> tuple[float, float]:
        """``(speed, course)`` over ground of a command (what an intent block tells the peers, whose
        predictors move over ground); the command's own (u_c, psi_c) when not estimating."""
        if not self.estimating:
            return cmd.u_c, cmd.psi_c
        c = ukf.current
        chi, _ = course_and_crab(cmd.u_c, cmd.psi_c, c)
        return float(math.hypot(cmd.u_c * math.cos(cmd.psi_c) + c[0], cmd.u_c * math.sin(cmd.psi_c) + c[1])), chi

    def log_fields(self, x: np.ndarray, ukf, t: float, cmd=None) -> dict:
        """Extra fields of a step record: the true and the estimated current (none in still water
        without estimation, so today's records are unchanged)."""
        if self.field is None and not self.estimating:
            return {}
        out: dict[str, object] = {"cur": self.truth_at(x, t)[0:2]}
        if self.estimating:
            out["cur_hat"] = ukf.current
            out["cur_var"] = np.diag(ukf.Pa)[12:14]
            if cmd is not None:
                out["crab"] = course_and_crab(cmd.u_c, cmd.psi_c, ukf.current)[1]
        return out


__all__ = ["VehicleCurrents"]
