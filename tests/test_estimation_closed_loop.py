"""Closed-loop evidence for the SP-UKF (fixed seed): plant + process noise + Gauss-Markov measurement
noise + autopilot fed by the estimate, T = 0.2 s, plant RK4 at 0.1 s, zig-zag headings at 1.5 m/s and
10 m depth. One simulated run (module fixture) carries every assertion:

- [20, 600) s: accuracy against the raw sensors and NEES consistency of the (x, y) estimate;
- [620, 680) s: forced USBL blackout (x, y NaN); recovery judged over the following 60 s;
- 760 s: a 50 m USBL jump for 5 samples; a shadow filter fed the clean samples measures how far the
  jump moved the estimate, and an ungated copy shows how far it would have moved it.

NEES criterion (per step, 2 dof, single run): at least 90 % of the steps inside the two-sided 95 %
band [chi2.ppf(0.025, 2), chi2.ppf(0.975, 2)] (95 % expected for a consistent filter), and the mean
NEES in [1, 3] (2 expected): neither over-confident nor grossly over-conservative.
"""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from config.seeding import rng
from vehicle.control import Command, ControllerGains, ControllerState, autopilot
from vehicle.dynamics import AUVParams, derivative
from vehicle.estimation import SPUKF, UKFParams
from vehicle.estimation.sigma import wrap_angle
from vehicle.integrator import rk4_step
from vehicle.noise import GaussMarkovBank, MeasurementNoiseParams, ProcessNoise, ProcessNoiseParams, inject
from vehicle.sensors import measure
from vehicle.state import PSI, U, X, Y, Z

# the closed-loop mission (one 6-9 s run behind every assertion) is slow; tests/test_ukf.py keeps the
# filter's unit checks in the fast tier
pytestmark = pytest.mark.slow

SEED = 11
T = 0.2
PLANT_DT = 0.1
DURATION = 800.0
STATS = (20.0, 600.0)
BLACKOUT = (620.0, 680.0)
RECOVERY = 60.0
JUMP = (760.0, 761.0)              # 5 samples
JUMP_VEC = np.array([30.0, 40.0])  # 50 m
SHADOW_END = 780.0
SPEED, DEPTH, ZIGZAG = 1.5, 10.0, np.deg2rad(40.0)


def _heading_command(t: float) -> float:
    return ZIGZAG if int(t // 60.0) % 2 == 0 else -ZIGZAG


def simulate(seed: int = SEED) -> dict:
    plant, gains = AUVParams(), ControllerGains()
    f = lambda x, u: derivative(x, u, plant)
    substeps = int(round(T / PLANT_DT))
    x = np.zeros(12)
    x[U], x[Z] = SPEED, DEPTH
    bank = GaussMarkovBank(MeasurementNoiseParams(), rng(seed, "vehicle", 0, "measurement"), T)
    bank.force_fault(["x", "y"], *BLACKOUT)
    proc = ProcessNoise(ProcessNoiseParams(), rng(seed, "vehicle", 0, "process"), T)
    params = UKFParams()
    x0 = x + rng(seed, "vehicle", 0, "x0").multivariate_normal(np.zeros(12), params.matrix("P0"))
    ukf = SPUKF(params, plant, x0, dt=T)
    ctrl = ControllerState()
    n = int(round(DURATION / T))
    out = {k: np.empty((n, 12)) for k in ("x", "xh", "y", "Pd")}
    out["Pxy"] = np.empty((n, 2, 2))
    out["gated"] = np.zeros((n, 12), dtype=bool)
    out["t"] = T * np.arange(1, n + 1)
    shadow = ungated = None
    shadow_dev, ungated_dev = [], []
    for k in range(n):
        t_next = (k + 1) * T
        cmd = Command(udot_c=0.0, u_c=SPEED, r_c=0.0, psi_c=_heading_command(k * T))
        u_act, ctrl = autopilot(ukf.x, cmd, DEPTH, ctrl, gains, plant)          # fed by the estimate
        x = inject(rk4_step(f, x, u_act, T, substeps), proc.sample(), T)
        y = measure(x, bank.sample(t_next))
        y_clean = y.copy()
        if JUMP[0] <= t_next < JUMP[1]:
            y[[X, Y]] += JUMP_VEC
        if shadow is None and t_next >= JUMP[0]:
            shadow = copy.deepcopy(ukf)
            ungated = copy.deepcopy(ukf)
            ungated.params = dataclasses.replace(ukf.params, gate_sigma=1e6)
        ukf.predict(u_act)
        rep = ukf.update(y)
        if shadow is not None and t_next < SHADOW_END:
            shadow.predict(u_act)
            shadow.update(y_clean)
            ungated.predict(u_act)
            ungated.update(y)
            shadow_dev.append(np.hypot(*(ukf.x[[X, Y]] - shadow.x[[X, Y]])))
            ungated_dev.append(np.hypot(*(ungated.x[[X, Y]] - shadow.x[[X, Y]])))
        out["x"][k], out["xh"][k], out["y"][k] = x, ukf.x, y
        out["Pd"][k], out["Pxy"][k], out["gated"][k] = np.diag(ukf.P), ukf.P[6:8, 6:8], rep.gated
    out["shadow_dev"], out["ungated_dev"] = np.array(shadow_dev), np.array(ungated_dev)
    out["ukf"] = ukf
    return out


def _window(run: dict, a: float, b: float) -> np.ndarray:
    return (run["t"] >= a - 1e-9) & (run["t"] < b - 1e-9)


def _rms(e: np.ndarray) -> float:
    e = np.asarray(e)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=-1)) if e.ndim > 1 else np.mean(e ** 2)))


