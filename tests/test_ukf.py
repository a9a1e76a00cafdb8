"""SP-UKF mechanics (Table 2): toy linear model against a textbook Kalman filter, batching, NaN
channels, the innovation gate, angle handling, covariance repair and finiteness guards."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints
from filterpy.kalman import unscented_transform as filterpy_ut

from config.seeding import rng
from vehicle.dynamics import AUVParams, derivative
from vehicle.estimation import SPUKF, UKFParams
from vehicle.estimation.sigma import AngleAware, unscented_transform, wrap_angle
from vehicle.estimation.tuning import noise_consistent_QR
from vehicle.integrator import rk4_step
from vehicle.state import ANGLE_STATES, PSI, U, X, Y, Z

DT = 0.2
PLANT = AUVParams()


def _toy_A() -> np.ndarray:
    """Linear toy dynamics: damped velocities driving positions; angles constant."""
    A = np.zeros((12, 12))
    A[:6, :6] = -0.2 * np.eye(6) + 0.05 * np.roll(np.eye(6), 1, axis=1)
    A[6:9, :3] = np.eye(3)
    return A


def _rk4_matrix(A: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    h = dt / substeps
    hA = h * A
    step = np.eye(12) + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    return np.linalg.matrix_power(step, substeps)


def _toy_filter(**kw):
    A = _toy_A()
    model = lambda x, u: x @ A.T + 0.0 * np.sum(u)          # batched like derivative()
    P0 = np.diag([0.04] * 6 + [1.0] * 3 + [1e-10] * 3)
    params = UKFParams(Q=[1e-3] * 6 + [1e-4] * 3 + [1e-12] * 3, R=[0.01] * 6 + [2.0] * 3 + [1e-4] * 3, **kw)
    x0 = np.r_[1.0, 0.2, -0.1, 0.0, 0.01, 0.0, 5.0, -3.0, 10.0, 0.1, -0.05, 0.3]
    return SPUKF(params, PLANT, x0, P0=P0, dt=DT, model=model), A, P0, params


def _kf_predict(x, P, Phi, Q):
    return Phi @ x, Phi @ P @ Phi.T + Q


def _kf_update(x, P, y, R, rows):
    H = np.eye(12)[rows]
    S = H @ P @ H.T + R[np.ix_(rows, rows)]
    K = P @ H.T @ np.linalg.inv(S)
    return x + K @ (y[rows] - H @ x), P - K @ S @ K.T


# ---------------------------------------------------------------- unscented transform
def test_vectorized_ut_matches_filterpy_with_angle_functions():
    g = rng(0, "ut")
    aa = AngleAware([1, 3])
    pts = MerweScaledSigmaPoints(4, alpha=0.7, beta=2.0, kappa=0.0, subtract=aa.residual)
    x = np.array([1.0, 3.1, -2.0, -3.1])
    B = g.standard_normal((4, 4)) * 0.3
    sig = pts.sigma_points(x, B @ B.T + 0.01 * np.eye(4))
    Q = np.diag([0.1, 0.2, 0.3, 0.4])
    m1, P1 = unscented_transform(sig, pts.Wm, pts.Wc, Q, aa.mean, aa.residual)
    m2, P2 = filterpy_ut(sig, pts.Wm, pts.Wc, Q, aa.mean, aa.residual)
    np.testing.assert_allclose(m1, m2, atol=1e-14)
    np.testing.assert_allclose(P1, P2, atol=1e-13)


def test_circular_mean_and_residual_across_the_pi_boundary():
    aa = AngleAware([0])
    sig = np.array([[np.pi - 0.1], [-np.pi + 0.1], [np.pi - 0.05], [-np.pi + 0.05]])
    m = aa.mean(sig, np.full(4, 0.25))
    assert abs(wrap_angle(m[0] - np.pi)) < 1e-12
    assert aa.residual(np.array([-np.pi + 0.1]), np.array([np.pi - 0.1]))[0] == pytest.approx(0.2)
    assert wrap_angle(np.pi) == pytest.approx(np.pi) and wrap_angle(-np.pi) == pytest.approx(np.pi)


# ---------------------------------------------------------------- Table 2 on a linear toy model
def test_predict_and_update_equal_the_linear_kalman_filter_on_a_linear_model():
    ukf, A, P0, params = _toy_filter()
    Phi = _rk4_matrix(A, DT, params.substeps)
    Q, R = params.matrix("Q"), params.matrix("R")
    x, P = ukf.x.copy(), P0.copy()
    g = rng(1, "toy")
    for k in range(30):
        ukf.predict(np.zeros(3))
        x, P = _kf_predict(x, P, Phi, Q)
        np.testing.assert_allclose(ukf.x, x, atol=1e-9)
        np.testing.assert_allclose(ukf.P, P, atol=1e-9)
        y = x + g.standard_normal(12) * np.sqrt(np.diag(R))
        rows = np.arange(12)
        if k % 3 == 1:                                     # faulted channels: reduced measurement vector
            y[[X, Y, 4]] = np.nan
            rows = np.flatnonzero(np.isfinite(y))
        rep = ukf.update(y)
        x, P = _kf_update(x, P, y, R, rows)
        assert rep.used.sum() == len(rows) and not rep.gated.any()
        np.testing.assert_allclose(ukf.x, x, atol=1e-9)
        np.testing.assert_allclose(ukf.P, P, atol=1e-9)
    assert ukf.counts["nan_dropped"][X] == 10 and ukf.counts["used"][U] == 30


def test_nan_channels_leave_their_states_unupdated_and_their_variance_growing():
    ukf, *_ = _toy_filter()
    var = []
    for _ in range(20):
        ukf.predict(np.zeros(3))
        y = ukf.x.copy()
        y[[X, Y]] = np.nan
        ukf.update(y)
        var.append(ukf.P[X, X])
    assert np.all(np.diff(var) > 0)


def test_predict_propagates_all_sigma_points_in_one_batch_per_rk4_stage():
    calls = []

    def model(x, u):
        calls.append(np.shape(x))
        return derivative(x, u, PLANT)

    ukf = SPUKF(dataclasses.replace(UKFParams(), substeps=3), PLANT, _cruise_state(), dt=DT, model=model)
    ukf.predict(np.array([0.0, 0.0, PLANT.n_for_speed(1.5)]))
    assert calls == [(25, 12)] * 12                     # 4 stages x 3 sub-steps, all 25 points each


def _cruise_state() -> np.ndarray:
    x = np.zeros(12)
    x[U], x[Z] = 1.5, 10.0
    return x


def test_predicted_mean_follows_the_plant_for_a_tight_covariance():
    x0 = _cruise_state()
    x0[PSI] = 3.0
    u = np.array([0.1, -0.05, PLANT.n_for_speed(1.5)])
    ukf = SPUKF(UKFParams(), PLANT, x0, P0=np.full(12, 1e-12), dt=DT)
    ukf.predict(u)
    ref = rk4_step(lambda x, uu: derivative(x, uu, PLANT), x0, u, DT, 2)
    np.testing.assert_allclose(ukf.x, ref, atol=1e-7)


# ---------------------------------------------------------------- gate, eqs. 76-78
def test_gate_rejects_channels_beyond_gate_sigma_of_the_innovation_covariance():
    ukf, *_ = _toy_filter()
    ukf.predict(np.zeros(3))
    S = np.diag(ukf.P + ukf.R)
    y = ukf.x.copy()
    y[X] += 3.9 * np.sqrt(S[X])                         # inside 4 sigma of S = P_y + R: used
    y[Y] += 4.1 * np.sqrt(S[Y])                         # outside: rejected
    x_before = ukf.x.copy()
    rep = ukf.update(y)
    assert rep.used[X] and rep.gated[Y] and not rep.used[Y]
    assert rep.used.sum() == 11 and rep.as_dict()["gated"] == ["y"]
    np.testing.assert_allclose(rep.S_diag, S, rtol=1e-9)
    assert ukf.counts["gated"][Y] == 1 and ukf.counts["gated"].sum() == 1
    assert ukf.x[X] > x_before[X] + 0.5 * np.sqrt(S[X])  # the used channel pulled its state


def test_a_huge_outlier_is_rejected_and_moves_nothing():
    ukf, *_ = _toy_filter()
    ukf.predict(np.zeros(3))
    y = ukf.x.copy()
    y[X] += 50.0
    x_prior = ukf.x.copy()
    rep = ukf.update(y)
    assert rep.gated[X] and rep.n_used == 11
    assert abs(ukf.x[X] - x_prior[X]) < 1e-9           # all other innovations are zero


def test_gate_release_lets_a_lost_channel_back_in():
    ukf, *_ = _toy_filter(gate_release=5)
    pattern = []
    for k in range(12):
        ukf.predict(np.zeros(3))
        y = ukf.x.copy()
        y[Z] += 1e3
        pattern.append(bool(ukf.update(y).gated[Z]))
    # five rejections in a row, then one sample is let through, and the count starts again
    assert pattern == [True] * 5 + [False] + [True] * 5 + [False]
    assert ukf.counts["gated"][Z] == 10 and ukf.counts["used"][Z] == 2
    ukf0, *_ = _toy_filter(gate_release=0)
    for k in range(12):
        ukf0.predict(np.zeros(3))
        y = ukf0.x.copy()
        y[Z] += 1e3
        assert ukf0.update(y).gated[Z]


def test_update_across_the_heading_wrap_is_a_small_correction():
    x0 = _cruise_state()
    x0[PSI] = np.pi - 0.01
    ukf = SPUKF(UKFParams(), PLANT, x0, dt=DT)
    y = x0.copy()
    y[PSI] = -np.pi + 0.01                               # 0.02 rad away, across the wrap
    rep = ukf.update(y)
    assert rep.used[PSI] and abs(rep.innovation[PSI] - 0.02) < 1e-12
    assert abs(wrap_angle(ukf.x[PSI] - (np.pi - 0.01))) < 0.02 and -np.pi < ukf.x[PSI] <= np.pi


# ---------------------------------------------------------------- PD repair and finiteness
def test_indefinite_covariance_is_repaired_and_counted():
    ukf = SPUKF(UKFParams(), PLANT, _cruise_state(), dt=DT)
    P = ukf.P.copy()
    P[X, Y] = P[Y, X] = 10.0 * np.sqrt(P[X, X] * P[Y, Y])   # impossible correlation
    ukf.P = P
    ukf.predict(np.array([0.0, 0.0, PLANT.n_for_speed(1.5)]))
    assert ukf.repairs >= 1 and ukf.counts["repairs"] == ukf.repairs
    np.linalg.cholesky(ukf.P)
    np.testing.assert_array_equal(ukf.P, ukf.P.T)


def test_finite_inputs_never_give_nan_or_inf():
    g = rng(7, "garbage")
    for trial in range(6):
        P0 = np.full(12, 10.0 ** g.uniform(-12, 6))
        ukf = SPUKF(UKFParams(), PLANT, _cruise_state(), P0=P0, dt=DT)
        for k in range(25):
            u = g.uniform(-1, 1, 3) * np.array([0.35, 0.35, 157.0]) * (10.0 ** g.integers(0, 3))
            ukf.predict(u)
            y = ukf.x + g.standard_normal(12) * 10.0 ** g.uniform(-3, 200)
            y[g.random(12) < 0.3] = np.nan
            ukf.update(y)
            assert np.all(np.isfinite(ukf.x)) and np.all(np.isfinite(ukf.P))
            np.testing.assert_array_equal(ukf.P, ukf.P.T)
            np.linalg.cholesky(ukf.P)
            assert np.all((-np.pi < ukf.x[list(ANGLE_STATES)]) & (ukf.x[list(ANGLE_STATES)] <= np.pi))


def test_bad_inputs_are_refused():
    ukf = SPUKF(UKFParams(), PLANT, _cruise_state(), dt=DT)
    with pytest.raises(ValueError):
        ukf.predict(np.array([0.0, np.nan, 100.0]))
    with pytest.raises(ValueError):
        ukf.update(np.zeros(11))
    with pytest.raises(ValueError):
        SPUKF(UKFParams(), PLANT, np.full(12, np.inf), dt=DT)
    with pytest.raises(ValueError):
        UKFParams(alpha=0.0)
    with pytest.raises(ValueError):
        UKFParams(Q=[-1.0] * 12)
    assert len(UKFParams(Q=[1e-3] * 12).Q) == 12 and len(UKFParams().Q) == 12


def test_state_dict_is_plain_data():
    import json
    ukf = SPUKF(UKFParams(), PLANT, _cruise_state(), dt=DT)
    ukf.predict(np.array([0.0, 0.0, 100.0]))
    ukf.update(np.full(12, np.nan))
    d = json.loads(json.dumps(ukf.state_dict()))
    assert len(d["x"]) == 12 and d["counts"]["nan_dropped"] == [1] * 12 and d["counts"]["update"] == 1


# ---------------------------------------------------------------- defaults vs. the noise models
def test_default_Q_and_R_agree_with_the_noise_models():
    Q, R = noise_consistent_QR(T=DT)
    p = UKFParams()
    np.testing.assert_allclose(np.asarray(p.R), R, rtol=0.03)
    Qd = p.matrix("Q")
    np.testing.assert_allclose(np.diag(Qd), np.diag(Q), rtol=0.03)
    assert np.linalg.norm(Qd[:6, :6] - Q[:6, :6]) <= 0.03 * np.linalg.norm(Q[:6, :6])
