"""Sonar physics and the world's sonar simulator (issue 20): comms/ocean/sonar.py, world/sonar.py."""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.obstacles import Circle
from comms.ocean.sonar import SonarParams, hull_ts_db, noise_level_db, p_detect, snr_db, two_way_loss_db
from config.schema import ConfigError
from world.sonar import CLUTTER, OBSTACLE, SonarWorld

pytestmark = pytest.mark.unit


def state(x, y, psi=0.0, z=10.0):
    s = np.zeros(12)
    s[6], s[7], s[8], s[11] = x, y, z, psi
    return s


def scan(p, own, others, t1, obstacles=(), seed=1):
    """Contacts of vehicle 0 over [0, t1) with every vehicle held still."""
    states = {0: own, **{j: s for j, s in others.items()}}
    sw = SonarWorld(p, seed, list(states))
    out = []
    t = 0.0
    while t < t1 - 1e-9:
        out += sw.scan(0, t, t + 1.0, states, states, list(obstacles))
        t += 1.0
    return sw, out


# -- parameters ------------------------------------------------------------------------------------

def test_presets_fill_the_kind_and_derive_the_scan_timing():
    m = SonarParams(kind="msis")
    assert (m.range_m, m.beam_h_deg, m.beam_v_deg, m.step_deg) == (75.0, 3.0, 35.0, 3.6)
    assert m.interval_s == pytest.approx(2 * 75.0 / 1500.0)       # a ping waits for its echo: 2R/c
    assert m.turn_s == pytest.approx(100 * 0.1)                    # 360 / 3.6 pings of 0.1 s: 10 s
    assert 5.0 <= m.turn_s <= 20.0                                 # the Micron DST's 5-20 s per turn
    f = SonarParams(kind="fls")
    assert (f.sector_deg, f.beam_v_deg) == (120.0, 20.0)
    assert f.interval_s >= f.two_way_s
    assert not SonarParams().enabled


@pytest.mark.parametrize("changes, problem", [
    ({"kind": "lidar"}, "kind must be one of"),
    ({"kind": "msis", "beam_h_deg": 400.0}, "wider than 360"),
    ({"kind": "fls", "sector_deg": 361.0}, "wider than 360"),
    ({"kind": "msis", "range_m": -5.0}, "range_m must be > 0"),
    ({"kind": "fls", "ping_interval_s": -1.0}, "ping_interval_s must be >= 0"),
    ({"kind": "fls", "ping_interval_s": 0.01}, "shorter than the two-way travel time"),
    ({"kind": "msis", "sector_deg": 90.0, "step_deg": 120.0}, "larger than the sector"),
    ({"kind": "msis", "obstacles": "contacts"}, "obstacles must be"),
    ({"kind": "msis", "range_m": float("nan")}, "finite"),
])
def test_bad_sonar_values_are_refused(changes, problem):
    with pytest.raises(ValueError, match=problem):
        SonarParams(**changes)


def test_validate_refuses_a_bad_sonar_block_in_one_line(tmp_path):
    from config.scenario import builtin_scenario, load_scenario
    text = builtin_scenario("sim1").read_text() + '\n[sonar]\nkind = "msis"\nstep_deg = 400.0\n'
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: sonar")
    assert "step_deg" in msg


# -- the sonar equation ----------------------------------------------------------------------------

def test_sonar_equation_by_hand():
    p = SonarParams(kind="msis")
    nl = noise_level_db(p)
    # 20 log10(50) + 50 m of Thorp's absorption at 700 kHz, both ways
    alpha = 0.11 * 700**2 / (1 + 700**2) + 44 * 700**2 / (4100 + 700**2) + 2.75e-4 * 700**2 + 0.003
    tl2 = 2 * (20 * math.log10(50.0) + 0.05 * alpha)
    assert two_way_loss_db(50.0, 700.0) == pytest.approx(tl2, abs=1e-9)
    ts = hull_ts_db(p, math.pi / 2)
    assert ts == pytest.approx(p.ts_beam_db)
    assert hull_ts_db(p, 0.0) == pytest.approx(p.ts_end_db)
    assert snr_db(p, 50.0, ts, nl) == pytest.approx(p.source_level_db - tl2 + ts - (nl - p.directivity_db))
    assert p_detect(p, p.detect_threshold_db) == pytest.approx(0.5)
    assert p_detect(p, 60.0) > 0.999 and p_detect(p, -20.0) < 1e-3


