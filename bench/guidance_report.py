"""Measured figures of the virtual-potential guidance (issue 4), printed; PNGs with --png DIR.

    .venv/bin/python bench/guidance_report.py [--png DIR] [--seeds N] [--unit-gains] [--only rotor,conditioning]

1. lattice: 20 seeded random releases of 4 ideal points within 3 f of each other, no way-point;
   shapes reached and lattice error (distance to the nearest vertex of another point's cell);
   the same over N seeds of 20 releases each for a broader histogram.
2. rotor: an ideal point dead behind a 160 m wall, way-point beyond: without / with rotor; a U trap.
3. conditioning: random forces and states through the Table 3 clamp, admissibility counts.
"""
from __future__ import annotations

import argparse
import collections
import dataclasses
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from config.seeding import rng  # noqa: E402
from vehicle.guidance.conditioning import clamp_force, envelope  # noqa: E402
from vehicle.guidance.ideal_point import IdealPointParams, random_release, simulate_fleets  # noqa: E402
from vehicle.guidance.lattice import classify_formation, lattice_errors  # noqa: E402
from vehicle.guidance.params import GuidanceParams  # noqa: E402
from vehicle.guidance.potentials import obstacle_magnitude  # noqa: E402
from comms.obstacles import Rectangle  # noqa: E402

LATTICE = {"square", "line", "T", "L", "S"}


def lattice_report(p: GuidanceParams, seeds: int, png: pathlib.Path | None) -> None:
    print("== lattice (sec. 3): 4 ideal points released uniformly in a disc of diameter 3f, no way-point")
    ip = IdealPointParams()
    all_counts: collections.Counter = collections.Counter()
    for seed in range(1, seeds + 1):
        x0 = random_release(rng(seed, "lattice-release"), 20, 4, 3 * p.f)
        t0 = time.perf_counter()
        x, v, _ = simulate_fleets(x0, p, ip, 4000)
        dt = time.perf_counter() - t0
        shapes = [classify_formation(xi, p.f, capture_range=3 * p.d_c) for xi in x]
        counts = collections.Counter(shapes)
        all_counts.update(counts)
        ok = np.array([s in LATTICE for s in shapes])
        err = lattice_errors(x, p.f)[ok]
        if seed == 1:
            print(f"  seed 1 (the test's): {ok.sum()}/20 reach a lattice; shapes {dict(sorted(counts.items()))}")
            print(f"  lattice error of those (m): max {err.max():.3f}, mean {err.mean():.3f}, "
                  f"median {np.median(err):.3f}  (= {err.max() / p.f:.4f} f max; criterion 0.05 f)")
            print(f"  max final speed {np.abs(v).max():.4f} m/s; 20 releases x 800 s simulated in {dt:.2f} s")
            if png is not None:
                _plot_lattice(x0, x, shapes, p, png / "lattice_releases.png")
    n = 20 * seeds
    ok = sum(c for s, c in all_counts.items() if s in LATTICE)
    print(f"  over seeds 1..{seeds} ({n} releases): {ok}/{n} lattice; {dict(sorted(all_counts.items()))}")


def _standoff(p: GuidanceParams) -> float:
    lo, hi = 1e-3, 1e3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if obstacle_magnitude(mid, p.A_plus, p.obstacle_saturation) > p.A_0 else (lo, mid)
    return 0.5 * (lo + hi)


def _run_point(start, p, obstacles, wp, steps=5000):
    x, v, traj = simulate_fleets(np.array([[start]], float), p, IdealPointParams(), steps, waypoint=wp,
                                 obstacles=obstacles, record_every=1)
    path = traj[:, 0, 0]
    d_wp = np.linalg.norm(path - wp, axis=1)
    d_obs = np.min([o.distance_normal(path)[0] for o in obstacles], axis=0)
    arrive = float(np.argmax(d_wp < 5.0) * 0.2) if np.any(d_wp < 5.0) else None
    return path, d_wp, d_obs, arrive, float(np.linalg.norm(v))


