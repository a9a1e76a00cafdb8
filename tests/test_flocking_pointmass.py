"""Olfati-Saber flocking on point-mass double integrators: the paper's own setting (sec. VIII:
d = 7, r = 1.2 d, eps = 0.1, a = b = 5, h = 0.2 / 0.9), a test of the law alone, through the same
compiled kernel the fleet's vehicles call (issue 24).

Fast: a small group converges to a quasi alpha-lattice, and the oracle agrees along the way.
Slow (the paper's sizes): 150 agents in 2-D and 50 in 3-D form one flock with a small deviation
energy; 50 agents without the gamma term fragment; 150 agents split around the six circles and
rejoin behind them. The reproduction's initial conditions (AIMSLab-IIITAllahabad/alpha-lattice-
flocking) are drawn here with numpy's default_rng, as it does; docs/guidance.md compares numbers.
"""
from __future__ import annotations

import numpy as np
import pytest

from comms.obstacles import Circle
from vehicle import kernels
from vehicle.guidance.laws import pointmass as pm
from vehicle.guidance.laws.flocking_params import FlockingParams

pytestmark = pytest.mark.unit

D = 7.0
R = 1.2 * D


def _flock2d(n, seed=0, scale=30.0):
    g = np.random.default_rng(seed)
    return g.normal(scale=scale, size=(n, 2)), g.uniform(-2.0, -1.0, size=(n, 2))


def test_small_group_forms_a_quasi_lattice_and_the_oracle_agrees():
    g = np.random.default_rng(0)
    q0, p0 = g.normal(scale=8.0, size=(12, 2)), g.uniform(-2.0, 2.0, size=(12, 2))
    params = FlockingParams.paper()
    target = pm.moving_target([0.0, 0.0], [5.0, 0.0])
    run = pm.simulate(q0, p0, params, D, steps=200, dt=0.03, target=target, every=50)
    d = run.diagnostics
    assert d.components[-1] == 1 and d.connectivity[-1] == 1.0     # one connected flock
    assert d.energy[-1] < 0.01 < d.energy[0]                        # quasi alpha-lattice: |q_ij| ~ d
    assert np.allclose(run.p.mean(axis=0), [5.0, 0.0], atol=1.0)    # moves with the gamma-agent
    assert d.mismatch[-1] < 0.1 * d.mismatch[0]                     # velocity consensus
    prev = kernels.set_backend("numpy")
    try:
        ref = pm.simulate(q0, p0, params, D, steps=40, dt=0.03, target=target, every=40)
    finally:
        kernels.set_backend(prev)
    compiled = pm.simulate(q0, p0, params, D, steps=40, dt=0.03, target=target, every=40)
    assert np.max(np.abs(ref.q - compiled.q)) < 1e-9


@pytest.mark.slow
def test_150_agents_in_2d_flock():
    q0, p0 = _flock2d(150)
    run = pm.simulate(q0, p0, FlockingParams.paper(), D, steps=400, dt=0.03,
                      target=pm.moving_target([0.0, 0.0], [5.0, 0.0]), every=100)
    d = run.diagnostics
    assert d.components[0] > 1 and d.components[-1] == 1
    assert d.connectivity[-1] == 1.0
    # quasi lattice: E~ 0.126 at the start, 0.029 at 12 s (the reproduction, same start: 0.028)
    assert d.energy[-1] < 0.05 and d.energy[-1] < 0.5 * d.energy[0]
    assert d.mismatch[-1] < 0.01 * d.mismatch.max()        # velocity consensus after the gathering


@pytest.mark.slow
def test_50_agents_in_3d_flock():
    g = np.random.default_rng(1)
    q0, p0 = g.normal(scale=15.0, size=(50, 3)), g.uniform(-0.5, 0.5, size=(50, 3))
    run = pm.simulate(q0, p0, FlockingParams.paper(), D, steps=400, dt=0.03,
                      target=pm.moving_target([0.0, 0.0, 0.0], [3.0, 2.0, 1.0]), every=100)
    d = run.diagnostics
    assert d.components[-1] == 1 and d.connectivity[-1] == 1.0
    assert d.energy[-1] < 0.01


@pytest.mark.slow
def test_without_gamma_the_group_fragments():
    g = np.random.default_rng(3)
    q0, p0 = g.uniform(0.0, 90.0, (50, 2)), g.uniform(-1.0, 1.0, (50, 2))
    run = pm.simulate(q0, p0, FlockingParams.paper(), D, steps=400, dt=0.03, target=None, every=100)
    d = run.diagnostics
    assert d.components[-1] >= 3 and d.connectivity[-1] < 0.95
    # each fragment is still a quasi lattice: fragmentation, not disorder
    assert d.energy[-1] < 0.01
    # with the gamma term the same start ends in one flock
    with_gamma = pm.simulate(q0, p0, FlockingParams.paper(), D, steps=400, dt=0.03,
                             target=pm.moving_target([45.0, 45.0], [0.0, 0.0]), every=400)
    assert with_gamma.diagnostics.components[-1] == 1


@pytest.mark.slow
def test_150_agents_split_around_the_six_circles_and_rejoin():
    g = np.random.default_rng(7)
    q0 = g.uniform(-40.0, 40.0, size=(150, 2))
    p0 = np.zeros_like(q0)
    obstacles = [Circle(center=c, radius=r) for c, r in pm.PAPER_CIRCLES]
    params = FlockingParams.paper(c1_gamma=2.0, c2_gamma=2.0 * np.sqrt(2.0))
    run = pm.simulate(q0, p0, params, D, steps=2100, dt=0.02, obstacles=obstacles,
                      target=pm.moving_target([-40.0, 30.0], [5.0, 0.0]), every=25)
    d = run.diagnostics
    passing = (d.t > 14.0) & (d.t < 32.0)                  # the flock's front crosses x = 90-165
    assert d.components[passing].max() >= 2                # it splits round the circles
    idx = np.flatnonzero(passing)
    split = int(idx[np.argmax(d.components[idx] >= 2)])   # the first split while passing
    assert d.components[split:].min() == 1                 # and rejoins behind them (at times)
    assert d.largest[-1] >= 0.9                            # at the end one flock holds >= 90 %
    assert run.min_clearance > 0.0                         # no agent inside a circle
    assert np.median(run.q[:, 0]) > 165.0                  # the flock is past the field
