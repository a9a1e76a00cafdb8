"""Compiled cv peer prediction (vehicle/kernels/peers.py) against the numpy oracle (vehicle/peers.py)."""
from __future__ import annotations

import numpy as np
import pytest

from config.seeding import rng
from vehicle import kernels
from vehicle.kernels import peers as kpeers
from vehicle.peers import PeerBelief, PeerParams, _cv_predict_reference, predict

pytestmark = pytest.mark.unit


def test_cv_predict_kernel_equals_reference():
    g = rng(1, "kpeers")
    for _ in range(300):
        state = g.normal(0, 100, 4) * np.array([1, 1, 0.01, 0.01])
        A = g.normal(size=(4, 4))
        cov = A @ A.T * g.uniform(0.01, 100)
        m, dt, q = g.uniform(0, 30), g.uniform(0, 60), g.uniform(0, 0.1)
        s, c = kpeers.cv_predict(state, cov, m, dt, q)
        rs, rc = _cv_predict_reference(state, cov, m, dt, q)
        assert np.max(np.abs(s - rs)) <= 1e-12 * np.max(np.abs(rs))
        assert np.max(np.abs(c - rc)) <= 1e-12 * np.max(np.abs(rc))
        np.testing.assert_array_equal(c, c.T)


def test_predict_is_the_same_on_both_backends():
    b = PeerBelief(peer=1, t=0.0, state=np.array([10.0, -5.0, 1.2, 0.3]), cov=np.diag([4.0, 4.0, 0.1, 0.1]),
                   t_source=0.0, t_heard=0.0, seq=1)
    p = PeerParams(max_prediction_s=5.0)
    a = predict(b, 8.0, p)                                  # past max_prediction_s: position held
    prev = kernels.set_backend("numpy")
    try:
        r = predict(b, 8.0, p)
    finally:
        kernels.set_backend(prev)
    np.testing.assert_allclose(a.state, r.state, rtol=1e-12)
    np.testing.assert_allclose(a.cov, r.cov, rtol=1e-12)
    assert a.state[0] == pytest.approx(10.0 + 5.0 * 1.2) and a.t == 8.0
