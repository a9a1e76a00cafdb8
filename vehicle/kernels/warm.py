"""Warm-up of every compiled kernel: each numba dispatcher of this package is called once with the
argument types the run uses, so numba compiles (cold cache) or loads (warm cache) all of them here,
once, instead of in every vehicle process in the middle of a run.

Why it matters: a vehicle that meets an uncompiled kernel mid-run (peer prediction, say: a lone
agent hears nobody) compiles it there -- seconds of CPU per kernel, in every vehicle at once on a
fresh clone -- and can miss the world's ack deadline (``clock.ack_timeout_s``) and be declared dead.

:func:`run` drives two throw-away agents of a scenario (the second one hears the first, so peer
prediction runs) through the real call sites, then calls the kernels the vehicle tick does not use
(batch plant and guidance paths, potentials, the world's signed distances) directly with the types
their public wrappers pass. ``tests/test_kernels_warm.py`` checks that afterwards every dispatcher
here has a compiled signature, so a kernel added later without warm-up coverage fails it.
"""
from __future__ import annotations

import time

import numpy as np


def _agents(scenario) -> None:
    from vehicle.agent import VehicleAgent
    ids = list(scenario.ids)
    a = VehicleAgent(scenario, ids[0])
    a.start_tick(list(scenario.obstacles), ids)
    sent = a.advance()
    if len(ids) < 2:
        return
    b = VehicleAgent(scenario, ids[1])
    for _ in range(3):                      # deliveries land a sample or more after they are heard
        b.start_tick(list(scenario.obstacles), ids)
        for m in sorted(sent, key=lambda m: (m.sender, m.seq)):
            b.hear(m)
        b.advance()
        a.start_tick(list(scenario.obstacles), ids)
        sent = a.advance()


def _direct(scenario) -> None:
    """The kernels a vehicle tick does not reach, called through their public wrappers (or, for
    the ones no wrapper calls, with the wrappers' types: C-contiguous float64 arrays, floats)."""
    from vehicle import peers as vpeers
    from vehicle.dynamics import AUVParams, derivative
    from vehicle.guidance.conditioning import condition
    from vehicle.guidance.field import total_force, total_force_batch
    from vehicle.integrator import rk4_step
    from vehicle.kernels import guidance as kg
    from vehicle.kernels.obstacles import signed_distances

    plant = AUVParams()
    x = np.zeros(12)
    x[0] = 1.0
    u = np.zeros(5)
    derivative(x, u, plant)                                   # derivative_batch, deriv_into
    derivative(np.stack([x, x]), np.stack([u, u]), plant)

    class _F:                                                 # rk4_step's compiled-path marker
        plant_params = plant

        def __call__(self, xx, uu):                           # pragma: no cover - never called compiled
            return derivative(xx, uu, plant)

    f = _F()
    rk4_step(f, x, u, 0.1, 1)                                 # rk4
    rk4_step(f, np.stack([x, x]), u, 0.1, 1)                  # rk4_cols
    rk4_step(f, np.stack([x, x]), np.stack([u, u]), 0.1, 1)   # rk4_batch
    vpeers.cv_predict(np.zeros(4), np.eye(4), 1.0, 1.0, 0.01)  # a one-vehicle scenario hears nobody
    _currents(plant, f, x, u)

    params = scenario.guidance
    obstacles = list(scenario.obstacles)
    pos, vel, wp = np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([50.0, 0.0])
    peers = np.array([[10.0, 5.0]])
    total_force(pos, vel, wp, obstacles, peers, params)
    total_force_batch(np.stack([pos, pos]), np.stack([vel, vel]), wp, obstacles,
                      np.stack([peers, peers]), params)                 # total_force_many
    condition(np.array([1.0, 0.5]), 1.0, 0.0, 0.0, params)
    p = kg.params_array(params)
    ones = np.ones(2)
    kg.clamp_force_many(ones, ones, ones, np.zeros(2), p)
    kg.obstacle_potential(1.0, 1.0, 1.0, 1.0)
    kg.waypoint_potential(1.0, 1.0, 1.0)
    kg.vertex_potential(1.0, 1.0, 1.0)
    kg.lattice_potential(0.0, 0.0, peers, np.ones(1, dtype=np.bool_), p)
    if obstacles:
        signed_distances(obstacles, np.zeros((2, 2)))          # the world's clearance (world/model.py)
    from vehicle.guidance.laws import flocking as flk          # [guidance] law = "flocking" (issue 24)
    flk.accel_one(pos, vel, peers, peers, obstacles, wp, np.zeros(2), scenario.flocking, params.f)
    flk.accel_one(pos, vel, peers, peers, [], wp, np.zeros(2), scenario.flocking, params.f)
    flk.group_accel(np.stack([pos, peers[0]]), np.stack([vel, vel]), obstacles, wp, np.zeros(2),
                    scenario.flocking, params.f)                # the point-mass harness (2-D)


def _currents(plant, f, x, u) -> None:
    """The current kernels (issue 21): the plant in a field (every kind shares one signature) and
    the 14-state filter, so a scenario with a current compiles nothing mid-run either."""
    from comms.ocean.currents import FieldContext, OceanParams, build_field
    from vehicle.estimation import UKFParams
    from vehicle.estimation.current_ukf import CurrentSPUKF
    from vehicle.integrator import rk4_step

    field = build_field(OceanParams(current="uniform", speed_m_s=0.1),
                        FieldContext(0, (0.0, 1.0, 0.0, 1.0), (0.0, 1.0), 1.0))
    rk4_step(f, x, u, 0.1, 1, field=field, t=0.0)             # rk4_current, current_kernel.velocity
    field.velocity_compiled(np.zeros((1, 3)), 0.0)             # current_kernel.velocities
    for water in (False, True):
        ukf = CurrentSPUKF(UKFParams(), plant, x, dt=0.2, water_dvl=water)
        ukf.predict(u[:3])
        ukf.update(x.copy())


def run(scenario=None) -> float:
    """Warm every kernel (see the module docstring); returns the seconds it took. ``scenario``
    defaults to the built-in ``sim1`` (four vehicles, obstacles)."""
    t0 = time.monotonic()
    if scenario is None:
        from config.scenario import builtin_scenario, load_scenario
        scenario = load_scenario(builtin_scenario("sim1"))
    _agents(scenario)
    _direct(scenario)
    return time.monotonic() - t0
