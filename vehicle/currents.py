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
from vehicle import kernels
from vehicle.estimation.current_ukf import CurrentSPUKF
from vehicle.guidance.conditioning import condition
from vehicle.guidance.crab import course_and_crab
from vehicle.sensors import SensorParams
from vehicle.state import PSI, R, U


def _body(x, n: float, e: float, d: float) -> np.ndarray:
    """``R(phi, theta, psi)^T (n, e, d)`` for one state (``vehicle.dynamics.body_from_inertial``)."""
    cphi, sphi = math.cos(x[9]), math.sin(x[9])
    cth, sth = math.cos(x[10]), math.sin(x[10])
    cpsi, spsi = math.cos(x[11]), math.sin(x[11])
    b0 = n * cpsi + e * spsi
    a1 = -n * spsi + e * cpsi
    a2 = b0 * sth + d * cth
    return np.array([b0 * cth - d * sth, a1 * cphi + a2 * sphi, -a1 * sphi + a2 * cphi])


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
        return condition(f, xr[U], xh[PSI], xh[R], params)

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
