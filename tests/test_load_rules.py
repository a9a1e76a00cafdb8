"""Every cross-field rule is checked when a scenario loads (issue 10): ``auvfleet validate`` accepts
exactly what ``auvfleet run`` can run, and refuses the rest with one line ``FILE: KEY: problem``."""
from __future__ import annotations

import pytest

from config.scenario import builtin_scenario, load_scenario
from config.schema import ConfigError
from world.runtime.cli import main

pytestmark = pytest.mark.unit

SIM1 = builtin_scenario("sim1").read_text()


def _with(section: str, body: str) -> str:
    assert f"[{section}]" not in SIM1 or section == "world"
    return SIM1 + f"\n[{section}]\n{body}\n"


CASES = {
    "tick_not_multiple_of_T": (_with("clock", "tick_s = 0.3"), "clock.tick_s", "whole multiple"),
    "tick_huge": (_with("clock", "tick_s = 1e300"), "clock.tick_s", "samples"),
    "plant_step_tiny": (_with("clock", "plant_dt_s = 1e-300"), "clock.plant_dt_s", "plant steps"),
    "plant_step_not_dividing_T": (_with("clock", "plant_dt_s = 0.15"), "clock.plant_dt_s", "divide"),
    "infinite_value": (_with("channel", "delay_s = inf"), "channel.delay_s", "finite"),
    "nan_value": (_with("channel", "jitter_s = nan"), "channel.jitter_s", "NaN"),
    "no_waypoint": (SIM1.replace("waypoint = [600.0, 15.0]", ""), "mission", "waypoint"),
    "duplicate_ids": (SIM1 + "\n[[vehicles]]\nid = 0\nposition = [5.0, 5.0]\n", "vehicles", "unique"),
    "t_max_below_a_tick": (SIM1.replace("t_max_s = 1200.0", "t_max_s = 0.5"), "world.t_max_s", "tick"),
    "bad_criteria": (_with("criteria", "region_f = -1.0"), "criteria", "region_f"),
    # issue 25: rules a component checked only when it was built, now checked at load
    "tdma_guard_below_T": (SIM1 + '\n[channel]\nmodem = "fsk80"\nmac = "tdma"\ntdma_guard_s = 0.01\n'
                           '\n[clock]\ntick_s = 0.2\n', "channel.tdma_guard_s", "sample period T"),
    "tdma_guard_below_T_ideal_modem": (_with("channel", 'mac = "poll"\ntdma_guard_s = 0.1'),
                                       "channel.tdma_guard_s", "sample period T"),
    "event_guard_below_a_longer_T": (SIM1 + '\n[channel]\nmac = "event"\ntdma_guard_s = 0.3\n'
                                     '\n[guidance]\nT = 0.5\n\n[clock]\ntick_s = 1.0\nplant_dt_s = 0.05\n',
                                     "channel.tdma_guard_s", "sample period T"),
    # found by tests/test_fuzz_scenarios.py: plant constants the run divided by or overflowed on
    "plant_no_thrust_coefficient": (_with("plant", "C_t0 = 0.0"), "plant", "C_t0"),
    "plant_absurd_coefficient": (_with("plant", "X_vp = 1e300"), "plant", "X_vp"),
    "plant_tiny_length": (_with("plant", "L = 1e-300"), "plant", "L"),
    "plant_negative_mass": (_with("plant", "m = -5454.54"), "plant", "m"),
    "plant_no_hull_span": (_with("plant", "x_nose = -3.0"), "plant", "x_nose"),
    "plant_singular_mass_matrix": (_with("plant", "X_udot = 0.5"), "plant", "mass matrix"),
    "plant_huge_length": (_with("plant", "L = 1e300"), "plant", "overflow"),
    "plant_no_propeller_gain": (_with("plant", "k_prop = 0.0"), "plant", "k_prop"),
    "plant_propeller_gain_squares_to_zero": (_with("plant", "k_prop = 1e-300"), "plant", "k_prop"),
    "process_noise_speed_ref_underflows": (_with("process_noise", "speed_ref_mps = 5e-324"),
                                           "process_noise", "speed_ref_mps"),
    "control_no_boundary_layer": (_with("control", "phi_z = 0"), "control", "phi_z"),
    "control_no_drag": (_with("control", "C_d = 0.0"), "control", "C_d"),
    "guidance_length_squares_to_zero": (_with("guidance", "d_c = 5e-324"), "guidance", "d_c"),
    "channel_wind_overflows_the_noise_model": (_with("channel", "wind_mps = 1e300"), "channel", "wind_mps"),
    "estimator_gate_squares_to_overflow": (_with("estimator", "gate_sigma = 1e300"), "estimator", "gate_sigma"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_scenario_that_cannot_run_does_not_load(case, tmp_path, capsys):
    text, key, problem = CASES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    line = str(err.value)
    assert "\n" not in line and str(path) in line and key in line and problem.lower() in line.lower(), line
    assert main(["validate", str(path)]) == 2
    out = capsys.readouterr()
    assert out.out == "" and len(out.err.strip().splitlines()) == 1


@pytest.mark.parametrize("name", ["sim1", "sim2"])
def test_the_shipped_scenarios_validate(name, capsys):
    assert main(["validate", name]) == 0
    assert "ok" in capsys.readouterr().out


def test_replace_block_checks_the_rules_too():
    sc = load_scenario(builtin_scenario("sim1"))
    with pytest.raises(ConfigError, match="whole multiple"):
        sc.replace_block("clock", tick_s=0.3)
    assert sc.replace_block("clock", tick_s=0.4).clock.tick_s == 0.4


def test_blocks_for_the_agent_and_the_world_are_narrow():
    sc = load_scenario(builtin_scenario("sim1"))
    vb, wb = sc.for_vehicle(2), sc.for_world()
    assert [v.id for v in vb.vehicles] == [2] and vb.spec.id == 2
    assert not hasattr(vb, "zenoh") and not hasattr(vb, "world") and not hasattr(vb, "obstacles")
    assert not hasattr(wb, "estimator") and not hasattr(wb, "channel")
    assert vb.guidance is sc.guidance and wb.world is sc.world


def test_the_slot_rule_at_load_is_the_one_the_mac_applies():
    """The load-time TDMA guard rule and the MAC's own check are one function: a guard the scenario
    refuses is one the schedule refuses, with the same words (issue 25)."""
    from comms.acoustic.mac import TdmaSchedule
    from comms.acoustic.rules import guard_problem
    problem = guard_problem(0.01, 0.2)
    assert problem and "sample period T" in problem
    with pytest.raises(ValueError) as err:
        TdmaSchedule([0, 1], 0, 3.7, 0.2).check(0.01)
    assert str(err.value) == problem
    assert guard_problem(0.2, 0.2) is None and guard_problem(0.3, 0.2) is None


def test_a_frame_larger_than_the_modem_packet_is_a_load_time_problem():
    """The modem's frame limit (ModemPreset.n_frames raises at send time) is stated at load too.
    No shipped preset is too small for a shipped layout (so no scenario can show it); a 16-byte
    modem shows that the rule names the frame and the limit."""
    from comms.acoustic import payload
    from comms.acoustic.modems import ModemPreset, preset
    from comms.acoustic.rules import frame_problem
    tiny = ModemPreset(name="tiny", bit_rate_bps=80.0, frame_bytes=16, max_frames=1, carrier_hz=22000.0,
                       bandwidth_hz=4000.0, modulation="fsk")
    wide = payload.frame_bytes("report", intent=True, layout="wide")
    problem = frame_problem(tiny, "report", wide)
    assert problem and "16 bytes" in problem and str(wide) in problem
    with pytest.raises(ValueError):
        tiny.n_frames(wide)
    for name in ("fsk80", "psk1000", "psk5000", "ideal"):
        for layout in ("compact", "wide"):
            assert frame_problem(preset(name), "report",
                                 payload.frame_bytes("report", intent=True, layout=layout)) is None
