"""Simulation 3 at the guidance + plant level (issue 19, items 1-3, 6-7 in part): 8 NPS AUV II in an
HCP lattice crossing a seamount and passing under a ship's hull, printed per seed.

    .venv/bin/python bench/sim3_plant_fleet.py [--seeds 10] [--t-max 900] [--png DIR]

What it is: the full plant (eqs. 31-40) and the sliding-mode autopilot (eqs. 41-45) of every vehicle,
steered by the 3-D field (vehicle/guidance/field3d.py), Table 3 for the horizontal part and the depth
conditioning (vehicle/guidance/depth.py) for the vertical part. What it is not: the fleet of
``auvfleet run`` -- there is no estimator, no noise and no acoustic link here; every vehicle knows the
true positions of the others (the comms and world of items 5-6 are not wired for 3-D yet).

Per seed: the start positions are the HCP layers' grid perturbed by +-6 m (seeded stream
"sim3-plant", seed), headings north at 1 m/s. Outcome: 3-D formation error (distance to the nearest
vertex of another vehicle's HCP cell, over f), the minimum pair distance (collision < 5.3 m), the
minimum altitude over the seabed (strike <= 0), the minimum depth (broach < 2 m), the minimum
clearance to the keel, arrival. Success: final formation error (mean over the vehicles, last 60 s)
< 0.15 f, no collision, no strike, no broach.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from comms.ocean import seabed as sb  # noqa: E402
from comms.obstacles import Rectangle  # noqa: E402
from comms.ocean.solids import Prism  # noqa: E402
from comms.ocean.water_column import WaterColumn  # noqa: E402
from config.seeding import rng  # noqa: E402
from vehicle import state as S  # noqa: E402
from vehicle.control import ControllerGains, ControllerState, autopilot  # noqa: E402
from vehicle.dynamics import AUVParams  # noqa: E402
from vehicle.guidance.conditioning import condition  # noqa: E402
from vehicle.guidance.depth import DepthParams, condition_depth, depth_band  # noqa: E402
from vehicle.guidance.field3d import total_force3  # noqa: E402
from vehicle.guidance.lattice3d import lattice_errors3, layer_spacing  # noqa: E402
from vehicle.guidance.params import GuidanceParams  # noqa: E402
from vehicle.integrator import rk4_step  # noqa: E402

LATTICE = "hcp"
F = 30.0
Z_REF = 50.0                       # the upper layer; the lower one is f sqrt(2/3) = 24.5 m deeper
GUIDANCE = GuidanceParams(d_c=7.0, A_c=0.1)
DEPTH = DepthParams()
WAYPOINT = np.array([1000.0, 0.0, Z_REF + 0.5 * layer_spacing(LATTICE, F)])
SEABED = sb.seamount(140.0, 80.0, (250.0, 0.0), 90.0)         # peak 80 m: 1.5 m over the lower layer's margin
WATER = WaterColumn(seabed=SEABED, min_depth_m=2.0, min_altitude_m=8.0)
# a ship's hull across the track, from the surface down to 32 m (40 m long, 300 m wide): under it is
# the only way on
KEEL = Prism(Rectangle(center=(480.0, 0.0), half_length=20.0, half_breadth=150.0), top_m=None, bottom_m=32.0)
SOLIDS = [KEEL]
COLLISION_M = 5.3


def start_positions(seed: int) -> np.ndarray:
    """Two HCP layers of four (an A-layer rhombus at Z_REF, a B-layer one below), perturbed."""
    h = layer_spacing(LATTICE, F)
    a = np.array([[0.0, 0.0], [0.0, F], [F * math.sqrt(3) / 2, F / 2], [F * math.sqrt(3) / 2, 1.5 * F]])
    b = a + F / math.sqrt(3) * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    p = np.vstack((np.column_stack((a, np.full(4, Z_REF))), np.column_stack((b, np.full(4, Z_REF + h)))))
    p[:, 1] -= p[:, 1].mean()
    return p + rng(seed, "sim3-plant").uniform(-6.0, 6.0, size=p.shape)


def run(seed: int, t_max: float, record_every: int = 5):
    plant, gains = AUVParams(), ControllerGains()
    k_pitch = -gains.s_z / gains.s_theta
    T = GUIDANCE.T
    p0 = start_positions(seed)
    n = len(p0)
    xs = np.zeros((n, S.N_STATES))
    xs[:, S.U] = 1.0
    xs[:, S.X], xs[:, S.Y], xs[:, S.Z] = p0.T
    w_c = np.zeros(n)
    ctrl = ControllerState()
    rec, t_rec = [], []
    steps = int(round(t_max / T))
    for k in range(steps):
        pos = xs[:, [S.X, S.Y, S.Z]].copy()
        c, s = np.cos(xs[:, S.PSI]), np.sin(xs[:, S.PSI])
        zdot = -xs[:, S.U] * np.sin(xs[:, S.THETA]) + xs[:, S.W] * np.cos(xs[:, S.THETA])
        vel = np.column_stack((xs[:, S.U] * c - xs[:, S.V] * s, xs[:, S.U] * s + xs[:, S.V] * c, zdot))
        for i in range(n):
            peers = np.delete(pos, i, axis=0)
            f, _ = total_force3(pos[i], vel[i], WAYPOINT, SOLIDS, WATER, peers, GUIDANCE, LATTICE, Z_REF,
                                rotor_prefer="over")
            x = xs[i]
            cmd = condition(f[:2], x[S.U], x[S.PSI], x[S.R], GUIDANCE)
            band = depth_band(WATER, pos[i, :2], vel[i, :2], DEPTH)
            dc = condition_depth(float(f[2]), pos[i, 2], w_c[i], x[S.U], band, T, DEPTH, k_pitch)
            w_c[i] = dc.w_c
            u_act, _ = autopilot(x, cmd, dc.z_c, ctrl, gains, plant)
            xs[i] = rk4_step(plant.rhs, x, u_act, T, substeps=2)
        if k % record_every == 0:
            rec.append(xs[:, [S.X, S.Y, S.Z, S.THETA, S.U]].copy())
            t_rec.append((k + 1) * T)
    return np.array(t_rec), np.array(rec)


def outcome(t, rec):
    pos = rec[:, :, :3]
    err = lattice_errors3(pos, LATTICE, F, Z_REF) / F                       # (K, n)
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    n = pos.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    alt = np.array([SEABED.altitude(p) for p in pos])
    keel_d = np.array([KEEL.distance_normal(p)[0] for p in pos])
    final = t >= t[-1] - 60.0
    arrived = np.linalg.norm(pos[-1] - WAYPOINT, axis=1).max()
    return {"err_final": float(err[final].mean()), "err_final_max": float(err[final].max(axis=1).mean()),
            "min_sep": float(d.min()), "min_alt": float(alt.min()), "min_depth": float(pos[:, :, 2].min()),
            "min_keel": float(keel_d.min()), "max_pitch": float(np.abs(rec[:, :, 3]).max()),
            "collisions": int(np.sum(np.triu(d.min(axis=0) < COLLISION_M, 1))),
            "strike": bool(alt.min() <= 0.0), "broach": bool(pos[:, :, 2].min() < WATER.min_depth_m),
            "dist_to_wp": float(arrived), "x_final": (float(pos[-1, :, 0].min()), float(pos[-1, :, 0].max())),
            "err_last": np.round(err[-1], 3).tolist()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--t-max", type=float, default=700.0)
    ap.add_argument("--png", type=pathlib.Path, default=None)
    ap.add_argument("--u-min", type=float, default=0.0,
                    help="GuidanceParams.u_min (m/s): a floor on the commanded speed, so that a vehicle "
                         "held back by a hull keeps the pitch authority to dive under it (0 = default)")
    args = ap.parse_args()
    global GUIDANCE
    GUIDANCE = dataclasses.replace(GUIDANCE, u_min=args.u_min)
    print(f"guidance: d_c {GUIDANCE.d_c} m, A_c {GUIDANCE.A_c} m/s^2, u_min {GUIDANCE.u_min} m/s; t_max {args.t_max} s")
    print("seed | err_final/f (mean, max) | min sep m | min alt m | min depth m | min keel m | max pitch | "
          "collisions | strike | broach | dist to wp m | x final (min, max) m | success | wall s | final errors/f")
    ok = 0
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        t0 = time.perf_counter()
        t, rec = run(seed, args.t_max)
        o = outcome(t, rec)
        succ = o["err_final"] < 0.15 and o["collisions"] == 0 and not o["strike"] and not o["broach"]
        ok += succ
        print(f"{seed} | {o['err_final']:.3f}, {o['err_final_max']:.3f} | {o['min_sep']:.1f} | {o['min_alt']:.1f} | "
              f"{o['min_depth']:.1f} | {o['min_keel']:.1f} | {o['max_pitch']:.3f} | {o['collisions']} | "
              f"{o['strike']} | {o['broach']} | {o['dist_to_wp']:.0f} | {o['x_final'][0]:.0f}, {o['x_final'][1]:.0f} | "
              f"{succ} | {time.perf_counter() - t0:.0f} | {o['err_last']}",
              flush=True)
        if args.png is not None and seed == args.first_seed:
            _plot(t, rec, args.png)
    print(f"success {ok}/{args.seeds}")


def _plot(t, rec, out: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    xs = np.linspace(-50, 1050, 400)
    h, _ = SEABED.depth_at(np.column_stack((xs, np.zeros_like(xs))))
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7))
    for i in range(rec.shape[1]):
        ax1.plot(rec[:, i, 0], rec[:, i, 2], lw=1)
        ax2.plot(t, rec[:, i, 2], lw=1)
    ax1.fill_between(xs, h, 160, color="0.7", label="seabed (y = 0)")
    ax1.fill_between([460, 500], 0, 32, color="tab:brown", alpha=0.6, label="hull (40 x 300 m, to 32 m)")
    ax1.invert_yaxis()
    ax1.set_xlabel("x north (m)")
    ax1.set_ylabel("depth (m)")
    ax1.set_title("Simulation 3 (guidance + plant, true peers): elevation view")
    ax1.legend(loc="lower left", fontsize=8)
    ax2.invert_yaxis()
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("depth (m)")
    ax2.set_title("depth against time")
    fig.tight_layout()
    fig.savefig(out / "sim3_plant_depth.png", dpi=90)
    fig = plt.figure(figsize=(9, 6))
    ax = fig.add_subplot(projection="3d")
    for i in range(rec.shape[1]):
        ax.plot(rec[:, i, 0], rec[:, i, 1], rec[:, i, 2], lw=1)
    ax.scatter(rec[-1, :, 0], rec[-1, :, 1], rec[-1, :, 2], c="k", s=15)
    ax.invert_zaxis()
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y east (m)")
    ax.set_zlabel("depth (m)")
    ax.set_title("Simulation 3 (guidance + plant): 3-D paths")
    fig.tight_layout()
    fig.savefig(out / "sim3_plant_paths3d.png", dpi=90)
    print("wrote", out / "sim3_plant_depth.png", out / "sim3_plant_paths3d.png")


if __name__ == "__main__":
    main()