def _pos_err(run: dict) -> np.ndarray:
    return np.hypot(*(run["xh"][:, [X, Y]] - run["x"][:, [X, Y]]).T)


@pytest.fixture(scope="module")
def run() -> dict:
    return simulate()


def compute_figures(run: dict) -> dict:
    """The measured numbers (printed with ``pytest -s``, quoted in docs/estimation.md)."""
    w = _window(run, *STATS)
    x, xh, y = run["x"][w], run["xh"][w], run["y"][w]
    raw_pos = (y[:, [X, Y]] - x[:, [X, Y]])
    ok_pos = np.all(np.isfinite(raw_pos), axis=1)
    raw_psi = wrap_angle(y[:, PSI] - x[:, PSI])
    raw_u = y[:, U] - x[:, U]
    e = xh[:, [X, Y]] - x[:, [X, Y]]
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(run["Pxy"][w]), e)
    lo, hi = chi2.ppf(0.025, 2), chi2.ppf(0.975, 2)
    fig = {
        "pos_est": _rms(e), "pos_raw": _rms(raw_pos[ok_pos]),
        "psi_est": _rms(wrap_angle(xh[:, PSI] - x[:, PSI])), "psi_raw": _rms(raw_psi[np.isfinite(raw_psi)]),
        "u_est": _rms(xh[:, U] - x[:, U]), "u_raw": _rms(raw_u[np.isfinite(raw_u)]),
        "nees_mean": float(nees.mean()), "nees_band": float(np.mean((nees >= lo) & (nees <= hi))),
        "nees_le95": float(np.mean(nees <= chi2.ppf(0.95, 2))),
        "speed_mean": float(x[:, U].mean()), "depth_rms": _rms(x[:, Z] - DEPTH),
    }
    perr = _pos_err(run)
    pre = _rms(perr[_window(run, BLACKOUT[0] - 60.0, BLACKOUT[0])])
    fig["pre_blackout"] = pre
    fig["blackout_end_err"] = float(perr[_window(run, BLACKOUT[1] - 1.0, BLACKOUT[1])].max())
    after = _window(run, BLACKOUT[1], BLACKOUT[1] + RECOVERY)
    moving = np.sqrt(np.convolve(perr[after] ** 2, np.ones(50) / 50, mode="valid"))   # 10 s moving RMS
    below = np.flatnonzero(moving < 2.0 * pre)
    fig["recovery_s"] = float((below[0] + 50) * T) if below.size else np.inf
    fig["post_blackout_last20"] = _rms(perr[_window(run, BLACKOUT[1] + RECOVERY - 20.0, BLACKOUT[1] + RECOVERY)])
    fig["jump_shift"] = float(run["shadow_dev"].max())
    fig["jump_shift_ungated"] = float(run["ungated_dev"].max())
    return fig


@pytest.fixture(scope="module")
def figures(run) -> dict:
    fig = compute_figures(run)
    print("\nclosed-loop figures:", {k: round(v, 4) for k, v in fig.items()})
    return fig


def test_the_run_is_the_claimed_mission(figures, run):
    assert 1.3 < figures["speed_mean"] < 1.7 and figures["depth_rms"] < 1.0
    psi = run["x"][:, PSI]
    assert psi.max() > np.deg2rad(30) and psi.min() < np.deg2rad(-30)          # it zig-zags
    assert np.all(np.isfinite(run["xh"])) and np.all(np.isfinite(run["Pd"]))


def test_position_estimate_beats_the_usbl_threefold(figures):
    assert figures["pos_est"] <= figures["pos_raw"] / 3.0


def test_heading_and_surge_estimates_beat_the_raw_sensors(figures):
    assert figures["psi_est"] < figures["psi_raw"]
    assert figures["u_est"] < figures["u_raw"]


def test_position_nees_is_consistent(figures):
    assert figures["nees_band"] >= 0.90
    assert 1.0 <= figures["nees_mean"] <= 3.0


def test_usbl_blackout_grows_the_variance_and_recovers(run, figures):
    w = _window(run, *BLACKOUT)
    trace = run["Pd"][w][:, X] + run["Pd"][w][:, Y]
    assert np.all(np.isnan(run["y"][w][:, [X, Y]]))
    assert np.all(np.diff(trace[::25]) > 0)                   # grows over every 5 s of the blackout
    assert trace[-1] > 3.0 * trace[0]                          # measured: 0.090 -> 0.379 m^2
    assert np.all(np.isfinite(run["xh"][w]))
    assert figures["recovery_s"] <= RECOVERY
    assert figures["post_blackout_last20"] <= 2.0 * figures["pre_blackout"]


def test_usbl_jump_is_gated_and_barely_moves_the_estimate(run, figures):
    w = _window(run, *JUMP)
    assert w.sum() == 5 and np.all(run["gated"][w][:, [X, Y]])
    assert figures["jump_shift"] <= 2.0
    assert figures["jump_shift_ungated"] > 2.0                 # without the gate it would have
