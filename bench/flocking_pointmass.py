"""The flocking law alone on point-mass double integrators (Olfati-Saber 2006, sec. VIII; issue 24):
the paper's diagnostics at the end of four cases, optionally next to the public reproduction.

    python bench/flocking_pointmass.py [--reference DIR] [--cases flock2d,frag,flock3d,obstacles]

Cases and initial conditions are those of the reproduction's demos (AIMSLab-IIITAllahabad/alpha-
lattice-flocking: numpy default_rng seeds 0 / 3 / 1 / 7, c1_alpha 3, c1_beta 1500, c1_gamma 0.3 / 2,
every c2 = 2 sqrt(c1), linear gamma, p += dt u then q += dt p). ``--reference DIR``: a folder holding
that repository's ``flocking.py`` (fetched separately; nothing of it is part of this project); its
``FlockSim`` is then run on the same start and both final states are measured with the same
functions (``vehicle.guidance.laws.pointmass``). Prints one JSON line per case.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from comms.obstacles import Circle
from vehicle.guidance.laws import pointmass as pm
from vehicle.guidance.laws.flocking_params import FlockingParams

D = 7.0
R = 1.2 * D


def _diag(q, p) -> dict:
    return dict(C=pm.relative_connectivity(q, R), E=pm.deviation_energy(q, D, R),
                Es=pm.deviation_energy(q, D, R, 0.1), R=pm.cohesion_radius(q), K=pm.velocity_mismatch(p),
                components=pm.components(q, R))


def _cases() -> dict:
    out = {}
    g = np.random.default_rng(0)
    out["flock2d"] = dict(name="2-D flocking, n=150 (Alg. 2)", q0=g.normal(scale=30.0, size=(150, 2)),
                          p0=g.uniform(-2.0, -1.0, size=(150, 2)), steps=400, dt=0.03, target=([0, 0], [5, 0]))
    g = np.random.default_rng(3)
    out["frag"] = dict(name="fragmentation, n=50, no gamma (Alg. 1)", q0=g.uniform(0.0, 90.0, (50, 2)),
                       p0=g.uniform(-1.0, 1.0, (50, 2)), steps=400, dt=0.03, target=None)
    g = np.random.default_rng(1)
    out["flock3d"] = dict(name="3-D flocking, n=50 (Alg. 2)", q0=g.normal(scale=15.0, size=(50, 3)),
                          p0=g.uniform(-0.5, 0.5, size=(50, 3)), steps=400, dt=0.03,
                          target=([0, 0, 0], [3, 2, 1]))
    g = np.random.default_rng(7)
    q0 = g.uniform(-40.0, 40.0, size=(150, 2))
    out["obstacles"] = dict(name="six circles, n=150 (Alg. 3)", q0=q0, p0=np.zeros_like(q0), steps=2100,
                            dt=0.02, target=([-40, 30], [5, 0]), c1_gamma=2.0, circles=pm.PAPER_CIRCLES)
    return out


def _reference(ref, c: dict):
    kw: dict = dict(algorithm=1 if c["target"] is None else 2, c1_alpha=3.0)
    if c["target"] is not None:
        q_r0, v = (np.asarray(x, float) for x in c["target"])
        kw.update(c1_gamma=c.get("c1_gamma", 0.3), target_pos=lambda t: q_r0 + v * t, target_vel=v)
    if c.get("circles"):
        kw.update(algorithm=3, c1_beta=1500.0, obstacles=[ref.SphereObstacle(y, r) for y, r in c["circles"]])
    sim = ref.FlockSim(c["q0"], c["p0"], **kw)
    for k in range(c["steps"]):
        sim.step(c["dt"], t=k * c["dt"])
    return sim.q, sim.p


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default=None, help="folder with the reproduction's flocking.py")
    ap.add_argument("--cases", default="flock2d,frag,flock3d,obstacles")
    a = ap.parse_args(argv)
    ref = None
    if a.reference:
        sys.path.insert(0, a.reference)
        import flocking as ref  # type: ignore[import-not-found]   # the external reproduction
    cases = _cases()
    for key in a.cases.split(","):
        c = cases[key]
        c1g = c.get("c1_gamma", 0.3)
        params = FlockingParams.paper(c1_gamma=c1g, c2_gamma=2.0 * np.sqrt(c1g))
        t0 = time.process_time()
        run = pm.simulate(c["q0"], c["p0"], params, D, steps=c["steps"], dt=c["dt"],
                          target=None if c["target"] is None else pm.moving_target(*c["target"]),
                          obstacles=[Circle(center=y, radius=r) for y, r in c.get("circles", ())],
                          scheme="symplectic", every=25)
        row = dict(case=c["name"], ours=_diag(run.q, run.p), cpu_s=round(time.process_time() - t0, 1),
                   components_max=int(run.diagnostics.components.max()), min_clearance=run.min_clearance)
        if ref is not None:
            q, p = _reference(ref, c)
            row.update(reference=_diag(q, p), max_position_difference_m=float(np.max(np.abs(run.q - q))))
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
