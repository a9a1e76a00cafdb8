"""Compiled plant kernels (vehicle/kernels/plant.py) against the numpy oracle: derivative and RK4
equal the reference to 1e-12 relative on random inputs; the backend switch selects the reference."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from config.seeding import rng
from vehicle import kernels
from vehicle.dynamics import AUVParams, derivative, derivative_reference
from vehicle.integrator import rk4_step, rk4_step_reference
from vehicle.kernels import plant as kplant

pytestmark = pytest.mark.unit

RTOL = 1e-12
PARAMS = (AUVParams(), AUVParams.mss(), AUVParams(x_G=0.05, y_G=-0.02, z_B=-0.01, W=53500.0, n_quad=7))


def assert_close(a, b, rtol=RTOL):
    """``|a - b| <= rtol * scale`` per state component, the scale being the largest ``|b|`` of that
    component over the batch (a component that cancels to ~0 is judged on its batch's magnitude)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    assert a.shape == b.shape
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    err = np.max(np.abs(a - b) / scale)
    assert err <= rtol, f"relative error {err:.3g} > {rtol}"


def random_states(g, n: int) -> tuple[np.ndarray, np.ndarray]:
    """States across the envelope (reversing, at rest, steep pitch, large angles) and 5 actuators."""
    x = np.empty((n, 12))
    x[:, 0] = g.uniform(-1.0, 2.5, n)
    x[:, 1:3] = g.normal(0.0, 0.4, (n, 2))
    x[:, 3:6] = g.normal(0.0, 0.3, (n, 3))
    x[:, 6:9] = g.uniform(-500, 500, (n, 3))
    x[:, 9] = g.uniform(-np.pi, np.pi, n)
    x[:, 10] = g.uniform(-1.55, 1.55, n)
    x[:, 11] = g.uniform(-4 * np.pi, 4 * np.pi, n)
    x[: n // 8, 0] = 0.0                                     # u = 0
    x[n // 8: n // 4, 1:6] = 0.0                             # no cross-flow at all
    u = np.column_stack([g.uniform(-0.4, 0.4, (n, 2)), g.uniform(-160, 160, n), g.uniform(-0.4, 0.4, (n, 2))])
    u[: n // 16, 2] = 0.0                                    # n = 0
    return x, u


@pytest.mark.parametrize("params", PARAMS, ids=["table1", "mss", "offset-cg"])
@pytest.mark.parametrize("n_in", [3, 5])
def test_derivative_kernel_equals_reference_on_random_states(params, n_in):
    x, u = random_states(rng(1, "kplant", n_in), 400)
    u = u[:, :n_in]
    ref = derivative_reference(x, u, params)
    out = kplant.derivative_batch(x, kplant.as_inputs(u), params.packed)
    assert_close(out, ref)
    assert_close(derivative(x, u, params), ref)                  # the public function dispatches


def test_derivative_shapes_and_broadcasting_match_the_reference():
    x, u = random_states(rng(2, "kplant-shapes"), 6)
    p = PARAMS[0]
    for xa, ua in ((x[0], u[0, :3]), (x, u[0, :3]), (x[0], u[:, :3]), (x, u), (x[:1], u[0])):
        a, b = derivative(xa, ua, p), derivative_reference(xa, ua, p)
        assert a.shape == b.shape
        assert_close(a, b)
    with pytest.raises(ValueError):
        derivative(x[0], np.zeros(4), p)


@pytest.mark.parametrize("substeps", [1, 2, 3])
def test_rk4_kernel_equals_reference(substeps):
    g = rng(3, "kplant-rk4", substeps)
    for params in PARAMS:
        x, u = random_states(g, 64)
        x[:, 10] = np.clip(x[:, 10], -1.2, 1.2)
        f_ref = lambda xx, uu, params=params: derivative_reference(xx, uu, params)  # noqa: E731
        for k in range(8):                                         # one state at a time
            a = rk4_step(params.rhs, x[k], u[k, :3], 0.2, substeps)
            assert a.shape == (12,)
            assert_close(a, rk4_step_reference(f_ref, x[k], u[k, :3], 0.2, substeps))
        a = rk4_step(params.rhs, x, u[0], 0.2, substeps)             # a batch, one input held
        assert_close(a, rk4_step_reference(f_ref, x, u[0], 0.2, substeps))
        a = rk4_step(params.rhs, x, u, 0.1, substeps)                # a batch, one input per row
        assert_close(a, rk4_step_reference(f_ref, x, u, 0.1, substeps))


def test_packed_params_are_one_read_only_float_array_per_parameter_set():
    p = AUVParams()
    assert p.packed is p.packed and p.packed.dtype == np.float64 and not p.packed.flags.writeable
    assert not np.array_equal(AUVParams.mss().packed, p.packed)


def test_numpy_backend_is_the_reference_bit_for_bit():
    x, u = random_states(rng(4, "kplant-backend"), 16)
    p = PARAMS[0]
    prev = kernels.set_backend("numpy")
    try:
        np.testing.assert_array_equal(derivative(x, u, p), derivative_reference(x, u, p))
        np.testing.assert_array_equal(rk4_step(p.rhs, x, u[0], 0.2, 2),
                                      rk4_step_reference(p.rhs, x, u[0], 0.2, 2))
    finally:
        kernels.set_backend(prev)
    with pytest.raises(ValueError):
        kernels.set_backend("fortran")


def test_environment_variable_selects_the_backend():
    code = "from vehicle import kernels; print(kernels.backend())"
    env = dict(os.environ, AUVFLEET_KERNELS="numpy")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "numpy"
    env["AUVFLEET_KERNELS"] = "cuda"
    bad = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert bad.returncode != 0 and "AUVFLEET_KERNELS must be one of" in bad.stderr


def test_column_batch_rk4_is_the_row_kernel_bit_for_bit():
    x, u = random_states(rng(5, "kplant-cols"), 40)
    x[:, 10] = np.clip(x[:, 10], -1.2, 1.2)
    for params in PARAMS:
        for substeps in (1, 2):
            rows = kplant.rk4_batch(x, u[:1], 0.2, substeps, params.packed)
            np.testing.assert_array_equal(kplant.rk4_cols(x, u[0], 0.2, substeps, params.packed), rows)
