"""Measurement-noise bank (eqs. 63-75), process noise (eqs. 79-80), PSD repair and the sensor model."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from config.seeding import rng
from vehicle.estimation.psd import ensure_pd, nearest_psd, nearest_psd_keep_diagonal, symmetrize
from vehicle.noise import (FAULT, NOMINAL, GaussMarkovBank, MeasurementNoiseParams, ProcessNoise,
                           ProcessNoiseParams, inject, mix, rate_limit, simulate_noise)
from vehicle.noise.process import simulate_process_noise
from vehicle.sensors import measure
from vehicle.state import PSI, STATE_NAMES, X, Y

T = 0.2
IDENTITY_MIX = tuple(tuple(float(i == j) for j in range(12)) for i in range(12))


@pytest.fixture(scope="module")
def params() -> MeasurementNoiseParams:
    return MeasurementNoiseParams()


# ---------------------------------------------------------------- parameters from the data file
def test_packaged_data_has_the_chapter_numbers(params):
    mu, sigma, rate = (np.asarray(a) for a in (params.mu, params.sigma, params.rate))
    assert mu.shape == sigma.shape == rate.shape == (12, 5)
    assert sigma[X, 0] == 1.0 and rate[X, 0] == 0.012 and mu[X, 3] == 3.85        # eq. 69
    assert sigma[3, 0] == pytest.approx(np.pi / 85) and rate[3, 0] == pytest.approx(np.pi / 227.608)  # eq. 67
    assert rate[PSI, 3] == pytest.approx(np.pi / 10) and sigma[PSI, 1] == pytest.approx(np.pi / 176)  # eq. 73
    assert mu[0, 1] == 0.09 and mu[0, 2] == -0.09 and sigma[8, 1] == 0.1208                   # eqs. 65, 71
    Tm = np.asarray(params.transition)
    assert Tm.shape == (12, 6, 6)
    np.testing.assert_allclose(Tm.sum(axis=2), 1.0, atol=1e-15)                          # renormalized
    assert Tm[X, 0, 0] == pytest.approx(0.4809, abs=2e-4) and Tm[0, 5, 5] == pytest.approx(0.1081, abs=2e-4)
    S = np.asarray(params.S_y)
    assert S.shape == (12, 12) and not np.allclose(S, S.T)                               # as printed
    assert S[6, 7] == 3e-4 and S[8, 6] == 4e-6 and S[9, 8] == 1.0 and S[9, 9] == 0.0     # eq. 75 rows 7, 9, 10
    assert MeasurementNoiseParams.default() == params


def test_params_rebuilt_from_their_own_fields_are_equal(params):
    again = MeasurementNoiseParams(**{f.name: getattr(params, f.name) for f in dataclasses.fields(params)})
    assert again == params                                            # renormalization is idempotent
    assert ProcessNoiseParams(**dataclasses.asdict(ProcessNoiseParams())) == ProcessNoiseParams()


def test_fault_entries_and_bad_rows_are_validated(params):
    six = [list(r) + [float("nan")] for r in params.mu]
    assert MeasurementNoiseParams(mu=six).mu == params.mu            # chapter form with a NaN fault entry
    with pytest.raises(ValueError):
        MeasurementNoiseParams(mu=[list(r) + [0.0] for r in params.mu])
    bad = np.asarray(params.transition).copy()
    bad[0, 0, 0] += 0.01
    with pytest.raises(ValueError):
        MeasurementNoiseParams(transition=bad.tolist())
    with pytest.raises(ValueError):
        MeasurementNoiseParams(rate_limit="per_fortnight")


def test_from_toml_reads_the_same_format(tmp_path, params):
    from vehicle.noise.measurement import _data_text
    text = _data_text().replace("sigma = [1.0, 1.5, 1.5, 4.0, 4.0, nan]", "sigma = [2.0, 1.5, 1.5, 4.0, 4.0, nan]")
    path = tmp_path / "noise.toml"
    path.write_text(text)
    p = MeasurementNoiseParams.from_toml(path)
    assert p.sigma[X][0] == 2.0 and p.sigma[Y][0] == 2.0 and p.sigma[0] == params.sigma[0]


# ---------------------------------------------------------------- rate limiter, eq. 64
def test_rate_limit_moves_at_most_the_bound_towards_the_proposal():
    prev = np.array([0.0, 0.0, 1.0, 1.0])
    prop = np.array([5.0, 0.05, -3.0, 1.0])
    out = rate_limit(prev, prop, np.full(4, 0.1))
    np.testing.assert_allclose(out, [0.1, 0.05, 0.9, 1.0])


def test_step_bound_is_a_per_second_rate(params):
    np.testing.assert_allclose(params.step_bound(T), np.asarray(params.rate) * T)
    np.testing.assert_allclose(params.step_bound(0.05), np.asarray(params.rate) * 0.05)
    per_step = dataclasses.replace(params, rate_limit="per_step")
    np.testing.assert_allclose(per_step.step_bound(T), np.asarray(params.rate))


def test_output_increments_within_a_state_respect_the_rate_limit(params):
    p = dataclasses.replace(params, S_y=IDENTITY_MIX)
    bank = GaussMarkovBank(p, rng(3, "rate"), T)
    bound = p.step_bound(T)
    prev_n, prev_m = bank.sample(), bank.modes.copy()
    worst = 0.0
    for _ in range(3000):
        n, m = bank.sample(), bank.modes.copy()
        same = (m == prev_m) & (m != FAULT)
        ch = np.flatnonzero(same)
        excess = np.abs(n[ch] - prev_n[ch]) - bound[ch, m[ch]]
        worst = max(worst, float(excess.max(initial=-1.0)))
        prev_n, prev_m = n, m
    assert worst <= 1e-12
    # and the limiter is active: the nominal USBL generator barely moves (sigma 1 m, 2.4 mm per sample)
    assert bound[X, NOMINAL] == pytest.approx(0.0024)


# ---------------------------------------------------------------- Markov chains
def test_switching_statistics_match_the_transition_matrices(params):
    bank = GaussMarkovBank(params, rng(5, "markov"), T)
    n = 20000
    modes = np.empty((n, 12), dtype=int)
    for k in range(n):
        bank.sample()
        modes[k] = bank.modes
    Tm = np.asarray(params.transition)
    for c in (0, 3, X, 8, PSI):                                   # one channel of each sensor
        counts = np.zeros((6, 6))
        np.add.at(counts, (modes[:-1, c], modes[1:, c]), 1)
        emp = counts / counts.sum(axis=1, keepdims=True)
        visits = counts.sum(axis=1)
        for i in np.flatnonzero(visits > 1500):
            np.testing.assert_allclose(emp[i], Tm[c, i], atol=4.0 / np.sqrt(visits[i]))
        occupancy = np.bincount(modes[:, c], minlength=6) / n
        np.testing.assert_allclose(occupancy, params.stationary_mode_probabilities()[c], atol=0.015)


def test_fault_state_outputs_nan_and_faults_are_short(params):
    bank = GaussMarkovBank(params, rng(6, "fault"), T)
    nan_mode = []
    runs = []
    run = 0
    for _ in range(20000):
        y = bank.sample()
        nan_mode.append(np.array_equal(np.isnan(y), bank.modes == FAULT))
        f = bank.modes[X] == FAULT
        if f:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    assert all(nan_mode)
    assert len(runs) > 50
    assert max(runs) <= 4


def _fault_runs(params, channel: int, n: int, seed: int) -> list[int]:
    bank = GaussMarkovBank(params, rng(seed, "fault-runs"), T)
    runs, run = [], 0
    for _ in range(n):
        bank.sample()
        if bank.modes[channel] == FAULT:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    return runs


def test_fault_runs_last_as_long_as_the_fault_persistence_says(params):
    """A fault run's length is geometric in the FAULT row's self-transition t_ff (x: 0.0306):
    mean 1/(1 - t_ff), sd sqrt(t_ff)/(1 - t_ff). How often the chain enters FAULT does not change
    a run's length (Markov), so the NOMINAL row of x is given a 0.4 entry into FAULT (renormalized)
    to see thousands of runs in 20000 samples; the FAULT row is the packaged one. Tolerance: 4
    standard errors of the mean (a false alarm ~6e-5), which refuses t_ff = 0 and t_ff = 0.06."""
    Tm = np.array(params.transition)
    t_ff = Tm[X, FAULT, FAULT]
    row = Tm[X, NOMINAL] * (0.6 / (1.0 - Tm[X, NOMINAL, FAULT]))
    row[FAULT] = 0.4
    Tm[X, NOMINAL] = row
    boosted = dataclasses.replace(params, transition=tuple(tuple(tuple(r) for r in m) for m in Tm))
    assert boosted.transition[X][FAULT][FAULT] == pytest.approx(t_ff, abs=1e-12)
    runs = _fault_runs(boosted, X, 20000, seed=6)
    n = len(runs)
    assert n > 2000
    mean, sd = 1.0 / (1.0 - t_ff), np.sqrt(t_ff) / (1.0 - t_ff)
    tol = 4.0 * sd / np.sqrt(n)
    assert abs(np.mean(runs) - mean) <= tol, (np.mean(runs), mean, tol)
    for wrong in (0.0, 2 * t_ff):                  # the tolerance tells these persistences apart
        assert abs(1.0 / (1.0 - wrong) - mean) > 2 * tol


def test_first_sample_is_in_the_initial_state(params):
    bank = GaussMarkovBank(params, rng(1, "init"), T)
    y = bank.sample()
    assert np.all(bank.modes == NOMINAL) and np.all(np.isfinite(y))


def test_bank_and_vectorized_simulation_are_the_same_model(params):
    bank = GaussMarkovBank(params, rng(9, "same"), T)
    a = np.array([bank.sample() for _ in range(400)])
    b = simulate_noise(params, rng(9, "same"), T, 400, 1)[:, 0]
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=0, atol=1e-15)


def test_stationary_noise_is_unbiased_with_the_expected_spread(params):
    y = simulate_noise(params, rng(2, "stats"), T, 3000, 32)[500:]
    mean = np.nanmean(y, axis=(0, 1))
    std = np.nanstd(y, axis=(0, 1))
    assert np.all(np.abs(mean) < 0.1 * std)                      # symmetric +-states: no bias
    # a mixture dominated by the state means: USBL between the nominal sigma (1 m) and the unreliable one
    assert 1.3 < std[X] < 2.2 and 1.3 < std[Y] < 2.2
    assert 0.07 < std[0] < 0.12 and 0.02 < std[PSI] < 0.04


# ---------------------------------------------------------------- forced faults (sensor storms)
def test_forced_fault_window_nans_exactly_the_chosen_channels(params):
    ref = GaussMarkovBank(params, rng(4, "storm"), T)
    bank = GaussMarkovBank(params, rng(4, "storm"), T)
    bank.force_fault(["x", "y"], 10.0, 20.0)                      # (channels, t_start, t_end)
    bank.force_fault([PSI], t_start=30.0, t_end=31.0)
    for k in range(200):
        t = k * T
        a, b = ref.sample(), bank.sample()
        inside = 10.0 <= t < 20.0
        assert np.isnan(b[X]) == (inside or np.isnan(a[X]))
        assert np.isnan(b[Y]) == (inside or np.isnan(a[Y]))
        if inside:
            assert bank.modes[X] == FAULT and bank.modes[Y] == FAULT
        if 30.0 <= t < 31.0:
            assert np.isnan(b[PSI])
        keep = np.isfinite(b)
        # the stream underneath is untouched; only the mixing input of the faulted channels is 0
        assert np.all(np.abs(b[keep] - a[keep]) <= 5e-3)


def test_force_fault_until_form_and_explicit_time(params):
    bank = GaussMarkovBank(params, rng(4, "until"), T)
    bank.force_fault(["z"], 5.0)                                   # (channels, until_t): from now
    assert np.isnan(bank.sample(0.0)[8]) and np.isnan(bank.sample(4.8)[8])
    y = bank.sample(5.0)
    assert np.isnan(y[8]) == (bank.modes[8] == FAULT)
    with pytest.raises(ValueError):
        bank.force_fault(["nope"], 1.0)
    with pytest.raises(ValueError):
        bank.force_fault([0], 5.0, 4.0)
    with pytest.raises(TypeError):
        bank.force_fault([0], 1.0, 2.0, 3.0)


# ---------------------------------------------------------------- mixing, eq. 75
def test_mixing_keeps_faulted_channels_nan_and_uses_s_y_as_printed(params):
    S = np.asarray(params.S_y)
    n = rng(0, "mix").standard_normal(12)
    np.testing.assert_allclose(mix(S, n), S @ n)
    n[[X, 4]] = np.nan
    out = mix(S, n)
    assert np.isnan(out[X]) and np.isnan(out[4]) and np.sum(np.isnan(out)) == 2
    n0 = np.where(np.isnan(n), 0.0, n)
    np.testing.assert_allclose(out[np.isfinite(out)], (S @ n0)[np.isfinite(out)])
    # as printed, row 10 (phi) takes the depth noise: y_phi = n_z + small terms
    e = np.zeros(12)
    e[8] = 1.0
    assert mix(S, e)[9] == 1.0


# ---------------------------------------------------------------- PSD repair and process noise
def test_printed_process_covariance_needs_repair_and_gets_it():
    p = ProcessNoiseParams()
    printed = np.asarray(p.covariance)
    assert printed[4, 2] == 0.03 and printed[2, 4] == 0.003                 # not symmetric
    assert np.linalg.eigvalsh(symmetrize(printed)).min() < -0.005            # not PSD when symmetrized
    C = p.repaired_covariance()
    np.testing.assert_allclose(C, C.T)
    assert np.linalg.eigvalsh(C).min() >= -1e-12
    np.testing.assert_allclose(np.diag(C), np.diag(printed), rtol=1e-9)     # variances kept
    clipped = ProcessNoiseParams(repair="clip").repaired_covariance()
    assert np.linalg.eigvalsh(clipped).min() >= -1e-12
    # clipping is the Frobenius-nearest PSD matrix, but inflates the yaw-rate variance ~5x
    assert np.linalg.norm(clipped - symmetrize(printed)) <= np.linalg.norm(C - symmetrize(printed))
    assert clipped[5, 5] > 4 * printed[5, 5]


def test_nearest_psd_keep_diagonal_on_random_indefinite_matrices():
    g = rng(0, "psd")
    for _ in range(20):
        A = g.standard_normal((6, 6))
        A = A @ A.T + np.diag(g.uniform(0.1, 2, 6))
        A[0, 3] = A[3, 0] = 3 * np.sqrt(A[0, 0] * A[3, 3])                   # impossible correlation
        assert np.linalg.eigvalsh(A).min() < 0
        B = nearest_psd_keep_diagonal(A)
        assert np.linalg.eigvalsh(B).min() >= -1e-10
        np.testing.assert_allclose(np.diag(B), np.diag(A), rtol=1e-9)
        C = nearest_psd(A)
        assert np.linalg.eigvalsh(C).min() >= -1e-12
        P, repaired = ensure_pd(A)
        assert repaired and np.all(np.isfinite(P))
        np.linalg.cholesky(P)


def test_process_noise_is_unbiased_and_rate_limited():
    pp = ProcessNoiseParams()
    proc = ProcessNoise(pp, rng(1, "proc"), T)
    w = np.array([proc.sample() for _ in range(4000)])
    steps = np.abs(np.diff(w, axis=0))
    assert np.all(steps <= pp.scale * np.asarray(pp.rate_limits) * T + 1e-12)   # eq. 80 per second
    W = simulate_process_noise(pp, rng(2, "proc"), T, 4000, 16)[500:]
    std = W.std(axis=(0, 1))
    assert np.all(np.abs(W.mean(axis=(0, 1))) < 0.1 * std)
    assert np.all(std > 0) and np.all(std < pp.scale * np.sqrt(np.diag(pp.repaired_covariance())))
    off = ProcessNoise(dataclasses.replace(pp, scale=0.0), rng(1, "proc"), T)
    assert np.all(off.sample() == 0.0)


def test_inject_adds_a_held_acceleration_to_the_velocities_only():
    x = np.arange(12.0)
    w = np.array([0.1, -0.2, 0.3, 0.01, 0.02, -0.03])
    out = inject(x, w, 0.5)
    np.testing.assert_allclose(out[:6], x[:6] + 0.5 * w)
    np.testing.assert_array_equal(out[6:], x[6:])
    assert x[0] == 0.0                                               # input not modified
    batch = inject(np.zeros((3, 12)), w, 0.2)
    np.testing.assert_allclose(batch[:, :6], np.broadcast_to(0.2 * w, (3, 6)))
    np.testing.assert_array_equal(ProcessNoise.inject(x, w, 0.5), out)


# ---------------------------------------------------------------- sensors
def test_measure_wraps_angles_and_passes_nan():
    x = np.zeros(12)
    x[PSI] = np.pi - 0.01
    x[X] = 100.0
    n = np.zeros(12)
    n[PSI] = 0.03
    n[Y] = np.nan
    y = measure(x, n)
    assert y[PSI] == pytest.approx(-np.pi + 0.02)
    assert np.isnan(y[Y]) and y[X] == 100.0
    assert measure(np.zeros(12), np.full(12, -np.pi))[PSI] == pytest.approx(np.pi)   # (-pi, pi]
    assert measure(np.zeros((4, 12)), np.zeros((4, 12))).shape == (4, 12)
    with pytest.raises(ValueError):
        measure(np.zeros(11), np.zeros(12))
    assert STATE_NAMES[X] == "x"
