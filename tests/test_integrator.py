"""RK4 integrator: accuracy order, sub-stepping, batching, input held constant."""
from __future__ import annotations

import numpy as np
import pytest

from vehicle.integrator import rk4_step, simulate

A = np.array([[0.0, 1.0], [-4.0, -0.4]])   # lightly damped oscillator


def _lin(x, u):
    return x @ A.T + u


def _exact(x0, t):
    w, V = np.linalg.eig(A)
    return np.real(V @ np.diag(np.exp(w * t)) @ np.linalg.solve(V, x0))


def test_fourth_order_convergence():
    x0 = np.array([1.0, 0.0])
    errs = []
    for dt in (0.1, 0.05, 0.025):
        x = x0
        for _ in range(int(round(2.0 / dt))):
            x = rk4_step(_lin, x, np.zeros(2), dt)
        errs.append(np.abs(x - _exact(x0, 2.0)).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.8) and np.all(orders < 4.2), orders


def test_substeps_equal_repeated_small_steps():
    x0 = np.array([0.3, -1.0])
    u = np.array([0.5, 0.1])
    a = rk4_step(_lin, x0, u, 0.3, substeps=3)
    b = x0
    for _ in range(3):
        b = rk4_step(_lin, b, u, 0.1)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)
    assert not np.allclose(a, rk4_step(_lin, x0, u, 0.3), rtol=0, atol=1e-9)
    with pytest.raises(ValueError):
        rk4_step(_lin, x0, u, 0.1, substeps=0)


def test_batched_state_equals_rows_and_input_is_held():
    xs = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, -3.0]])
    us = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, -2.0]])
    batch = rk4_step(_lin, xs, us, 0.05, substeps=2)
    rows = np.array([rk4_step(_lin, x, u, 0.05, substeps=2) for x, u in zip(xs, us)])
    np.testing.assert_allclose(batch, rows, rtol=0, atol=1e-15)
    # constant forcing u: xdot = u integrates exactly to x0 + u dt
    np.testing.assert_allclose(rk4_step(lambda x, u: u + 0 * x, xs, us, 0.7), xs + 0.7 * us, atol=1e-15)


def test_simulate_shapes_and_input_function():
    seen = []

    def u_fn(t, x):
        seen.append(t)
        return np.array([0.0, 1.0 if t < 0.5 else 0.0])

    t, xs = simulate(_lin, np.zeros(2), u_fn, 0.1, 10)
    assert t.shape == (11,) and xs.shape == (11, 2)
    np.testing.assert_allclose(seen, 0.1 * np.arange(10))
    assert xs[0].tolist() == [0.0, 0.0] and xs[-1, 1] != 0.0
