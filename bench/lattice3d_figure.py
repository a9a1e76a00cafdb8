"""3-D lattices forming from a random cloud (issue 19, item 2): counts printed, one figure written.

    .venv/bin/python bench/lattice3d_figure.py [--png docs/figures/lattice3d_forming.png] [--releases 6]

For each of cubic, hex_prism, fcc, hcp: ``--releases`` releases of 8 ideal points at rest in a ball
of diameter 2 f (the seeded stream of tests/test_lattice3d.py), 800 s of the 3-D lattice terms
(d_c = 7 m, damping 0.15 1/s); a release has formed when every point is within 0.05 f of a vertex
of another point's cell. The figure shows release 0 of each lattice: the cloud (grey), the paths,
the settled points and their nearest-neighbour bonds (|d - f| < 0.05 f).
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from config.seeding import rng  # noqa: E402
from vehicle.guidance.ideal_point import IdealPointParams  # noqa: E402
from vehicle.guidance.ideal_point3d import random_cloud, simulate_fleets3  # noqa: E402
from vehicle.guidance.lattice3d import lattice_errors3, neighbour_counts  # noqa: E402
from vehicle.guidance.params import GuidanceParams  # noqa: E402

LATTICES3 = ("cubic", "hex_prism", "fcc", "hcp")
# the unit-test gains of tests/guidance_params.py with the 3-D d_c (see tests/test_lattice3d.py)
PARAMS = GuidanceParams(A_plus=7.5, A_peer=7.5, A_p=0.005, A_0=0.1, A_c=0.2, d_c=7.0, A_r=10.0,
                        damping=0.15, u_min=0.3, rdot_max=0.04, turn_speed=0.0, turn_force_min=0.03,
                        waypoint_group_radius=0.0, park_force=0.0)
Z_REF = 50.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", type=pathlib.Path, default=None)
    ap.add_argument("--releases", type=int, default=6)
    args = ap.parse_args()
    p = PARAMS
    results = {}
    for lat in LATTICES3:
        x0 = random_cloud(rng(1, "lattice3d-release", lat), args.releases, 8, 2 * p.f, (0.0, 0.0, Z_REF))
        t0 = time.perf_counter()
        x, v, traj = simulate_fleets3(x0, p, IdealPointParams(), 4000, lat, Z_REF, record_every=25)
        dt = time.perf_counter() - t0
        err = lattice_errors3(x, lat, p.f, Z_REF) / p.f
        formed = err.max(axis=1) < 0.05
        nb = neighbour_counts(x, p.f, 0.05 * p.f)
        print(f"{lat:10s} formed {formed.sum()}/{args.releases}; max error/f per release "
              f"{np.round(err.max(axis=1), 3).tolist()}; mean bonds per point {nb.mean(axis=1).round(2).tolist()}; "
              f"max speed {np.abs(v).max():.4f} m/s; {dt:.1f} s")
        results[lat] = (x0[0], x[0], traj[:, 0], err[0].max())
    if args.png is not None:
        _plot(results, p, args.png)


def _plot(results, p, path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(11, 10))
    for k, (lat, (x0, x, traj, emax)) in enumerate(results.items()):
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        ax.scatter(x0[:, 0], x0[:, 1], x0[:, 2], c="0.6", marker="x", s=25, label="released")
        for i in range(x.shape[0]):
            ax.plot(traj[:, i, 0], traj[:, i, 1], traj[:, i, 2], lw=0.6, c="0.75")
        d = np.linalg.norm(x[:, None] - x[None], axis=-1)
        for i in range(len(x)):
            for j in range(i + 1, len(x)):
                if abs(d[i, j] - p.f) < 0.05 * p.f:
                    ax.plot(*np.stack((x[i], x[j])).T, c="tab:blue", lw=1.4)
        ax.scatter(x[:, 0], x[:, 1], x[:, 2], c="tab:red", s=40, depthshade=False, label="settled")
        ax.invert_zaxis()
        ax.set_xlabel("x north (m)")
        ax.set_ylabel("y east (m)")
        ax.set_zlabel("depth (m)")
        ax.set_title(f"{lat}: 8 points, max error {emax:.3f} f")
        if k == 0:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"3-D lattices forming from a random cloud (f = {p.f:g} m, 800 s, bonds |d - f| < 0.05 f)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    print("wrote", path)


if __name__ == "__main__":
    main()
