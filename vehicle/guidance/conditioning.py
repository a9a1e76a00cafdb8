"""Command conditioning of sec. 5.4 (eqs. 81-88, Table 3): clamp f to what the vehicle can do.

f (m/s^2) is split in the heading frame of the previous heading psi: f_par along
e_par = (cos psi, sin psi), f_perp along e_perp = (-sin psi, cos psi) (starboard). The naive new
velocity (Euler backwards, eqs. 81-83) is, in that frame, V = (u_prev + T f_par, T f_perp).
The envelope (u_max, udot_max, r_max, rdot_max) makes the admissible set an annular sector in V:

    rho_lo <= |V| <= rho_hi,   theta_lo <= angle(V) <= theta_hi,

    rho_hi   = min(u_max, u_prev + T udot_max)                       (eqs. 85, 86)
    rho_lo   = max(u_prev - T udot_max, min(u_min, rho_hi), 0)       (eq. 86, plus u_min)
    theta_hi = min(T r_max,  T r_prev + T^2 rdot_max)                (eqs. 87, 88)
    theta_lo = max(-T r_max, T r_prev - T^2 rdot_max)

Decisions (one line each):
- eq. 88 is read as |angle/T - r_prev| <= T rdot_max (the printed T^2/2 factor is dropped).
- u_min (not in the chapter) keeps the commanded speed from falling below u_min (approached at
  udot_max), so a vehicle at rest can still turn; u_min = 0 gives exactly eqs. 85-88.
- If the state is outside the envelope (u_prev > u_max + T udot_max, |r_prev| > r_max + T rdot_max)
  the set would be empty; the rate limits (86, 88) then win: slow down / unwind at the maximal rate.
- Negative u_prev (backing) is treated as 0 in the geometry.
- Table 3 is applied as printed (accelerating: keep the lateral part, put V on the outer circle, then
  project onto the violated angle ray; braking: keep the braking part, shrink the lateral part),
  using the violated bound of the asymmetric angle interval as psi_crit and rho_hi in place of
  u_max/T in the braking branch; an inner-bound violation is fixed radially. If the result is
  still outside the set (Table 3 does not guarantee it), the Euclidean projection onto the annular
  sector finishes the job.
- Heading hold (issue 11): below ``hold_speed`` the direction of V is meaningless (braking to rest
  leaves a round-off V of ~1e-18 m/s whose atan2 flipped the commanded heading by pi and asked for
  r_c ~ -15.7 rad/s); there the angle of V is taken as the admissible angle nearest to 0: the
  heading holds, or turns at the rate limit when r_prev is too large to stop in one sample.
- Feasible set of the output (tested over 200 000 random draws): with u+ = max(u_prev, 0), every
  command is finite, rho_lo <= u_c <= rho_hi, udot_c = (u_c - u+)/T, theta_lo <= T r_c <= theta_hi
  and psi_c = wrap(psi_prev + T r_c) in (-pi, pi]. For a state inside the envelope that is
  0 <= u_c <= u_max, |udot_c| <= udot_max, |r_c| <= r_max, |r_c - r_prev| <= T rdot_max.
- Non-finite inputs are read as 0 (no force, at rest, no yaw rate, heading 0) and forces above
  ``MAX_FORCE`` are scaled down to it (same direction), so no NaN leaves ``condition``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from config.angles import wrap_angle
from vehicle import kernels
from vehicle.control import Command
from vehicle.guidance.params import GuidanceParams

# numerical slack of the admissibility test (speeds in m/s, angles in rad)
ADMISSIBLE_TOL = 1e-9
# smallest |V| (m/s) that is scaled radially onto the inner circle; below it V is replaced by rho_lo e_par
MIN_SCALABLE = 1e-150
# forces (m/s^2) above this magnitude are scaled down to it before conditioning (no overflow)
MAX_FORCE = 1e12


@dataclass(frozen=True)
class Envelope:
    """Bounds of the admissible annular sector in V (each an array broadcast over the batch)."""

    rho_lo: np.ndarray
    rho_hi: np.ndarray
    theta_lo: np.ndarray
    theta_hi: np.ndarray


def envelope(u_prev, r_prev, params: GuidanceParams) -> Envelope:
    """The admissible annular sector for previous speed u_prev (m/s) and yaw rate r_prev (rad/s)."""
    T = params.T
    u = np.maximum(np.asarray(u_prev, dtype=float), 0.0)
    r = np.asarray(r_prev, dtype=float)
    rho_hi = np.minimum(params.u_max, u + T * params.udot_max)  # eqs. 85, 86
    rho_lo_rate = np.maximum(u - T * params.udot_max, 0.0)  # eq. 86
    overspeed = rho_lo_rate > rho_hi
    rho_hi = np.where(overspeed, rho_lo_rate, rho_hi)
    rho_lo = np.maximum(rho_lo_rate, np.minimum(params.u_min, rho_hi))
    th_lo_88 = T * r - T * T * params.rdot_max  # eq. 88
    th_hi_88 = T * r + T * T * params.rdot_max
    th_lo = np.maximum(-T * params.r_max, th_lo_88)  # eq. 87
    th_hi = np.minimum(T * params.r_max, th_hi_88)
    empty = th_lo > th_hi
    th_fix = np.where(th_lo_88 > T * params.r_max, th_lo_88, th_hi_88)
    th_lo = np.where(empty, th_fix, th_lo)
    th_hi = np.where(empty, th_fix, th_hi)
    return Envelope(rho_lo=rho_lo, rho_hi=rho_hi, theta_lo=th_lo, theta_hi=th_hi)


def _angle(v_par, v_perp, env: Envelope, hold: float = 0.0):
    """angle(V), with the convention for |V| <= hold (the admissible angle nearest to 0)."""
    rho = np.hypot(v_par, v_perp)
    return np.where(rho > hold, np.arctan2(v_perp, v_par), np.clip(0.0, env.theta_lo, env.theta_hi))


def is_admissible(v_par, v_perp, env: Envelope, tol: float = ADMISSIBLE_TOL, hold: float = 0.0):
    """Whether V lies in the annular sector (up to tol in m/s and rad); below ``hold`` (and tol)
    the angle is the convention of :func:`_angle`."""
    rho = np.hypot(v_par, v_perp)
    theta = _angle(v_par, v_perp, env, hold)
    radial = (rho >= env.rho_lo - tol) & (rho <= env.rho_hi + tol)
    angular = (theta >= env.theta_lo - tol) & (theta <= env.theta_hi + tol)
    return radial & (angular | (rho <= tol))


def project_to_sector(v_par, v_perp, env: Envelope):
    """Nearest point of the annular sector to V (Euclidean); the sector is narrower than pi."""
    v_par = np.asarray(v_par, dtype=float)
    v_perp = np.asarray(v_perp, dtype=float)
    rho = np.hypot(v_par, v_perp)
    theta = np.where(rho > 0.0, np.arctan2(v_perp, v_par), 0.0)
    inside = (theta >= env.theta_lo) & (theta <= env.theta_hi)
    # within the angular range: clamp the radius along the same ray
    r_in = np.clip(rho, env.rho_lo, env.rho_hi)
    best_par = r_in * np.cos(theta)
    best_perp = r_in * np.sin(theta)
    # outside: the nearer of the two bounding radial segments
    cands = []
    for beta in (env.theta_lo, env.theta_hi):
        c, s = np.cos(beta), np.sin(beta)
        t = np.clip(v_par * c + v_perp * s, env.rho_lo, env.rho_hi)
        cands.append((t * c, t * s))
    (p0, q0), (p1, q1) = cands
    first = (p0 - v_par) ** 2 + (q0 - v_perp) ** 2 <= (p1 - v_par) ** 2 + (q1 - v_perp) ** 2
    seg_par = np.where(first, p0, p1)
    seg_perp = np.where(first, q0, q1)
    return np.where(inside, best_par, seg_par), np.where(inside, best_perp, seg_perp)


@dataclass(frozen=True)
class ClampInfo:
    """Which stages acted (boolean arrays): Table 3 radial branch, angle branch, final projection."""

    radial: np.ndarray
    angular: np.ndarray
    projected: np.ndarray


def clamp_force(f_par, f_perp, u_prev, r_prev, params: GuidanceParams, return_info: bool = False):
    """Clamp f (heading frame, m/s^2) into the admissible set by Table 3 (+ final projection).

    Vectorized over any broadcastable shapes. Returns (f_par, f_perp) or (f_par, f_perp, ClampInfo).
    Admissible inputs are returned unchanged.
    """
    T = params.T
    f_par = np.asarray(f_par, dtype=float)
    f_perp = np.asarray(f_perp, dtype=float)
    f_par, f_perp, u_prev, r_prev = np.broadcast_arrays(f_par, f_perp, np.asarray(u_prev, float),
                                                        np.asarray(r_prev, float))
    env = envelope(u_prev, r_prev, params)
    u = np.maximum(u_prev, 0.0)
    vp = u + T * f_par  # eqs. 81-83: V = u e_par + T f
    vq = T * f_perp
    rho = np.hypot(vp, vq)
    sq = np.where(vq < 0.0, -1.0, 1.0)

    # --- Table 3, first block: if not (85) or (86) ---
    too_fast = rho > env.rho_hi + ADMISSIBLE_TOL
    too_slow = rho < env.rho_lo - ADMISSIBLE_TOL
    accel = f_par > 0.0
    # accelerating: keep lateral priority, put V on the outer circle
    vq_a = sq * np.minimum(np.abs(vq), env.rho_hi)
    vp_a = np.sqrt(np.maximum(env.rho_hi ** 2 - vq_a ** 2, 0.0))
    # braking: limit the braking, then shrink the lateral part to the outer circle
    vp_b = np.maximum(vp, env.rho_lo)
    vq_b = sq * np.minimum(np.abs(vq), np.sqrt(np.maximum(env.rho_hi ** 2 - vp_b ** 2, 0.0)))
    # inner violation (only possible with u_min or rounding): radial scaling up to rho_lo
    tiny = rho > MIN_SCALABLE  # a subnormal |V| would overflow the scale (inf * 0 = nan)
    scale = env.rho_lo / np.where(tiny, rho, 1.0)
    vp_s = np.where(tiny, vp * scale, env.rho_lo)
    vq_s = np.where(tiny, vq * scale, 0.0)
    radial = too_fast | too_slow
    vp = np.where(too_fast & accel, vp_a, np.where(too_fast, vp_b, np.where(too_slow & accel, vp_s,
                                                                              np.where(too_slow, vp_b, vp))))
    vq = np.where(too_fast & accel, vq_a, np.where(too_fast, vq_b, np.where(too_slow & accel, vq_s,
                                                                              np.where(too_slow, vq_b, vq))))

    # --- Table 3, second block: if (87) or (88) is violated ---
    theta = _angle(vp, vq, env, params.hold_speed)
    over = theta > env.theta_hi + ADMISSIBLE_TOL
    under = theta < env.theta_lo - ADMISSIBLE_TOL
    angular = (over | under) & (np.hypot(vp, vq) > 0.0)
    psi_crit = np.where(over, env.theta_hi, env.theta_lo)
    c, s = np.cos(psi_crit), np.sin(psi_crit)
    dot = vp * c + vq * s
    vp_proj = dot * c  # accelerating: orthogonal projection onto the ray psi_crit
    vp_ang = np.where(accel, vp_proj, vp)
    vq_ang = vp_ang * np.tan(psi_crit)  # then f_perp = (f_par + u/T) tan psi_crit
    vp = np.where(angular, vp_ang, vp)
    vq = np.where(angular, vq_ang, vq)

    # --- heading hold: a V below hold_speed pointing outside the angle range (e.g. a round-off
    # V astern when braking to rest) is turned onto the admissible angle nearest to 0 ---
    rho2 = np.hypot(vp, vq)
    raw = np.arctan2(vq, vp)
    flip = ((rho2 > 0.0) & (rho2 <= params.hold_speed)
            & ((raw < env.theta_lo - ADMISSIBLE_TOL) | (raw > env.theta_hi + ADMISSIBLE_TOL)))
    th_hold = np.clip(0.0, env.theta_lo, env.theta_hi)
    vp = np.where(flip, rho2 * np.cos(th_hold), vp)
    vq = np.where(flip, rho2 * np.sin(th_hold), vq)
    angular = angular | flip

    # --- guarantee: project what Table 3 left outside ---
    projected = ~is_admissible(vp, vq, env, hold=params.hold_speed)
    pp, pq = project_to_sector(vp, vq, env)
    vp = np.where(projected, pp, vp)
    vq = np.where(projected, pq, vq)

    out_par = (vp - u) / T
    out_perp = vq / T
    # untouched inputs come back bit-identical
    touched = radial | angular | projected
    out_par = np.where(touched, out_par, f_par)
    out_perp = np.where(touched, out_perp, f_perp)
    if return_info:
        return out_par, out_perp, ClampInfo(radial=radial, angular=angular, projected=projected)
    return out_par, out_perp


def heading_frame(f, psi):
    """Global f (..., 2) -> (f_par, f_perp) in the heading frame of psi (rad)."""
    f = np.asarray(f, dtype=float)
    c, s = np.cos(psi), np.sin(psi)
    return f[..., 0] * c + f[..., 1] * s, -f[..., 0] * s + f[..., 1] * c


def command_from_clamped(f_par, f_perp, u_prev, psi_prev, r_prev, params: GuidanceParams):
    """(udot_c, u_c, r_c, psi_c) arrays from an admissible heading-frame f (eqs. 81-84).

    Below ``hold_speed`` the heading holds (or turns at the rate limit); udot_c is taken from
    u+ = max(u_prev, 0), the speed the geometry uses, so that |udot_c| <= udot_max also when the
    vehicle drifts astern."""
    T = params.T
    env = envelope(u_prev, r_prev, params)
    u = np.maximum(np.asarray(u_prev, dtype=float), 0.0)
    vp = u + T * np.asarray(f_par, dtype=float)
    vq = T * np.asarray(f_perp, dtype=float)
    u_c = np.clip(np.hypot(vp, vq), env.rho_lo, env.rho_hi)  # eq. 81 (clip: round-off only)
    theta = np.clip(_angle(vp, vq, env, params.hold_speed), env.theta_lo, env.theta_hi)
    udot_c = (u_c - u) / T  # eq. 82
    r_c = theta / T  # eq. 83
    psi_c = wrap_angle(np.asarray(psi_prev, dtype=float) + theta)
    return udot_c, u_c, r_c, psi_c


def turn_around(f_par, f_perp, u_prev, params: GuidanceParams, r_prev=0.0):
    """An AUV cannot back up (our addition to sec. 5.4): a force behind the beam (f_par < 0) of at
    least ``turn_force_min`` is read as "turn around": the lateral part becomes |f| on the side of
    f_perp (starboard on an exact tie) and the surge part drives the speed towards ``turn_speed``,
    at which the rudder can turn the vehicle. Smaller or forward forces pass unchanged (a vehicle
    parked at its vertex stays parked).

    The decision and |f| use the potential force only: the viscous term -damping * v (field.py)
    always points astern and would otherwise make every moving vehicle turn round; it is added
    back here as +damping * u along e_par (v ~ u e_par) and kept in the returned surge part.
    The side is that of f_perp, except when the force is nearly dead astern (|f_perp| below
    ``turn_side_keep`` |f|): then the vehicle keeps turning the way it already turns (sign of
    r_prev), so that noise on f_perp does not flip the rudder at every sample."""
    f_par = np.asarray(f_par, dtype=float)
    f_perp = np.asarray(f_perp, dtype=float)
    u = np.maximum(np.asarray(u_prev, dtype=float), 0.0)
    f_pot = f_par + params.damping * u
    mag = np.hypot(f_pot, f_perp)
    behind = (f_pot < 0.0) & (mag >= params.turn_force_min)
    side = np.where(f_perp < 0.0, -1.0, 1.0)
    r = np.asarray(r_prev, dtype=float)
    keep = (np.abs(f_perp) < params.turn_side_keep * mag) & (r != 0.0)
    side = np.where(keep, np.sign(r), side)
    drive = np.clip((params.turn_speed - u) / params.T, -params.udot_max, params.udot_max)
    return np.where(behind, drive, f_par), np.where(behind, side * mag, f_perp)


def park(f_par, f_perp, u_prev, params: GuidanceParams):
    """Parking (our addition, sec. 6.1 "the AUVs have parked"): when the potential force (f without
    the viscous term, see :func:`turn_around`) is weaker than ``park_force``, the vehicle is where
    the field wants it up to what it could correct at low speed; it brakes (at most udot_max) and
    holds no lateral demand, instead of creeping and turning on its 16 m circle around the spot."""
    f_par = np.asarray(f_par, dtype=float)
    f_perp = np.asarray(f_perp, dtype=float)
    u = np.maximum(np.asarray(u_prev, dtype=float), 0.0)
    # a vehicle already at rest stays parked until the pull is unpark_factor times stronger
    # (hysteresis, so that residual formation forces do not start it creeping again)
    threshold = np.where(u < params.rest_speed, params.park_force * params.unpark_factor, params.park_force)
    weak = np.hypot(f_par + params.damping * u, f_perp) < threshold
    brake = -np.minimum(u / params.T, params.udot_max)
    return np.where(weak, brake, f_par), np.where(weak, 0.0, f_perp)


def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, 0.0)


def condition_batch(f, u_prev, psi_prev, r_prev, params: GuidanceParams):
    """Vectorized :func:`condition`: f (..., 2) global frame; returns (udot_c, u_c, r_c, psi_c) arrays.

    Every output lies in the feasible set of the module docstring, for every input (non-finite
    inputs are read as 0, forces above MAX_FORCE scaled down to it)."""
    f = _finite(f)
    mag = np.hypot(f[..., 0], f[..., 1])
    f = f * np.minimum(1.0, MAX_FORCE / np.where(mag > 0.0, mag, 1.0))[..., None]
    u_prev, psi_prev, r_prev = _finite(u_prev), _finite(psi_prev), _finite(r_prev)
    f_par, f_perp = heading_frame(f, psi_prev)
    if params.park_force > 0:
        f_par, f_perp = park(f_par, f_perp, u_prev, params)
    if params.turn_speed > 0:
        f_par, f_perp = turn_around(f_par, f_perp, u_prev, params, r_prev)
    f_par, f_perp = clamp_force(f_par, f_perp, u_prev, r_prev, params)
    return command_from_clamped(f_par, f_perp, u_prev, psi_prev, r_prev, params)


def condition(f, u_prev: float, psi_prev: float, r_prev: float, params: GuidanceParams) -> Command:
    """Clamp the global-frame force f (2,) (from total_force) and form c = [udot_c u_c r_c psi_c].

    Runs the compiled kernel (vehicle.kernels.guidance) unless AUVFLEET_KERNELS=numpy."""
    if kernels.compiled():
        from vehicle.kernels.guidance import call_condition
        return call_condition(f, u_prev, psi_prev, r_prev, params)
    return condition_reference(f, u_prev, psi_prev, r_prev, params)


def condition_reference(f, u_prev: float, psi_prev: float, r_prev: float, params: GuidanceParams) -> Command:
    """The readable numpy implementation of :func:`condition` (the kernels' oracle)."""
    udot_c, u_c, r_c, psi_c = condition_batch(np.asarray(f, dtype=float).reshape(2), u_prev, psi_prev,
                                              r_prev, params)
    return Command(udot_c=float(udot_c), u_c=float(u_c), r_c=float(r_c), psi_c=float(psi_c))
