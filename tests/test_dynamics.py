"""Physical sanity and implementation checks of the NPS AUV II plant (vehicle/dynamics.py)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from config.fields import describe
from config.seeding import rng
from vehicle.dynamics import AUVParams, derivative
from vehicle.integrator import rk4_step, simulate
from vehicle.state import PHI, PSI, Q, R, THETA, U, X, Y

P = AUVParams()


def _run_open_loop(p: AUVParams, x0, u, seconds: float, dt: float = 0.1):
    return simulate(lambda x, uu: derivative(x, uu, p), x0, lambda t, x: u, dt, int(round(seconds / dt)))


def _cruise(u0: float = 1.5, z0: float = 10.0) -> np.ndarray:
    x0 = np.zeros(12)
    x0[U] = u0
    x0[8] = z0
    return x0


# --------------------------------------------------------------------------------------------------
# An independent, term-by-term scalar transcription of eqs. 31-40 (with the documented decisions),
# rigid-body terms written out as in Fossen's npsauv.m, cross-flow integrals by adaptive quadrature.
# Valid for u > 0 and n > 0, where eq. 39 can be used literally.
# --------------------------------------------------------------------------------------------------
def _reference_derivative(x, act, p: AUVParams) -> np.ndarray:
    u, v, w, pp, q, r = x[:6]
    phi, th, psi = x[9:12]
    dr, ds, n, dbp, dbs = act
    L, rho, m = p.L, p.rho, p.m
    r2, r3, r4, r5 = (rho / 2 * L ** k for k in (2, 3, 4, 5))
    xG, yG, zG, xB, yB, zB = p.x_G, p.y_G, p.z_G, p.x_B, p.y_B, p.z_B
    W, B = p.W, p.B
    Ix, Iy, Iz, Ixy, Iyz, Ixz = p.I_x, p.I_y, p.I_z, p.I_xy, p.I_yz, p.I_xz
    eta = p.k_prop * n / u                                               # eq. 38
    Xprop = p.C_d0 * (eta * abs(eta) - 1.0)
    Ct = p.C_t0 * L ** 2 * eta * abs(eta) / 2.0                          # eq. 40
    Ct1 = p.C_t0 * L ** 2 / 2.0
    eps = -1.0 + np.sign(n) / np.sign(u) * (math.sqrt(Ct + 1) - 1) / (math.sqrt(Ct1 + 1) - 1)  # eq. 39

    def cf(kind):
        def integrand(xx):
            vl, wl = v + xx * r, w - xx * q
            U_cf = math.hypot(vl, wl)
            if U_cf == 0.0:
                return 0.0
            D = (p.C_dy * p.h * vl ** 2 + p.C_dz * p.b * wl ** 2) / U_cf
            return {"Y": -D * vl, "Z": -D * wl, "M": D * wl * xx, "N": -D * vl * xx}[kind]
        return rho / 2 * quad(integrand, p.x_tail, p.x_nose, epsabs=1e-13, epsrel=1e-12, limit=200)[0]

    sth, cth, sphi, cphi = math.sin(th), math.cos(th), math.sin(phi), math.cos(phi)
    Xf = (r4 * (p.X_pp * pp ** 2 + p.X_qq * q ** 2 + p.X_rr * r ** 2 + p.X_pr * pp * r)
          + r3 * (p.X_wq * w * q + p.X_vp * v * pp + p.X_vr * v * r
                  + u * q * (p.X_qds * ds + p.X_qdb2 * dbp + p.X_qdb2 * dbs) + p.X_rdr * u * r * dr)
          + r2 * (p.X_vv * v ** 2 + p.X_ww * w ** 2 + p.X_vdr * u * v * dr
                  + u * w * (p.X_wds * ds + p.X_wdb2 * dbs + p.X_wdb2 * dbp)
                  + u ** 2 * (p.X_dsds * ds ** 2 + p.X_dbdb2 * (dbp ** 2 + dbs ** 2) + p.X_drdr * dr ** 2))
          - (W - B) * sth + r3 * p.X_qdsn * u * q * ds * eps
          + r2 * (p.X_wdsn * u * w * ds + p.X_dsdsn * u ** 2 * ds ** 2) * eps + r2 * u ** 2 * Xprop
          + m * (v * r - w * q + xG * (q ** 2 + r ** 2) - yG * pp * q - zG * pp * r))
    Yf = (r4 * (p.Y_pq * pp * q + p.Y_qr * q * r)
          + r3 * (p.Y_p * u * pp + p.Y_r * u * r + p.Y_vq * v * q + p.Y_wp * w * pp + p.Y_wr * w * r)
          + r2 * (p.Y_v * u * v + p.Y_vw * v * w + p.Y_dr * u ** 2 * dr) + cf("Y")
          + (W - B) * cth * sphi
          - m * (u * r - w * pp + xG * pp * q - yG * (pp ** 2 + r ** 2) + zG * q * r))
    Zf = (r4 * (p.Z_pp * pp ** 2 + p.Z_pr * pp * r + p.Z_rr * r ** 2)
          + r3 * (p.Z_q * u * q + p.Z_vp * v * pp + p.Z_vr * v * r)
          + r2 * (p.Z_w * u * w + p.Z_vv * v ** 2 + u ** 2 * (p.Z_ds * ds + p.Z_db2 * (dbs + dbp)))
          + cf("Z") + (W - B) * cth * cphi + r3 * p.Z_qn * u * q * eps
          + r2 * (p.Z_wn * u * w + p.Z_dsn * u ** 2 * ds) * eps
          - m * (v * pp - u * q + xG * pp * r + yG * q * r - zG * (pp ** 2 + q ** 2)))
    Kf = (r5 * (p.K_pq * pp * q + p.K_qr * q * r)
          + r4 * (p.K_p * u * pp + p.K_r * u * r + p.K_vq * v * q + p.K_wp * w * pp + p.K_wr * w * r)
          + r3 * (p.K_v * u * v + p.K_vw * v * w + u ** 2 * p.K_db2 * (dbp + dbs))
          + (yG * W - yB * B) * cth * cphi - (zG * W - zB * B) * cth * sphi
          + r4 * p.K_pn * u * pp * eps + r3 * u ** 2 * p.K_prop
          + (Iy - Iz) * q * r - Ixy * pp * r - (r ** 2 - q ** 2) * Iyz + Ixz * pp * q
          - m * (yG * (v * pp - u * q) - zG * (u * r - w * pp)))
    Mf = (r5 * (p.M_pp * pp ** 2 + p.M_pr * pp * r + p.M_rr * r ** 2)
          + r4 * (p.M_uq * u * q + p.M_vp * v * pp + p.M_vr * v * r)
          + r3 * (p.M_uw * u * w + p.M_vv * v ** 2 + u ** 2 * (p.M_ds * ds + p.M_db2 * (dbs + dbp)))
          + cf("M") - (xG * W - xB * B) * cth * cphi - (zG * W - zB * B) * sth
          + r4 * p.M_qn * u * q * eps + r3 * (p.M_wn * u * w + p.M_dsn * u ** 2 * ds) * eps
          + (Iz - Ix) * pp * r + Ixy * q * r - Iyz * pp * q - (pp ** 2 - r ** 2) * Ixz
          + m * (xG * (v * pp - u * q) - zG * (w * q - v * r)))
    Nf = (r5 * (p.N_pq * pp * q + p.N_qr * q * r)
          + r4 * (p.N_p * u * pp + p.N_r * u * r + p.N_vq * v * q + p.N_wp * w * pp + p.N_wr * w * r)
          + r3 * (p.N_v * u * v + p.N_vw * v * w + p.N_dr * u ** 2 * dr) + cf("N")
          + (xG * W - xB * B) * cth * sphi + (yG * W - yB * B) * sth + r3 * u ** 2 * p.N_prop
          + (Ix - Iy) * pp * q + (pp ** 2 - q ** 2) * Ixy + Iyz * pp * r - Ixz * q * r
          - m * (xG * (u * r - w * pp) - yG * (w * q - v * r)))
    Mm = np.array([
        [m - r3 * p.X_udot, 0, 0, 0, m * zG, -m * yG],
        [0, m - r3 * p.Y_vdot, 0, -m * zG - r4 * p.Y_pdot, 0, m * xG - r4 * p.Y_rdot],
        [0, 0, m - r3 * p.Z_wdot, m * yG, -m * xG - r4 * p.Z_qdot, 0],
        [0, -m * zG - r4 * p.K_vdot, m * yG, Ix - r5 * p.K_pdot, -Ixy, -Ixz - r5 * p.K_rdot],
        [m * zG, 0, -m * xG - r4 * p.M_wdot, -Ixy, Iy - r5 * p.M_qdot, -Iyz],
        [-m * yG, m * xG - r4 * p.N_vdot, 0, -Ixz - r5 * p.N_pdot, -Iyz, Iz - r5 * p.N_rdot]])
    nudot = np.linalg.solve(Mm, [Xf, Yf, Zf, Kf, Mf, Nf])
    cps, sps = math.cos(psi), math.sin(psi)
    J1 = np.array([[cps * cth, -sps * cphi + cps * sth * sphi, sps * sphi + cps * cphi * sth],
                   [sps * cth, cps * cphi + sphi * sth * sps, -cps * sphi + sth * sps * cphi],
                   [-sth, cth * sphi, cth * cphi]])
    J2 = np.array([[1, sphi * sth / cth, cphi * sth / cth], [0, cphi, -sphi], [0, sphi / cth, cphi / cth]])
    return np.concatenate([nudot, J1 @ [u, v, w], J2 @ [pp, q, r]])


def _random_states(n: int, seed_name: str) -> tuple[np.ndarray, np.ndarray]:
    g = rng(7, "test_dynamics", seed_name)
    x = np.zeros((n, 12))
    x[:, U] = g.uniform(0.5, 2.0, n)
    x[:, 1:3] = g.normal(0, 0.2, (n, 2))
    x[:, 3:6] = g.normal(0, 0.1, (n, 3))
    x[:, 6:9] = g.normal(0, 50, (n, 3))
    x[:, 9:12] = g.uniform(-0.6, 0.6, (n, 3))
    u = np.zeros((n, 5))
    u[:, [0, 1, 3, 4]] = g.uniform(-0.349, 0.349, (n, 4))
    u[:, 2] = g.uniform(20, 157, n)
    return x, u


@pytest.mark.parametrize("params", [AUVParams(), AUVParams.mss()], ids=["table1", "mss"])
def test_matches_independent_term_by_term_transcription(params):
    xs, us = _random_states(6, "reference")
    # without cross-flow drag: the same algebra, so agreement to rounding
    no_cf = dataclasses.replace(params, C_dy=0.0, C_dz=0.0)
    for x, u, g in zip(xs, us, derivative(xs, us, no_cf)):
        ref = _reference_derivative(x, u, no_cf)
        np.testing.assert_allclose(g, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    # with it: 10-node Gauss-Legendre against adaptive quadrature of the kinked integrand
    for x, u, g in zip(xs, us, derivative(xs, us, params)):
        ref = _reference_derivative(x, u, params)
        np.testing.assert_allclose(g, ref, rtol=1e-5, atol=1e-5 * np.abs(ref[:6]).max())


def test_params_cover_table1_and_override_by_name():
    names = {row[0] for row in describe(AUVParams)}
    for must in ("rho", "g", "m", "W", "B", "L", "x_G", "z_G", "z_B", "I_x", "I_y", "I_z", "I_xy",
                 "I_yz", "I_xz", "X_qq", "X_qdb2", "X_qdsn", "K_vdot", "M_wdot", "Y_dr", "Z_dsn",
                 "N_prop", "K_prop", "C_d0", "C_dy", "C_dz", "h", "b", "x_tail", "x_nose",
                 "delta_max", "n_max"):
        assert must in names, must
    assert all(row[2] and row[3] for row in describe(AUVParams)), "every field has unit and source"
    assert (P.I_x, P.I_y, P.I_z) == (2038.0, 13587.0, 13587.0)
    mss = AUVParams.mss()
    diff = {f.name for f in dataclasses.fields(AUVParams) if getattr(mss, f.name) != getattr(P, f.name)}
    assert diff == {"rho", "m", "K_vdot", "M_wdot"}
    assert mss.rho == 1025.0 and mss.K_vdot == 1.2e-4 and mss.M_wdot == -6.8e-3
    assert mss.m == pytest.approx(5443.4, abs=0.1)
    # an override changes the output, and the cached constants follow the new instance
    x = _cruise()
    stiff = dataclasses.replace(P, N_dr=2 * P.N_dr)
    yaw = [(p.mass_matrix @ derivative(x, [0.1, 0, 125.0], p)[:6])[5] for p in (P, stiff)]
    r3 = 0.5 * P.rho * P.L ** 3
    assert yaw[1] - yaw[0] == pytest.approx(r3 * P.N_dr * 1.5 ** 2 * 0.1, rel=1e-9)  # eq. 36


def test_straight_running_equilibrium_u_equals_0_012_n():
    assert P.u_equilibrium(125.0) == pytest.approx(1.5)
    assert P.n_for_speed(P.u_equilibrium(100.0)) == pytest.approx(100.0)
    for n in (50.0, 125.0, 157.0):
        x = _cruise(P.u_equilibrium(n))
        assert np.abs(derivative(x, [0, 0, n], P)[:6]).max() < 1e-12
    # from 1.0 m/s, n = 125 rad/s accelerates the vehicle to 1.5 m/s and holds it straight and level
    t, xs = _run_open_loop(P, _cruise(1.0), np.array([0.0, 0.0, 125.0]), 300.0)
    assert xs[-1, U] == pytest.approx(1.5, rel=0.01)
    assert abs(xs[-1, PSI]) < 1e-6 and abs(xs[-1, THETA]) < 1e-4
    assert np.all(np.diff(xs[:, U]) >= -1e-12), "monotone approach, no overshoot"


def test_steady_turn_is_a_circle_and_rudder_positive_turns_to_port():
    n = P.n_for_speed(1.5)
    t, xs = _run_open_loop(P, _cruise(1.5), np.array([P.delta_max, 0.0, n]), 300.0)
    assert xs[-1, R] < 0 and np.all(np.diff(xs[-1000:, PSI]) < 0), "delta_r > 0 turns to port"
    tail = xs[-1500:, [X, Y]]  # last 150 s, several revolutions
    A = np.c_[2 * tail, np.ones(len(tail))]
    (cx, cy, c), *_ = np.linalg.lstsq(A, (tail ** 2).sum(1), rcond=None)
    radius = math.sqrt(c + cx ** 2 + cy ** 2)
    d = np.hypot(tail[:, 0] - cx, tail[:, 1] - cy)
    assert (d.max() - d.min()) / radius < 0.02
    assert 8.0 < radius < 40.0                   # 1.5 to 7.5 hull lengths: a plausible turning circle
    assert radius == pytest.approx(xs[-1, U] / abs(xs[-1, R]), rel=0.05)
    print(f"\nturning radius at delta_r = 20 deg, n = {n:.1f} rad/s (1.5 m/s): {radius:.2f} m, "
          f"steady u = {xs[-1, U]:.3f} m/s, r = {xs[-1, R]:.4f} rad/s")


def test_stern_planes_positive_pitch_nose_down():
    x = _cruise()
    assert derivative(x, [0, 0.1, 125.0], P)[Q] < 0
    t, xs = _run_open_loop(P, x, np.array([0.0, 0.1, 125.0]), 10.0)
    assert xs[-1, THETA] < -0.05 and xs[-1, 8] > x[8], "nose down and diving"


def test_restoring_moment_rights_a_heeled_vehicle():
    x0 = _cruise()
    x0[PHI] = math.radians(20)
    t, xs = _run_open_loop(P, x0, np.array([0.0, 0.0, 125.0]), 30.0)
    assert abs(xs[-1, PHI]) < math.radians(0.5)
    # without the metacentric height (z_G = z_B) there is nothing to right it
    flat = dataclasses.replace(P, z_G=0.0)
    t, xs0 = _run_open_loop(flat, x0, np.array([0.0, 0.0, 125.0]), 30.0)
    assert abs(xs0[-1, PHI]) > math.radians(10)


@pytest.mark.parametrize("n", [100.0, -100.0, 0.0])
def test_no_nan_and_no_jump_as_surge_passes_through_zero(n):
    us = np.linspace(-0.2, 0.2, 40001)  # steps of 1e-5 m/s, including u = 0 exactly
    xs = np.zeros((us.size, 12))
    xs[:, U] = us
    xs[:, 1], xs[:, 2], xs[:, Q] = 0.05, 0.1, 0.05
    d = derivative(xs, [0.1, 0.2, n, 0.1, -0.1], P)
    assert np.isfinite(d).all()
    assert np.abs(np.diff(d[:, :6], axis=0)).max() < 1e-5   # Lipschitz-like: no jump anywhere in the sweep
    # thrust at standstill is the bollard value rho/2 L^2 C_d0 0.012^2 n|n|
    expected = 0.5 * P.rho * P.L ** 2 * P.C_d0 * P.k_prop ** 2 * n * abs(n)
    force = P.mass_matrix @ derivative(np.zeros(12), [0, 0, n], P)[:6]
    assert force[0] == pytest.approx(expected, abs=1e-9)


def test_batch_of_25_equals_rows_one_by_one():
    xs, us = _random_states(25, "batch")
    batch = derivative(xs, us, P)
    single = np.array([derivative(x, u, P) for x, u in zip(xs, us)])
    assert batch.shape == (25, 12) and single.shape == (25, 12)
    np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-12)
    # three inputs == five inputs with the bow planes at zero; one u row broadcasts over the batch
    u3 = us[:, :3]
    u5 = np.c_[u3, np.zeros((25, 2))]
    np.testing.assert_allclose(derivative(xs, u3, P), derivative(xs, u5, P), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(derivative(xs, us[0], P), np.array([derivative(x, us[0], P) for x in xs]),
                               rtol=1e-12, atol=1e-12)
    # and RK4 over the batch equals RK4 row by row
    f = lambda x, u: derivative(x, u, P)  # noqa: E731
    step_b = rk4_step(f, xs, us, 0.1)
    step_1 = np.array([rk4_step(f, x, u, 0.1) for x, u in zip(xs, us)])
    np.testing.assert_allclose(step_b, step_1, rtol=1e-12, atol=1e-12)


def test_cross_flow_quadrature_is_converged_and_dissipative():
    x = _cruise(0.3)
    x[1], x[2], x[Q], x[R] = 0.4, -0.3, 0.05, -0.08
    fine = dataclasses.replace(P, n_quad=60)
    d10, d60 = derivative(x, [0, 0, 25.0], P), derivative(x, [0, 0, 25.0], fine)
    np.testing.assert_allclose(d10[:6], d60[:6], rtol=1e-3, atol=1e-6)
    # the drag opposes the local cross-flow: each pure sway/heave/pitch/yaw motion is damped by
    # its own cross-flow force or moment, and the total cross-flow power is negative
    off = dataclasses.replace(P, C_dy=0.0, C_dz=0.0)

    def f_cf(y):
        return P.mass_matrix @ (derivative(y, [0, 0, 0.0], P)[:6] - derivative(y, [0, 0, 0.0], off)[:6])

    for k in (1, 2, 4, 5):
        for sign in (1.0, -1.0):
            y = np.zeros(12)
            y[k] = sign * 0.2
            assert f_cf(y)[k] * y[k] < 0, (k, sign)
    for sign in (1.0, -1.0):
        y = x.copy()
        y[1:6] *= sign
        assert f_cf(y) @ y[:6] < 0


def test_kinematics_finite_near_vertical_and_saturate_batched():
    x = _cruise()
    x[THETA] = math.pi / 2
    assert np.isfinite(derivative(x, [0, 0, 125.0], P)).all()
    u = np.array([[1.0, -1.0, 500.0], [0.1, 0.2, -300.0]])
    s = P.saturate(u)
    np.testing.assert_allclose(s, [[0.349, -0.349, 157.0], [0.1, 0.2, -157.0]])
    assert u[0, 0] == 1.0, "input not modified"
    np.testing.assert_allclose(P.saturate([0.5, 0.0, 10.0, -0.5, 0.1]), [0.349, 0, 10, -0.349, 0.1])


def test_docs_parameter_table_is_current():
    import pathlib

    from config.fields import markdown_table

    doc = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "plant.md").read_text()
    assert markdown_table(AUVParams) in doc, "regenerate the table in docs/plant.md"
