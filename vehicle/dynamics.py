"""NPS AUV II 6-DOF plant (sec. 4.1, eqs. 31-40, Table 1): ``AUVParams`` and ``derivative``.

Structure follows Healey & Lienard (1993) as transcribed in the chapter, checked against the public
reference implementation of the same model (Fossen's MSS ``npsauv.m``). The equations are written
as ``M nu_dot = F(x, u)`` with a constant 6x6 mass matrix ``M`` (rigid body + added mass) and

    F = C_e (e (x) e) + X_prop + F_crossflow + F_restoring,

where ``e = [u v w p q r | u d_r  u d_s  u d_bp  u d_bs | u eps(n)  u eps(n) d_s]`` and ``C_e`` is a
constant coefficient matrix assembled once per parameter set from the chapter's terms (and the
rigid-body Coriolis terms).  Every term of eqs. 31-36 is a product of two entries of ``e``, so
one outer product and one matrix product evaluate all of them for a whole batch.

Decisions on the transcription's typos and gaps (see docs/plant.md):
- eq. 31: the group holding X_udot, X_wq, X_vp, X_vr, X_qds, X_rdr is scaled by rho/2 L^3 (the
  transcription prints L^2); bow-plane quadratic drag taken as X_dbdb2 (d_bp^2 + d_bs^2).
- eqs. 34-36: rigid-body side taken in the standard vector form (Fossen 2021):
  ``M_RB nu_dot + C_RB(nu) nu`` with inertia tensor ``[[I_x,-I_xy,-I_xz],[-I_xy,I_y,-I_yz],
  [-I_xz,-I_yz,I_z]]`` (the transcription writes I_x q_dot in roll and I_x p_dot in pitch).
- eqs. 32, 33, 35, 36: cross-flow drag per unit length opposes the local cross-flow
  ``(v + x r, w - x q)``: Y = -int D (v+xr), Z = -int D (w-xq), M = +int D (w-xq) x, N = -int D (v+xr) x,
  D = rho/2 [C_dy h (v+xr)^2 + C_dz b (w-xq)^2] / U_cf; Gauss-Legendre over [x_tail, x_nose].
- eq. 33/35: Z_dsn and M_dsn multiply u^2 d_s (the transcription prints u d_s); eq. 35's M_qn
  multiplies u q (printed q n); eq. 36 N_vu is Table 1's N_v.
- eq. 38: u^2 X_prop = C_d0 (0.012^2 n|n| - u|u|), identical to C_d0 u^2 (eta|eta| - 1) for u > 0,
  smooth through u = 0 and giving drag that opposes motion for u < 0.
- eqs. 39-40: the terms carry u eps(n), evaluated as
  ``-u + sign(n) (sqrt(a n^2 + u^2) - |u|) / (sqrt(C_t1 + 1) - 1)``, a = C_t0 L^2 0.012^2 / 2,
  identical to eq. 39 when n and u have the same sign, finite and continuous as u -> 0.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import types

import numpy as np

from config.fields import param
from vehicle import kernels
from vehicle.kernels import plant as kplant

_T1 = "Table 1"
_MSS = "MSS npsauv.m (Fossen), per SEED-NOTES"
_ND = "-"  # prime-system (non-dimensional) hydrodynamic coefficient


def _coef(default: float, source: str = _T1, doc: str = "") -> float:
    return param(default, _ND, source, doc)


@dataclasses.dataclass(frozen=True, kw_only=True)
class AUVParams:
    """Every constant of the NPS AUV II plant (Table 1 plus the chapter's gaps, filled per SEED-NOTES).

    Hydrodynamic coefficients are non-dimensional (prime system); the dimensional force is the
    coefficient times rho/2 L^k times the velocity monomial, as in eqs. 31-36.
    ``AUVParams()`` is the chapter's Table 1; ``AUVParams.mss()`` the MSS npsauv.m set.
    """

    # --- environment and rigid body --------------------------------------------------------------
    rho: float = param(1000.0, "kg/m^3", _T1, "water density (MSS: 1025)")
    g: float = param(9.81, "m/s^2", _T1, "gravity")
    m: float = param(5454.54, "kg", _T1, "vehicle mass (MSS: W/g = 5443.4)")
    W: float = param(53400.0, "N", _T1, "weight")
    B: float = param(53400.0, "N", _T1, "buoyancy")
    L: float = param(5.3, "m", _T1, "vehicle length (reference length of the prime system)")
    x_G: float = param(0.0, "m", _T1, "centre of gravity, body x")
    y_G: float = param(0.0, "m", _T1, "centre of gravity, body y")
    z_G: float = param(0.061, "m", _T1, "centre of gravity, body z (below the origin)")
    x_B: float = param(0.0, "m", _T1, "centre of buoyancy, body x")
    y_B: float = param(0.0, "m", _T1, "centre of buoyancy, body y")
    z_B: float = param(0.0, "m", _T1, "centre of buoyancy, body z")
    I_x: float = param(2038.0, "N m s^2", "Table 1 (second I_x entry), SEED-NOTES", "roll inertia")
    I_y: float = param(13587.0, "N m s^2", _T1, "pitch inertia")
    I_z: float = param(13587.0, "N m s^2", "Table 1 (first 'I_x' entry is I_z), SEED-NOTES",
                       "yaw inertia")
    I_xy: float = param(-13.58, "N m s^2", _T1, "product of inertia")
    I_yz: float = param(-13.58, "N m s^2", _T1, "product of inertia")
    I_xz: float = param(-13.58, "N m s^2", _T1, "product of inertia")

    # --- surge, eq. 31 ----------------------------------------------------------------------------
    X_pp: float = _coef(7.0e-3)
    X_qq: float = _coef(-1.5e-2)
    X_rr: float = _coef(4.0e-3)
    X_pr: float = _coef(7.5e-4)
    X_udot: float = _coef(-7.6e-3, doc="added mass in surge")
    X_wq: float = _coef(-2.0e-1)
    X_vp: float = _coef(-3.0e-3)
    X_vr: float = _coef(2.0e-2)
    X_qds: float = _coef(2.5e-2, doc="u q d_s")
    X_qdb2: float = _coef(-1.3e-3, doc="u q (d_bp + d_bs)")
    X_rdr: float = _coef(-1.0e-3, doc="u r d_r")
    X_vv: float = _coef(5.3e-2)
    X_ww: float = _coef(1.7e-1)
    X_vdr: float = _coef(1.7e-3, doc="u v d_r")
    X_wds: float = _coef(4.6e-2, doc="u w d_s")
    X_wdb2: float = _coef(0.5e-2, doc="u w (d_bp + d_bs)")
    X_dsds: float = _coef(-1.0e-2, doc="u^2 d_s^2")
    X_dbdb2: float = _coef(-4.0e-3, doc="u^2 (d_bp^2 + d_bs^2)")
    X_drdr: float = _coef(-1.0e-2, doc="u^2 d_r^2")
    X_qdsn: float = _coef(2.0e-3, doc="u q d_s eps(n)")
    X_wdsn: float = _coef(3.5e-3, doc="u w d_s eps(n)")
    X_dsdsn: float = _coef(-1.6e-3, doc="u^2 d_s^2 eps(n)")

    # --- sway, eq. 32 -----------------------------------------------------------------------------
    Y_pdot: float = _coef(1.2e-4)
    Y_rdot: float = _coef(1.2e-3)
    Y_pq: float = _coef(4.0e-3)
    Y_qr: float = _coef(-6.5e-3)
    Y_vdot: float = _coef(-5.5e-2, doc="added mass in sway")
    Y_p: float = _coef(3.0e-3, doc="u p")
    Y_r: float = _coef(3.0e-2, doc="u r")
    Y_vq: float = _coef(2.4e-2)
    Y_wp: float = _coef(2.3e-1)
    Y_wr: float = _coef(-1.9e-2)
    Y_v: float = _coef(-1.0e-1, doc="u v")
    Y_vw: float = _coef(6.8e-2)
    Y_dr: float = _coef(2.7e-2, doc="u^2 d_r")

    # --- heave, eq. 33 ----------------------------------------------------------------------------
    Z_qdot: float = _coef(-6.8e-3)
    Z_pp: float = _coef(1.3e-4)
    Z_pr: float = _coef(6.7e-3)
    Z_rr: float = _coef(-7.4e-3)
    Z_wdot: float = _coef(-2.4e-1, doc="added mass in heave")
    Z_q: float = _coef(-1.4e-1, doc="u q")
    Z_vp: float = _coef(-4.8e-2)
    Z_vr: float = _coef(4.5e-2)
    Z_w: float = _coef(-3.0e-1, doc="u w")
    Z_vv: float = _coef(-6.8e-2)
    Z_ds: float = _coef(-7.3e-2, doc="u^2 d_s")
    Z_db2: float = _coef(-1.3e-2, doc="u^2 (d_bp + d_bs)")
    Z_qn: float = _coef(-2.9e-3, doc="u q eps(n)")
    Z_wn: float = _coef(-5.1e-3, doc="u w eps(n)")
    Z_dsn: float = _coef(-1.0e-2, doc="u^2 d_s eps(n) (eq. 33 prints u d_s)")

    # --- roll, eq. 34 -----------------------------------------------------------------------------
    K_pdot: float = _coef(-1.0e-3)
    K_rdot: float = _coef(-3.4e-5)
    K_pq: float = _coef(-6.9e-5)
    K_qr: float = _coef(1.7e-2)
    K_vdot: float = _coef(1.3e-4, doc="MSS: 1.2e-4")
    K_p: float = _coef(-1.1e-2, doc="u p")
    K_r: float = _coef(-8.4e-4, doc="u r")
    K_vq: float = _coef(-5.1e-3)
    K_wp: float = _coef(-1.3e-4)
    K_wr: float = _coef(1.4e-2)
    K_v: float = _coef(3.1e-3, doc="u v")
    K_vw: float = _coef(-1.9e-1)
    K_db2: float = _coef(0.0, doc="u^2 (d_bp + d_bs)")
    K_pn: float = _coef(-5.7e-4, doc="u p eps(n)")
    K_prop: float = _coef(0.0, doc="u^2, propeller torque")

    # --- pitch, eq. 35 ----------------------------------------------------------------------------
    M_qdot: float = _coef(-1.7e-2)
    M_pp: float = _coef(5.3e-5)
    M_pr: float = _coef(5.0e-3)
    M_rr: float = _coef(2.9e-3)
    M_wdot: float = _coef(-6.8e-2, doc="MSS: -6.8e-3")
    M_uq: float = _coef(-6.8e-2, doc="u q (eq. 35 writes M_q)")
    M_vp: float = _coef(1.2e-3)
    M_vr: float = _coef(1.7e-2)
    M_uw: float = _coef(1.0e-1, doc="u w (Munk moment)")
    M_vv: float = _coef(-2.6e-2)
    M_ds: float = _coef(-4.1e-2, doc="u^2 d_s")
    M_db2: float = _coef(3.5e-3, doc="u^2 (d_bp + d_bs)")
    M_qn: float = _coef(-1.6e-3, doc="u q eps(n) (eq. 35 prints q n)")
    M_wn: float = _coef(-2.9e-3, doc="u w eps(n)")
    M_dsn: float = _coef(-5.2e-3, doc="u^2 d_s eps(n)")

    # --- yaw, eq. 36 ------------------------------------------------------------------------------
    N_pdot: float = _coef(-3.4e-5)
    N_rdot: float = _coef(-3.4e-3)
    N_pq: float = _coef(-2.1e-2)
    N_qr: float = _coef(2.7e-3)
    N_vdot: float = _coef(1.2e-3)
    N_p: float = _coef(-8.4e-4, doc="u p")
    N_r: float = _coef(-1.6e-2, doc="u r")
    N_vq: float = _coef(-1.0e-2)
    N_wp: float = _coef(-1.7e-2)
    N_wr: float = _coef(7.4e-3)
    N_v: float = _coef(-7.4e-3, doc="u v (eq. 36 writes N_vu)")
    N_vw: float = _coef(-2.7e-2)
    N_dr: float = _coef(-1.3e-2, doc="u^2 d_r")
    N_prop: float = _coef(0.0, doc="u^2, propeller side moment")

    # --- propeller, eqs. 38-40 --------------------------------------------------------------------
    C_d0: float = _coef(0.00385, "eq. 38", "propeller/hull drag coefficient of X_prop")
    k_prop: float = param(0.012, "m/rad", "eq. 38", "advance ratio gain: eta = k_prop n / u")
    C_t0: float = _coef(0.008, "eq. 40", "thrust coefficient: C_t = C_t0 L^2 eta|eta| / 2")

    # --- cross-flow drag, eqs. 32-37 (values of the reference implementation) ---------------------
    C_dy: float = _coef(0.5, _MSS, "cross-flow drag coefficient, lateral")
    C_dz: float = _coef(0.6, _MSS, "cross-flow drag coefficient, vertical")
    h: float = param(0.53, "m", _MSS, "section height h(x), constant along the hull")
    b: float = param(0.53, "m", _MSS, "section breadth b(x), constant along the hull")
    x_tail: float = param(-2.65, "m", _MSS, "aft limit of the cross-flow integrals (-L/2)")
    x_nose: float = param(2.65, "m", _MSS, "forward limit of the cross-flow integrals (+L/2)")
    n_quad: int = param(10, "-", "design choice", "Gauss-Legendre nodes for the cross-flow integrals")

    # --- actuators and numerical guards -----------------------------------------------------------
    delta_max: float = param(0.349, "rad", _MSS, "fin deflection limit (20 deg), all fins")
    n_max: float = param(157.0, "rad/s", _MSS, "propeller rate limit (1500 rpm)")
    cos_theta_min: float = param(1e-6, "-", "design choice",
                                 "|cos theta| floor in the Euler-rate kinematics (theta -> +-90 deg)")

    def __post_init__(self) -> None:
        problem = plant_problem(self)
        if problem:
            raise ValueError(problem)

    # ------------------------------------------------------------------------------------------
    @classmethod
    def mss(cls, **overrides: float) -> "AUVParams":
        """The parameter set of Fossen's MSS ``npsauv.m`` (rho, m = W/g, K_vdot, M_wdot differ)."""
        base = dict(rho=1025.0, m=53400.0 / 9.81, K_vdot=1.2e-4, M_wdot=-6.8e-3)
        base.update(overrides)
        return cls(**base)  # type: ignore[arg-type]

    def u_equilibrium(self, n):
        """Straight-running surge speed (m/s) for propeller rate ``n`` (rad/s): u = 0.012 n (eq. 38)."""
        return self.k_prop * np.asarray(n, dtype=float) if np.ndim(n) else self.k_prop * float(n)

    def n_for_speed(self, u):
        """Propeller rate (rad/s) that holds surge speed ``u`` (m/s) in straight running: n = u / 0.012."""
        return np.asarray(u, dtype=float) / self.k_prop if np.ndim(u) else float(u) / self.k_prop

    def saturate(self, u):
        """``u`` (..., 3) or (..., 5) clipped: fins to +-delta_max, propeller to +-n_max (a new array)."""
        u = np.asarray(u, dtype=float)
        lim = self.consts.u_lim[: u.shape[-1]]
        return np.clip(u, -lim, lim)

    @functools.cached_property
    def mass_matrix(self) -> np.ndarray:
        """The constant 6x6 mass matrix of eqs. 31-36 (rigid body + added mass), SI units."""
        r3, r4, r5 = (0.5 * self.rho * self.L ** k for k in (3, 4, 5))
        m = self.m
        rg = np.array([self.x_G, self.y_G, self.z_G])
        S = _skew(rg)
        I_g = np.array([[self.I_x, -self.I_xy, -self.I_xz],
                        [-self.I_xy, self.I_y, -self.I_yz],
                        [-self.I_xz, -self.I_yz, self.I_z]])
        M = np.zeros((6, 6))
        M[:3, :3] = m * np.eye(3)
        M[:3, 3:] = -m * S
        M[3:, :3] = m * S
        M[3:, 3:] = I_g
        U, V, W_, P, Q, R = range(6)
        # added mass: the hydrodynamic acceleration terms moved to the left-hand side (eqs. 31-36)
        M[U, U] -= r3 * self.X_udot
        M[V, V] -= r3 * self.Y_vdot
        M[V, P] -= r4 * self.Y_pdot
        M[V, R] -= r4 * self.Y_rdot
        M[W_, W_] -= r3 * self.Z_wdot
        M[W_, Q] -= r4 * self.Z_qdot
        M[P, V] -= r4 * self.K_vdot
        M[P, P] -= r5 * self.K_pdot
        M[P, R] -= r5 * self.K_rdot
        M[Q, W_] -= r4 * self.M_wdot
        M[Q, Q] -= r5 * self.M_qdot
        M[R, V] -= r4 * self.N_vdot
        M[R, P] -= r5 * self.N_pdot
        M[R, R] -= r5 * self.N_rdot
        M.setflags(write=False)
        return M

    @functools.cached_property
    def consts(self) -> types.SimpleNamespace:
        """Precomputed constants of ``derivative`` (built once per parameter set)."""
        return _precompute(self)

    @functools.cached_property
    def packed(self) -> np.ndarray:
        """The constants of ``derivative`` as one float64 array for the compiled kernels."""
        return kplant.pack(self)

    @functools.cached_property
    def rhs(self) -> "PlantRHS":
        """``rhs(x, u) = derivative(x, u, self)``; ``rk4_step(self.rhs, ...)`` runs the compiled RK4."""
        return PlantRHS(self)


def _skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _rigid_body_rhs(p: AUVParams, nu: np.ndarray) -> np.ndarray:
    """-C_RB(nu) nu: the rigid-body Coriolis/centripetal forces moved to the right-hand side."""
    v1, w = nu[:3], nu[3:]
    rg = np.array([p.x_G, p.y_G, p.z_G])
    I_g = np.array([[p.I_x, -p.I_xy, -p.I_xz],
                    [-p.I_xy, p.I_y, -p.I_yz],
                    [-p.I_xz, -p.I_yz, p.I_z]])
    f = -p.m * (np.cross(w, v1) + np.cross(w, np.cross(w, rg)))
    t = -np.cross(w, I_g @ w) - p.m * np.cross(rg, np.cross(w, v1))
    return np.concatenate([f, t])


# indices into the feature vector e (see module docstring)
_EU, _EV, _EW, _EP, _EQ, _ER, _UDR, _UDS, _UDBP, _UDBS, _EPS, _EPSDS = range(12)
_NE = 12


def _coefficient_matrix(p: AUVParams) -> np.ndarray:
    """C_e (144, 6): force/moment = (e outer e).ravel() @ C_e for all bilinear terms of eqs. 31-36."""
    r2, r3, r4, r5 = (0.5 * p.rho * p.L ** k for k in (2, 3, 4, 5))
    C = np.zeros((_NE, _NE, 6))

    def add(row: int, i: int, j: int, coef: float) -> None:
        C[i, j, row] += coef

    u, v, w, pp, q, r = _EU, _EV, _EW, _EP, _EQ, _ER
    X, Y, Z, K, M, N = range(6)
    # eq. 31 (surge)
    for i, j, c in ((pp, pp, p.X_pp), (q, q, p.X_qq), (r, r, p.X_rr), (pp, r, p.X_pr)):
        add(X, i, j, r4 * c)
    for i, j, c in ((w, q, p.X_wq), (v, pp, p.X_vp), (v, r, p.X_vr), (_UDS, q, p.X_qds),
                    (_UDBP, q, p.X_qdb2), (_UDBS, q, p.X_qdb2), (_UDR, r, p.X_rdr)):
        add(X, i, j, r3 * c)
    for i, j, c in ((v, v, p.X_vv), (w, w, p.X_ww), (_UDR, v, p.X_vdr), (_UDS, w, p.X_wds),
                    (_UDBS, w, p.X_wdb2), (_UDBP, w, p.X_wdb2), (_UDS, _UDS, p.X_dsds),
                    (_UDBP, _UDBP, p.X_dbdb2), (_UDBS, _UDBS, p.X_dbdb2), (_UDR, _UDR, p.X_drdr)):
        add(X, i, j, r2 * c)
    add(X, q, _EPSDS, r3 * p.X_qdsn)            # u q d_s eps
    add(X, w, _EPSDS, r2 * p.X_wdsn)            # u w d_s eps
    add(X, _UDS, _EPSDS, r2 * p.X_dsdsn)        # u^2 d_s^2 eps
    # eq. 32 (sway)
    add(Y, pp, q, r4 * p.Y_pq)
    add(Y, q, r, r4 * p.Y_qr)
    for i, j, c in ((u, pp, p.Y_p), (u, r, p.Y_r), (v, q, p.Y_vq), (w, pp, p.Y_wp), (w, r, p.Y_wr)):
        add(Y, i, j, r3 * c)
    for i, j, c in ((u, v, p.Y_v), (v, w, p.Y_vw), (u, _UDR, p.Y_dr)):
        add(Y, i, j, r2 * c)
    # eq. 33 (heave)
    for i, j, c in ((pp, pp, p.Z_pp), (pp, r, p.Z_pr), (r, r, p.Z_rr)):
        add(Z, i, j, r4 * c)
    for i, j, c in ((u, q, p.Z_q), (v, pp, p.Z_vp), (v, r, p.Z_vr)):
        add(Z, i, j, r3 * c)
    for i, j, c in ((u, w, p.Z_w), (v, v, p.Z_vv), (u, _UDS, p.Z_ds), (u, _UDBS, p.Z_db2),
                    (u, _UDBP, p.Z_db2)):
        add(Z, i, j, r2 * c)
    add(Z, q, _EPS, r3 * p.Z_qn)                # u q eps
    add(Z, w, _EPS, r2 * p.Z_wn)                # u w eps
    add(Z, u, _EPSDS, r2 * p.Z_dsn)             # u^2 d_s eps
    # eq. 34 (roll)
    add(K, pp, q, r5 * p.K_pq)
    add(K, q, r, r5 * p.K_qr)
    for i, j, c in ((u, pp, p.K_p), (u, r, p.K_r), (v, q, p.K_vq), (w, pp, p.K_wp), (w, r, p.K_wr)):
        add(K, i, j, r4 * c)
    for i, j, c in ((u, v, p.K_v), (v, w, p.K_vw), (u, _UDBP, p.K_db2), (u, _UDBS, p.K_db2),
                    (u, u, p.K_prop)):
        add(K, i, j, r3 * c)
    add(K, pp, _EPS, r4 * p.K_pn)               # u p eps
    # eq. 35 (pitch)
    for i, j, c in ((pp, pp, p.M_pp), (pp, r, p.M_pr), (r, r, p.M_rr)):
        add(M, i, j, r5 * c)
    for i, j, c in ((u, q, p.M_uq), (v, pp, p.M_vp), (v, r, p.M_vr)):
        add(M, i, j, r4 * c)
    for i, j, c in ((u, w, p.M_uw), (v, v, p.M_vv), (u, _UDS, p.M_ds), (u, _UDBS, p.M_db2),
                    (u, _UDBP, p.M_db2)):
        add(M, i, j, r3 * c)
    add(M, q, _EPS, r4 * p.M_qn)                # u q eps
    add(M, w, _EPS, r3 * p.M_wn)                # u w eps
    add(M, u, _EPSDS, r3 * p.M_dsn)             # u^2 d_s eps
    # eq. 36 (yaw)
    add(N, pp, q, r5 * p.N_pq)
    add(N, q, r, r5 * p.N_qr)
    for i, j, c in ((u, pp, p.N_p), (u, r, p.N_r), (v, q, p.N_vq), (w, pp, p.N_wp), (w, r, p.N_wr)):
        add(N, i, j, r4 * c)
    for i, j, c in ((u, v, p.N_v), (v, w, p.N_vw), (u, _UDR, p.N_dr), (u, u, p.N_prop)):
        add(N, i, j, r3 * c)
    # rigid-body Coriolis/centripetal terms (left-hand sides of eqs. 31-36), a quadratic form in
    # nu: its coefficients are extracted exactly by polarization of the vector formula.
    E = np.eye(6)
    for i in range(6):
        fi = _rigid_body_rhs(p, E[i])
        C[i, i, :] += fi
        for j in range(i + 1, 6):
            C[i, j, :] += _rigid_body_rhs(p, E[i] + E[j]) - fi - _rigid_body_rhs(p, E[j])
    return C.reshape(_NE * _NE, 6)


def _precompute(p: AUVParams) -> types.SimpleNamespace:
    K = int(p.n_quad)
    xg, wg = np.polynomial.legendre.leggauss(K)
    half, mid = 0.5 * (p.x_nose - p.x_tail), 0.5 * (p.x_nose + p.x_tail)
    xk, wk = mid + half * xg, half * wg
    # local cross-flow (v + x r, w - x q) at the K stations = nu @ P_cf  (eq. 37)
    P_cf = np.zeros((6, 2 * K))
    P_cf[1, :K] = 1.0
    P_cf[5, :K] = xk
    P_cf[2, K:] = 1.0
    P_cf[4, K:] = -xk
    # D_k = rho/2 [C_dy h vl^2 + C_dz b wl^2] / U_cf  (numerator as a matrix on [vl^2, wl^2])
    num = np.vstack([np.diag(np.full(K, 0.5 * p.rho * p.C_dy * p.h)),
                     np.diag(np.full(K, 0.5 * p.rho * p.C_dz * p.b))])
    # [D vl, D wl] @ W_cf -> (Y, Z, M, N) with drag opposing the local cross-flow (eqs. 32-36)
    W_cf = np.zeros((2 * K, 6))
    W_cf[:K, 1] = -wk            # Y = -int D (v + x r) dx
    W_cf[K:, 2] = -wk            # Z = -int D (w - x q) dx
    W_cf[K:, 4] = wk * xk        # M = +int D (w - x q) x dx   (M = -x F_z)
    W_cf[:K, 5] = -wk * xk       # N = -int D (v + x r) x dx   (N = +x F_y)
    # restoring forces (eqs. 31-36): F = [s_theta, c_theta s_phi, c_theta c_phi] @ G
    WB = p.W - p.B
    xw, yw, zw = p.x_G * p.W - p.x_B * p.B, p.y_G * p.W - p.y_B * p.B, p.z_G * p.W - p.z_B * p.B
    G = np.array([[-WB, 0.0, 0.0, 0.0, -zw, yw],
                  [0.0, WB, 0.0, -zw, 0.0, xw],
                  [0.0, 0.0, WB, yw, -xw, 0.0]])
    Minv = np.linalg.inv(p.mass_matrix)
    Ct1 = p.C_t0 * p.L ** 2 / 2.0                                   # eq. 40
    u_lim = np.array([p.delta_max, p.delta_max, p.n_max, p.delta_max, p.delta_max])
    u_lim.setflags(write=False)
    return types.SimpleNamespace(
        C_e=_coefficient_matrix(p), P_cf=P_cf, num_cf=num, W_cf=W_cf, K=K, xk=xk, wk=wk,
        G=G, MinvT=np.ascontiguousarray(Minv.T),
        prop_gain=0.5 * p.rho * p.L ** 2 * p.C_d0,                  # eq. 38: rho/2 L^2 C_d0
        k2=p.k_prop ** 2,
        eps_a=Ct1 * p.k_prop ** 2,                                  # C_t u^2 = eps_a n^2 (eq. 40)
        eps_inv_d=1.0 / (math.sqrt(Ct1 + 1.0) - 1.0),              # eq. 39 denominator
        cmin=p.cos_theta_min, u_lim=u_lim,
    )


MIN_POSITIVE = 1e-6            # floor of the positive sizes (k_prop = 1e-300 squared to 0 in eq. 41)
MAX_PRIME_COEFFICIENT = 10.0   # sanity bound on |non-dimensional coefficient| (Table 1's largest: 0.24)
_POSITIVE = ("rho", "g", "m", "W", "B", "L", "I_x", "I_y", "I_z", "C_t0", "k_prop", "h", "b", "n_max",
             "delta_max")


def plant_problem(p: AUVParams) -> str | None:
    """The first reason why the plant of ``p`` cannot be integrated, or None (issue 25: refused when
    the scenario loads, not by a ZeroDivisionError or an overflow in the first sample):
    the physical sizes are positive (>= MIN_POSITIVE), the hull spans x_tail < x_nose, the propeller thrust
    coefficient is positive (eq. 39 divides by sqrt(1 + C_t0 L^2 / 2) - 1), the prime coefficients
    are within +-MAX_PRIME_COEFFICIENT (a sanity bound: the chapter's are below 0.25), the mass
    matrix (rigid body + added mass) has a positive diagonal and is well conditioned, and every
    derived constant is finite."""
    for name in _POSITIVE:
        if not getattr(p, name) >= MIN_POSITIVE:
            return f"{name} must be >= {MIN_POSITIVE} (positive; the plant squares it), got {getattr(p, name)!r}"
    if not p.x_tail < p.x_nose:
        return f"x_nose ({p.x_nose}) must be ahead of x_tail ({p.x_tail})"
    if not 1 <= p.n_quad <= 256:
        return f"n_quad must be in 1..256, got {p.n_quad!r}"
    if not 0 < p.cos_theta_min < 1:
        return f"cos_theta_min must be in (0, 1), got {p.cos_theta_min!r}"
    for f in dataclasses.fields(p):
        if f.name[:2] in ("X_", "Y_", "Z_", "K_", "M_", "N_") or f.name in ("C_d0", "C_dy", "C_dz"):
            v = getattr(p, f.name)
            if not abs(v) <= MAX_PRIME_COEFFICIENT:
                return f"{f.name} = {v!r} is beyond the sanity bound +-{MAX_PRIME_COEFFICIENT} of a prime coefficient"
    with np.errstate(all="ignore"):
        try:
            M = p.mass_matrix
        except OverflowError:
            return "the mass matrix (rho L^5 ...) would overflow: a size or density is far too large"
        if not (np.all(np.isfinite(M)) and np.all(np.diag(M) > 0) and np.linalg.cond(M) < 1e12):
            return ("the mass matrix (rigid body + added mass, eqs. 31-36) must have a positive "
                    "diagonal and be invertible (condition number < 1e12)")
        try:
            c = p.consts
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            return f"the plant's constants cannot be computed ({type(exc).__name__})"
        for name, v in vars(c).items():
            if isinstance(v, (float, int, np.ndarray)) and not np.all(np.isfinite(v)):
                return f"the plant's derived constant {name} is not finite"
    return None


class PlantRHS:
    """The plant's right-hand side ``f(x, u)`` for one parameter set (what ``rk4_step`` integrates).

    ``vehicle.integrator.rk4_step`` recognizes it (``plant_params``) and runs the whole RK4 in one
    compiled call; any other callable is integrated stage by stage in numpy."""

    __slots__ = ("plant_params",)

    def __init__(self, params: AUVParams) -> None:
        self.plant_params = params

    def __call__(self, x, u) -> np.ndarray:
        return derivative(x, u, self.plant_params)


def derivative(x, u, params: AUVParams = AUVParams()) -> np.ndarray:  # noqa: B008 - immutable default
    """State derivative ``xdot`` of eqs. 31-40; the compiled kernel unless the numpy backend is
    selected (``vehicle.kernels``); :func:`derivative_reference` is the numpy oracle."""
    if kernels.compiled():
        x = np.asarray(x, dtype=np.float64)
        U = kplant.as_inputs(u)
        X2 = np.ascontiguousarray(x.reshape(-1, 12))
        if X2.shape[0] == 1 and U.shape[0] > 1:
            X2 = np.ascontiguousarray(np.broadcast_to(X2, (U.shape[0], 12)))
        elif U.shape[0] != 1 and U.shape[0] != X2.shape[0]:
            raise ValueError(f"x and u batches differ: {X2.shape[0]} vs {U.shape[0]}")
        out = kplant.derivative_batch(X2, U, params.packed)
        return out[0] if (x.ndim == 1 and np.ndim(u) == 1) else out
    return derivative_reference(x, u, params)


def derivative_reference(x, u, params: AUVParams = AUVParams()) -> np.ndarray:  # noqa: B008
    """State derivative ``xdot`` of eqs. 31-40 (dynamics) and the Euler zyx kinematics.

    ``x``: (12,) or (N, 12) in ``vehicle.state`` order; ``u``: (3,)|(N,3)|(5,)|(N,5) as
    ``[delta_r, delta_s, n, (delta_bp, delta_bs)]`` (rad, rad, rad/s). A single ``u`` row is
    broadcast over a batch of ``x`` and vice versa. The result has the leading shape of the batch.
    Inputs are used as given (no saturation; see ``AUVParams.saturate``).
    """
    c = params.consts
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    single = x.ndim == 1 and u.ndim == 1
    X2 = x.reshape(-1, 12)
    U2 = u.reshape(-1, u.shape[-1])
    n_in = U2.shape[1]
    N = max(X2.shape[0], U2.shape[0])
    if X2.shape[0] != N:
        X2 = np.broadcast_to(X2, (N, 12))
    if U2.shape[0] != N:
        U2 = np.broadcast_to(U2, (N, n_in))
    if n_in not in (3, 5):
        raise ValueError(f"u must have 3 or 5 inputs, got {n_in}")

    uu = X2[:, 0]
    ds = U2[:, 1]
    n = U2[:, 2]
    # feature vector e (module docstring)
    e = np.empty((N, _NE))
    e[:, :6] = X2[:, :6]
    uc = X2[:, 0:1]
    e[:, 6:8] = uc * U2[:, 0:2]
    if n_in == 5:
        e[:, 8:10] = uc * U2[:, 3:5]
    else:
        e[:, 8:10] = 0.0
    au = np.abs(uu)
    # u eps(n), eqs. 39-40, in the form that is finite and continuous at u = 0
    eps_u = np.sign(n) * (np.sqrt(c.eps_a * n * n + uu * uu) - au) * c.eps_inv_d - uu
    e[:, _EPS] = eps_u
    e[:, _EPSDS] = eps_u * ds
    F = (e[:, :, None] * e[:, None, :]).reshape(N, _NE * _NE) @ c.C_e
    # eq. 38: rho/2 L^2 u^2 X_prop = rho/2 L^2 C_d0 (0.012^2 n|n| - u|u|)
    F[:, 0] += c.prop_gain * (c.k2 * n * np.abs(n) - uu * au)
    # cross-flow drag, eqs. 32-37 (Gauss-Legendre quadrature over the hull)
    VW = X2[:, :6] @ c.P_cf
    VW2 = VW * VW
    Ucf = np.sqrt(VW2[:, : c.K] + VW2[:, c.K:])
    D = (VW2 @ c.num_cf) / (Ucf + 1e-12)
    F += (VW.reshape(N, 2, c.K) * D[:, None, :]).reshape(N, 2 * c.K) @ c.W_cf
    # restoring forces and moments
    s = np.sin(X2[:, 9:12])
    co = np.cos(X2[:, 9:12])
    sphi, sth, spsi = s[:, 0], s[:, 1], s[:, 2]
    cphi, cth, cpsi = co[:, 0], co[:, 1], co[:, 2]
    g3 = np.empty((N, 3))
    g3[:, 0] = sth
    g3[:, 1] = cth * sphi
    g3[:, 2] = cth * cphi
    F += g3 @ c.G
    out = np.empty((N, 12))
    out[:, :6] = F @ c.MinvT                                   # M nu_dot = F
    # kinematics, Euler zyx: position rates R(phi, theta, psi) [u v w] as three plane rotations
    vv, ww = X2[:, 1], X2[:, 2]
    a1 = vv * cphi - ww * sphi
    a2 = vv * sphi + ww * cphi
    b0 = uu * cth + a2 * sth
    out[:, 6] = b0 * cpsi - a1 * spsi
    out[:, 7] = b0 * spsi + a1 * cpsi
    out[:, 8] = a2 * cth - uu * sth
    # Euler-angle rates, |cos theta| floored to keep them finite near theta = +-90 deg
    pp, q, r = X2[:, 3], X2[:, 4], X2[:, 5]
    t1 = q * sphi + r * cphi
    cth_g = np.where(cth >= 0.0, np.maximum(cth, c.cmin), np.minimum(cth, -c.cmin))
    out[:, 9] = pp + t1 * (sth / cth_g)
    out[:, 10] = q * cphi - r * sphi
    out[:, 11] = t1 / cth_g
    return out[0] if single else out


# -- currents (issue 21) -----------------------------------------------------------------------
def body_from_inertial(x, v_ned) -> np.ndarray:
    """``R(phi, theta, psi)^T v``: inertial NED vectors ``v_ned`` (..., 3) in the body axes of ``x`` (..., 12)."""
    x = np.asarray(x, dtype=float)
    v = np.asarray(v_ned, dtype=float)
    phi, th, psi = x[..., 9], x[..., 10], x[..., 11]
    n, e, d = v[..., 0], v[..., 1], v[..., 2]
    cphi, sphi, cth, sth, cpsi, spsi = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    b0 = n * cpsi + e * spsi
    a1 = -n * spsi + e * cpsi
    a2 = b0 * sth + d * cth
    return np.stack([b0 * cth - d * sth, a1 * cphi + a2 * sphi, -a1 * sphi + a2 * cphi], axis=-1)


def derivative_in_current(x, u, params: AUVParams, v_c) -> np.ndarray:
    """``xdot`` in a current constant in the inertial frame, in the MSS npsauv.m form (Fossen 2021,
    sec. 10.3): the hydrodynamic and rigid-body terms use ``nu_r = nu - nu_c``, ``nu_c = R^T V_c``,
    and ``nu_dot = M^-1 F(nu_r) + nu_c x omega`` (the rotation term of a current fixed in the
    inertial frame: d/dt R^T V_c = -omega x nu_c; MSS keeps its yaw part [v_c r, -u_c r, 0]);
    the kinematics use the over-ground ``nu``. ``x`` (12,) or (N, 12), ``v_c`` (3,) NED.

    The plant integrates the same ODE in the water frame (:func:`rk4_current_reference`)."""
    x = np.asarray(x, dtype=float)
    nu_c = body_from_inertial(x, np.broadcast_to(np.asarray(v_c, float), x.shape[:-1] + (3,)))
    xr = x.copy()
    xr[..., 0:3] -= nu_c
    out = derivative_reference(xr, u, params)
    w = x[..., 3:6]
    out[..., 0:3] += np.cross(nu_c, w)
    out[..., 6:9] = derivative_reference(x, u, params)[..., 6:9]
    return out


def rk4_current_reference(x, u, dt: float, substeps: int, params: AUVParams, field, t0: float) -> np.ndarray:
    """One plant step of ``dt`` in ``substeps`` RK4 steps in the current ``field``
    (``comms.ocean.currents.CurrentField``) from time ``t0``; the numpy oracle of
    ``vehicle.kernels.plant.rk4_current``.

    Each sub-step works in the water frame: ``nu_r = nu - R^T V_c(eta, t)`` at its start, then
    ``nu_r' = M^-1 F(nu_r)`` (the still-water dynamics of the relative velocity: for a current
    constant in the inertial frame this is exactly :func:`derivative_in_current`, whose
    ``nu_c x omega`` is the derivative of ``R^T V_c``; for a neutrally buoyant hull, W = B here, an
    accelerating water mass carries the vehicle with it, the Froude-Krylov and added-mass forces of
    the fluid's acceleration), ``eta' = R nu_r + V_c(eta, t)`` evaluated at every stage, and back to
    the over-ground ``nu = nu_r + R^T V_c`` at its end. RK4 integrates the constant ``V_c`` of a
    uniform current exactly, so the trajectory is the still-water one plus ``V_c t`` to round-off."""
    x = np.asarray(x, dtype=float)
    h = dt / substeps
    h2 = 0.5 * h

    def stage(s: np.ndarray, t: float) -> np.ndarray:
        d = derivative_reference(s, u, params)
        d[6:9] += field.velocity(s[6:9], t)
        return d

    for k in range(substeps):
        t = t0 + k * h
        s = x.copy()
        s[0:3] -= body_from_inertial(s, field.velocity(s[6:9], t))
        k1 = stage(s, t)
        k2 = stage(s + h2 * k1, t + h2)
        k3 = stage(s + h2 * k2, t + h2)
        k4 = stage(s + h * k3, t + h)
        s = s + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        s[0:3] += body_from_inertial(s, field.velocity(s[6:9], t + h))
        x = s
    return x
