"""Compiled noise steps (vehicle/kernels/noise.py) against the numpy oracle: the Gauss-Markov bank and
the process noise give the same modes (exactly) and outputs (1e-12 relative) from the same draws."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from config.seeding import rng
from vehicle import kernels
from vehicle.noise import GaussMarkovBank, ProcessNoise
from vehicle.noise.measurement import MeasurementNoiseParams
from vehicle.noise.process import ProcessNoiseParams

pytestmark = pytest.mark.unit


def _run(backend, fn):
    prev = kernels.set_backend(backend)
    try:
        return fn()
    finally:
        kernels.set_backend(prev)


def _bank_run(params, seed, n=600):
    bank = GaussMarkovBank(params, rng(seed, "kn-bank"), 0.2)
    bank.force_fault(["x", "psi"], 20.0, 31.0)
    bank.force_fault([3], 50.0)
    out, modes = [], []
    for _ in range(n):
        out.append(bank.sample())
        modes.append(bank.modes.copy())
    return np.array(out), np.array(modes), bank._gen.copy(), bank._chain.copy()


@pytest.mark.parametrize("rate_limit", ["per_second", "per_step"])
def test_measurement_bank_kernel_equals_reference(rate_limit):
    params = dataclasses.replace(MeasurementNoiseParams(), rate_limit=rate_limit)
    a = _run("numba", lambda: _bank_run(params, 1))
    b = _run("numpy", lambda: _bank_run(params, 1))
    np.testing.assert_array_equal(a[1], b[1])                        # Markov modes, faults: exact
    np.testing.assert_array_equal(a[2], b[2])                        # generator states: exact
    np.testing.assert_array_equal(a[3], b[3])
    np.testing.assert_array_equal(np.isnan(a[0]), np.isnan(b[0]))
    assert np.isnan(a[0]).any() and (a[1] == 5).any() and len(np.unique(a[1])) == 6
    scale = np.nanmax(np.abs(b[0]), axis=0)
    assert np.nanmax(np.abs(a[0] - b[0]) / scale) <= 1e-12          # eq. 75 mixing: round-off only


def _process_run(params, seed, n=500):
    pn = ProcessNoise(params, rng(seed, "kn-proc"), 0.2)
    g = rng(seed, "kn-states")
    out = []
    for _ in range(n):
        x = np.r_[g.uniform(-0.5, 2.0), g.normal(0, 0.2, 2), g.normal(0, 0.05, 3), g.normal(0, 100, 6)]
        out.append(pn.apply(x))
    return np.array(out), pn.w.copy()


@pytest.mark.parametrize("speed_ref", [1.5, 0.0])
def test_process_noise_kernel_equals_reference(speed_ref):
    params = ProcessNoiseParams(speed_ref_mps=speed_ref, scale=0.7)
    a = _run("numba", lambda: _process_run(params, 2))
    b = _run("numpy", lambda: _process_run(params, 2))
    scale = np.max(np.abs(b[0]), axis=0)
    assert np.max(np.abs(a[0] - b[0]) / scale) <= 1e-12
    assert np.max(np.abs(a[1] - b[1])) <= 1e-12 * np.max(np.abs(b[1]))
    assert np.any(a[0][:, :6] != 0)


def test_measure_kernel_equals_reference_bit_for_bit():
    from vehicle.sensors import measure
    g = rng(3, "kn-measure")
    for _ in range(200):
        x = g.normal(0, 3, 12)
        n = g.normal(0, 1, 12) * g.choice([1.0, 50.0])
        n[g.random(12) < 0.2] = np.nan
        np.testing.assert_array_equal(measure(x, n), _run("numpy", lambda x=x, n=n: measure(x, n)))
