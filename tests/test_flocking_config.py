"""``[guidance] law`` and the ``[flocking]`` block (issue 24): what `auvfleet validate` refuses, with
one line each, and what it accepts; the registry maps every law name to a force function."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from config.scenario import builtin_scenario, load_scenario
from vehicle.guidance.laws import LAWS, LawInputs, law
from world.runtime.cli import main

pytestmark = pytest.mark.integration

SIM1 = builtin_scenario("sim1").read_text()

CASES = {
    "unknown_law": ('[guidance]\nlaw = "boids"\n', "guidance", "law"),
    "a_above_b": ("[flocking]\na = 6.0\nb = 5.0\n", "flocking", "a (6.0) must not exceed b"),
    "h_alpha_zero": ("[flocking]\nh_alpha = 0.0\n", "flocking", "h_alpha must lie in (0, 1)"),
    "h_beta_one": ("[flocking]\nh_beta = 1.0\n", "flocking", "h_beta must lie in (0, 1)"),
    "eps_zero": ("[flocking]\neps = 0.0\n", "flocking", "eps must be"),
    "eps_negative": ("[flocking]\neps = -0.1\n", "flocking", "eps must be"),
    "r_not_above_d": ("[flocking]\nrange_ratio = 1.0\n", "flocking", "range_ratio must be > 1"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_validate_refuses_with_one_line(case, tmp_path, capsys):
    block, key, problem = CASES[case]
    bad = tmp_path / f"{case}.toml"
    bad.write_text(SIM1 + "\n" + block)
    assert main(["validate", str(bad)]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    assert f"{bad}: {key}: " in lines[0] and problem in lines[0], lines[0]


def test_validate_accepts_the_flocking_law(tmp_path, capsys):
    ok = tmp_path / "ok.toml"
    ok.write_text(SIM1 + '\n[guidance]\nlaw = "flocking"\n\n[flocking]\na = 4.0\nb = 5.0\n')
    assert main(["validate", str(ok)]) == 0
    sc = load_scenario(ok)
    assert sc.guidance.law == "flocking" and sc.flocking.a == 4.0
    assert sc.for_vehicle(0).flocking is sc.flocking


class _Peers:
    def __init__(self, q, p):
        self.q, self.p = q, p

    def positions(self):
        return self.q

    def velocities(self):
        return self.p


def test_every_registered_law_maps_the_inputs_to_a_finite_force():
    sc = load_scenario(builtin_scenario("sim2"))
    assert {"potentials", "flocking"} <= set(LAWS) and law("flocking") is LAWS["flocking"]
    with pytest.raises(KeyError, match="boids"):
        law("boids")
    inputs = LawInputs(position=np.array([100.0, 0.0]), velocity=np.array([1.2, 0.1]),
                       peers=_Peers(np.array([[70.0, 0.0], [100.0, 31.0]]), np.array([[1.0, 0.0], [1.3, 0.0]])),
                       obstacles=list(sc.obstacles), waypoint=np.asarray(sc.mission.waypoint, float))
    blocks = sc.for_vehicle(0)
    forces = {}
    for name, fn in LAWS.items():
        f, state = fn(inputs, None, dataclasses.replace(blocks, guidance=dataclasses.replace(blocks.guidance, law=name)))
        assert f.shape == (2,) and np.all(np.isfinite(f))
        forces[name] = f
    assert not np.allclose(forces["potentials"], forces["flocking"])
