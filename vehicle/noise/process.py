"""Process noise: multivariate rate-limited white noise without bias on the 6 velocity states
(sec. 5.3.3, eqs. 79-80).

Decisions (see docs/estimation.md):
- eq. 79 is neither symmetric nor PSD. It is symmetrized and repaired, by default to the nearest PSD
  matrix *with the printed diagonal* (Higham 2002 alternating projections on the correlation matrix;
  ``repair = "keep_diagonal"``): the printed variances stay, only the impossible correlations (the
  printed v-r covariance is a correlation of 2.4) change. ``repair = "clip"`` is plain eigenvalue
  clipping (nearest PSD in the Frobenius norm), which would multiply the yaw-rate variance by 5.
- the rate limit (eq. 80) is a per-second rate, step bound ``n_v T`` per sample, as for eq. 64.
- the sample ``w`` is a body-frame *acceleration* disturbance (m/s^2 and rad/s^2) held over one
  sample time: :func:`inject` adds ``w T`` to the velocity states after each plant step. Read as
  velocity jumps per sample, eq. 79 would be a 0.45 m/s surge jump every step. ``scale`` multiplies
  the disturbance.
- the disturbance scales with dynamic pressure below ``speed_ref_mps`` (:meth:`ProcessNoise.apply`):
  without this a vehicle at rest integrates the time-correlated acceleration and drifts 12-31 m and
  40-140 deg in 100 s (measured), which no vehicle without thrusters could hold against.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from config.fields import param
from vehicle import kernels
from vehicle.kernels import noise as knoise
from vehicle.estimation.psd import nearest_psd, nearest_psd_keep_diagonal, symmetrize
from vehicle.noise.measurement import rate_limit

N_VEL = 6

_R_V_PRINTED = (   # eq. 79 as printed (row 5 col 3 is 0.03, row 3 col 5 is 0.003)
    (0.2, 0.01, 0.01, 0.0, 0.005, 0.005),
    (0.01, 0.1, 0.0275, 0.01, 0.003, 0.035),
    (0.01, 0.0275, 0.1, 0.01, 0.003, 0.0),
    (0.0, 0.01, 0.01, 0.0011, 0.0001, 0.00015),
    (0.005, 0.003, 0.03, 0.0001, 0.002, 0.0),
    (0.005, 0.035, 0.0, 0.00015, 0.0, 0.0022),
)
_N_V = (0.2, 0.2, 0.2, np.pi / 36, np.pi / 36, np.pi / 36)   # eq. 80


MIN_SPEED_REF = 1e-3   # m/s: a smaller reference speed squares to (nearly) zero


@dataclass(frozen=True, kw_only=True)
class ProcessNoiseParams:
    covariance: tuple[tuple[float, ...], ...] = param(
        _R_V_PRINTED, "(m/s^2)^2, (rad/s^2)^2", "eq. 79 (as printed)",
        "covariance of the white-noise proposals on [u v w p q r]; repaired to PSD before use")
    rate_limits: tuple[float, ...] = param(
        _N_V, "m/s^2/s, rad/s^2/s", "eq. 80 (per-second reading)",
        "largest change per second of each disturbance component (step bound rate * T)")
    scale: float = param(0.2, "-", "design choice (docs/estimation.md)",
                         "multiplies the disturbance; at 1 the surge disturbance beats the speed loop "
                         "and the vehicle reverses and strays 25 m in depth (0 switches it off)")
    speed_ref_mps: float = param(1.5, "m/s", "ours (flow-induced forces scale with dynamic pressure)",
                                 "the disturbance is eq. 79's at this speed and scales with (speed/speed_ref)^2 "
                                 "below it (down to rest_fraction): a hull at rest in still water is not "
                                 "buffeted like one at cruise; 0 = off (speed-independent)")
    rest_fraction: float = param(0.02, "-", "ours", "disturbance scale left at rest (with speed_ref_mps > 0)")
    repair: str = param("keep_diagonal", "-", "design choice",
                        "'keep_diagonal' (Higham 2002, variances kept) or 'clip' (eigenvalue clipping)",
                        choices=("keep_diagonal", "clip"))

    def __post_init__(self) -> None:
        C = np.asarray(self.covariance, dtype=float)
        if C.shape != (N_VEL, N_VEL) or not np.all(np.isfinite(C)):
            raise ValueError("covariance must be a finite 6x6 matrix")
        object.__setattr__(self, "covariance", tuple(tuple(float(v) for v in row) for row in C))
        n = np.asarray(self.rate_limits, dtype=float)
        if n.shape != (N_VEL,) or not np.all(n >= 0):
            raise ValueError("rate_limits must be 6 non-negative numbers")
        object.__setattr__(self, "rate_limits", tuple(float(v) for v in n))
        if not self.scale >= 0:
            raise ValueError("scale must be >= 0")
        if not self.speed_ref_mps >= 0 or not 0 <= self.rest_fraction <= 1:
            raise ValueError("speed_ref_mps must be >= 0 and rest_fraction in [0, 1]")
        if 0 < self.speed_ref_mps < MIN_SPEED_REF:     # (speed / speed_ref)^2 would divide by 0.0
            raise ValueError(f"speed_ref_mps must be 0 (off) or >= {MIN_SPEED_REF} m/s, got {self.speed_ref_mps!r}")
        if self.repair not in ("keep_diagonal", "clip"):
            raise ValueError("repair must be 'keep_diagonal' or 'clip'")

    def repaired_covariance(self) -> np.ndarray:
        """Eq. 79 symmetrized and repaired to PSD (6x6)."""
        return _repaired(self.covariance, self.repair)


@functools.lru_cache(maxsize=8)
def _repaired(cov: tuple, how: str) -> np.ndarray:
    C = symmetrize(np.asarray(cov, dtype=float))
    out = nearest_psd_keep_diagonal(C, floor=1e-9) if how == "keep_diagonal" else nearest_psd(C)
    out.setflags(write=False)
    return out


class ProcessNoise:
    """Rate-limited multivariate white noise, zero mean, starting at 0. ``sample() -> (6,)``."""

    def __init__(self, params: ProcessNoiseParams, rng: np.random.Generator, T: float) -> None:
        if not T > 0:
            raise ValueError("sample time T must be > 0")
        self.params = params
        self.T = float(T)
        self._rng = rng
        self.covariance = params.repaired_covariance()
        lam, V = np.linalg.eigh(self.covariance)
        self._L = np.ascontiguousarray(V * np.sqrt(np.maximum(lam, 0.0)))   # L L^T = covariance
        self._bound = np.asarray(params.rate_limits, dtype=float) * self.T  # eq. 80, per-second reading
        self.w = np.zeros(N_VEL)

    def sample(self) -> np.ndarray:
        """The disturbance for the next sample (body-frame accelerations, scaled)."""
        proposal = self._L @ self._rng.standard_normal(N_VEL)   # white, covariance eq. 79 (repaired)
        self.w = rate_limit(self.w, proposal, self._bound)      # eq. 80 rate limit
        return self.params.scale * self.w

    @staticmethod
    def inject(x: np.ndarray, w: np.ndarray, T: float) -> np.ndarray:
        """Same as the module-level :func:`inject`."""
        return inject(x, w, T)

    def speed_factor(self, x: np.ndarray) -> float:
        """Scale of the disturbance at the state ``x``: 1 at and above ``speed_ref_mps``, falling with
        the square of the speed through the water below it, to ``rest_fraction`` at rest."""
        ref = self.params.speed_ref_mps
        if ref <= 0:
            return 1.0
        q = float(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) / (ref * ref)
        return min(1.0, self.params.rest_fraction + (1.0 - self.params.rest_fraction) * q)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Draw the next disturbance and inject it into ``x`` (after a plant step), speed-scaled."""
        if kernels.compiled() and np.shape(x) == (12,):              # same draw, compiled arithmetic
            p = self.params
            zn = self._rng.standard_normal(N_VEL)
            return knoise.process_step(np.asarray(x, dtype=np.float64), self.w, self._L, zn, self._bound,
                                       float(p.scale), float(p.speed_ref_mps), float(p.rest_fraction), self.T)
        return inject(x, self.sample() * self.speed_factor(x), self.T)


