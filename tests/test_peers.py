import math

import numpy as np
import pytest

from vehicle.peers import Intent, Limits, PeerParams, PeerTable, intent_track


def _table():
    return PeerTable(0, PeerParams(accel_noise=0.01, silence_s=30.0, max_prediction_s=20.0))


def test_belief_is_predicted_forward_with_growing_covariance():
    tab = _table()
    tab.receive(peer=1, seq=1, t_source=10.0, state=np.array([0, 0, 1.0, 0.5]), cov=np.eye(4) * 0.1,
                t_now=12.0)
    b = tab.beliefs[1]
    np.testing.assert_allclose(b.position, [2.0, 1.0])           # moved 2 s at (1, 0.5) m/s
    v0 = np.trace(b.cov[:2, :2])
    tab.advance(20.0)
    b2 = tab.beliefs[1]
    np.testing.assert_allclose(b2.position, [10.0, 5.0])
    assert np.trace(b2.cov[:2, :2]) > v0                          # uncertainty grows between messages
    assert np.all(np.linalg.eigvalsh(b2.cov) > 0)


def test_velocity_is_not_extrapolated_past_the_prediction_horizon():
    tab = _table()
    tab.receive(peer=1, seq=1, t_source=0.0, state=np.array([0, 0, 1.0, 0]), cov=np.eye(4), t_now=0.0)
    tab.advance(25.0)
    assert tab.beliefs[1].position[0] == pytest.approx(20.0)      # held after 20 s


def test_stale_and_own_messages_are_ignored():
    tab = _table()
    assert tab.receive(peer=1, seq=2, t_source=5.0, state=np.zeros(4), cov=np.eye(4), t_now=5.0)
    assert not tab.receive(peer=1, seq=1, t_source=4.0, state=np.ones(4), cov=np.eye(4), t_now=6.0)
    assert not tab.receive(peer=0, seq=1, t_source=6.0, state=np.ones(4), cov=np.eye(4), t_now=6.0)
    assert tab.ids() == [1]
    np.testing.assert_allclose(tab.beliefs[1].position, [0, 0])


def test_silent_peer_is_dropped():
    tab = _table()
    tab.receive(peer=3, seq=1, t_source=0.0, state=np.zeros(4), cov=np.eye(4), t_now=0.0)
    tab.receive(peer=2, seq=1, t_source=0.0, state=np.zeros(4), cov=np.eye(4), t_now=0.0)
    tab.advance(29.0)
    assert tab.ids() == [2, 3]
    tab.receive(peer=2, seq=2, t_source=29.0, state=np.zeros(4), cov=np.eye(4), t_now=29.0)
    tab.advance(31.0)
    assert tab.ids() == [2]
    assert tab.dropped == [(31.0, 3)]
    assert tab.positions().shape == (1, 2)


def test_params_validate():
    with pytest.raises(ValueError):
        PeerParams(silence_s=0)


# --- intent predictor (issue 12) -------------------------------------------------------------------

LIM = Limits(udot_max=0.05, r_max=0.1)


def _numeric_track(intent, tau, lim, h=2e-3):
    u, psi = max(intent.speed, 0.0), intent.heading
    u_t = 0.0 if intent.parking else intent.u_c
    dpsi = (intent.psi_c - intent.heading + math.pi) % (2 * math.pi) - math.pi
    rate = min(abs(intent.r_c), lim.r_max) or lim.r_max
    x = y = 0.0
    for _ in range(int(round(tau / h))):
        du = max(-lim.udot_max * h, min(lim.udot_max * h, u_t - u))
        dp = max(-rate * h, min(rate * h, intent.psi_c - psi if abs(dpsi) > 0 else 0.0))
        um, pm = u + du / 2, psi + dp / 2          # midpoint rule
        x += um * math.cos(pm) * h
        y += um * math.sin(pm) * h
        u, psi = u + du, psi + dp
    return complex(x, y), u, psi


