"""The on-board peer tracker (issue 20): vehicle/tracking.py, with Stone Soup as the oracle."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle.peers import PeerParams, PeerTable
from vehicle.tracking import ANON_BASE, PeerTracker, TrackerParams, contact_position, gnn, kf_update

pytestmark = pytest.mark.unit

S_R, S_B = 0.25, math.radians(0.9)
Q = 0.02       # the peer table's cv acceleration density (PeerParams.accel_noise)


def own_fix(t, x=0.0, y=0.0, psi=0.0):
    return (t, x, y, psi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def no_obstacles(points):
    return np.full(len(points), np.inf)


def contact(t, own, target, rng=None):
    dx, dy = target[0] - own[1], target[1] - own[2]
    r, b = math.hypot(dx, dy), math.atan2(dy, dx) - own[3]
    if rng is not None:
        r += S_R * rng.standard_normal()
        b += S_B * rng.standard_normal()
    return (t, r, b, 0.0, 30.0)


def test_contact_position_is_the_first_order_conversion():
    z, R = contact_position(30.0, math.pi / 2, own_fix(0.0, 10.0, 5.0, 0.0), S_R, S_B)
    assert z == pytest.approx([10.0, 35.0])
    # along the line of sight (east) the range sigma, across it r * bearing sigma
    assert R[1, 1] == pytest.approx(S_R**2)
    assert R[0, 0] == pytest.approx((30.0 * S_B) ** 2)


def test_gnn_takes_the_global_optimum_not_the_greedy_one():
    cost = np.array([[1.0, 2.0], [1.5, 8.0]])
    # greedy would give (0, 0) and then (1, 1) = 9.0; the optimum is (0, 1) + (1, 0) = 3.5
    assert sorted(gnn(cost, gate=9.21)) == [(0, 1), (1, 0)]
    assert gnn(np.array([[20.0]]), gate=9.21) == []


def test_confirms_after_m_hits_and_ignores_clutter_and_mapped_obstacles():
    peers = PeerTable(0, PeerParams())
    tr = PeerTracker(TrackerParams(), S_R, S_B)
    rng = np.random.default_rng(1)
    for k in range(4):
        t = float(k)
        peers.advance(t)
        cs = [contact(t, own_fix(t), (0.0, 30.0), rng),                            # a peer, still
              (t, 50.0 * rng.random(), math.pi * (2 * rng.random() - 1), 0.0, 12.0),  # clutter
              contact(t, own_fix(t), (-40.0, 0.0))]                                 # a rock face
        rock = lambda pts: np.hypot(pts[:, 0] + 40.0, pts[:, 1])                   # noqa: E731
        tr.process(t, cs, [own_fix(t)], peers, obstacles=[object()], clearance=rock)
        if k < 2:
            assert len(peers) == 0                   # still tentative
    assert peers.ids() == [ANON_BASE]                # confirmed at the third hit: one track, the peer
    assert peers.positions()[0] == pytest.approx([0.0, 30.0], abs=1.0)
    assert tr.counts["obstacle_returns"] == 4
    assert tr.counts["confirmed"] == 1


def test_an_anonymous_track_is_dropped_when_silent_and_merged_into_a_labelled_peer():
    p = TrackerParams(track_silence_s=5.0)
    peers = PeerTable(0, PeerParams())
    tr = PeerTracker(p, S_R, S_B)
    for k in range(3):
        peers.advance(float(k))
        tr.process(float(k), [contact(float(k), own_fix(k), (0.0, 30.0))], [own_fix(k)], peers, (), no_obstacles)
    assert peers.ids() == [ANON_BASE]
    # the modem now reports vehicle 2 there: the anonymous track is that vehicle
    peers.receive(peer=2, seq=1, t_source=3.0, state=np.array([0.0, 30.0, 0.0, 0.0]), cov=np.eye(4) * 0.5,
                  t_now=3.0)
    peers.advance(3.0)
    tr.process(3.0, [], [own_fix(3.0)], peers, (), no_obstacles)
    assert peers.ids() == [2] and tr.counts["merged"] == 1
    # a lone track far from any report goes silent and is dropped
    for k in range(4, 8):
        peers.advance(float(k))
        tr.process(float(k), [contact(k, own_fix(k), (60.0, 0.0))] if k < 7 else [], [own_fix(k)], peers, (),
                   no_obstacles)
    assert ANON_BASE + 1 in peers.ids()
    for k in range(8, 15):
        peers.advance(float(k))
        tr.process(float(k), [], [own_fix(k)], peers, (), no_obstacles)
    assert peers.ids() == [2] and tr.counts["dropped"] == 1


def test_a_sonar_fix_does_not_make_a_delayed_report_stale():
    peers = PeerTable(0, PeerParams())
    peers.receive(peer=1, seq=1, t_source=0.0, state=np.zeros(4), cov=np.eye(4), t_now=0.0)
    peers.fuse(1, np.array([1.0, 0.0, 0.0, 0.0]), np.eye(4) * 0.1, t=5.0)
    # a report made at t = 2 arrives late: it is newer than the last report, so it is taken
    assert peers.receive(peer=1, seq=2, t_source=2.0, state=np.zeros(4), cov=np.eye(4), t_now=6.0)
    assert not peers.receive(peer=1, seq=3, t_source=1.0, state=np.zeros(4), cov=np.eye(4), t_now=6.0)


# -- Stone Soup as the oracle ----------------------------------------------------------------------

def test_tracks_equal_a_stone_soup_gnn_tracker_on_the_same_detections():
    stonesoup = pytest.importorskip("stonesoup", reason="Stone Soup (test extra) is the oracle")
    from datetime import datetime, timedelta

    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.kalman import KalmanUpdater
    assert stonesoup

    rng = np.random.default_rng(7)
    steps = 40
    truth = [[(20.0 + 0.5 * k, -30.0 + 1.0 * k), (32.0 + 0.5 * k, 30.0 - 1.0 * k), (70.0 - 0.2 * k, 0.1 * k)]
             for k in range(steps)]
    params = TrackerParams()
    peers = PeerTable(0, PeerParams(accel_noise=Q, max_prediction_s=1e6))
    tr = PeerTracker(params, S_R, S_B)
    P0 = np.diag([1.0, 1.0, 0.25, 0.25])
    starts = [(20.0, -30.0, 0.5, 1.0), (32.0, 30.0, 0.5, -1.0), (70.0, 0.0, -0.2, 0.1)]
    for i, s0 in enumerate(starts):
        peers.add_anonymous(ANON_BASE + i, np.array(s0), P0, 0.0)
        tr.last_update[ANON_BASE + i] = 0.0

    # Stone Soup: state [x, vx, y, vy]; the same cv model, the converted measurement with our R
    perm = [0, 2, 1, 3]
    epoch = datetime(2026, 1, 1)
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(Q), ConstantVelocity(Q)])
    predictor = KalmanPredictor(transition)
    tracks = {ANON_BASE + i: Track([GaussianState(np.array(s0)[perm].reshape(4, 1), P0[np.ix_(perm, perm)],
                                                  timestamp=epoch)]) for i, s0 in enumerate(starts)}
    ours_vs_theirs = []
    for k in range(1, steps):
        t = float(k)
        own = own_fix(t)
        cs = [contact(t, own, truth[k][j], rng) for j in (2, 0, 1)]      # unordered, unlabelled
        peers.advance(t)
        tr.process(t, cs, [own], peers, (), no_obstacles)
        dets = set()
        for c in cs:
            z, R = contact_position(c[1], c[2], own, S_R, S_B)
            mm = LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=R)
            dets.add(Detection(z.reshape(2, 1), timestamp=epoch + timedelta(seconds=t), measurement_model=mm))
        hyp = DistanceHypothesiser(predictor, KalmanUpdater(None), Mahalanobis(),
                                   missed_distance=math.sqrt(params.gate_chi2))
        assoc = GNNWith2DAssignment(hyp).associate(set(tracks.values()), dets, epoch + timedelta(seconds=t))
        updater = KalmanUpdater(None)
        for track, h in assoc.items():
            track.append(updater.update(h) if h else h.prediction)
        states, _ = peers.arrays()
        for i, aid in enumerate(peers.ids()):
            theirs = np.asarray(tracks[aid].state_vector, float).ravel()[perm]
            ours_vs_theirs.append(float(np.max(np.abs(states[i] - theirs))))
    assert peers.ids() == [ANON_BASE, ANON_BASE + 1, ANON_BASE + 2]      # no track lost, none spawned
    assert tr.counts["associated"] == 3 * (steps - 1)
    print(f"largest state difference ours - Stone Soup over {steps - 1} scans: {max(ours_vs_theirs):.2e}")
    assert max(ours_vs_theirs) < 1e-6
    for i, aid in enumerate(peers.ids()):       # and every track follows its own target
        assert np.hypot(*(peers.positions()[i] - np.array(truth[-1][i]))) < 2.0


def test_kf_update_is_the_textbook_update():
    x, P = kf_update(np.zeros(4), np.eye(4), np.array([1.0, 0.0]), np.eye(2))
    assert x == pytest.approx([0.5, 0.0, 0.0, 0.0])
    assert P[0, 0] == pytest.approx(0.5) and P[2, 2] == pytest.approx(1.0)


def test_batched_conversion_equals_the_single_one():
    from vehicle.tracking import contact_positions
    rng = np.random.default_rng(3)
    own = np.column_stack([np.zeros(50), rng.normal(0, 50, (50, 2)), rng.uniform(-3, 3, 50),
                           rng.uniform(0, 2, 50), rng.uniform(-0.5, 0.5, 50), rng.uniform(0, 2, 50),
                           rng.uniform(0, 1e-3, 50), np.zeros((50, 2))])
    r, b, sb = rng.uniform(1, 75, 50), rng.uniform(-3, 3, 50), rng.uniform(1e-3, 0.1, 50)
    Z, R = contact_positions(r, b, own, S_R, sb)
    for k in range(50):
        z1, R1 = contact_position(r[k], b[k], tuple(own[k]), S_R, sb[k])
        assert Z[k] == pytest.approx(z1, abs=1e-9) and R[k] == pytest.approx(R1, rel=1e-9, abs=1e-12)


def test_two_tentative_tracks_of_one_ping_confirm_independently():
    """Regression (a sweep run crashed): confirming the second of two tentative tracks started on
    the same ping removed it from the list by comparing arrays."""
    peers = PeerTable(0, PeerParams())
    tr = PeerTracker(TrackerParams(), S_R, S_B)
    # A is seen at t = 0 and 2, B at 0, 1 and 2: at t = 2 both tentatives share t_first and t_last,
    # A comes first in the list, and B (three hits) is confirmed and removed
    seen = {0: [(0.0, 30.0), (30.0, 0.0)], 1: [(30.0, 0.0)], 2: [(0.0, 30.0), (30.0, 0.0)]}
    for k in range(3):
        t = float(k)
        peers.advance(t)
        tr.process(t, [contact(t, own_fix(t), p) for p in seen[k]], [own_fix(t)], peers, (), no_obstacles)
    assert len(peers) == 1 and tr.counts["confirmed"] == 1
    assert peers.positions()[0] == pytest.approx([30.0, 0.0], abs=0.5)
    assert len(tr.tentative) == 1 and tr.tentative[0].hits == 2