def rotor_report(p: GuidanceParams, png: pathlib.Path | None) -> None:
    print("== rotor (sec. 2.4): ideal point from (-150, 2) m, way-point (100, 0) m")
    s = _standoff(p)
    wall = [Rectangle((0.0, 0.0), 5.0, 80.0)]
    print(f"  stand-off where repulsion balances A_0: {s:.2f} m; wall 160 m wide (= {160 / s:.1f} x)")
    wp = np.array([100.0, 0.0])
    variants = [("no rotor", dataclasses.replace(p, A_r=0.0)),
                ("rotor, position tie-break", dataclasses.replace(p, rotor_tie_break="position")),
                ("rotor, velocity tie-break", dataclasses.replace(p, rotor_tie_break="velocity"))]
    paths = {}
    for name, q in variants:
        path, d_wp, d_obs, arrive, speed = _run_point([-150.0, 2.0], q, wall, wp)
        paths[("wall", name)] = path
        outcome = f"arrives (within 5 m at t = {arrive:.0f} s)" if arrive is not None else "stalls"
        print(f"  wall, {name:26s}: {outcome}; closest to way-point {d_wp.min():.1f} m, "
              f"final {np.round(path[-1], 1).tolist()}, min clearance {d_obs.min():.2f} m")
    U = [Rectangle((0.0, 0.0), 5.0, 45.0), Rectangle((-40.0, 40.0), 40.0, 5.0),
         Rectangle((-40.0, -40.0), 40.0, 5.0)]
    print("  U trap (bottom x in [-5, 5], |y| <= 45; arms |y| in [35, 45], x in [-80, 0]; opening towards -x):")
    for start in ([-150.0, 2.0], [-40.0, 2.0]):
        for name, q in variants:
            path, d_wp, d_obs, arrive, speed = _run_point(start, q, U, wp, steps=5000)
            paths[("U", name, tuple(start))] = path
            tail = path[-500:]
            span = np.ptp(tail[:, 1])
            if arrive is not None:
                outcome = f"escapes, arrives at t = {arrive:.0f} s"
            elif span > 5:
                outcome = f"shuttles along the bottom (|dy| {span:.0f} m over the last 100 s, speed {speed:.2f} m/s)"
            else:
                outcome = f"stalls at {np.round(path[-1], 1).tolist()}"
            print(f"    from {start}, {name:26s}: {outcome}; min clearance {d_obs.min():.2f} m")
    if png is not None:
        _plot_rotor(paths, wall, U, wp, png / "rotor_wall_and_u_trap.png")


