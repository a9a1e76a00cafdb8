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


def test_cv_advance_many_is_cv_predict_row_by_row_bit_for_bit():
    g = rng(2, "kpeers-many")
    M = 7
    state = g.normal(0, 100, (M, 4))
    cov = np.stack([a @ a.T for a in g.normal(size=(M, 4, 4))])
    t_row = g.uniform(0, 10, M)
    t_row[3] = 12.0                                           # valid at t already: left alone
    t_source = t_row - g.uniform(0, 40, M)
    t, mp, q = 12.0, 20.0, 0.03
    rows = np.array([0, 1, 3, 4, 6], dtype=np.int64)          # rows 2 and 5 are not cv rows
    s, c, tr = state.copy(), cov.copy(), t_row.copy()
    kpeers.cv_advance_many(s, c, tr, t_source, rows, t, mp, q)
    for i in range(M):
        if i in rows and t > t_row[i]:
            moving = max(0.0, min(t, t_source[i] + mp) - t_row[i])
            es, ec = kpeers.cv_predict(state[i], cov[i], moving, t - t_row[i], q)
            np.testing.assert_array_equal(s[i], es)
            np.testing.assert_array_equal(c[i], ec)
            assert tr[i] == t
        else:
            np.testing.assert_array_equal(s[i], state[i])
            np.testing.assert_array_equal(c[i], cov[i])
            assert tr[i] == t_row[i]


@pytest.mark.parametrize("name", ["numba", "numpy"])
def test_peer_table_advance_equals_predict_of_each_belief(name):
    from vehicle.peers import PeerTable
    p = PeerParams(accel_noise=0.01, silence_s=30.0, max_prediction_s=5.0)
    prev = kernels.set_backend(name)
    try:
        tab = PeerTable(0, p)
        for peer, ts in ((3, 1.0), (1, 2.0), (2, 0.5)):
            tab.receive(peer=peer, seq=1, t_source=ts, state=np.array([peer, 2.0, 1.0, -0.5]),
                        cov=np.eye(4) * peer, t_now=2.0)
        before = tab.beliefs
        tab.advance(9.0)
        assert tab.ids() == [1, 2, 3] and len(tab) == 3
        for peer, b in tab.beliefs.items():
            e = predict(before[peer], 9.0, p)
            np.testing.assert_array_equal(b.state, e.state)
            np.testing.assert_array_equal(b.cov, e.cov)
            assert b.t == 9.0 and b.t_source == e.t_source
        np.testing.assert_array_equal(tab.positions(), [tab.beliefs[i].position for i in (1, 2, 3)])
        np.testing.assert_array_equal(tab.position_vars(), [np.trace(tab.beliefs[i].cov[:2, :2]) for i in (1, 2, 3)])
    finally:
        kernels.set_backend(prev)
