"""Parameters of the virtual-potential guidance (secs. 2.3, 2.4, 3, 5.4).

The chapter gives the forms of the potentials but none of the numbers; the defaults here are ours,
chosen for NPS AUV II formations (f = 30 m cell, cruise ~1.5 m/s, turning radius ~20 m) and checked
by tests/test_lattice.py and tests/test_rotor.py. Forces are accelerations (m/s^2): the chapter's
eqs. 7 and 26 are read with an implicit unit gain, so that A_plus and A_r carry metres.
"""
from __future__ import annotations

from dataclasses import dataclass

from config.fields import param


MIN_POSITIVE = 1e-6   # floor of the positive gains, lengths and limits (d_c = 5e-324 squared is 0)


@dataclass(frozen=True, kw_only=True)
class GuidanceParams:
    """Gains of the potential field, formation cell, command envelope and guidance sample time."""

    law: str = param("potentials", "-", "issue 24",
                     "guidance law (vehicle/guidance/laws): 'potentials' (the chapter's, eq. 2) or "
                     "'flocking' (Olfati-Saber 2006, Algorithm 3; its gains in [flocking])")
    # --- obstacles, eqs. 6-7 ---
    A_plus: float = param(35.0, "m", "ours (eq. 6-7, A^+; sims 1-2)",
                          "obstacle range scale: a_o(d) = A+/d^2 exp(A+/d); balances A_0 at ~25 m (braking distance and ~20 m turning radius of the AUV)")
    obstacle_saturation: float = param(1.0, "m/s^2", "ours (SEED-NOTES: eqs. 6-7 overflow)",
                                       "cap on obstacle and rotor force magnitudes; below the distance"
                                       " where it is reached (and inside) the potential is linear")
    # --- way-point, eqs. 8-10 ---
    A_p: float = param(0.005, "1/s^2", "ours (eq. 8, A_p^-)",
                       "proportional way-point attraction inside d_0 = A_0/A_p")
    A_0: float = param(0.225, "m/s^2", "ours (eq. 8, A_0^-; cruise A_0/damping = 1.5 m/s)",
                       "constant way-point attraction beyond d_0 (magnitude min(A_p d, A_0))")
    waypoint_group_radius: float = param(60.0, "m", "ours (eq. 21, second term, evaluated at a centroid; 2 f)",
                                         "the way-point term is evaluated at the centroid of the vehicle "
                                         "and the peers within this radius (a common force on the group, "
                                         "no squeeze of the lattice); 0 = at the vehicle (the chapter)")
    # --- cell vertices, eqs. 11-16 ---
    A_c: float = param(0.06, "m/s^2", "ours (eq. 11, A_c^-; stiffness within the AUV's lateral authority)",
                       "peak vertex attraction, reached at d = d_c (formation keeping beats A_0)")
    d_c: float = param(10.0, "m", "ours (eq. 11, d_c)",
                       "distance of peak vertex attraction; <= f/3 keeps neighbouring cells from "
                       "pulling a settled square together; sets the capture range (~3 d_c)")
    # --- rotor, eqs. 25-29 ---
    A_r: float = param(35.0, "m", "ours (eq. 26, A^(r); = A_plus)",
                       "rotor range scale: a_r(d) = A_r/d^2 exp(A_r/d), tangential to obstacles;"
                       " 0 turns the rotor off")
    rotor_align_tol: float = param(1e-6, "1", "ours (eq. 29, case r_i = 1)",
                                   "relative asymmetry of a group's lateral extent (and sine of the "
                                   "velocity's lateral part) below which the rotor side counts as tied")
    rotor_group_gap: float = param(50.0, "m", "ours (sec. 2.4; issue 11: one circulation per blocking group)",
                                   "obstacles closer than this (about two stand-offs, where a_o = A_0 at"
                                   " ~25 m) form one group that shares one rotor side")
    rotor_switch_ratio: float = param(2.0, "1", "ours (issue 11: rotor hysteresis)",
                                      "a group's rotor side is kept until it needs this many times the"
                                      " other side's lateral excursion round the group")
    rotor_tie_break: str = param("position", "-", "ours (eq. 29, case r_i = 1)",
                                 "how the rotor side is picked: 'position' (the group's extent seen "
                                 "from the vehicle, then the velocity on a tie) or 'velocity' "
                                 "(velocity first, as eq. 29 prints for r_i = 1, then the extent)",
                                 choices=("position", "velocity"))
    # --- dissipation, sec. 2.1 ---
    damping: float = param(0.15, "1/s", "ours (sec. 2.1: the chapter relies on lag for dissipation)",
                           "viscous term -damping * v added to f; the guidance's velocity command is a "
                           "double integrator of f, which lag alone does not damp. 0 = the chapter's field")
    # --- formation, sec. 3 ---
    f: float = param(30.0, "m", "ours (sec. 3, f)", "square-cell size: vertices at x_j + f (+-1, 0), x_j + f (0, +-1)")
    A_peer: float = param(7.5, "m", "ours (sec. 3: peers are obstacles, eq. 6-7 form)",
                          "range scale of the peers' safety-disc repulsion; separate from A_plus so that "
                          "a long obstacle stand-off does not push a settled lattice apart")
    safety_radius: float = param(10.0, "m", "ours (sec. 2, O_j^(ag))",
                                 "radius of the safety disc around each peer (a circle obstacle, "
                                 "gain A_peer); large enough to break two points sharing a vertex")
    # --- command envelope, sec. 5.4 ---
    u_max: float = param(1.8, "m/s", "ours (propeller limit 1.88 m/s)", "maximum commanded speed (eq. 85)")
    udot_max: float = param(0.15, "m/s^2", "ours", "maximum commanded surge acceleration (eq. 86)")
    r_max: float = param(0.08, "rad/s", "ours (~19 m turning radius at 1.5 m/s)",
                         "maximum commanded yaw rate (eq. 87)")
    rdot_max: float = param(0.4, "rad/s^2", "ours (r_prev is the measured rate, see docs/guidance.md)", "maximum commanded yaw acceleration (eq. 88)")
    hold_speed: float = param(1e-3, "m/s", "ours (issue 11: parking heading reversal)",
                              "below this commanded speed |V| the direction of V is meaningless: the "
                              "heading holds (or turns at the rate limit) instead of following atan2")
    u_min: float = param(0.0, "m/s", "ours (not in the chapter; 0 = eqs. 85-88)",
                         "minimum commanded speed, approached at udot_max, so that the vehicle can "
                         "always turn; 0 gives the chapter's set (85-88) exactly")
    turn_speed: float = param(0.3, "m/s", "ours (not in the chapter; an AUV cannot back up)",
                              "a force behind the beam turns the vehicle around at this speed; 0 = off "
                              "(the chapter's point-mass reading)")
    turn_force_min: float = param(0.15, "m/s^2", "ours",
                                  "smallest backward force that triggers a turn-around")
    park_force: float = param(0.1, "m/s^2", "ours (sec. 6.1: the AUVs park in formation)",
                              "below this potential force the vehicle brakes to a stop and holds no "
                              "lateral demand; 0 = off")
    unpark_factor: float = param(3.0, "1", "ours",
                                 "a vehicle at rest (slower than rest_speed) leaves its parking spot only "
                                 "when the pull exceeds unpark_factor * park_force")
    rest_speed: float = param(0.05, "m/s", "ours", "below this speed a vehicle counts as at rest (parked)")
    park_against_current: bool = param(False, "-", "ours (issue 21: station keeping)",
                                       "in a current (estimated), a parked vehicle stems it (heads into the "
                                       "estimated current at its speed: at rest over ground) instead of "
                                       "stopping in the water and drifting; off = the conditioning's parking")
    turn_side_keep: float = param(0.3, "1", "ours",
                                  "a turn-around keeps the current turning side (sign of r) while the "
                                  "force is within asin(turn_side_keep) of dead astern")
    T: float = param(0.2, "s", "ours", "guidance sample time")

    def __post_init__(self) -> None:
        from vehicle.guidance.laws import LAWS   # the registry imports this module
        if self.law not in LAWS:
            raise ValueError(f"law: unknown guidance law {self.law!r}; choose one of {sorted(LAWS)}")
        positive = ("A_plus", "A_peer", "obstacle_saturation", "A_p", "A_0", "A_c", "d_c", "f",
                    "u_max", "udot_max", "r_max", "rdot_max", "T")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= MIN_POSITIVE and value < float("inf")):
                raise ValueError(f"GuidanceParams.{name} must be a positive finite number (>= {MIN_POSITIVE}: "
                                 f"the fields square lengths and gains), got {value!r}")
        if not self.rotor_switch_ratio >= 1.0:
            raise ValueError(f"GuidanceParams.rotor_switch_ratio must be >= 1, got {self.rotor_switch_ratio}")
        for name in ("A_r", "rotor_group_gap", "hold_speed", "safety_radius", "u_min", "rotor_align_tol", "damping", "turn_speed",
                     "turn_force_min", "turn_side_keep", "waypoint_group_radius", "park_force",
                     "unpark_factor", "rest_speed"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value < float("inf")):
                raise ValueError(f"GuidanceParams.{name} must be a non-negative finite number, got {value!r}")
        if self.rotor_tie_break not in ("position", "velocity"):
            raise ValueError(f"GuidanceParams.rotor_tie_break must be 'position' or 'velocity', "
                             f"got {self.rotor_tie_break!r}")
        if self.u_min > self.u_max:
            raise ValueError(f"GuidanceParams.u_min ({self.u_min}) exceeds u_max ({self.u_max})")
        if self.safety_radius >= self.f:
            raise ValueError(f"GuidanceParams.safety_radius ({self.safety_radius}) must be smaller "
                             f"than the cell size f ({self.f})")

    @property
    def d_0(self) -> float:
        """Radius of proportional way-point attraction, d_0 = A_0 / A_p (eq. 8)."""
        return self.A_0 / self.A_p
