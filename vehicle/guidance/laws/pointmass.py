"""Point-mass double integrators under the flocking law: the paper's own setting (Olfati-Saber 2006,
sec. VIII), a test of the law alone, and the paper's diagnostics (sec. IX.A).

q_i' = p_i, p_i' = u_i with u from :func:`vehicle.guidance.laws.flocking.group_accel` -- the same
compiled kernel the fleet's vehicles call -- held over each step. Two steppers: ``"zoh"``, the
project's RK4 (:func:`vehicle.integrator.rk4_step`, exact for a double integrator with u held), and
``"symplectic"``, p += dt u then q += dt p (the public reproduction's scheme, to compare on the same
initial conditions).

Diagnostics of a configuration q with desired distance d and range r = kappa d:
- relative connectivity C = rank(L(q)) / (n - 1), L the Laplacian of the proximity net |q_j - q_i| < r;
- normalized deviation energy E~ = E(q)/d^2, E(q) = 1/(|E| + 1) sum over the edges of
  (|q_j - q_i| - d)^2 (eq. 7 with psi(z) = z^2);
- the reproduction's sigma variant of it: (||q_j - q_i||_s - d_a)^2 in place of the metric square;
- cohesion radius max_i |q_i - q_c|, normalized velocity mismatch K~ = sum |p_i - p_c|^2 / n,
  connected components of the proximity net (1 = one flock; more = fragments) and the share of the
  agents in the largest one.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vehicle.guidance.laws.flocking import group_accel
from vehicle.guidance.laws.flocking_params import FlockingParams
from vehicle.integrator import rk4_step
from vehicle.kernels.flocking import sigma_norm_of

Target = Callable[[float], tuple[np.ndarray, np.ndarray]]   # t -> (q_r, p_r) of the gamma-agent


def _distances(q: np.ndarray) -> np.ndarray:
    return np.linalg.norm(q[None, :, :] - q[:, None, :], axis=-1)


def proximity(q: np.ndarray, r: float) -> np.ndarray:
    """0/1 adjacency (n, n) of the proximity net |q_j - q_i| < r (no self-loops)."""
    a = (_distances(q) < r).astype(float)
    np.fill_diagonal(a, 0.0)
    return a


def relative_connectivity(q: np.ndarray, r: float) -> float:
    """C = rank(L) / (n - 1) (sec. IX.A)."""
    a = proximity(q, r)
    lap = np.diag(a.sum(axis=1)) - a
    return float(np.linalg.matrix_rank(lap, tol=1e-6)) / max(q.shape[0] - 1, 1)


def components(q: np.ndarray, r: float) -> int:
    """Connected components of the proximity net (n - rank L)."""
    a = proximity(q, r)
    lap = np.diag(a.sum(axis=1)) - a
    return int(q.shape[0] - np.linalg.matrix_rank(lap, tol=1e-6))


def largest_fraction(q: np.ndarray, r: float) -> float:
    """Share of the agents in the largest connected component of the proximity net."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    _, labels = connected_components(csr_matrix(proximity(q, r)), directed=False)
    return float(np.bincount(labels).max()) / q.shape[0]


def deviation_energy(q: np.ndarray, d: float, r: float, eps: float | None = None) -> float:
    """E~ = E(q)/d^2 (eq. 7, psi(z) = z^2, metric distances); with ``eps`` the reproduction's sigma
    variant ((||q_ij||_s - ||d||_s)^2 summed over the same edges, also divided by d^2)."""
    dist = _distances(q)
    iu = np.triu_indices(q.shape[0], 1)
    dij = dist[iu]
    edge = dij < r
    if eps is None:
        dev = (dij[edge] - d) ** 2
    else:
        sig = (np.sqrt(1.0 + eps * dij[edge] ** 2) - 1.0) / eps
        dev = (sig - sigma_norm_of(d, eps)) ** 2
    return float(dev.sum() / (edge.sum() + 1)) / d ** 2


def cohesion_radius(q: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(q - q.mean(axis=0), axis=-1)))


def velocity_mismatch(p: np.ndarray) -> float:
    """K~ = sum_i |p_i - p_c|^2 / n."""
    return float(np.sum((p - p.mean(axis=0)) ** 2)) / p.shape[0]


