"""Compiled SP-UKF kernels (vehicle/kernels/ukf.py) against the numpy oracle (vehicle/estimation):
angle wrap, Cholesky, LU solve, Merwe sigma points, time and measurement updates equal the reference
to 1e-12 relative on random inputs; a whole filter run gives the same estimates and counts."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from config.seeding import rng
from vehicle import kernels
from vehicle.dynamics import AUVParams, derivative_reference
from vehicle.estimation import SPUKF, UKFParams
from vehicle.estimation.sigma import (
    AngleAware,
    BatchedMerweSigmaPoints,
    unscented_transform,
    wrap_angle,
)
from vehicle.integrator import rk4_step_reference
from vehicle.kernels import plant as kplant
from vehicle.kernels import ukf as kukf
from vehicle.state import ANGLE_STATES

pytestmark = pytest.mark.unit

RTOL = 1e-12
PLANT = AUVParams()
PARAMS = UKFParams()
ANG = AngleAware(ANGLE_STATES)


def assert_close(a, b, rtol=RTOL):
    """``|a - b| <= rtol * scale``, the scale being the largest ``|b|`` of the same column (vectors:
    of the whole vector)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    if a.ndim == 1:
        a, b = a[None, :], b[None, :]
        scale = max(float(np.max(np.abs(b))), 1e-300)
    else:
        scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    err = np.max(np.abs(a - b) / scale)
    assert err <= rtol, f"relative error {err:.3g} > {rtol}"


def random_state(g) -> np.ndarray:
    x = np.empty(12)
    x[0] = g.uniform(0.3, 2.0)
    x[1:6] = g.normal(0.0, 0.1, 5)
    x[6:9] = g.uniform(-300, 300, 3)
    x[9:11] = g.normal(0.0, 0.2, 2)
    x[11] = g.choice([g.uniform(-np.pi, np.pi), np.pi - 1e-3, -np.pi + 1e-3])   # near the wrap too
    return x


def random_cov(g) -> np.ndarray:
    """A random full covariance with the filter's spread of scales (velocities to positions)."""
    s = np.array([0.05, 0.05, 0.05, 0.01, 0.01, 0.01, 2.0, 2.0, 0.3, 0.05, 0.02, 0.05]) * g.uniform(0.2, 3, 12)
    A = g.normal(size=(12, 12))
    C = A @ A.T / 12 + 0.2 * np.eye(12)
    d = np.sqrt(np.diag(C))
    return (C / np.outer(d, d)) * np.outer(s, s)


def test_wrap_equals_numpy_wrap_angle_bit_for_bit():
    g = rng(1, "kukf-wrap")
    a = np.concatenate([g.uniform(-50, 50, 5000), np.pi * np.arange(-9, 10), [0.0, -0.0, 1e-300, -1e-300,
                        np.nextafter(np.pi, 0), np.nextafter(np.pi, 4), -np.pi, 1e9, -1e9]])
    out = np.array([kukf.wrap(v) for v in a])
    np.testing.assert_array_equal(out, wrap_angle(a))


def test_cholesky_and_lu_solve_equal_lapack():
    g = rng(2, "kukf-linalg")
    for _ in range(20):
        P = random_cov(g)
        L = np.empty((12, 12))
        assert kukf.cholesky_lower(P, L)
        assert_close(L, np.linalg.cholesky(P))
        k = int(g.integers(1, 13))
        B = g.normal(size=(k, 12))
        X, ok = kukf.lu_solve(P[:k, :k], B)
        assert ok
        assert_close(X, np.linalg.solve(P[:k, :k], B))
    bad = np.diag([1.0, -1e-9, 1.0])
    assert not kukf.cholesky_lower(bad, np.empty((3, 3)))
    assert not kukf.symmetrize_check(np.full((3, 3), np.nan))[1]
    assert not kukf.lu_solve(np.zeros((2, 2)), np.ones((2, 1)))[1]


def test_sigma_points_equal_filterpy_merwe_with_angle_subtract():
    g = rng(3, "kukf-sigma")
    pts = BatchedMerweSigmaPoints(12, alpha=PARAMS.alpha, beta=PARAMS.beta, kappa=PARAMS.kappa,
                                  subtract=ANG.residual)
    c = PARAMS.alpha ** 2 * (12 + PARAMS.kappa)
    for _ in range(30):
        x, P = random_state(g), random_cov(g)
        sig, ok = kukf.sigma_points(x, P, c)
        assert ok
        assert_close(sig, pts.sigma_points(x, P))
    assert not kukf.sigma_points(x, -P, c)[1]


def _reference_predict(x, P, u, ukf):
    X = ukf.points.sigma_points(x, P)
    Xf = rk4_step_reference(lambda xx, uu: derivative_reference(xx, uu, PLANT), X, u, ukf.dt,
                            ukf.params.substeps)
    Xf[:, ANGLE_STATES] = ANG.add(Xf, 0.0)[:, ANGLE_STATES]
    xm, Pm = unscented_transform(Xf, ukf.Wm, ukf.Wc, ukf.Q, ANG.mean, ANG.residual)
    return Xf, xm, 0.5 * (Pm + Pm.T)