def conditioning_report(p: GuidanceParams, n: int = 100000) -> None:
    print(f"== conditioning (sec. 5.4, Table 3): {n} random forces and states per parameter set")
    for label, q in (("u_min = %.2g m/s" % p.u_min, p), ("u_min = 0 (eqs. 85-88 only)", dataclasses.replace(p, u_min=0.0))):
        g = rng(2, "bench-conditioning", label)
        u = g.uniform(0.0, q.u_max, n)
        u[: n // 20] = 0.0
        r = g.uniform(-q.r_max, q.r_max, n)
        mag = 10.0 ** g.uniform(-5, 2, n)
        ang = g.uniform(-np.pi, np.pi, n)
        fpar, fperp = mag * np.cos(ang), mag * np.sin(ang)
        ok_in = _admissible(fpar, fperp, u, r, q)
        t0 = time.perf_counter()
        fp, fq, info = clamp_force(fpar, fperp, u, r, q, return_info=True)
        dt = time.perf_counter() - t0
        ok_out = _admissible(fp, fq, u, r, q)
        unchanged = np.sum((fp == fpar) & (fq == fperp) & ok_in)
        print(f"  {label}: inadmissible before {np.sum(~ok_in)}, after {np.sum(~ok_out)}; admissible "
              f"inputs left unchanged {unchanged}/{ok_in.sum()}; Table 3 radial step {info.radial.sum()}, "
              f"angle step {info.angular.sum()}, final projection needed {info.projected.sum()} "
              f"({dt * 1e6 / n:.2f} us per force, vectorized)")
        env = envelope(u, r, q)
        rho = env.rho_lo + g.uniform(0, 1, n) * (env.rho_hi - env.rho_lo)
        th = env.theta_lo + g.uniform(0, 1, n) * (env.theta_hi - env.theta_lo)
        a_par, a_perp = (rho * np.cos(th) - u) / q.T, rho * np.sin(th) / q.T
        bp, bq = clamp_force(a_par, a_perp, u, r, q)
        print(f"    {n} forces drawn inside the set: unchanged {np.sum((bp == a_par) & (bq == a_perp))}")


def _admissible(f_par, f_perp, u, r, p, tol=1e-9):
    T = p.T
    vp, vq = u + T * f_par, T * f_perp
    speed, ang = np.hypot(vp, vq), np.arctan2(vq, vp)
    apex = speed <= tol
    return ((speed <= p.u_max + tol) & (np.abs(speed - u) <= T * p.udot_max + tol)
            & (apex | (np.abs(ang) <= T * p.r_max + tol))
            & (apex | (np.abs(ang / T - r) <= T * p.rdot_max + tol / T))
            & (speed >= np.minimum(p.u_min, np.minimum(p.u_max, u + T * p.udot_max)) - tol))


def _plot_lattice(x0, x, shapes, p, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(4, 5, figsize=(15, 12))
    for ax, a, b, s in zip(axes.ravel(), x0, x, shapes):
        ax.plot(a[:, 0], a[:, 1], "o", mfc="none", color="0.6", label="release")
        ax.plot(b[:, 0], b[:, 1], "o", color="C0", label="settled")
        for i in range(4):
            ax.plot([a[i, 0], b[i, 0]], [a[i, 1], b[i, 1]], ":", color="0.7")
        ax.set_title(s)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"4 ideal points, no way-point, f = {p.f} m, d_c = {p.d_c} m: settled shapes")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    print(f"  wrote {path}")


def _plot_rotor(paths, wall, U, wp, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle as Patch
    fig, axes = plt.subplots(1, 2, figsize=(14, 6))
    for ax, obstacles, key in ((axes[0], wall, "wall"), (axes[1], U, "U")):
        for o in obstacles:
            ax.add_patch(Patch((o.center[0] - o.half_length, o.center[1] - o.half_breadth),
                               2 * o.half_length, 2 * o.half_breadth, color="0.7"))
        for k, pth in paths.items():
            if k[0] == key and (key == "wall" or k[2] == (-150.0, 2.0)):
                ax.plot(pth[:, 0], pth[:, 1], label=k[1], lw=1)
        ax.plot(*wp, "r*", ms=12)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{key}: ideal point from (-150, 2)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    print(f"  wrote {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", type=pathlib.Path, default=None, help="folder for PNG figures")
    ap.add_argument("--seeds", type=int, default=5, help="seeds of 20 releases for the histogram")
    ap.add_argument("--unit-gains", action="store_true",
                    help="the unit tests' gains (tests/guidance_params.py), as docs/guidance.md's figures")
    ap.add_argument("--only", default="lattice,rotor,conditioning", help="comma-separated sections")
    args = ap.parse_args(argv)
    if args.png is not None:
        args.png.mkdir(parents=True, exist_ok=True)
    p = GuidanceParams()
    if args.unit_gains:
        sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
        from guidance_params import unit_test_params
        p = unit_test_params()
    only = set(args.only.split(","))
    if "lattice" in only:
        lattice_report(p, args.seeds, args.png)
    if "rotor" in only:
        rotor_report(p, args.png)
    if "conditioning" in only:
        conditioning_report(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
