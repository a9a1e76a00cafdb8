"""Large fleets (issue 22): the generated fleet, the neighbourhood-only guidance and logging,
sensing sent only when it changes."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from config.fleet import FleetLayout, start_positions
from config.scenario import builtin_scenario, load_scenario, parse_scenario
from config.schema import ConfigError
from world.core import WorldCore

pytestmark = pytest.mark.unit

BASE = {"mission": {"waypoint": [600.0, 0.0]}}


def test_grid_layout_rows_trail_the_front_row():
    pos = start_positions(FleetLayout(n=5, spacing_m=30.0, origin=(10.0, -5.0)))
    assert pos == [(10.0, -5.0), (10.0, 25.0), (10.0, 55.0), (-20.0, -5.0), (-20.0, 25.0)]   # 3 columns
    assert start_positions(FleetLayout(n=3, layout="line", spacing_m=10.0)) == [(0.0, 0.0), (0.0, 10.0), (0.0, 20.0)]
    assert len(set(start_positions(FleetLayout(n=128, columns=12)))) == 128


def test_generated_fleet_is_listed_in_the_resolved_scenario():
    sc = parse_scenario({**BASE, "fleet": {"generate": {"n": 6, "spacing_m": 40.0, "speed": 1.0}}})
    assert sc.ids == list(range(6)) and sc.vehicles[4].position == (-40.0, 40.0) and sc.vehicles[4].speed == 1.0
    import tomllib
    again = parse_scenario(tomllib.loads(sc.to_toml()))
    assert again.vehicles == sc.vehicles


@pytest.mark.parametrize("fleet, where", [
    ({"generate": {"n": 0}}, "fleet.generate"),
    ({"generate": {"n": 4, "layout": "hexagon"}}, "fleet.generate"),
    ({"generate": {"n": 4, "spacing": 3.0}}, "fleet.generate"),
    ({"generator": {"n": 4}}, "fleet.generator"),
    ({"generate": 4}, "fleet.generate"),
])
def test_bad_fleet_generate_is_a_one_line_error(fleet, where):
    with pytest.raises(ConfigError) as ei:
        parse_scenario({**BASE, "fleet": fleet}, file="f.toml")
    assert str(ei.value).startswith(f"f.toml: {where}") and "\n" not in str(ei.value)


def test_fleet_generate_and_listed_vehicles_are_exclusive():
    doc = {**BASE, "fleet": {"generate": {"n": 2}}, "vehicles": [{"id": 0}]}
    with pytest.raises(ConfigError, match="either"):
        parse_scenario(doc, file="f.toml")


def test_interaction_radius_must_keep_the_waypoint_group():
    with pytest.raises(ConfigError, match="peers.interaction_radius_m"):
        parse_scenario({**BASE, "fleet": {"generate": {"n": 2}}, "peers": {"interaction_radius_m": 30.0}})


def test_swarm128_ships_128_vehicles_through_an_obstacle_field():
    sc = load_scenario(builtin_scenario("swarm128"))
    assert len(sc.vehicles) == 128 and len(sc.obstacles) >= 5 and sc.peers.interaction_radius_m == 90.0


def test_far_peers_are_left_out_of_guidance_and_the_log():
    from vehicle.agent import VehicleAgent
    sc = load_scenario(builtin_scenario("sim1"))
    near = VehicleAgent(dataclasses.replace(sc, peers=dataclasses.replace(sc.peers, interaction_radius_m=60.0)), 0)
    peers = np.array([[10.0, 0.0], [59.0, 0.0], [61.0, 0.0], [0.0, -100.0]])
    assert near._near(np.array([0.0, 0.0]), peers).tolist() == [True, True, False, False]
    assert VehicleAgent(sc, 0)._near(np.zeros(2), peers) is None     # radius 0: every peer, as before


def test_sensing_is_sent_only_when_the_sensed_set_changes():
    sc = load_scenario(builtin_scenario("sim1"))
    core = WorldCore(sc)
    first = core.new_sensings()
    assert sorted(first) == sc.ids and core.tick().same_sensing == ()
    for vid, s in first.items():
        assert s == core.sensing(vid)                               # the batched call decides the same
    assert core.new_sensings() == {} and core.tick().same_sensing == tuple(sc.ids)
    x = core.truth[2].copy()
    x[6:8] = (300.0, 15.0)                                          # between the two obstacles
    core.truth[2] = x
    changed = core.new_sensings()
    assert list(changed) == [2] and changed[2] == core.sensing(2)
    assert core.tick().same_sensing == (0, 1, 3) and core.tick(stop=True).same_sensing == ()


@pytest.mark.parametrize("n", [2, 40, 200])
def test_the_spatial_index_agrees_with_the_distance_matrix(n):
    from config.seeding import rng
    from world import spatial
    from world.model import pair_separations
    xy = rng(7, "spatial-test", str(n)).uniform(0.0, 12.0 * np.sqrt(n), size=(n, 2))
    xy[-1] = xy[0] + [1.0, 2.0]                                      # at least one close pair
    d = pair_separations(xy)
    a, b = spatial.close_pairs(xy, 5.3)
    ra, rb = np.nonzero(np.triu(d < 5.3, 1))
    assert a.tolist() == ra.tolist() and b.tolist() == rb.tolist() and len(a) >= 1
    assert spatial.min_separation(xy) == float(d.min())             # the same value, bit for bit
    assert spatial.min_separation(xy[:1]) == float("inf")


def test_a_peer_reporting_from_beyond_the_radius_leaves_the_table():
    from comms.messages import Estimate
    from vehicle.agent import VehicleAgent
    sc = load_scenario(builtin_scenario("sim1"))
    a = VehicleAgent(dataclasses.replace(sc, peers=dataclasses.replace(sc.peers, interaction_radius_m=60.0)), 0)
    own = a.ukf.x[6:8]

    def report(seq, dx):
        x, y = float(own[0] + dx), float(own[1])
        return Estimate(sender=1, seq=seq, t=0.0, pos=(x, y, 10.0), vel=(0.0, 0.0), heading=0.0, speed=0.0,
                        cov=tuple(np.eye(4).ravel().tolist()), tx_pos=(x, y))
    a._deliver(report(1, 100.0), 0.0)
    assert a.peers.ids() == [] and a.counts["rx_far"] == 1
    a._deliver(report(2, 50.0), 0.0)
    assert a.peers.ids() == [1]
    a._deliver(report(3, 70.0), 0.0)                                   # moved out: forgotten
    assert a.peers.ids() == [] and a.counts["rx_far"] == 2