@pytest.mark.unit
@pytest.mark.parametrize("intent", [
    Intent(u_c=1.0, psi_c=0.3, r_c=0.0, parking=False, speed=1.0, heading=0.3),       # straight
    Intent(u_c=1.2, psi_c=0.5, r_c=0.05, parking=False, speed=0.8, heading=0.0),      # speed up + turn
    Intent(u_c=1.2, psi_c=-1.0, r_c=-0.5, parking=False, speed=1.5, heading=0.2),     # slow down, r capped
    Intent(u_c=1.0, psi_c=0.0, r_c=0.0, parking=True, speed=1.0, heading=0.0),        # parking: brake to rest
])
def test_intent_track_matches_a_fine_numerical_integration(intent):
    for tau in (0.2, 3.0, 12.0, 40.0):
        z, u, psi = intent_track(intent, tau, LIM)
        zn, un, pn = _numeric_track(intent, tau, LIM)
        assert abs(z - zn) < 1e-3 and u == pytest.approx(un, abs=1e-3) and psi == pytest.approx(pn, abs=1e-3)


@pytest.mark.unit
def test_parking_peer_is_predicted_to_stop_where_cv_overshoots():
    z, u, _ = intent_track(Intent(1.0, 0.0, 0.0, True, 1.0, 0.0), 60.0, LIM)
    assert u == 0.0 and z.real == pytest.approx(1.0 ** 2 / (2 * 0.05)) and abs(z.imag) < 1e-12


def _intent_table(predictor="intent"):
    return PeerTable(0, PeerParams(predictor=predictor, intent_accel_noise=0.01), limits=LIM)


@pytest.mark.unit
def test_intent_belief_is_a_function_of_the_report_and_time_only():
    it = Intent(u_c=1.2, psi_c=0.5, r_c=0.05, parking=False, speed=0.8, heading=0.0)
    st, cov = np.array([10.0, 5.0, 0.8, 0.0]), np.eye(4) * 0.2
    a, b = _intent_table(), _intent_table()
    a.receive(peer=1, seq=1, t_source=10.0, state=st, cov=cov, t_now=11.0, intent=it)
    b.receive(peer=1, seq=1, t_source=10.0, state=st, cov=cov, t_now=14.0, intent=it)
    for k in range(1, 101):                       # a in 0.2 s steps, b in one jump
        a.advance(11.0 + 0.2 * k)
    b.advance(31.0)
    np.testing.assert_array_equal(a.beliefs[1].state, b.beliefs[1].state)
    np.testing.assert_array_equal(a.beliefs[1].cov, b.beliefs[1].cov)
    z, u, psi = intent_track(it, 21.0, LIM)
    np.testing.assert_allclose(a.beliefs[1].position, [10.0 + z.real, 5.0 + z.imag])
    assert np.all(np.linalg.eigvalsh(a.beliefs[1].cov) > 0) and a.sigma(1) > math.sqrt(0.4)
    assert a.sigma(2) == math.inf


@pytest.mark.unit
def test_cv_table_ignores_intent_and_is_unchanged():
    it = Intent(u_c=0.0, psi_c=0.0, r_c=0.0, parking=True, speed=1.0, heading=0.0)
    ref, cv = _table(), PeerTable(0, PeerParams(accel_noise=0.01, silence_s=30.0, max_prediction_s=20.0))
    ref.receive(peer=1, seq=1, t_source=0.0, state=np.array([0, 0, 1.0, 0]), cov=np.eye(4), t_now=1.0)
    cv.receive(peer=1, seq=1, t_source=0.0, state=np.array([0, 0, 1.0, 0]), cov=np.eye(4), t_now=1.0,
               intent=it)
    ref.advance(9.0)
    cv.advance(9.0)
    assert cv.beliefs[1].intent is None
    np.testing.assert_array_equal(ref.beliefs[1].state, cv.beliefs[1].state)
    with pytest.raises(ValueError):
        PeerParams(predictor="kalman")
    with pytest.raises(ValueError):
        PeerTable(0, PeerParams(predictor="intent"))