# -- the simulator ---------------------------------------------------------------------------------

def test_msis_sees_a_peer_only_when_the_beam_sweeps_over_it():
    p = SonarParams(kind="msis", clutter_per_ping=0.0)
    sw, cs = scan(p, state(0, 0), {1: state(0, 30, psi=0.0)}, t1=2 * p.turn_s)   # peer abeam to starboard
    peer = [c for c in cs if c.label == 1]
    assert sw.pings[0] == 200                                             # 2 turns of 100 pings
    # seen on a few consecutive pings of each turn (beam 3 deg + the hull's extent at 30 m), not more
    assert 2 <= len(peer) <= 2 * 6
    turns = {int(c.t // p.turn_s) for c in peer}
    assert turns == {0, 1}
    for c in peer:
        assert abs(c.bearing - math.pi / 2) < math.radians(8)
        assert abs(c.range - 30.0) < 1.5


def test_fls_sees_ahead_but_not_abeam_or_outside_its_fan():
    p = SonarParams(kind="fls", clutter_per_ping=0.0)
    _, cs = scan(p, state(0, 0), {1: state(30, 0), 2: state(0, 30), 3: state(20, 0, z=40.0)}, t1=10.0)
    labels = [c.label for c in cs]
    assert labels.count(1) >= 45            # ahead: detected on (nearly) every one of 50 pings
    assert 2 not in labels                  # abeam: outside the 120 deg sector
    assert 3 not in labels                  # 30 m below at 20 m: outside the 20 deg vertical fan


def test_an_obstacle_hides_a_peer_and_returns_an_echo():
    p = SonarParams(kind="fls", clutter_per_ping=0.0)
    rock = Circle(center=(20.0, 0.0), radius=5.0)
    _, cs = scan(p, state(0, 0), {1: state(40, 0)}, t1=5.0, obstacles=[rock])
    assert not any(c.label == 1 for c in cs)
    echoes = [c for c in cs if c.label == OBSTACLE]
    assert echoes and min(c.range for c in echoes) == pytest.approx(15.0, abs=1.0)


def test_clutter_rate_is_the_poisson_mean():
    p = SonarParams(kind="fls", clutter_per_ping=0.3)
    sw, cs = scan(p, state(0, 0), {}, t1=200.0)
    n = sum(c.label == CLUTTER for c in cs)
    pings = sw.pings[0]
    # Poisson(0.3 * 1000): 4 sigma = 4 sqrt(300)
    assert abs(n - 0.3 * pings) < 4 * math.sqrt(0.3 * pings)


def test_the_simulator_is_a_function_of_the_seed():
    p = SonarParams(kind="msis")
    a = scan(p, state(0, 0), {1: state(10, 20)}, t1=30.0, seed=3)[1]
    b = scan(p, state(0, 0), {1: state(10, 20)}, t1=30.0, seed=3)[1]
    c = scan(p, state(0, 0), {1: state(10, 20)}, t1=30.0, seed=4)[1]
    assert a == b and a != c


def test_sonar_streams_are_not_channel_streams():
    from config.seeding import CHANNEL_STREAMS
    assert "sonar" not in CHANNEL_STREAMS      # common random numbers across comms cells


def test_contacts_carry_no_identity_on_the_wire():
    from comms.messages import Sensing, decode, encode
    p = SonarParams(kind="msis")
    _, cs = scan(p, state(0, 0), {1: state(0, 30)}, t1=10.0)
    msg = Sensing(k=3, vehicle=0, t=3.0, contacts=tuple(c.wire() for c in cs))
    back = decode(encode(msg), expect="sensing")
    assert back == msg and all(len(c) == 5 for c in back.contacts)
