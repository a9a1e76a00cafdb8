import numpy as np
import pytest

from vehicle.peers import PeerParams, PeerTable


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
