"""Parameters of Olfati-Saber's flocking law (IEEE TAC 51(3) 2006, Algorithm 3; issue 24).

The shape parameters (eps, a, b, h, the range ratios) are the paper's section VIII values. The gains
c1/c2 of the defaults are ours, scaled for NPS AUV II on the chapter's conditioning (docs/guidance.md,
"Flocking"): the paper's point-mass gains (c1_alpha = 3, c1_beta = 1500, as in the public
reproduction) ask for accelerations of many m/s^2, two orders above what the AUV's envelope passes
(udot_max 0.15 m/s^2, r_max u ~ 0.12 m/s^2); :meth:`FlockingParams.paper` gives those point-mass
values (the law-alone reproduction of tests/test_flocking_pointmass.py).

The desired distance d is the formation's cell size ``[guidance] f`` (one lattice for both laws).
Lengths are metres and the sigma-norm is taken of vectors in metres, as in the paper.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from config.fields import param

_PAPER = "Olfati-Saber 2006, sec. VIII"


@dataclass(frozen=True, kw_only=True)
class FlockingParams:
    """Olfati-Saber's Algorithm 3: alpha (peers), beta (obstacles), gamma (way-point) terms."""

    eps: float = param(0.1, "1/m^2", _PAPER, "sigma-norm parameter: sigma(z) = (sqrt(1 + eps z.z) - 1)/eps (eq. 8)")
    a: float = param(5.0, "1", _PAPER, "action phi's lower level, 0 < a <= b (eq. 15)")
    b: float = param(5.0, "1", _PAPER, "action phi's upper level (eq. 15)")
    h_alpha: float = param(0.2, "1", _PAPER, "bump rho_h of the alpha terms: 1 on [0, h) (eq. 10)")
    h_beta: float = param(0.9, "1", _PAPER, "bump rho_h of the beta terms (eq. 56)")
    range_ratio: float = param(1.2, "1", _PAPER, "kappa = r/d: interaction range r = kappa d, > 1 (eq. 5)")
    obstacle_distance_ratio: float = param(0.6, "1", _PAPER, "d'/d: obstacle stand-off d' (eq. 56)")
    obstacle_range_ratio: float = param(1.2, "1", _PAPER, "r'/d': obstacle interaction range r' (eq. 57)")
    c1_alpha: float = param(0.015, "m/s^2 per sigma-unit", "ours (AUV envelope; paper point mass: 3)",
                            "gain of the alpha gradient term (eq. 59, first sum)")
    c2_alpha: float = param(0.25, "1/s", "ours (~ 2 sqrt(c1_alpha), the reproduction's rule)",
                            "gain of the alpha velocity consensus (eq. 59, second sum)")
    c1_beta: float = param(0.05, "m/s^2 per sigma-unit", "ours (AUV envelope; paper point mass: 1500)",
                           "gain of the beta (obstacle) gradient term (eq. 59)")
    c2_beta: float = param(0.45, "1/s", "ours (~ 2 sqrt(c1_beta))",
                           "gain of the beta velocity term: removes the velocity towards the obstacle")
    c1_gamma: float = param(0.0015, "1/s^2", "ours (tuned on sim1 seed 1: linear over 150 m, so the front and "
                            "rear of the group are pulled alike and the lattice is not squeezed on arrival)",
                            "gain of the gamma (way-point) position feedback (eq. 59, last term)")
    c2_gamma: float = param(0.15, "1/s", "ours (= the chapter law's damping; cruise c1 L / c2 = 1.5 m/s)",
                            "gain of the gamma velocity feedback -c2 (p - p_r), p_r = 0 at a way-point")
    gamma_saturation_m: float = param(150.0, "m", "ours (c1_gamma L = 0.225 m/s^2, the chapter law's A_0)",
                                      "L of the bounded gamma term -c1 e/sqrt(1 + e.e/L^2), e = q - q_r: "
                                      "linear inside L, at most c1 L beyond (the paper's sigma_1 form "
                                      "is L = 1 m); 0 = linear (the public reproduction)")

    def __post_init__(self) -> None:
        for name in ("eps", "a", "b"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.a > self.b:
            raise ValueError(f"a ({self.a}) must not exceed b ({self.b}): the action needs 0 < a <= b (eq. 15)")
        for name in ("h_alpha", "h_beta"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < 1.0):
                raise ValueError(f"{name} must lie in (0, 1), got {v!r}")
        if not (isinstance(self.range_ratio, (int, float)) and math.isfinite(self.range_ratio)
                and self.range_ratio > 1.0):
            raise ValueError(f"range_ratio must be > 1 (the interaction range r = range_ratio * d must "
                             f"exceed the desired distance d), got {self.range_ratio!r}")
        for name in ("obstacle_distance_ratio", "obstacle_range_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not self.obstacle_range_ratio > 1.0:
            raise ValueError(f"obstacle_range_ratio must be > 1 (r' > d'), got {self.obstacle_range_ratio!r}")
        for name in ("c1_alpha", "c2_alpha", "c1_beta", "c2_beta", "c1_gamma", "c2_gamma",
                     "gamma_saturation_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def paper(cls, **changes) -> FlockingParams:
        """The point-mass setting of sec. VIII with the public reproduction's gains
        (AIMSLab-IIITAllahabad/alpha-lattice-flocking: c1_alpha = 3, c1_beta = 1500, c1_gamma 0.3 free
        flocking / 2 with obstacles, every c2 = 2 sqrt(c1); linear gamma term)."""
        base = dict(c1_alpha=3.0, c2_alpha=2.0 * math.sqrt(3.0), c1_beta=1500.0,
                    c2_beta=2.0 * math.sqrt(1500.0), c1_gamma=0.3, c2_gamma=2.0 * math.sqrt(0.3),
                    gamma_saturation_m=0.0)
        base.update(changes)
        return dataclasses.replace(cls(), **base)
