"""Single-vehicle manoeuvre demo: the plant under the sliding-mode autopilot.

Speed-up to 1.5 m/s, a 90 deg heading change, then a depth change 5 -> 10 m, with the plant
integrated by RK4 at ``dt`` and the autopilot sampled every ``T`` (zero-order hold).
``python -m vehicle.demo [out_dir]`` writes ``demo.png`` and prints the measured figures.
"""
from __future__ import annotations

import dataclasses
import math
import pathlib
import sys
import time
from typing import Callable

import numpy as np

from config.fields import param
from vehicle.control import Command, ControllerGains, ControllerState, autopilot
from vehicle.dynamics import AUVParams, derivative
from vehicle.integrator import rk4_step
from vehicle.state import PSI, U, X, Y, Z


@dataclasses.dataclass(frozen=True, kw_only=True)
class DemoParams:
    """Timing and set-points of the demo manoeuvre."""

    dt: float = param(0.1, "s", "design choice", "plant integration step (RK4)")
    T: float = param(0.2, "s", "design choice", "autopilot sample time (5 Hz, zero-order hold)")
    duration: float = param(300.0, "s", "design choice", "length of the run")
    u0: float = param(0.5, "m/s", "design choice", "initial surge speed")
    z0: float = param(5.0, "m", "design choice", "initial depth")
    u_c: float = param(1.5, "m/s", "design choice", "commanded speed from t = 0")
    t_turn: float = param(60.0, "s", "design choice", "time of the heading step")
    psi_c: float = param(math.pi / 2, "rad", "design choice", "heading after the step")
    t_dive: float = param(120.0, "s", "design choice", "time of the depth step")
    z_c: float = param(10.0, "m", "design choice", "depth after the step")


def simulate_autopilot(x0, command_at: Callable[[float], Command], z_c_at: Callable[[float], float],
                       duration: float, plant: AUVParams = AUVParams(),
                       gains: ControllerGains = ControllerGains(), dt: float = 0.1,
                       T: float = 0.2) -> dict[str, np.ndarray]:
    """Closed loop: RK4 plant at ``dt``, autopilot every ``T`` (ZOH). Returns ``t``, ``x``, ``u``."""
    hold = max(1, int(round(T / dt)))
    steps = int(round(duration / dt))
    f = lambda x, u: derivative(x, u, plant)  # noqa: E731
    x = np.array(x0, dtype=float)
    xs = np.empty((steps + 1, 12))
    us = np.empty((steps, 3))
    xs[0] = x
    state = ControllerState()
    u_act = np.zeros(3)
    for k in range(steps):
        t = k * dt
        if k % hold == 0:
            u_act, state = autopilot(x, command_at(t), z_c_at(t), state, gains, plant)
        x = rk4_step(f, x, u_act, dt)
        xs[k + 1] = x
        us[k] = u_act
    return {"t": dt * np.arange(steps + 1), "x": xs, "u": us}


def settling_time(t: np.ndarray, y: np.ndarray, target: float, tol: float, t0: float = 0.0) -> float:
    """Time after ``t0`` from which ``|y - target| <= tol`` holds to the end (inf if it never does)."""
    mask = t >= t0
    outside = np.flatnonzero(np.abs(y[mask] - target) > tol)
    if outside.size == 0:
        return 0.0
    if outside[-1] == mask.sum() - 1:
        return math.inf
    return float(t[mask][outside[-1] + 1] - t0)


def run_demo(out_dir: pathlib.Path, params: DemoParams = DemoParams(),
             plant: AUVParams = AUVParams(), gains: ControllerGains = ControllerGains()) -> dict:
    """Run the manoeuvre, write ``out_dir/demo.png``, return the measured figures."""
    p = params
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x0 = np.zeros(12)
    x0[U], x0[Z] = p.u0, p.z0

    def command_at(t: float) -> Command:
        return Command(udot_c=0.0, u_c=p.u_c, r_c=0.0, psi_c=p.psi_c if t >= p.t_turn else 0.0)

    def z_c_at(t: float) -> float:
        return p.z_c if t >= p.t_dive else p.z0

    wall = time.perf_counter()
    run = simulate_autopilot(x0, command_at, z_c_at, p.duration, plant, gains, p.dt, p.T)
    wall = time.perf_counter() - wall
    t, xs = run["t"], run["x"]
    psi_deg = np.degrees(np.unwrap(xs[:, PSI]))
    turn = t >= p.t_turn
    summary = {
        "final_speed_m_s": float(xs[-1, U]),
        "final_heading_deg": float(psi_deg[-1]),
        "final_depth_m": float(xs[-1, Z]),
        "speed_reach_s": float(t[np.argmax(np.abs(xs[:, U] - p.u_c) <= 0.05)]),
        "speed_settling_s": settling_time(t, xs[:, U], p.u_c, 0.05),  # includes the dip in the turn
        "heading_settling_s": settling_time(t, psi_deg, math.degrees(p.psi_c), 5.0, p.t_turn),
        "heading_overshoot_deg": float(max(0.0, np.max(psi_deg[turn]) - math.degrees(p.psi_c))),
        "max_depth_error_before_dive_m": float(np.max(np.abs(xs[t < p.t_dive, Z] - p.z0))),
        "depth_settling_s": settling_time(t, xs[:, Z], p.z_c, 0.5, p.t_dive),
        "depth_overshoot_m": float(max(0.0, np.max(xs[:, Z]) - p.z_c)),
        "distance_run_m": float(np.sum(np.hypot(np.diff(xs[:, X]), np.diff(xs[:, Y])))),
        "simulated_s": float(t[-1]),
        "wall_s": wall,
    }
    _plot(out_dir / "demo.png", run, p)
    summary["figure"] = str(out_dir / "demo.png")  # type: ignore[assignment]
    return summary


def _plot(path: pathlib.Path, run: dict, p: DemoParams) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, xs = run["t"], run["x"]
    fig = plt.figure(figsize=(11, 7), constrained_layout=True)
    gs = fig.add_gridspec(3, 2)
    ax = fig.add_subplot(gs[:, 0])
    ax.plot(xs[:, Y], xs[:, X], lw=1.5)
    ax.plot(xs[0, Y], xs[0, X], "go", label="start")
    ax.plot(xs[-1, Y], xs[-1, X], "rs", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y (east) [m]")
    ax.set_ylabel("x (north) [m]")
    ax.set_title("trajectory (NED, seen from above)")
    ax.legend()
    ax.grid(True)
    series = [
        (xs[:, U], np.full_like(t, p.u_c), "speed u [m/s]"),
        (np.degrees(np.unwrap(xs[:, PSI])), np.where(t >= p.t_turn, math.degrees(p.psi_c), 0.0),
         "heading psi [deg]"),
        (xs[:, Z], np.where(t >= p.t_dive, p.z_c, p.z0), "depth z [m]"),
    ]
    for i, (y, ref, label) in enumerate(series):
        a = fig.add_subplot(gs[i, 1])
        a.plot(t, y, label="actual")
        a.plot(t, ref, "k--", lw=1, label="command")
        a.set_ylabel(label)
        a.grid(True)
        if i == 2:
            a.invert_yaxis()
            a.set_xlabel("time [s]")
        if i == 0:
            a.legend(loc="lower right")
    fig.suptitle("NPS AUV II, sliding-mode autopilot (plant RK4 0.1 s, autopilot 5 Hz)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    out = pathlib.Path(args[0]) if args else pathlib.Path("runs/demo")
    summary = run_demo(out)
    width = max(len(k) for k in summary)
    for k, v in summary.items():
        print(f"{k:<{width}}  {v:.3f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
