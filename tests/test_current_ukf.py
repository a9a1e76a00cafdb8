"""The SP-UKF with the current as added states (issue 21), closed loop, fixed seed.

One run per DVL mode (module fixtures): the NPS AUV II plant in a uniform 0.3 m/s current flowing
east (across the mean course north), with process noise and the Gauss-Markov sensor bank, the
autopilot fed by the estimate's water-relative velocity, zig-zag headings +-40 deg every 60 s at
1.5 m/s. The estimate starts at zero current (sigma 0.5 m/s).

- convergence: from 120 s on, the current estimate's error stays below 0.05 m/s (the issue's bar);
- consistency: the (x, y) position NEES as in tests/test_estimation_closed_loop.py (>= 90 % of the
  steps in the two-sided 95 % band of chi2(2), mean in [1, 3]) and the current's own NEES mean in
  [0.5, 4] over [120, 300) s (one run: its samples are strongly correlated);
- the 12-state filter in the same water (no current states) is worse by far: the claim above is the
  added states' doing, not the sensors'.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from comms.ocean.currents import FieldContext, OceanParams, build_field
from config.seeding import rng
from vehicle.control import Command, ControllerGains, ControllerState, autopilot
from vehicle.dynamics import AUVParams, body_from_inertial
from vehicle.estimation import SPUKF, UKFParams
from vehicle.estimation.current_ukf import CurrentSPUKF
from vehicle.integrator import rk4_step
from vehicle.noise import GaussMarkovBank, MeasurementNoiseParams, ProcessNoise, ProcessNoiseParams
from vehicle.sensors import measure
from vehicle.state import U, X, Y, Z

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SEED, T, SUB = 21, 0.2, 2
DURATION, SETTLE = 300.0, 120.0
SPEED, DEPTH, ZIGZAG = 1.5, 10.0, math.radians(40.0)
V_C = 0.3
CTX = FieldContext(seed=SEED, area=(-100.0, 700.0, -200.0, 300.0), depth_range=(0.0, 20.0), t_max_s=DURATION)


def simulate(water_dvl: bool, current_states: bool = True) -> dict:
    plant, gains, params = AUVParams(), ControllerGains(), UKFParams()
    field = build_field(OceanParams(current="uniform", speed_m_s=V_C, direction_deg=90.0), CTX)
    truth_c = field.velocity(np.zeros(3), 0.0)
    x = np.zeros(12)
    x[U], x[Z] = SPEED, DEPTH
    x[0:3] += body_from_inertial(x, truth_c)
    bank = GaussMarkovBank(MeasurementNoiseParams(), rng(SEED, "vehicle", 0, "measurement"), T)
    proc = ProcessNoise(ProcessNoiseParams(), rng(SEED, "vehicle", 0, "process"), T)
    ukf = CurrentSPUKF(params, plant, x, dt=T, water_dvl=water_dvl) if current_states else SPUKF(params, plant, x, dt=T)
    ctrl = ControllerState()
    n = int(round(DURATION / T))
    out = {"t": T * np.arange(1, n + 1), "c_err": np.empty((n, 2)), "Pc": np.empty((n, 2, 2)),
           "e_xy": np.empty((n, 2)), "Pxy": np.empty((n, 2, 2))}
    for k in range(n):
        t = k * T
        cmd = Command(udot_c=0.0, u_c=SPEED, r_c=0.0, psi_c=ZIGZAG if int(t // 60.0) % 2 == 0 else -ZIGZAG)
        xr = np.array(ukf.x)
        if current_states:
            c3 = np.array([*ukf.current, 0.0])
            xr[0:3] -= body_from_inertial(xr, c3)
        u_act, ctrl = autopilot(xr, cmd, DEPTH, ctrl, gains, plant)
        x = proc.apply(rk4_step(plant.rhs, x, u_act, T, SUB, field=field, t=t))
        xs = x.copy()
        if water_dvl:
            xs[0:3] -= body_from_inertial(x, truth_c)
        y = measure(xs, bank.sample(t + T))
        ukf.predict(u_act)
        ukf.update(y)
        out["e_xy"][k] = ukf.x[[X, Y]] - x[[X, Y]]
        out["Pxy"][k] = ukf.P[6:8, 6:8]
        if current_states:
            out["c_err"][k] = ukf.current - truth_c[0:2]
            out["Pc"][k] = ukf.Pa[12:14, 12:14]
    return out


@pytest.fixture(scope="module", params=["bottom", "water"])
def run(request) -> dict:
    return simulate(water_dvl=request.param == "water")


def figures(run: dict) -> dict:
    w = run["t"] >= SETTLE - 1e-9
    err = np.hypot(*run["c_err"].T)
    e, P = run["e_xy"][w], run["Pxy"][w]
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(P), e)
    ec = run["c_err"][w]
    nees_c = np.einsum("ki,kij,kj->k", ec, np.linalg.inv(run["Pc"][w]), ec)
    lo, hi = chi2.ppf(0.025, 2), chi2.ppf(0.975, 2)
    first = run["t"][np.flatnonzero(err < 0.05)[0]] if np.any(err < 0.05) else math.inf
    return {"c_err_max_after": float(err[w].max()), "c_err_at_60": float(err[int(60 / T) - 1]),
            "first_below": float(first), "nees_band": float(np.mean((nees >= lo) & (nees <= hi))),
            "nees_mean": float(nees.mean()), "nees_c_mean": float(nees_c.mean())}


def test_current_estimate_converges(run):
    fig = figures(run)
    print(fig)
    assert fig["c_err_max_after"] < 0.05


def test_estimate_stays_consistent(run):
    fig = figures(run)
    assert fig["nees_band"] >= 0.90
    assert 1.0 <= fig["nees_mean"] <= 3.0
    assert 0.5 <= fig["nees_c_mean"] <= 4.0


def test_twelve_state_filter_is_worse_in_a_current():
    base = simulate(water_dvl=True, current_states=False)
    ours = simulate(water_dvl=True)
    w = base["t"] >= SETTLE - 1e-9
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e[w] ** 2, axis=1))))  # noqa: E731
    assert rms(base["e_xy"]) > 2.0 * rms(ours["e_xy"])