@pytest.mark.parametrize("substeps", [1, 2])
def test_time_update_kernel_equals_reference(substeps):
    g = rng(4, "kukf-predict", substeps)
    ukf = SPUKF(UKFParams(substeps=substeps), PLANT, np.r_[1.5, np.zeros(11)], dt=0.2)
    for _ in range(20):
        x, P = random_state(g), random_cov(g)
        u = np.array([g.uniform(-0.3, 0.3), g.uniform(-0.3, 0.3), g.uniform(40, 157)])
        status, Xf, xm, Pm, pd = kukf.predict(x, P, kplant.as_inputs(u)[0], ukf._Wm, ukf._Wc, ukf.Q,
                                              ukf._c, 0.2, substeps, PLANT.packed)
        assert status == kukf.OK and pd
        rXf, rx, rP = _reference_predict(x, P, u, ukf)
        assert_close(Xf, rXf)
        assert_close(xm, rx)
        assert_close(Pm, rP)
        np.testing.assert_array_equal(Pm, Pm.T)


def _pair(x, P, **kw):
    """Two filters in the same state; the second always runs the numpy reference."""
    params = UKFParams(**kw)
    a = SPUKF(params, PLANT, x, P0=P, dt=0.2)
    b = copy.deepcopy(a)
    return a, b


def _numpy(fn, *args):
    prev = kernels.set_backend("numpy")
    try:
        return fn(*args)
    finally:
        kernels.set_backend(prev)


def test_measurement_update_kernel_equals_reference_with_nan_channels_and_gate():
    g = rng(5, "kukf-update")
    for trial in range(40):
        x, P = random_state(g), random_cov(g)
        a, b = _pair(x, P, gate_release=int(g.choice([0, 2, 25])))
        consec = g.integers(0, 4, 12)
        a._consecutive_gated[:], b._consecutive_gated[:] = consec, consec
        y = x + g.normal(size=12) * np.sqrt(np.diag(P) + np.diag(a.R)) * g.choice([1.0, 3.0, 6.0], 12)
        y[g.random(12) < 0.2] = np.nan
        y[11] = wrap_angle(y[11])
        ra, rb = a.update(y), _numpy(b.update, y)
        for name in ("used", "nan_dropped", "gated"):
            np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name))
        np.testing.assert_array_equal(a._consecutive_gated, b._consecutive_gated)
        np.testing.assert_array_equal(np.isnan(ra.innovation), np.isnan(rb.innovation))
        assert_close(np.nan_to_num(ra.innovation), np.nan_to_num(rb.innovation))
        assert_close(ra.S_diag, rb.S_diag)
        assert_close(a.x, b.x)
        assert_close(a.P, b.P)
        np.testing.assert_array_equal(a.P, a.P.T)
        assert a.counts["rejected_steps"] == b.counts["rejected_steps"]
    assert trial == 39


def test_a_filter_run_equals_the_reference_run():
    """200 predict/update cycles with faults, outliers and a heading near the wrap: the compiled and
    the numpy filters give the same estimates (round-off) and exactly the same counts."""
    g = rng(6, "kukf-run")
    x0 = np.r_[1.5, np.zeros(7), 10.0, 0.0, 0.0, np.pi - 0.05]
    a, b = _pair(x0, None)
    for k in range(200):
        u = np.array([0.05 * np.sin(0.05 * k), 0.01, 125.0])
        a.predict(u)
        _numpy(b.predict, u)
        y = b.x + g.normal(size=12) * np.sqrt(np.diag(a.R))
        y[11] = wrap_angle(y[11])
        y[g.random(12) < 0.05] = np.nan
        if k % 17 == 0:
            y[6] += 60.0                                     # an outlier the gate rejects
        a.update(y)
        _numpy(b.update, y)
    assert_close(a.x, b.x, 1e-9)                              # 200 steps of round-off, fed back
    assert_close(a.P, b.P, 1e-9)
    for key in ("used", "nan_dropped", "gated"):
        np.testing.assert_array_equal(a.counts[key], b.counts[key])
    assert a.counts["gated"][6] > 0 and a.counts["nan_dropped"].sum() > 0


def test_repairs_run_on_the_compiled_path_too():
    a, b = _pair(np.r_[1.5, np.zeros(7), 10.0, 0, 0, 0], None)
    P = a.P.copy()
    P[6, 7] = P[7, 6] = 10.0 * np.sqrt(P[6, 6] * P[7, 7])      # impossible correlation
    a.P, b.P = P.copy(), P.copy()
    u = np.array([0.0, 0.0, 125.0])
    a.predict(u)
    _numpy(b.predict, u)
    assert a.repairs == b.repairs >= 1
    assert_close(a.P, b.P)
    np.linalg.cholesky(a.P)


def test_merwe_points_equal_filterpy_without_importing_it():
    import subprocess
    import sys

    from filterpy.kalman import MerweScaledSigmaPoints
    g = rng(7, "kukf-filterpy")
    ours = BatchedMerweSigmaPoints(12, alpha=0.7, beta=2.0, kappa=0.0, subtract=ANG.residual)
    theirs = MerweScaledSigmaPoints(12, alpha=0.7, beta=2.0, kappa=0.0, subtract=ANG.residual)
    np.testing.assert_array_equal(ours.Wm, theirs.Wm)
    np.testing.assert_array_equal(ours.Wc, theirs.Wc)
    x, P = random_state(g), random_cov(g)
    np.testing.assert_array_equal(ours.sigma_points(x, P), theirs.sigma_points(x, P))
    code = "import sys, vehicle.agent; print('filterpy' in sys.modules)"   # a vehicle's start-up
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