@dataclass(frozen=True)
class Diagnostics:
    t: np.ndarray            # (K,) s
    connectivity: np.ndarray
    energy: np.ndarray       # metric E~ (eq. 7)
    energy_sigma: np.ndarray  # the reproduction's sigma variant
    cohesion: np.ndarray     # m
    mismatch: np.ndarray     # m^2/s^2
    components: np.ndarray   # int
    largest: np.ndarray      # share of the agents in the largest component


@dataclass(frozen=True)
class PointMassRun:
    q: np.ndarray            # (N, m) final positions
    p: np.ndarray            # (N, m) final velocities
    diagnostics: Diagnostics
    min_clearance: float     # smallest signed distance of any agent to any obstacle (inf: none)


def simulate(q0, p0, params: FlockingParams, d: float, *, steps: int, dt: float,
             target: Target | None = None, obstacles=(), walls=None, scheme: str = "zoh",
             every: int = 1) -> PointMassRun:
    """Run N point masses for ``steps`` steps of ``dt`` under Algorithm 3 (Algorithm 1 when
    ``target`` is None and there are no obstacles), recording diagnostics every ``every`` steps."""
    if scheme not in ("zoh", "symplectic"):
        raise ValueError(f"scheme must be 'zoh' or 'symplectic', got {scheme!r}")
    q = np.array(q0, dtype=float)
    p = np.array(p0, dtype=float)
    n, m = q.shape
    r = params.range_ratio * d
    obstacles = list(obstacles)
    rec: dict[str, list] = {k: [] for k in ("t", "C", "E", "Es", "R", "K", "n", "L")}
    clearance = np.inf

    def record(t: float) -> None:
        rec["t"].append(t)
        rec["C"].append(relative_connectivity(q, r))
        rec["E"].append(deviation_energy(q, d, r))
        rec["Es"].append(deviation_energy(q, d, r, params.eps))
        rec["R"].append(cohesion_radius(q))
        rec["K"].append(velocity_mismatch(p))
        rec["n"].append(components(q, r))
        rec["L"].append(largest_fraction(q, r))

    def rhs(x, u):
        return np.concatenate([x[:, m:], u], axis=1)

    for k in range(steps):
        t = k * dt
        if k % every == 0:
            record(t)
        qr, pr = (None, None) if target is None else target(t)
        u = group_accel(q, p, obstacles, qr, pr, params, d, walls=walls)
        if scheme == "symplectic":
            p = p + dt * u
            q = q + dt * p
        else:
            x = rk4_step(rhs, np.concatenate([q, p], axis=1), u, dt)
            q, p = np.ascontiguousarray(x[:, :m]), np.ascontiguousarray(x[:, m:])
        if obstacles and m == 2:
            from comms.obstacles import pack_obstacles
            clearance = min(clearance, float(pack_obstacles(obstacles).distance_normal(q)[0].min()))
    record(steps * dt)
    diag = Diagnostics(t=np.array(rec["t"]), connectivity=np.array(rec["C"]), energy=np.array(rec["E"]),
                       energy_sigma=np.array(rec["Es"]), cohesion=np.array(rec["R"]),
                       mismatch=np.array(rec["K"]), components=np.array(rec["n"], dtype=int),
                       largest=np.array(rec["L"]))
    return PointMassRun(q=q, p=p, diagnostics=diag, min_clearance=clearance)


def moving_target(q0, velocity) -> Target:
    """A gamma-agent moving at constant velocity from q0: t -> (q0 + v t, v)."""
    q0 = np.asarray(q0, float)
    v = np.asarray(velocity, float)
    return lambda t: (q0 + v * t, v)


# Section VIII's six circles (OCEAN-NOTES; the reproduction's Fig. 10): centre, radius
PAPER_CIRCLES = (((100.0, 20.0), 10.0), ((110.0, 60.0), 4.0), ((120.0, 40.0), 2.0),
                 ((130.0, -20.0), 5.0), ((150.0, 40.0), 5.0), ((160.0, 0.0), 3.0))
