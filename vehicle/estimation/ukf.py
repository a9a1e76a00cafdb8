"""Scaled unscented (sigma-point) Kalman filter over the full 12-state plant (sec. 5.2, Table 2).

- Sigma points: filterpy's ``MerweScaledSigmaPoints`` (van der Merwe's scaled UT, Table 2 steps
  0.1-0.7), with an angle-aware ``subtract`` so that the Euler-angle entries of the points are wrapped.
- Time update (2.2.1-2.2.3): all 25 points go through ``vehicle.dynamics.derivative`` as one
  (25, 12) batch, one call per RK4 stage (``vehicle.integrator.rk4_step``); mean and covariance by
  the unscented transform with the circular mean and wrapped residuals for phi, theta, psi; ``+ Q``.
- Measurement update (2.2.4-2.3.5): the points are re-drawn from the predicted mean and covariance
  (2.2.4) and passed through ``H`` (the identity: every state is measured, angles wrapped).
  Faulted (NaN) channels are dropped (a reduced measurement vector, sec. 5.3.1). The outlier
  rejection of eqs. 76-78 is implemented as a per-channel innovation gate on the innovation
  covariance ``S = P_y + R``: channel i is rejected when ``nu_i^2 > gate_sigma^2 S_ii``.
- The covariance is symmetrized after every step; if its Cholesky factorization fails it is repaired
  by eigenvalue clipping and ``repairs`` is incremented. A non-finite result of either step is
  rejected (the filter keeps its previous, finite state) and counted.
- With the compiled backend (``vehicle.kernels``, the default) the algebra of both steps runs in
  ``vehicle.kernels.ukf`` (same scheme, same numbers to round-off); the numpy code below stays as
  the reference (``AUVFLEET_KERNELS=numpy``, or ``model=...``); the rare repairs run in numpy in both.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from config.fields import param
from vehicle import kernels
from vehicle.dynamics import AUVParams
from vehicle.kernels import plant as kplant
from vehicle.kernels import ukf as kukf
from vehicle.estimation.psd import ensure_pd, symmetrize
from vehicle.estimation.sigma import AngleAware, BatchedMerweSigmaPoints, cross_covariance, unscented_transform
from vehicle.integrator import rk4_step
from vehicle.state import ANGLE_STATES, N_STATES, STATE_NAMES

# Defaults consistent with the noise models at T = 0.2 s (process-noise scale 0.2), produced by
# vehicle.estimation.tuning.noise_consistent_QR(T=0.2, horizon_s=2.0, full_velocity_block=True);
# tests/test_ukf.py checks that they still agree with the noise models.
_QV_DEFAULT = (   # u v w p q r: white-noise equivalent of the injected velocity increments w T
    (1.42e-04, 8.53e-06, 5.67e-06, -9.88e-08, 2.79e-06, 2.25e-06),
    (8.53e-06, 9.18e-05, 1.66e-05, 4.84e-06, 1.32e-06, 1.34e-05),
    (5.67e-06, 1.66e-05, 9.21e-05, 5.94e-06, 1.03e-05, 7.41e-07),
    (-9.88e-08, 4.84e-06, 5.94e-06, 1.90e-06, 4.85e-07, 7.15e-07),
    (2.79e-06, 1.32e-06, 1.03e-05, 4.85e-07, 3.14e-06, 5.89e-08),
    (2.25e-06, 1.34e-05, 7.41e-07, 7.15e-07, 5.89e-08, 3.45e-06),
)
_Q_REG = (1e-6, 1e-6, 1e-6, 1e-8, 1e-8, 1e-8)   # x y z phi theta psi: regularization only
_Q_DEFAULT = tuple(tuple(_QV_DEFAULT[i][j] if i < 6 and j < 6 else (_Q_REG[i - 6] if i == j else 0.0)
                         for j in range(12)) for i in range(12))
_R_DEFAULT = (   # long-run variance of the Gauss-Markov bank per channel
    1.29e-02, 1.26e-02, 1.29e-02, 3.97e-03, 4.02e-03, 4.00e-03,
    4.53, 4.42, 7.35e-02, 7.38e-02, 1.25e-03, 1.22e-03,
)
_P0_DEFAULT = (0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 4.0, 4.0, 0.25, 0.05, 0.005, 0.005)


def _vec_or_mat(value: Any, name: str) -> np.ndarray:
    A = np.asarray(value, dtype=float)
    if A.shape == (N_STATES,):
        A = np.diag(A)
    if A.shape != (N_STATES, N_STATES) or not np.all(np.isfinite(A)):
        raise ValueError(f"{name}: need 12 variances or a finite 12x12 matrix, got shape {A.shape}")
    A = symmetrize(A)
    if np.min(np.linalg.eigvalsh(A)) < -1e-12 * max(1.0, float(np.max(np.abs(A)))):
        raise ValueError(f"{name}: must be positive semi-definite")
    return A


MAX_GATE_SIGMA = 1e6


@dataclass(frozen=True, kw_only=True)
class UKFParams:
    alpha: float = param(0.7, "-", "Table 2, 0.1", "spread of the sigma points (0 < alpha <= 1)")
    beta: float = param(2.0, "-", "Table 2, 0.2", "weight of the central point in the covariance (2: Gaussian)")
    kappa: float = param(0.0, "-", "Table 2, 0.3", "secondary scaling")
    gate_sigma: float = param(4.0, "sigma", "eqs. 76-78 (SEED-NOTES)",
                              "per-channel innovation gate: reject when nu^2 > gate_sigma^2 S_ii")
    gate_release: int = param(25, "samples", "design choice",
                              "after this many consecutive rejections a channel is accepted once "
                              "without the gate, so a lost filter can re-acquire (0: never)")
    Q: tuple = param(_Q_DEFAULT, "state units^2 per sample", "Table 2, 1.3; noise_consistent_QR",
                     "process-noise covariance per sample: 12 variances or 12x12")
    R: tuple = param(_R_DEFAULT, "channel units^2", "Table 2, 1.4; noise_consistent_QR",
                     "measurement-noise variance per channel (12) or 12x12")
    P0: tuple = param(_P0_DEFAULT, "state units^2", "Table 2, 1.2", "initial covariance: 12 variances or 12x12")
    substeps: int = param(1, "-", "design choice", "RK4 sub-steps per sample in the time update (one 0.2 s RK4 step: the plant is smooth on that scale; the truth plant uses clock.plant_dt_s)")
    eig_floor: float = param(1e-12, "-", "design choice",
                             "eigenvalue floor of a repaired covariance, relative to its largest eigenvalue")
    estimate_current: str = param("auto", "-", "issue 21",
                                  '"auto": estimate the local current (2 added states, '
                                  'vehicle/estimation/current_ukf.py) when [ocean] current != "none"; '
                                  '"on" always; "off" never (the 12-state filter)')
    current_rw_density: float = param(1e-5, "(m/s)^2/s", "design choice (issue 21)",
                                      "random-walk density of each horizontal current state: Q_c = density T "
                                      "(1e-5: a 1-sigma drift of 0.025 m/s in 60 s)")
    current_p0_var: float = param(0.25, "(m/s)^2", "design choice (issue 21)",
                                  "initial variance of each current state (1-sigma 0.5 m/s: the current is unknown)")

    def __post_init__(self) -> None:
        if not 0 < self.alpha <= 1:
            raise ValueError("alpha must be in (0, 1]")
        if not 0 < self.gate_sigma <= MAX_GATE_SIGMA:     # the update squares it (issue 25: 1e300 overflowed)
            raise ValueError(f"gate_sigma must be in (0, {MAX_GATE_SIGMA:g}] (a gate that wide never rejects)")
        if self.estimate_current not in ("auto", "on", "off"):
            raise ValueError(f'estimate_current must be "auto", "on" or "off", got {self.estimate_current!r}')
        if not (np.isfinite(self.current_rw_density) and self.current_rw_density > 0
                and np.isfinite(self.current_p0_var) and self.current_p0_var > 0):
            raise ValueError("current_rw_density and current_p0_var must be finite and > 0")
        if self.substeps < 1 or self.gate_release < 0:
            raise ValueError("substeps must be >= 1 and gate_release >= 0")
        lam = self.alpha ** 2 * (N_STATES + self.kappa) - N_STATES
        if not N_STATES + lam > 0:
            raise ValueError("alpha, kappa give L + lambda <= 0")
        for name in ("Q", "R", "P0"):
            A = _vec_or_mat(getattr(self, name), name)
            flat = tuple(float(v) for v in np.diag(A)) if np.count_nonzero(A - np.diag(np.diag(A))) == 0 \
                else tuple(tuple(float(v) for v in row) for row in A)
            object.__setattr__(self, name, flat)

    def matrix(self, name: str) -> np.ndarray:
        """``Q``, ``R`` or ``P0`` as a 12x12 array."""
        return _vec_or_mat(getattr(self, name), name)


@dataclass(frozen=True)
class UpdateReport:
    """What one measurement update did, per channel (boolean masks over the 12 channels)."""
    used: np.ndarray
    nan_dropped: np.ndarray
    gated: np.ndarray
    innovation: np.ndarray        # y - y_hat (wrapped), NaN where not finite
    S_diag: np.ndarray            # diagonal of the innovation covariance P_y + R

    @property
    def n_used(self) -> int:
        return int(self.used.sum())

    def as_dict(self) -> dict[str, list]:
        return {"used": [STATE_NAMES[i] for i in np.flatnonzero(self.used)],
                "nan_dropped": [STATE_NAMES[i] for i in np.flatnonzero(self.nan_dropped)],
                "gated": [STATE_NAMES[i] for i in np.flatnonzero(self.gated)]}


class SPUKF:
    """Sigma-point UKF of one vehicle. ``predict(u_act)`` then ``update(y)`` once per sample ``dt``."""

    def __init__(self, params: UKFParams, plant_params: AUVParams, x0, P0=None, dt: float = 0.2, *,
                 model=None) -> None:
        """``model(x, u) -> xdot`` replaces the plant's ``derivative`` (batched like it; for tests)."""
        if not dt > 0:
            raise ValueError("dt must be > 0")
        self.params = params
        self.plant_params = plant_params
        self.dt = float(dt)
        self._angles = AngleAware(ANGLE_STATES)
        self.points = BatchedMerweSigmaPoints(N_STATES, alpha=params.alpha, beta=params.beta,
                                              kappa=params.kappa, subtract=self._angles.residual)
        self.Wm, self.Wc = self.points.Wm, self.points.Wc
        self.Q = params.matrix("Q")
        self.R = params.matrix("R")
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (N_STATES,) or not np.all(np.isfinite(x0)):
            raise ValueError("x0 must be a finite (12,) state")
        self.x = self._angles.add(x0, 0.0)  # type: ignore[arg-type]
        P = params.matrix("P0") if P0 is None else _vec_or_mat(P0, "P0")
        self.P, _ = ensure_pd(P, params.eig_floor)
        self.repairs = 0
        self.counts: dict[str, Any] = {
            "predict": 0, "update": 0, "repairs": 0, "rejected_steps": 0,
            "used": np.zeros(N_STATES, dtype=int), "nan_dropped": np.zeros(N_STATES, dtype=int),
            "gated": np.zeros(N_STATES, dtype=int),
        }
        self._consecutive_gated = np.zeros(N_STATES, dtype=int)
        self.sigmas_f = self.points.sigma_points(self.x, self.P)
        self._model = model
        self._f = model if model is not None else plant_params.rhs
        self._c = params.alpha ** 2 * (N_STATES + params.kappa)     # n + lambda (Table 2, 0.4)
        self._Wm = np.ascontiguousarray(self.Wm, dtype=np.float64)
        self._Wc = np.ascontiguousarray(self.Wc, dtype=np.float64)

    def _compiled(self) -> bool:
        return self._model is None and kernels.compiled()

    # ------------------------------------------------------------------ helpers
    def _set_covariance(self, P: np.ndarray) -> None:
        P, repaired = ensure_pd(P, self.params.eig_floor)
        if repaired:
            self.repairs += 1
            self.counts["repairs"] = self.repairs
        self.P = P

    def _repair_for_sigma_points(self) -> None:
        """P is kept PD, so a failed factorization is round-off: clip its eigenvalues."""
        w, V = np.linalg.eigh(symmetrize(self.P))
        top = float(np.max(np.abs(w))) or 1.0
        self.P = symmetrize((V * np.maximum(w, 1e-9 * top)) @ V.T)
        self.repairs += 1
        self.counts["repairs"] = self.repairs

    def _sigma_points(self) -> np.ndarray:
        try:
            return self.points.sigma_points(self.x, self.P)
        except np.linalg.LinAlgError:      # P is kept PD, so only after round-off: repair and retry
            self._repair_for_sigma_points()
            return self.points.sigma_points(self.x, self.P)

    # ------------------------------------------------------------------ Table 2
    def predict(self, u_act) -> None:
        """Time update over one sample with the actuator vector ``u_act`` held (Table 2, 2.1-2.2.3)."""
        u = np.asarray(u_act, dtype=float)
        if u.ndim != 1 or u.shape[0] not in (3, 5) or not np.all(np.isfinite(u)):
            raise ValueError("u_act must be a finite (3,) or (5,) actuator vector")
        if self._compiled():
            self._predict_compiled(u)
            return
        with np.errstate(all="ignore"):                                    # finiteness checked below
            X = self._sigma_points()                                        # 2.1.1
            Xf = rk4_step(self._f, X, u, self.dt, self.params.substeps)    # 2.2.1, batched
            ok = bool(np.all(np.isfinite(Xf)))
            if ok:
                Xf[:, ANGLE_STATES] = self._angles.add(Xf, 0.0)[:, ANGLE_STATES]  # type: ignore[arg-type]
                x, P = unscented_transform(Xf, self.Wm, self.Wc, self.Q,
                                           self._angles.mean, self._angles.residual)  # 2.2.2-2.2.3
                ok = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(P)))
        self.counts["predict"] += 1
        if not ok:                                  # keep the (finite) estimate, inflate P by Q
            self.counts["rejected_steps"] += 1
            self._set_covariance(self.P + self.Q)
            return
        self.sigmas_f = Xf
        self.x = x
        self._set_covariance(P)

    def update(self, y) -> UpdateReport:
        """Measurement update with the 12-channel ``y`` (NaN = faulted), Table 2, 2.2.4-2.3.5."""
        y = np.asarray(y, dtype=float)
        if y.shape != (N_STATES,):
            raise ValueError("y must have 12 channels")
        if self._compiled():
            return self._update_compiled(y)
        finite = np.isfinite(y)
        with np.errstate(all="ignore"):                                    # finiteness checked below
            X = self._sigma_points()                                        # 2.2.4: re-draw
            Y = X.copy()                                                    # 2.2.5: H = identity
            y_hat, S = unscented_transform(Y, self.Wm, self.Wc, self.R,
                                           self._angles.mean, self._angles.residual)  # 2.2.6, 2.3.1 (+R)
            dX = self._angles.residual(X, self.x[None, :])
            dY = self._angles.residual(Y, y_hat[None, :])
            Pxy = cross_covariance(dX, dY, self.Wc)                         # 2.3.2
            nu = np.full(N_STATES, np.nan)
            nu[finite] = self._angles.residual(np.where(finite, y, 0.0), y_hat)[finite]
            S_diag = np.diag(S).copy()
            g2 = self.params.gate_sigma ** 2
            gated = finite & ~(nu * nu <= g2 * S_diag)                      # eqs. 76-78 as a gate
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
                    K = np.linalg.solve(Smm, Pxy[:, m].T).T                 # 2.3.3
                    x = self._angles.add(self.x, K @ nu[m])                 # 2.3.4
                    P = self.P - K @ Smm @ K.T                              # 2.3.5
                ok = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(P)))
            except np.linalg.LinAlgError:
                ok = False
            if ok:
                self.x = x
                self._set_covariance(P)
            else:                                   # keep the prior; count it
                self.counts["rejected_steps"] += 1
                used = np.zeros(N_STATES, dtype=bool)
        self.counts["update"] += 1
        self.counts["used"] += used
        self.counts["nan_dropped"] += ~finite
        self.counts["gated"] += gated
        return UpdateReport(used=used, nan_dropped=~finite, gated=gated, innovation=nu, S_diag=S_diag)

    # ------------------------------------------------------------------ compiled paths
    def _predict_compiled(self, u: np.ndarray) -> None:
        """:meth:`predict` through ``vehicle.kernels.ukf.predict`` (same steps, same repairs)."""
        u5 = kplant.as_inputs(u)[0]
        pk = self.plant_params.packed
        for attempt in range(2):
            status, Xf, x, P, pd = kukf.predict(self.x, self.P, u5, self._Wm, self._Wc, self.Q, self._c,
                                                self.dt, int(self.params.substeps), pk)
            if status != kukf.SIGMA_FAILED:
                break
            if attempt == 0:
                self._repair_for_sigma_points()
        self.counts["predict"] += 1
        if status != kukf.OK:                       # keep the (finite) estimate, inflate P by Q
            self.counts["rejected_steps"] += 1
            self._set_covariance(self.P + self.Q)
            return
        self.sigmas_f = Xf
        self.x = x
        if pd:
            self.P = P                              # symmetrized, Cholesky-checked in the kernel
        else:
            self._set_covariance(P)

    def _update_compiled(self, y: np.ndarray) -> UpdateReport:
        """:meth:`update` through ``vehicle.kernels.ukf.update`` (same gate, same bookkeeping)."""
        g2 = float(self.params.gate_sigma) ** 2
        release = int(self.params.gate_release)
        for attempt in range(2):
            status, x, P, pd, used, nan_dropped, gated, nu, S_diag = kukf.update(
                self.x, self.P, y, self.R, self._Wm, self._Wc, self._c, g2, self._consecutive_gated, release)
            if status != kukf.SIGMA_FAILED:
                break
            if attempt == 0:
                self._repair_for_sigma_points()
        if status == kukf.OK:
            if used.any():
                self.x = x
                if pd:
                    self.P = P
                else:
                    self._set_covariance(P)
        else:                                       # keep the prior; count it
            self.counts["rejected_steps"] += 1
            used = np.zeros(N_STATES, dtype=bool)
        self.counts["update"] += 1
        self.counts["used"] += used
        self.counts["nan_dropped"] += nan_dropped
        self.counts["gated"] += gated
        return UpdateReport(used=used, nan_dropped=nan_dropped, gated=gated, innovation=nu, S_diag=S_diag)

    def step(self, u_act, y) -> UpdateReport:
        """``predict(u_act)`` then ``update(y)``."""
        self.predict(u_act)
        return self.update(y)

    # ------------------------------------------------------------------ logging
    def state_dict(self) -> dict[str, Any]:
        """Plain snapshot (lists and ints) for logs and messages."""
        return {
            "x": self.x.tolist(),
            "P_diag": np.diag(self.P).tolist(),
            "repairs": int(self.repairs),
            "counts": {k: (v.tolist() if isinstance(v, np.ndarray) else int(v)) for k, v in self.counts.items()},
        }


__all__ = ["UKFParams", "SPUKF", "UpdateReport"]
