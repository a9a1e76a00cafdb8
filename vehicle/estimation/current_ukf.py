"""The SP-UKF with the local current as two added states (issue 21): 14 states ``[x12 | c_n, c_e]``.

Used only when the scenario has a current (``[ocean] current != "none"``) or the switch
``[estimator] estimate_current = "on"``; otherwise the vehicle runs the 12-state
:class:`vehicle.estimation.ukf.SPUKF` unchanged (bit for bit).

- Current model: a random walk, ``c' = w_c`` with white ``w_c`` of density ``current_rw_density``
  ((m/s)^2/s per axis), so ``Q_c = current_rw_density T`` per sample; horizontal only (the
  vertical current of a scenario is not estimated). The current is taken uniform around the
  vehicle over one sample (its own field is the truth's business).
- Time update: every sigma point through the plant in its own uniform current, in the water frame
  (``nu_r = nu - R^T c``, still-water RK4 of the relative state, ``position += c T``, back to the
  over-ground ``nu = nu_r + R^T c``; ``vehicle.dynamics.rk4_current_reference``), so the
  prediction uses ``nu_r`` as the plant does; the points go through the compiled RK4 when active.
- Measurement update: the 12 channels of :mod:`vehicle.sensors`; the DVL channels measure the
  over-ground ``nu`` (bottom lock) or the water-relative ``nu - R^T c`` (water track,
  ``water_dvl=True``). NaN channels dropped, the same per-channel innovation gate (and release) as
  :class:`SPUKF`, symmetrized covariance with the same repair.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from vehicle import kernels
from vehicle.dynamics import AUVParams, body_from_inertial
from vehicle.estimation.psd import ensure_pd, symmetrize
from vehicle.estimation.sigma import AngleAware, BatchedMerweSigmaPoints, cross_covariance, unscented_transform
from vehicle.estimation.ukf import UKFParams, UpdateReport
from vehicle.integrator import rk4_step
from vehicle.kernels import plant as kplant
from vehicle.kernels import ukf_current as kuc
from vehicle.state import ANGLE_STATES, N_STATES

N_AUG = N_STATES + 2
CN, CE = N_STATES, N_STATES + 1


def propagate_in_uniform_current(X: np.ndarray, u, dt: float, substeps: int, plant: AUVParams,
                                 C: np.ndarray) -> np.ndarray:
    """Rows ``X`` (N, 12) advanced by ``dt``, each in its own uniform current ``C`` (N, 3) NED."""
    Xr = np.array(X, dtype=float)
    Xr[:, 0:3] -= body_from_inertial(Xr, C)
    Xn = rk4_step(plant.rhs, Xr, u, dt, substeps)
    Xn = np.array(Xn, dtype=float).reshape(-1, N_STATES)
    Xn[:, 6:9] += dt * C
    Xn[:, 0:3] += body_from_inertial(Xn, C)
    return Xn


class CurrentSPUKF:
    """The 14-state filter; the same interface as :class:`SPUKF` (``x``, ``P`` are the 12-state
    views; ``xa``, ``Pa`` the 14 states; ``current`` the estimated (c_n, c_e))."""

    def __init__(self, params: UKFParams, plant_params: AUVParams, x0, dt: float = 0.2, *,
                 water_dvl: bool = False, c0=(0.0, 0.0)) -> None:
        if not dt > 0:
            raise ValueError("dt must be > 0")
        self.params = params
        self.plant_params = plant_params
        self.dt = float(dt)
        self.water_dvl = bool(water_dvl)
        self._angles = AngleAware(ANGLE_STATES)
        self.points = BatchedMerweSigmaPoints(N_AUG, alpha=params.alpha, beta=params.beta,
                                              kappa=params.kappa, subtract=self._angles.residual)
        self.Wm, self.Wc = self.points.Wm, self.points.Wc
        q_c = params.current_rw_density * self.dt
        self.Q = np.zeros((N_AUG, N_AUG))
        self.Q[:N_STATES, :N_STATES] = params.matrix("Q")
        self.Q[CN, CN] = self.Q[CE, CE] = q_c
        self.R = params.matrix("R")
        x = np.zeros(N_AUG)
        x[:N_STATES] = np.asarray(x0, dtype=float)
        x[CN:] = c0
        if not np.all(np.isfinite(x)):
            raise ValueError("x0 must be finite")
        self.xa = self._angles.add(x, 0.0)  # type: ignore[arg-type]
        P = np.zeros((N_AUG, N_AUG))
        P[:N_STATES, :N_STATES] = params.matrix("P0")
        P[CN, CN] = P[CE, CE] = params.current_p0_var
        self.Pa, _ = ensure_pd(P, params.eig_floor)
        self.repairs = 0
        self.counts: dict[str, Any] = {
            "predict": 0, "update": 0, "repairs": 0, "rejected_steps": 0,
            "used": np.zeros(N_STATES, dtype=int), "nan_dropped": np.zeros(N_STATES, dtype=int),
            "gated": np.zeros(N_STATES, dtype=int),
        }
        self._consecutive_gated = np.zeros(N_STATES, dtype=np.int64)
        self._c = params.alpha ** 2 * (N_AUG + params.kappa)          # n + lambda
        self._Wm = np.ascontiguousarray(self.Wm, dtype=np.float64)
        self._Wc = np.ascontiguousarray(self.Wc, dtype=np.float64)
        self._Qc = np.ascontiguousarray(self.Q)
        self._Rc = np.ascontiguousarray(self.R)

    # -- views ---------------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """The 12-state estimate (what the vehicle's guidance and reports use)."""
        return self.xa[:N_STATES]

    @property
    def P(self) -> np.ndarray:
        """Its 12 x 12 covariance."""
        return self.Pa[:N_STATES, :N_STATES]

    @property
    def current(self) -> np.ndarray:
        """Estimated horizontal current (north, east), m/s."""
        return self.xa[CN:].copy()

    def _set_covariance(self, P: np.ndarray) -> None:
        P, repaired = ensure_pd(P, self.params.eig_floor)
        if repaired:
            self.repairs += 1
            self.counts["repairs"] = self.repairs
        self.Pa = P

    def _repair(self) -> None:
        w, V = np.linalg.eigh(symmetrize(self.Pa))
        top = float(np.max(np.abs(w))) or 1.0
        self.Pa = symmetrize((V * np.maximum(w, 1e-9 * top)) @ V.T)
        self.repairs += 1
        self.counts["repairs"] = self.repairs

    def _sigma_points(self) -> np.ndarray:
        try:
            return self.points.sigma_points(self.xa, self.Pa)
        except np.linalg.LinAlgError:
            self._repair()
            return self.points.sigma_points(self.xa, self.Pa)

    @staticmethod
    def _currents(X: np.ndarray) -> np.ndarray:
        C = np.zeros((X.shape[0], 3))
        C[:, 0:2] = X[:, CN:]
        return C

    # -- Table 2 with the added states ------------------------------------------------------------
    def predict(self, u_act) -> None:
        u = np.asarray(u_act, dtype=float)
        if u.ndim != 1 or u.shape[0] not in (3, 5) or not np.all(np.isfinite(u)):
            raise ValueError("u_act must be a finite (3,) or (5,) actuator vector")
        if kernels.compiled():
            self._predict_compiled(u)
            return
        with np.errstate(all="ignore"):
            X = self._sigma_points()
            Xf = X.copy()
            Xf[:, :N_STATES] = propagate_in_uniform_current(X[:, :N_STATES], u, self.dt, self.params.substeps,
                                                            self.plant_params, self._currents(X))
            ok = bool(np.all(np.isfinite(Xf)))
            if ok:
                Xf[:, ANGLE_STATES] = self._angles.add(Xf, 0.0)[:, ANGLE_STATES]  # type: ignore[arg-type]
                x, P = unscented_transform(Xf, self.Wm, self.Wc, self.Q, self._angles.mean, self._angles.residual)
                ok = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(P)))
        self.counts["predict"] += 1
        if not ok:
            self.counts["rejected_steps"] += 1
            self._set_covariance(self.Pa + self.Q)
            return
        self.xa = x
        self._set_covariance(P)

    def measurement(self, X: np.ndarray) -> np.ndarray:
        """``h(X)``: the 12 channels of each 14-state row (water track: the DVL minus the current)."""
        Y = np.array(X[:, :N_STATES], dtype=float)
        if self.water_dvl:
            Y[:, 0:3] -= body_from_inertial(Y, self._currents(X))
        return Y

    def update(self, y) -> UpdateReport:
        y = np.asarray(y, dtype=float)
        if y.shape != (N_STATES,):
            raise ValueError("y must have 12 channels")
        if kernels.compiled():
            return self._update_compiled(y)
        finite = np.isfinite(y)
        with np.errstate(all="ignore"):
            X = self._sigma_points()
            Y = self.measurement(X)
            y_hat, S = unscented_transform(Y, self.Wm, self.Wc, self.R, self._angles.mean, self._angles.residual)
            dX = self._angles.residual(X, self.xa[None, :])
            dY = self._angles.residual(Y, y_hat[None, :])
            Pxy = cross_covariance(dX, dY, self.Wc)
            nu = np.full(N_STATES, np.nan)
            nu[finite] = self._angles.residual(np.where(finite, y, 0.0), y_hat)[finite]
            S_diag = np.diag(S).copy()
            gated = finite & ~(nu * nu <= self.params.gate_sigma ** 2 * S_diag)
        release = self.params.gate_release
        if release > 0:
            gated &= ~(self._consecutive_gated >= release)
        self._consecutive_gated = np.where(gated, self._consecutive_gated + 1,
                                           np.where(finite, 0, self._consecutive_gated))
        used = finite & ~gated
        if used.any():
            m = np.flatnonzero(used)
            try:
                with np.errstate(all="ignore"):
                    Smm = symmetrize(S[np.ix_(m, m)])
                    K = np.linalg.solve(Smm, Pxy[:, m].T).T
                    x = self._angles.add(self.xa, K @ nu[m])
                    P = self.Pa - K @ Smm @ K.T
                ok = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(P)))
            except np.linalg.LinAlgError:
                ok = False
            if ok:
                self.xa = x
                self._set_covariance(P)
            else:
                self.counts["rejected_steps"] += 1
                used = np.zeros(N_STATES, dtype=bool)
        self.counts["update"] += 1
        self.counts["used"] += used
        self.counts["nan_dropped"] += ~finite
        self.counts["gated"] += gated
        return UpdateReport(used=used, nan_dropped=~finite, gated=gated, innovation=nu, S_diag=S_diag)

    # -- compiled paths (vehicle/kernels/ukf_current.py), the same steps ----------------------------
    def _predict_compiled(self, u: np.ndarray) -> None:
        u5 = kplant.as_inputs(u)[0]
        for attempt in range(2):
            status, x, P, pd = kuc.predict(self.xa, self.Pa, u5, self._Wm, self._Wc, self._Qc, self._c,
                                           self.dt, int(self.params.substeps), self.plant_params.packed)
            if status != kuc.SIGMA_FAILED:
                break
            if attempt == 0:
                self._repair()
        self.counts["predict"] += 1
        if status != kuc.OK:
            self.counts["rejected_steps"] += 1
            self._set_covariance(self.Pa + self.Q)
            return
        self.xa = x
        if pd:
            self.Pa = P
        else:
            self._set_covariance(P)

    def _update_compiled(self, y: np.ndarray) -> UpdateReport:
        g2 = float(self.params.gate_sigma) ** 2
        release = int(self.params.gate_release)
        for attempt in range(2):
            status, x, P, pd, used, nan_dropped, gated, nu, S_diag = kuc.update(
                self.xa, self.Pa, y, self._Rc, self._Wm, self._Wc, self._c, g2, self._consecutive_gated,
                release, self.water_dvl)
            if status != kuc.SIGMA_FAILED:
                break
            if attempt == 0:
                self._repair()
        if status == kuc.OK:
            if used.any():
                self.xa = x
                if pd:
                    self.Pa = P
                else:
                    self._set_covariance(P)
        else:
            self.counts["rejected_steps"] += 1
            used = np.zeros(N_STATES, dtype=bool)
        self.counts["update"] += 1
        self.counts["used"] += used
        self.counts["nan_dropped"] += nan_dropped
        self.counts["gated"] += gated
        return UpdateReport(used=used, nan_dropped=nan_dropped, gated=gated, innovation=nu, S_diag=S_diag)


__all__ = ["CurrentSPUKF", "propagate_in_uniform_current", "N_AUG"]
