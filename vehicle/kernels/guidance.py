"""Compiled guidance (secs. 2, 3, 5.4): potentials, lattice, rotor, the total field, conditioning.

Oracles (kept readable, vectorized numpy): ``vehicle.guidance.potentials`` (obstacle, way-point and
vertex terms), ``.lattice.lattice_forces``, ``.rotor.rotor_forces``, ``.field.total_force_batch`` and
``.field.waypoint_reference``, ``.conditioning`` (``envelope``, ``clamp_force`` with the final
projection, ``park``, ``turn_around``, ``command_from_clamped``). The kernels repeat that arithmetic
one scalar at a time, in the same order where it matters, so compiled == reference to rounding
(tests/test_kernels_guidance.py checks 1e-12 relative on random inputs for every kernel).

Parameters are packed once per GuidanceParams object into a float array (:func:`pack_params`,
indices ``P_*`` below); obstacles once per tick (``vehicle.kernels.obstacles.pack_obstacle_array``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from vehicle.kernels.obstacles import circle_dn, distance_normal_into, obstacle_array

# --- packed GuidanceParams: indices into the float array of pack_params ---
P_A_PLUS = 0
P_SAT = 1
P_DS_PLUS = 2  # saturation distance of the obstacle term (Lambert W, computed in Python)
P_A_P = 3
P_A_0 = 4
P_GROUP_R = 5
P_A_C = 6
P_D_C = 7
P_A_R = 8
P_DS_R = 9
P_ALIGN_TOL = 10
P_TIE_VELOCITY = 11  # 1.0: rotor_tie_break == "velocity"
P_DAMPING = 12
P_F = 13
P_A_PEER = 14
P_DS_PEER = 15
P_SAFETY_R = 16
P_T = 17
P_U_MAX = 18
P_UDOT_MAX = 19
P_R_MAX = 20
P_RDOT_MAX = 21
P_U_MIN = 22
P_TURN_SPEED = 23
P_TURN_FORCE_MIN = 24
P_PARK_FORCE = 25
P_UNPARK = 26
P_REST_SPEED = 27
P_TURN_SIDE_KEEP = 28
P_SWITCH_RATIO = 29  # rotor hysteresis (group sides)
P_HOLD_SPEED = 30  # heading hold below this |V| (issue 11)
N_PARAMS = 31

# parts rows of total_force (ForceParts order)
PART_OBSTACLES, PART_ROTOR, PART_WAYPOINT, PART_VERTICES, PART_PEERS, PART_DAMPING = range(6)

# the oracle's constants (vehicle.guidance.conditioning)
ADMISSIBLE_TOL = 1e-9
MIN_SCALABLE = 1e-150
MAX_FORCE = 1e12


def pack_params(params) -> np.ndarray:
    """GuidanceParams -> float array (N_PARAMS,) with the saturation distances precomputed."""
    from vehicle.guidance.potentials import saturation_distance

    p = np.zeros(N_PARAMS)
    p[P_A_PLUS] = params.A_plus
    p[P_SAT] = params.obstacle_saturation
    p[P_DS_PLUS] = saturation_distance(params.A_plus, params.obstacle_saturation)
    p[P_A_P] = params.A_p
    p[P_A_0] = params.A_0
    p[P_GROUP_R] = params.waypoint_group_radius
    p[P_A_C] = params.A_c
    p[P_D_C] = params.d_c
    p[P_A_R] = params.A_r
    p[P_DS_R] = saturation_distance(params.A_r, params.obstacle_saturation) if params.A_r > 0 else 1.0
    p[P_ALIGN_TOL] = params.rotor_align_tol
    p[P_TIE_VELOCITY] = 1.0 if params.rotor_tie_break == "velocity" else 0.0
    p[P_DAMPING] = params.damping
    p[P_F] = params.f
    p[P_A_PEER] = params.A_peer
    p[P_DS_PEER] = saturation_distance(params.A_peer, params.obstacle_saturation)
    p[P_SAFETY_R] = params.safety_radius
    p[P_T] = params.T
    p[P_U_MAX] = params.u_max
    p[P_UDOT_MAX] = params.udot_max
    p[P_R_MAX] = params.r_max
    p[P_RDOT_MAX] = params.rdot_max
    p[P_U_MIN] = params.u_min
    p[P_TURN_SPEED] = params.turn_speed
    p[P_TURN_FORCE_MIN] = params.turn_force_min
    p[P_PARK_FORCE] = params.park_force
    p[P_UNPARK] = params.unpark_factor
    p[P_REST_SPEED] = params.rest_speed
    p[P_TURN_SIDE_KEEP] = params.turn_side_keep
    p[P_SWITCH_RATIO] = params.rotor_switch_ratio
    p[P_HOLD_SPEED] = params.hold_speed
    return p


# ----------------------------------------------------------------------------------------------
# potentials (oracle: vehicle/guidance/potentials.py)

@njit(cache=True)
def obstacle_magnitude(d, A, a_max, d_s):
    """a_o(d) = A/d^2 exp(A/d) (eq. 7) for d > d_s, a_max below (and inside)."""
    if d > d_s:
        s = A / d
        return s / d * math.exp(s)  # eq. 7
    return a_max


@njit(cache=True)
def obstacle_potential(d, A, a_max, d_s):
    """p_o(d) = exp(A/d) - 1 (eq. 6) for d > d_s; linear continuation with slope -a_max below."""
    if d > d_s:
        return math.expm1(A / d)  # eq. 6
    return math.expm1(A / d_s) + a_max * (d_s - d)


@njit(cache=True)
def waypoint_force(x, y, wx, wy, A_p, A_0):
    """min(A_p d, A_0) (w - x)/|w - x| (eq. 21, second term), exactly 0 at w."""
    dx = wx - x
    dy = wy - y
    d = math.hypot(dx, dy)
    if A_p * d <= A_0:
        scale = A_p
    else:
        scale = A_0 / d
    return scale * dx, scale * dy


@njit(cache=True)
def waypoint_potential(d, A_p, A_0):
    """p_w(d) of eq. 8."""
    d_0 = A_0 / A_p
    p_0 = A_0 * A_0 / (2.0 * A_p)
    if d <= d_0:
        return 0.5 * A_p * d * d
    return A_0 * (d - d_0) + p_0


@njit(cache=True)
def vertex_force(x, y, vx, vy, A_c, d_c):
    """(A_c/d_c) exp(1/2 - d^2/(2 d_c^2)) (v - x) (eq. 21, third sum), exactly 0 at the vertex."""
    dx = vx - x
    dy = vy - y
    d2 = dx * dx + dy * dy
    gain = A_c / d_c * math.exp(0.5 - d2 / (2.0 * d_c * d_c))
    return gain * dx, gain * dy


@njit(cache=True)
def vertex_potential(d, A_c, d_c):
    """p_c(d) = -A_c d_c exp(1/2 - d^2/(2 d_c^2)) (eq. 11 renormalized)."""
    return -A_c * d_c * math.exp(0.5 - d * d / (2.0 * d_c * d_c))


# ----------------------------------------------------------------------------------------------
# lattice (oracle: vehicle/guidance/lattice.py)

@njit(cache=True)
def _peer_ok(peers, valid, j):
    return (math.isfinite(peers[j, 0]) and math.isfinite(peers[j, 1])) and valid[j]


@njit(cache=True)
def lattice_forces(x, y, peers, valid, p):
    """(vertex attraction, safety-disc repulsion) summed over the valid finite peers (M, 2)."""
    f = p[P_F]
    A_c = p[P_A_C]
    d_c = p[P_D_C]
    vx_sum = 0.0
    vy_sum = 0.0
    ox_sum = 0.0
    oy_sum = 0.0
    for j in range(peers.shape[0]):
        if not _peer_ok(peers, valid, j):
            continue
        qx = peers[j, 0]
        qy = peers[j, 1]
        # the four vertices x_j + f (1, 0), (0, 1), (-1, 0), (0, -1) (sec. 3), eq. 21 third sum
        ax, ay = vertex_force(x, y, qx + f * 1.0, qy + f * 0.0, A_c, d_c)
        vx_sum += ax
        vy_sum += ay
        ax, ay = vertex_force(x, y, qx + f * 0.0, qy + f * 1.0, A_c, d_c)
        vx_sum += ax
        vy_sum += ay
        ax, ay = vertex_force(x, y, qx + f * -1.0, qy + f * 0.0, A_c, d_c)
        vx_sum += ax
        vy_sum += ay
        ax, ay = vertex_force(x, y, qx + f * 0.0, qy + f * -1.0, A_c, d_c)
        vx_sum += ax
        vy_sum += ay
        # the peer's safety disc: a circle obstacle (eqs. 46-47, 6-7)
        d, nx, ny = circle_dn(x, y, qx, qy, p[P_SAFETY_R])
        a = obstacle_magnitude(d, p[P_A_PEER], p[P_SAT], p[P_DS_PEER])
        ox_sum += a * nx
        oy_sum += a * ny
    return vx_sum, vy_sum, ox_sum, oy_sum


@njit(cache=True)
def lattice_potential(x, y, peers, valid, p):
    """Sum of the vertex (eq. 11) and safety-disc (eq. 6) potentials of the valid peers."""
    f = p[P_F]
    pc = 0.0
    po = 0.0
    for j in range(peers.shape[0]):
        if not _peer_ok(peers, valid, j):
            continue
        qx = peers[j, 0]
        qy = peers[j, 1]
        pc += vertex_potential(math.hypot(x - (qx + f), y - qy), p[P_A_C], p[P_D_C])
        pc += vertex_potential(math.hypot(x - qx, y - (qy + f)), p[P_A_C], p[P_D_C])
        pc += vertex_potential(math.hypot(x - (qx - f), y - qy), p[P_A_C], p[P_D_C])
        pc += vertex_potential(math.hypot(x - qx, y - (qy - f)), p[P_A_C], p[P_D_C])
        d, _, _ = circle_dn(x, y, qx, qy, p[P_SAFETY_R])
        po += obstacle_potential(d, p[P_A_PEER], p[P_SAT], p[P_DS_PEER])
    return pc + po


# ----------------------------------------------------------------------------------------------
# rotor (oracle: vehicle/guidance/rotor.py)

@njit(cache=True)
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def half_width(row, ex, ey):
    """Support half-width of a packed obstacle along the unit direction e (PackedObstacles.half_widths)."""
    kind = int(row[0])
    if kind == 0:
        return row[3]
    pa = ex * row[6] + ey * row[7]  # e along the obstacle's own x axis
    pb = -ex * row[7] + ey * row[6]
    if kind == 1:
        return row[3] * abs(pa) + row[4] * abs(pb)
    return math.hypot(row[3] * pa, row[4] * pb)


@njit(cache=True)
def rotor_group_into(x, y, vx, vy, wx, wy, d, n, obs, labels, prev, p, forces, sides):
    """Group rotor (eqs. 25-29, issue 11): per-obstacle forces (K, 2) and circulation sides (K,).

    d (K,), n (K, 2) at the vehicle; obs (K, NCOL); labels (K,) the obstacle groups (the oracle's
    obstacle_groups, static per obstacle set); prev (K,) the previous sides (RotorState re-indexed).
    One side per group from its lateral extent seen along the way-point direction (then the
    velocity, then +1), kept with hysteresis (switch beyond rotor_switch_ratio), 0 when inactive.
    """
    k_obs = obs.shape[0]
    tol = p[P_ALIGN_TOL]
    dx = wx - x
    dy = wy - y
    norm = math.hypot(dx, dy)
    has_wp = norm > 0.0
    if has_wp:
        ux = dx / norm
        uy = dy / norm
    else:
        ux = dx
        uy = dy
    px = -uy  # lateral axis, +90 deg from u
    py = ux
    px_x = px * x + py * y
    # per group (label = index of the group's smallest member): extent, activity, previous side
    s_hi = np.full(k_obs, -np.inf)
    s_lo = np.full(k_obs, np.inf)
    g_active = np.zeros(k_obs, dtype=np.bool_)
    g_prev = np.zeros(k_obs)
    g_prev_d = np.full(k_obs, np.finfo(np.float64).max)
    active = np.empty(k_obs, dtype=np.bool_)
    for k in range(k_obs):
        g = labels[k]
        act = has_wp and (ux * n[k, 0] + uy * n[k, 1] < 0.0)  # obstacle between vehicle and way-point
        active[k] = act
        if act:
            g_active[g] = True
        mid = (px * obs[k, 1] + py * obs[k, 2]) - px_x
        half = half_width(obs[k], px, py)
        s_hi[g] = max(s_hi[g], mid + half)
        s_lo[g] = min(s_lo[g], mid - half)
        if prev[k] != 0.0 and d[k] < g_prev_d[g]:  # nearest member that has a side (first on ties)
            g_prev_d[g] = d[k]
            g_prev[g] = prev[k]
    v_lat = vx * px + vy * py
    speed = math.hypot(vx, vy)
    by_velocity = abs(v_lat) > tol * speed
    velocity_side = -1.0 if v_lat > 0.0 else 1.0  # moving towards +p: go round on +p
    g_side = np.zeros(k_obs)
    for g in range(k_obs):
        if not g_active[g]:
            continue
        dev_plus = s_hi[g]  # lateral excursion to clear the group on +p / -p
        dev_minus = -s_lo[g]
        if g_prev[g] != 0.0:
            if g_prev[g] < 0.0:
                dev_cur, dev_other = dev_plus, dev_minus
            else:
                dev_cur, dev_other = dev_minus, dev_plus
            switch = dev_cur > p[P_SWITCH_RATIO] * max(dev_other, 0.0)
            g_side[g] = -g_prev[g] if switch else g_prev[g]
        else:
            asym = dev_minus - dev_plus  # > 0: +p is shorter -> sigma = -1
            by_extent = abs(asym) > tol * max(dev_plus + dev_minus, 1e-300)
            extent_side = -1.0 if asym > 0.0 else 1.0
            if p[P_TIE_VELOCITY] != 0.0:  # eq. 29 as printed: the velocity, then the extent
                if by_velocity:
                    g_side[g] = velocity_side
                elif by_extent:
                    g_side[g] = extent_side
                else:
                    g_side[g] = 1.0
            else:  # default: the extent, then the velocity, then +1
                if by_extent:
                    g_side[g] = extent_side
                elif by_velocity:
                    g_side[g] = velocity_side
                else:
                    g_side[g] = 1.0
    for k in range(k_obs):
        sigma = g_side[labels[k]]
        sides[k] = sigma
        if active[k]:
            a_r = obstacle_magnitude(d[k], p[P_A_R], p[P_SAT], p[P_DS_R])  # eq. 26, saturated
            forces[k, 0] = (a_r * sigma) * -n[k, 1]  # eq. 25, perp(n) = (-n_y, n_x)
            forces[k, 1] = (a_r * sigma) * n[k, 0]
        else:
            forces[k, 0] = 0.0
            forces[k, 1] = 0.0


# ----------------------------------------------------------------------------------------------
# the total field (oracle: vehicle/guidance/field.py)

@njit(cache=True)
def waypoint_reference(x, y, peers, valid, p):
    """Centroid of the vehicle and the valid peers within waypoint_group_radius (eq. 21, ours)."""
    R = p[P_GROUP_R]
    if R <= 0.0 or peers.shape[0] == 0:
        return x, y
    sx = 0.0
    sy = 0.0
    wsum = 0.0
    for j in range(peers.shape[0]):
        if not _peer_ok(peers, valid, j):
            continue
        qx = peers[j, 0]
        qy = peers[j, 1]
        ddx = qx - x
        ddy = qy - y
        if math.sqrt(ddx * ddx + ddy * ddy) <= R:
            sx += qx
            sy += qy
            wsum += 1.0
    return (x + sx) / (1.0 + wsum), (y + sy) / (1.0 + wsum)


@njit(cache=True)
def total_force_into(x, y, vx, vy, wx, wy, has_wp, obs, labels, prev, peers, valid, p, parts, sides,
                     d_buf, n_buf, r_buf):
    """f at one vehicle: parts (6, 2) and the rotor sides (K,) filled in place; returns (fx, fy).

    obs (K, NCOL) packed obstacles, labels (K,) their groups, prev (K,) the previous rotor sides;
    peers (M, 2), valid (M,) bool; d_buf (K,), n_buf (K, 2), r_buf (K, 2) scratch.
    """
    for i in range(6):
        parts[i, 0] = 0.0
        parts[i, 1] = 0.0
    k_obs = obs.shape[0]
    for k in range(k_obs):
        sides[k] = 0.0
    if k_obs > 0:
        distance_normal_into(x, y, obs, d_buf, n_buf)  # eqs. 46-62
        for k in range(k_obs):
            a = obstacle_magnitude(d_buf[k], p[P_A_PLUS], p[P_SAT], p[P_DS_PLUS])  # eq. 21, first sum
            parts[PART_OBSTACLES, 0] += a * n_buf[k, 0]
            parts[PART_OBSTACLES, 1] += a * n_buf[k, 1]
        if has_wp and p[P_A_R] != 0.0:
            rotor_group_into(x, y, vx, vy, wx, wy, d_buf, n_buf, obs, labels, prev, p, r_buf, sides)
            for k in range(k_obs):
                parts[PART_ROTOR, 0] += r_buf[k, 0]
                parts[PART_ROTOR, 1] += r_buf[k, 1]
    if has_wp:
        xr, yr = waypoint_reference(x, y, peers, valid, p)
        ax, ay = waypoint_force(xr, yr, wx, wy, p[P_A_P], p[P_A_0])
        parts[PART_WAYPOINT, 0] = ax
        parts[PART_WAYPOINT, 1] = ay
    if peers.shape[0] > 0:
        ax, ay, bx, by = lattice_forces(x, y, peers, valid, p)
        parts[PART_VERTICES, 0] = ax
        parts[PART_VERTICES, 1] = ay
        parts[PART_PEERS, 0] = bx
        parts[PART_PEERS, 1] = by
    if p[P_DAMPING] != 0.0:
        parts[PART_DAMPING, 0] = -p[P_DAMPING] * vx
        parts[PART_DAMPING, 1] = -p[P_DAMPING] * vy
    fx = parts[0, 0] + parts[1, 0] + parts[2, 0] + parts[3, 0] + parts[4, 0] + parts[5, 0]
    fy = parts[0, 1] + parts[1, 1] + parts[2, 1] + parts[3, 1] + parts[4, 1] + parts[5, 1]
    return fx, fy


@njit(cache=True)
def total_force_one(x, y, vx, vy, wx, wy, has_wp, obs, labels, prev, peers, valid, p):
    """f (2,), parts (6, 2) and rotor sides (K,) at one vehicle (allocates its outputs)."""
    parts = np.zeros((6, 2))
    k = obs.shape[0]
    sides = np.zeros(k)
    d_buf = np.empty(k)
    n_buf = np.empty((k, 2))
    r_buf = np.empty((k, 2))
    fx, fy = total_force_into(x, y, vx, vy, wx, wy, has_wp, obs, labels, prev, peers, valid, p, parts,
                              sides, d_buf, n_buf, r_buf)
    f = np.empty(2)
    f[0] = fx
    f[1] = fy
    return f, parts, sides


@njit(cache=True)
def total_force_many(positions, velocities, wx, wy, has_wp, obs, labels, prev, peers, valid, p):
    """f (N, 2), parts (6, N, 2), sides (N, K) for N vehicles; prev (N, K), peers (N, M, 2), valid (N, M)."""
    n_veh = positions.shape[0]
    k = obs.shape[0]
    f = np.empty((n_veh, 2))
    parts_all = np.zeros((6, n_veh, 2))
    sides = np.zeros((n_veh, k))
    parts = np.zeros((6, 2))
    d_buf = np.empty(k)
    n_buf = np.empty((k, 2))
    r_buf = np.empty((k, 2))
    for i in range(n_veh):
        fx, fy = total_force_into(positions[i, 0], positions[i, 1], velocities[i, 0], velocities[i, 1],
                                  wx, wy, has_wp, obs, labels, prev[i], peers[i], valid[i], p, parts,
                                  sides[i], d_buf, n_buf, r_buf)
        f[i, 0] = fx
        f[i, 1] = fy
        for r in range(6):
            parts_all[r, i, 0] = parts[r, 0]
            parts_all[r, i, 1] = parts[r, 1]
    return f, parts_all, sides


# ----------------------------------------------------------------------------------------------
# conditioning (oracle: vehicle/guidance/conditioning.py)

@njit(cache=True)
def envelope(u_prev, r_prev, p):
    """(rho_lo, rho_hi, theta_lo, theta_hi) of the admissible annular sector (eqs. 85-88)."""
    T = p[P_T]
    u = max(u_prev, 0.0)
    r = r_prev
    rho_hi = min(p[P_U_MAX], u + T * p[P_UDOT_MAX])  # eqs. 85, 86
    rho_lo_rate = max(u - T * p[P_UDOT_MAX], 0.0)  # eq. 86
    rho_hi = max(rho_hi, rho_lo_rate)  # overspeed: the rate limit wins
    rho_lo = max(rho_lo_rate, min(p[P_U_MIN], rho_hi))
    th_lo_88 = T * r - T * T * p[P_RDOT_MAX]  # eq. 88
    th_hi_88 = T * r + T * T * p[P_RDOT_MAX]
    th_lo = max(-T * p[P_R_MAX], th_lo_88)  # eq. 87
    th_hi = min(T * p[P_R_MAX], th_hi_88)
    if th_lo > th_hi:
        th_fix = th_lo_88 if th_lo_88 > T * p[P_R_MAX] else th_hi_88
        th_lo = th_fix
        th_hi = th_fix
    return rho_lo, rho_hi, th_lo, th_hi


@njit(cache=True)
def _clip(a, lo, hi):
    return min(max(a, lo), hi)


@njit(cache=True)
def _angle(vp, vq, th_lo, th_hi, hold):
    """angle(V); for |V| <= hold the admissible angle nearest to 0 (heading hold)."""
    if math.hypot(vp, vq) > hold:
        return math.atan2(vq, vp)
    return _clip(0.0, th_lo, th_hi)


@njit(cache=True)
def is_admissible(vp, vq, rho_lo, rho_hi, th_lo, th_hi, tol, hold):
    rho = math.hypot(vp, vq)
    theta = _angle(vp, vq, th_lo, th_hi, hold)
    radial = rho >= rho_lo - tol and rho <= rho_hi + tol
    angular = theta >= th_lo - tol and theta <= th_hi + tol
    return radial and (angular or rho <= tol)


@njit(cache=True)
def project_to_sector(vp, vq, rho_lo, rho_hi, th_lo, th_hi):
    """Nearest point of the annular sector to V (Euclidean)."""
    rho = math.hypot(vp, vq)
    theta = math.atan2(vq, vp) if rho > 0.0 else 0.0
    if theta >= th_lo and theta <= th_hi:
        r_in = _clip(rho, rho_lo, rho_hi)
        return r_in * math.cos(theta), r_in * math.sin(theta)
    c0 = math.cos(th_lo)
    s0 = math.sin(th_lo)
    t0 = _clip(vp * c0 + vq * s0, rho_lo, rho_hi)
    p0 = t0 * c0
    q0 = t0 * s0
    c1 = math.cos(th_hi)
    s1 = math.sin(th_hi)
    t1 = _clip(vp * c1 + vq * s1, rho_lo, rho_hi)
    p1 = t1 * c1
    q1 = t1 * s1
    if (p0 - vp) ** 2 + (q0 - vq) ** 2 <= (p1 - vp) ** 2 + (q1 - vq) ** 2:
        return p0, q0
    return p1, q1


@njit(cache=True)
def clamp_force_one(f_par, f_perp, u_prev, r_prev, p):
    """Table 3 (+ final projection) for one heading-frame force; returns (f_par, f_perp, flags).

    flags = 1 radial step + 2 angle step + 4 final projection (the oracle's ClampInfo).
    """
    T = p[P_T]
    tol = ADMISSIBLE_TOL
    rho_lo, rho_hi, th_lo, th_hi = envelope(u_prev, r_prev, p)
    u = max(u_prev, 0.0)
    vp = u + T * f_par  # eqs. 81-83
    vq = T * f_perp
    rho = math.hypot(vp, vq)
    sq = -1.0 if vq < 0.0 else 1.0

    # Table 3, first block: (85) or (86) violated
    too_fast = rho > rho_hi + tol
    too_slow = rho < rho_lo - tol
    accel = f_par > 0.0
    radial = too_fast or too_slow
    if radial:
        if accel and too_fast:  # keep lateral priority, V on the outer circle
            vq_n = sq * min(abs(vq), rho_hi)
            vp_n = math.sqrt(max(rho_hi ** 2 - vq_n ** 2, 0.0))
        elif accel:  # too slow, accelerating: radial scaling up to rho_lo
            if rho > MIN_SCALABLE:
                scale = rho_lo / rho
                vp_n = vp * scale
                vq_n = vq * scale
            else:
                vp_n = rho_lo
                vq_n = 0.0
        else:  # braking: limit the braking, then shrink the lateral part
            vp_n = max(vp, rho_lo)
            vq_n = sq * min(abs(vq), math.sqrt(max(rho_hi ** 2 - vp_n ** 2, 0.0)))
        vp = vp_n
        vq = vq_n

    # Table 3, second block: (87) or (88) violated
    hold = p[P_HOLD_SPEED]
    theta = _angle(vp, vq, th_lo, th_hi, hold)
    over = theta > th_hi + tol
    under = theta < th_lo - tol
    angular = (over or under) and math.hypot(vp, vq) > 0.0
    if angular:
        psi_crit = th_hi if over else th_lo
        if accel:
            c = math.cos(psi_crit)
            s = math.sin(psi_crit)
            vp = (vp * c + vq * s) * c  # orthogonal projection onto the ray psi_crit
        vq = vp * math.tan(psi_crit)

    # heading hold: a V below hold_speed pointing outside the angle range (a round-off V astern
    # when braking to rest) is turned onto the admissible angle nearest to 0
    rho2 = math.hypot(vp, vq)
    if rho2 > 0.0 and rho2 <= hold:
        raw = math.atan2(vq, vp)
        if raw < th_lo - tol or raw > th_hi + tol:
            th_hold = _clip(0.0, th_lo, th_hi)
            vp = rho2 * math.cos(th_hold)
            vq = rho2 * math.sin(th_hold)
            angular = True

    # guarantee: project what Table 3 left outside
    projected = not is_admissible(vp, vq, rho_lo, rho_hi, th_lo, th_hi, tol, hold)
    if projected:
        vp, vq = project_to_sector(vp, vq, rho_lo, rho_hi, th_lo, th_hi)
    flags = (1 if radial else 0) + (2 if angular else 0) + (4 if projected else 0)
    if flags == 0:
        return f_par, f_perp, 0
    return (vp - u) / T, vq / T, flags


@njit(cache=True)
def clamp_force_many(f_par, f_perp, u_prev, r_prev, p):
    """clamp_force_one over 1-D arrays: (f_par, f_perp, flags)."""
    n = f_par.shape[0]
    out_p = np.empty(n)
    out_q = np.empty(n)
    flags = np.empty(n, dtype=np.int64)
    for i in range(n):
        a, b, fl = clamp_force_one(f_par[i], f_perp[i], u_prev[i], r_prev[i], p)
        out_p[i] = a
        out_q[i] = b
        flags[i] = fl
    return out_p, out_q, flags


@njit(cache=True)
def wrap_angle(a):
    """Wrap to (-pi, pi] (the oracle's pi - mod(pi - a, 2 pi))."""
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


@njit(cache=True)
def park(f_par, f_perp, u_prev, p):
    """Parking (ours, sec. 6.1): brake and hold no lateral demand below park_force (hysteresis)."""
    u = max(u_prev, 0.0)
    threshold = p[P_PARK_FORCE] * p[P_UNPARK] if u < p[P_REST_SPEED] else p[P_PARK_FORCE]
    if math.hypot(f_par + p[P_DAMPING] * u, f_perp) < threshold:
        return -min(u / p[P_T], p[P_UDOT_MAX]), 0.0
    return f_par, f_perp


@njit(cache=True)
def turn_around(f_par, f_perp, u_prev, r_prev, p):
    """Turn-around (ours, sec. 5.4): a force behind the beam turns the vehicle at turn_speed."""
    u = max(u_prev, 0.0)
    f_pot = f_par + p[P_DAMPING] * u
    mag = math.hypot(f_pot, f_perp)
    if not (f_pot < 0.0 and mag >= p[P_TURN_FORCE_MIN]):
        return f_par, f_perp
    side = -1.0 if f_perp < 0.0 else 1.0
    if abs(f_perp) < p[P_TURN_SIDE_KEEP] * mag and r_prev != 0.0:
        side = _sign(r_prev)
    drive = _clip((p[P_TURN_SPEED] - u) / p[P_T], -p[P_UDOT_MAX], p[P_UDOT_MAX])
    return drive, side * mag


@njit(cache=True)
def command_from_clamped(f_par, f_perp, u_prev, psi_prev, r_prev, p):
    """(udot_c, u_c, r_c, psi_c) from an admissible heading-frame f (eqs. 81-84)."""
    T = p[P_T]
    rho_lo, rho_hi, th_lo, th_hi = envelope(u_prev, r_prev, p)
    u = max(u_prev, 0.0)
    vp = u + T * f_par
    vq = T * f_perp
    u_c = _clip(math.hypot(vp, vq), rho_lo, rho_hi)  # eq. 81 (clip: round-off only)
    theta = _clip(_angle(vp, vq, th_lo, th_hi, p[P_HOLD_SPEED]), th_lo, th_hi)
    return (u_c - u) / T, u_c, theta / T, wrap_angle(psi_prev + theta)  # eqs. 82-84


@njit(cache=True)
def _finite(a):
    return a if math.isfinite(a) else 0.0


@njit(cache=True)
def condition(fx, fy, u_prev, psi_prev, r_prev, p):
    """Global force -> (udot_c, u_c, r_c, psi_c): heading frame, parking, turn-around, Table 3.

    Non-finite inputs are read as 0 and forces above MAX_FORCE scaled down to it (the oracle's
    condition_batch), so every output is finite and in the feasible set.
    """
    fx = _finite(fx)
    fy = _finite(fy)
    mag = math.hypot(fx, fy)
    scale = min(1.0, MAX_FORCE / (mag if mag > 0.0 else 1.0))
    fx = fx * scale
    fy = fy * scale
    u_prev = _finite(u_prev)
    psi_prev = _finite(psi_prev)
    r_prev = _finite(r_prev)
    c = math.cos(psi_prev)
    s = math.sin(psi_prev)
    f_par = fx * c + fy * s
    f_perp = -fx * s + fy * c
    if p[P_PARK_FORCE] > 0.0:
        f_par, f_perp = park(f_par, f_perp, u_prev, p)
    if p[P_TURN_SPEED] > 0.0:
        f_par, f_perp = turn_around(f_par, f_perp, u_prev, r_prev, p)
    f_par, f_perp, _ = clamp_force_one(f_par, f_perp, u_prev, r_prev, p)
    return command_from_clamped(f_par, f_perp, u_prev, psi_prev, r_prev, p)


# ----------------------------------------------------------------------------------------------
# Python glue: pack once, call the kernel, rebuild the public return types (no math here)

_PARAMS_CACHE: dict = {}
_CACHE_MAX = 256


def params_array(params) -> np.ndarray:
    """Packed GuidanceParams, cached per params object (frozen dataclasses, so never stale)."""
    hit = _PARAMS_CACHE.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    if len(_PARAMS_CACHE) >= _CACHE_MAX:
        _PARAMS_CACHE.clear()
    arr = pack_params(params)
    _PARAMS_CACHE[id(params)] = (params, arr)
    return arr


_ONES = np.ones(0, dtype=np.bool_)


def _all_valid(m: int) -> np.ndarray:
    global _ONES
    if _ONES.shape[0] < m:
        _ONES = np.ones(max(m, 64), dtype=np.bool_)
    return _ONES[:m]


_GROUPS_CACHE: dict = {}


def _obstacle_setup(obstacles, params):
    """(packed PackedObstacles, obstacle array (K, NCOL), group labels (K,) int64, rotor keys).

    Static per obstacle set: cached on the identities of the (frozen) obstacle objects (a list
    re-built every tick from the same objects hits; one mutated in place misses) and the group gap.
    """
    from comms.obstacles import PackedObstacles, pack_obstacles
    from vehicle.guidance.rotor import obstacle_groups, obstacle_keys

    gap = float(params.rotor_group_gap)
    if isinstance(obstacles, PackedObstacles):
        key = (id(obstacles), gap)
        held = obstacles
    else:
        held = tuple(obstacles)
        key = (*map(id, held), gap)
    hit = _GROUPS_CACHE.get(key)
    if hit is not None:
        return hit[1:]
    if len(_GROUPS_CACHE) >= _CACHE_MAX:
        _GROUPS_CACHE.clear()
    packed = pack_obstacles(held)
    arr = obstacle_array(packed)
    if len(packed):
        labels = np.array(obstacle_groups(packed, gap), dtype=np.int64)  # a writable copy
        keys = obstacle_keys(packed)
    else:
        labels, keys = np.zeros(0, dtype=np.int64), ()
    _GROUPS_CACHE[key] = (held, packed, arr, labels, keys)  # held: the ids are not reused
    return packed, arr, labels, keys


def _waypoint(waypoint):
    if waypoint is None:
        return 0.0, 0.0, False
    if not (isinstance(waypoint, np.ndarray) and waypoint.shape == (2,)):
        waypoint = np.asarray(waypoint, dtype=np.float64).reshape(2)
    return float(waypoint[0]), float(waypoint[1]), True


def _xy(a):
    if not (isinstance(a, np.ndarray) and a.shape == (2,)):
        a = np.asarray(a, dtype=np.float64).reshape(2)
    return float(a[0]), float(a[1])


_TYPES: list = []


def _types():
    """(ForceParts, RotorState), imported once (the guidance package imports this module lazily)."""
    if not _TYPES:
        from vehicle.guidance.field import ForceParts
        from vehicle.guidance.rotor import RotorState
        _TYPES.extend((ForceParts, RotorState))
    return _TYPES


def call_total_force(position, velocity, waypoint, obstacles, peer_positions, params, rotor_state=None):
    """Compiled ``vehicle.guidance.field.total_force`` (same arguments and return types)."""
    ForceParts, RotorState = _types()
    x, y = _xy(position)
    vx, vy = _xy(velocity)
    peers = peer_positions
    if not (isinstance(peers, np.ndarray) and peers.ndim == 2 and peers.dtype == np.float64
            and peers.flags.c_contiguous):
        peers = np.ascontiguousarray(np.asarray(peers, dtype=np.float64).reshape(-1, 2))
    wx, wy, has_wp = _waypoint(waypoint)
    _, arr, labels, keys = _obstacle_setup(obstacles, params)
    if rotor_state is None or not keys:
        prev = np.zeros(len(keys))
    elif rotor_state.keys == keys:
        prev = np.ascontiguousarray(np.asarray(rotor_state.sides, dtype=np.float64).reshape(len(keys)))
    else:
        prev = rotor_state.sides_for(keys, ())
    f, parts, sides = total_force_one(x, y, vx, vy, wx, wy, has_wp, arr, labels, prev, peers,
                                      _all_valid(peers.shape[0]), params_array(params))
    return f, ForceParts(obstacles=parts[0], rotor=parts[1], waypoint=parts[2], vertices=parts[3],
                         peers=parts[4], damping=parts[5], rotor_state=RotorState(keys=keys, sides=sides))


def call_total_force_batch(positions, velocities, waypoint, obstacles, peer_positions, params,
                           peer_valid=None, rotor_state=None):
    """Compiled ``vehicle.guidance.field.total_force_batch`` (same arguments and return types).

    positions, velocities (..., 2); peer_positions (..., M, 2) (broadcast); the leading shape of
    the positions is kept in every output.
    """
    ForceParts, RotorState = _types()

    pos = np.asarray(positions, dtype=np.float64)
    lead = pos.shape[:-1]
    x = np.ascontiguousarray(pos.reshape(-1, 2))
    n = x.shape[0]
    v = np.ascontiguousarray(np.broadcast_to(np.asarray(velocities, dtype=np.float64), pos.shape)).reshape(n, 2)
    peers = np.asarray(peer_positions, dtype=np.float64)
    m = peers.shape[-2] if peers.ndim >= 2 else 0
    peers = np.ascontiguousarray(np.broadcast_to(peers.reshape(peers.shape[:-2] + (m, 2)),
                                                 lead + (m, 2))).reshape(n, m, 2)
    if peer_valid is None:
        valid = np.ones((n, m), dtype=np.bool_)
    else:
        valid = np.ascontiguousarray(np.broadcast_to(np.asarray(peer_valid, dtype=np.bool_),
                                                     lead + (m,))).reshape(n, m)
    wx, wy, has_wp = _waypoint(waypoint)
    _, arr, labels, keys = _obstacle_setup(obstacles, params)
    prev = np.ascontiguousarray((rotor_state or RotorState()).sides_for(keys, lead)).reshape(n, len(keys))
    f, parts, sides = total_force_many(x, v, wx, wy, has_wp, arr, labels, prev, peers, valid,
                                       params_array(params))
    f = f.reshape(lead + (2,))
    parts = parts.reshape((6,) + lead + (2,))
    return f, ForceParts(obstacles=parts[0], rotor=parts[1], waypoint=parts[2], vertices=parts[3],
                         peers=parts[4], damping=parts[5],
                         rotor_state=RotorState(keys=keys, sides=sides.reshape(lead + (len(keys),))))


def call_condition(f, u_prev, psi_prev, r_prev, params):
    """Compiled ``vehicle.guidance.conditioning.condition`` (returns a vehicle.control.Command)."""
    from vehicle.control import Command

    fx, fy = _xy(f)
    udot_c, u_c, r_c, psi_c = condition(fx, fy, float(u_prev), float(psi_prev), float(r_prev),
                                        params_array(params))
    return Command(udot_c=udot_c, u_c=u_c, r_c=r_c, psi_c=psi_c)
