"""The plant's Galilean invariance in a uniform constant current (issue 21): figure and numbers.

One NPS AUV II with a turning rudder schedule is integrated 600 s (RK4, 0.1 s) in still water and
in a 0.3 m/s current towards 60 deg; the current run's trajectory minus ``V_c t`` must be the
still-water one (to round-off; tests/test_currents.py asserts 1e-9 m). Writes
``docs/figures/currents_invariance.png`` and prints the largest deviation for the compiled kernel
and the numpy oracle (the oracle over the first 60 s).

    PYTHONPATH=. python bench/currents_invariance.py [--out docs/figures/currents_invariance.png]
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from comms.ocean.currents import FieldContext, OceanParams, build_field
from vehicle import kernels
from vehicle.dynamics import AUVParams
from vehicle.integrator import rk4_step

P = AUVParams()
DIR = 60.0
VC = 0.3 * np.array([math.cos(math.radians(DIR)), math.sin(math.radians(DIR)), 0.0])
FIELD = build_field(OceanParams(current="uniform", speed_m_s=0.3, direction_deg=DIR),
                    FieldContext(1, (0.0, 1.0, 0.0, 1.0), (0.0, 20.0), 600.0))


def trajectory(field, n: int, backend: str) -> np.ndarray:
    prev = kernels.set_backend(backend)
    try:
        x = np.zeros(12)
        x[0], x[8] = 1.2, 10.0
        if field is not None:
            x[0:3] += VC                      # psi = 0: body axes = NED; the same speed through the water
        out = [x]
        for k in range(n):
            u = np.array([0.2 * math.sin(0.013 * k), 0.03 * math.cos(0.007 * k), 110.0 + 20 * math.sin(0.002 * k)])
            x = rk4_step(P.rhs, x, u, 0.1, 1, field=field, t=0.1 * k)
            out.append(x)
        return np.array(out)
    finally:
        kernels.set_backend(prev)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/figures/currents_invariance.png")
    a = ap.parse_args()
    t0 = time.process_time()
    still, moving = trajectory(None, 6000, "numba"), trajectory(FIELD, 6000, "numba")
    t = 0.1 * np.arange(6001)
    dev = moving[:, 6:9] - np.outer(t, VC) - still[:, 6:9]
    err = np.linalg.norm(dev, axis=1)
    o_still, o_moving = trajectory(None, 600, "numpy"), trajectory(FIELD, 600, "numpy")
    oerr = np.linalg.norm(o_moving[:, 6:9] - np.outer(t[:601], VC) - o_still[:, 6:9], axis=1)
    print(f"compiled: max |x_current(t) - V_c t - x_still(t)| over 600 s = {err.max():.3e} m")
    print(f"numpy oracle: the same over 60 s = {oerr.max():.3e} m; "
          f"oracle vs compiled (current) = {np.abs(o_moving - moving[:601]).max():.3e}")
    print(f"(CPU {time.process_time() - t0:.1f} s)")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5), layout="constrained")
    ax.plot(moving[:, 7], moving[:, 6], "tab:blue", lw=1.2, label="0.3 m/s towards 60 deg")
    sh = moving[:, 6:8] - np.outer(t, VC[:2])
    ax.plot(sh[::60, 1], sh[::60, 0], "o", color="tab:orange", ms=5, label="current run minus V_c t")
    ax.plot(still[:, 7], still[:, 6], "k-", lw=1.0, label="still water (on the dots)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title("NPS AUV II, 600 s, same actuators")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    bx.semilogy(t[1:], np.maximum(err[1:], 1e-17), lw=1.0)
    bx.axhline(1e-9, color="tab:red", ls="--", lw=1, label="test bound 1e-9 m")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("|x_current - V_c t - x_still| (m)")
    bx.set_title(f"Galilean invariance of the plant: max {err.max():.1e} m")
    bx.grid(True, alpha=0.3, which="both")
    bx.legend(fontsize=8)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"figure: {a.out}")


if __name__ == "__main__":
    main()