def inject(x: np.ndarray, w: np.ndarray, T: float) -> np.ndarray:
    """State after a held acceleration disturbance ``w`` (6,) over ``T``: velocities += ``w T``.

    Call after each plant step: ``x = inject(rk4_step(...), proc.sample(), T)``. Works on (12,) or
    (N, 12); returns a new array.
    """
    x = np.array(x, dtype=float, copy=True)
    x[..., :N_VEL] += np.asarray(w, dtype=float) * T
    return x


def simulate_process_noise(params: ProcessNoiseParams, rng: np.random.Generator, T: float,
                           n_steps: int, n_copies: int = 1) -> np.ndarray:
    """``n_copies`` independent :class:`ProcessNoise` streams, vectorized: (n_steps, n_copies, 6)."""
    C = params.repaired_covariance()
    lam, V = np.linalg.eigh(C)
    L = V * np.sqrt(np.maximum(lam, 0.0))
    bound = np.asarray(params.rate_limits) * T
    w = np.zeros((n_copies, N_VEL))
    out = np.empty((n_steps, n_copies, N_VEL))
    for k in range(n_steps):
        w = rate_limit(w, rng.standard_normal((n_copies, N_VEL)) @ L.T, bound)
        out[k] = params.scale * w
    return out


def equivalent_velocity_noise(params: ProcessNoiseParams, T: float, *, seed: int = 0,
                              n_steps: int = 6000, n_copies: int = 32, burn_in: int = 500,
                              horizon_s: float = 20.0) -> np.ndarray:
    """Per-sample white-noise covariance (6x6) of the velocity increments ``w T`` that :func:`inject`
    adds, with the same spread over ``horizon_s`` as the real (time-correlated) disturbance:
    ``Cov(sum of w T over H samples) / H``. This is the ``Q`` a filter with a white-noise model
    needs on the velocity states to stay consistent over that horizon. Deterministic for ``seed``.
    """
    from config.seeding import rng as make_rng
    w = simulate_process_noise(params, make_rng(seed, "equivalent_velocity_noise"), T, n_steps, n_copies)
    w = w[burn_in:] * T
    H = max(1, int(round(horizon_s / T)))
    nb = w.shape[0] // H
    sums = w[: nb * H].reshape(nb, H, n_copies, N_VEL).sum(axis=1).reshape(-1, N_VEL)
    return symmetrize(np.cov(sums, rowvar=False) / H)


__all__ = ["ProcessNoiseParams", "ProcessNoise", "inject", "simulate_process_noise", "equivalent_velocity_noise"]
