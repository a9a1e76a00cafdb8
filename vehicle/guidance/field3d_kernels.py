"""Compiled (numba) twin of :func:`vehicle.guidance.field3d.total_force3_reference` (issue 19, item 10).

The numpy function in ``field3d.py`` is the oracle (tests/test_field3d.py: 1e-12 relative). The
kernel repeats its arithmetic scalar by scalar: solids (prisms of the packed planar rows of
``vehicle/kernels/obstacles.py`` plus their depth range, and spheres), the seabed through
``comms/ocean/seabed_kernels.py``, the lattice, way-point, rotor and damping.

It lives beside its oracle rather than in ``vehicle/kernels/`` because no run path calls it yet (no
scenario runs in 3-D): ``vehicle/kernels/warm.py`` and its completeness test cover exactly the
kernels a run uses. It moves there, with warm-up coverage, when the vehicle agent uses it.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from comms.ocean.seabed_kernels import seabed_distance_normal
from comms.ocean.solids import Prism, Sphere
from vehicle.guidance.potentials import saturation_distance
from vehicle.kernels.obstacles import obstacle_dn, pack_obstacle_array

SOLID_COLS = 11     # planar row (8) + top, bottom, cz; kind 3 = sphere (cx, cy, radius in col 3, cz)
KIND_SPHERE = 3
ROTOR_CODES = {None: 0, "over": 1, "around": 2}


@functools.lru_cache(maxsize=256)
def _d_s(A: float, a_max: float) -> float:
    return saturation_distance(A, a_max) if A > 0 else math.inf


def call_total_force3(x, v, waypoint, solids, water, peers, params, lattice: str, z_ref: float,
                      A_boundary: float, mask_vertices: bool, rotor_prefer) -> np.ndarray:
    """Pack the arguments of :func:`field3d.total_force3` and run the kernel: (7, 3) parts."""
    from vehicle.guidance.lattice3d import _HCP_H, HCP_ODD, UNIT_OFFSETS, check_lattice
    check_lattice(lattice)
    p = params
    a_max = p.obstacle_saturation
    gains = np.array([p.A_plus, _d_s(p.A_plus, a_max), a_max, A_boundary, _d_s(A_boundary, a_max), p.A_peer,
                      _d_s(p.A_peer, a_max), p.A_r, _d_s(p.A_r, a_max), p.A_p, p.A_0, p.A_c, p.d_c,
                      p.safety_radius, p.damping, p.waypoint_group_radius])
    packed = pack_solids(tuple(solids)) if solids else _NO_SOLIDS
    seabed = water.seabed if water is not None else None
    has_wp = waypoint is not None
    wp = np.asarray(waypoint, float).reshape(3) if has_wp else _ZERO3
    offsets = UNIT_OFFSETS[lattice] * p.f
    odd = HCP_ODD * p.f
    if rotor_prefer not in ROTOR_CODES:
        raise ValueError(f"rotor_prefer must be one of {['over', 'around']}, got {rotor_prefer!r}")
    return total_force3_kernel(
        np.asarray(x, float).reshape(3), np.asarray(v, float).reshape(3), wp, has_wp, packed,
        seabed.kind if seabed is not None else 0, seabed.par if seabed is not None else _ZERO1,
        seabed.depth if seabed is not None else _ZERO11, seabed is not None, water is not None,
        water.min_depth_m if water is not None else 0.0, water.min_altitude_m if water is not None else 0.0,
        np.ascontiguousarray(peers, dtype=float).reshape(-1, 3), offsets, odd, lattice == "hcp",
        p.f * _HCP_H, float(z_ref), gains, ROTOR_CODES[rotor_prefer],
        bool(mask_vertices and (bool(solids) or water is not None)))


_NO_SOLIDS = np.zeros((0, SOLID_COLS))
_ZERO3 = np.zeros(3)
_ZERO1 = np.zeros(1)
_ZERO11 = np.zeros((1, 1))


@functools.lru_cache(maxsize=64)
def pack_solids(solids: tuple) -> np.ndarray:
    rows = np.zeros((len(solids), SOLID_COLS))
    for k, s in enumerate(solids):
        if isinstance(s, Sphere):
            rows[k, :4] = (KIND_SPHERE, s.center[0], s.center[1], s.radius)
            rows[k, 10] = s.center[2]
        elif isinstance(s, Prism):
            rows[k, :8] = pack_obstacle_array([s.shape])[0]
            rows[k, 8], rows[k, 9] = s.depth_range
        else:
            raise TypeError(f"not a solid: {s!r}")
    rows.setflags(write=False)
    return rows


@njit(cache=True)
def _solid_dn(px, py, pz, row):
    if int(row[0]) == KIND_SPHERE:
        dx = px - row[1]
        dy = py - row[2]
        dz = pz - row[10]
        rho = math.sqrt(dx * dx + dy * dy + dz * dz)
        if rho > 0.0:
            return rho - row[3], dx / rho, dy / rho, dz / rho
        return rho - row[3], 1.0, 0.0, 0.0
    d2, nx, ny = obstacle_dn(px, py, row)
    above = row[8] - pz
    below = pz - row[9]
    dzs = max(above, below)
    sz = -1.0 if above >= below else 1.0
    if d2 > 0.0 and dzs > 0.0:
        d = math.hypot(d2, dzs)
        return d, nx * (d2 / d), ny * (d2 / d), sz * dzs / d
    if d2 >= dzs:
        return max(d2, dzs), nx, ny, 0.0
    return max(d2, dzs), 0.0, 0.0, sz


@njit(cache=True)
def _mag(d, A, a_max, d_s):
    """Saturated eq. 7 magnitude (potentials.obstacle_magnitude)."""
    if d > d_s:
        s = A / d
        return s / d * math.exp(s)
    return a_max


@njit(cache=True)
def total_force3_kernel(x, v, wp, has_wp, solids, sb_kind, sb_par, sb_depth, has_seabed, has_water,
                        min_depth, min_alt, peers, offsets, offsets_odd, is_hcp, layer_h, z_ref,
                        gains, rotor_code, mask_on):
    """(7, 3): obstacles, rotor, boundaries, waypoint, vertices, peers, damping.

    gains = [A_plus, d_s(A_plus), a_max, A_boundary, d_s(A_boundary), A_peer, d_s(A_peer), A_r,
             d_s(A_r), A_p, A_0, A_c, d_c, safety_radius, damping, waypoint_group_radius]."""
    A_plus, ds_plus, a_max, A_b, ds_b, A_peer, ds_peer, A_r, ds_r = (gains[0], gains[1], gains[2], gains[3],
                                                                      gains[4], gains[5], gains[6], gains[7],
                                                                      gains[8])
    A_p, A_0, A_c, d_c, safety, damping, R = gains[9], gains[10], gains[11], gains[12], gains[13], gains[14], gains[15]
    out = np.zeros((7, 3))
    px, py, pz = x[0], x[1], x[2]
    # solids: stator and rotor
    gx, gy, gz = 0.0, 0.0, 0.0
    if has_wp:
        gx, gy, gz = wp[0] - px, wp[1] - py, wp[2] - pz
        gn = math.sqrt(gx * gx + gy * gy + gz * gz)
        if gn > 0.0:
            gx, gy, gz = gx / gn, gy / gn, gz / gn
        else:
            rotor_code = 0
    else:
        rotor_code = 0
    for k in range(solids.shape[0]):
        d, nx, ny, nz = _solid_dn(px, py, pz, solids[k])
        m = _mag(d, A_plus, a_max, ds_plus)
        out[0, 0] += m * nx
        out[0, 1] += m * ny
        out[0, 2] += m * nz
        if rotor_code != 0 and A_r > 0.0:
            dot = nx * gx + ny * gy + nz * gz
            tx, ty, tz = gx - dot * nx, gy - dot * ny, gz - dot * nz
            if math.sqrt(tx * tx + ty * ty + tz * tz) <= 1e-3:
                if rotor_code == 1:
                    du = -nz                               # up = (0, 0, -1): n . up
                    tx, ty, tz = -du * nx, -du * ny, -1.0 - du * nz
                    if nz > 0.0:
                        tx, ty, tz = -tx, -ty, -tz
                else:
                    tx, ty, tz = -ny, nx, 0.0
            tn = math.sqrt(tx * tx + ty * ty + tz * tz)
            if tn > 0.0:
                mr = _mag(d, A_r, a_max, ds_r)
                out[1, 0] += mr * (tx / tn)
                out[1, 1] += mr * (ty / tn)
                out[1, 2] += mr * (tz / tn)
    # the water column
    if has_water:
        m = _mag(pz - min_depth, A_b, a_max, ds_b)
        out[2, 2] += m
        if has_seabed:
            d, nx, ny, nz, _ = seabed_distance_normal(sb_kind, sb_par, sb_depth, px, py, pz)
            m = _mag(d - min_alt, A_b, a_max, ds_b)
            out[2, 0] += m * nx
            out[2, 1] += m * ny
            out[2, 2] += m * nz
    # the way-point at the group's centroid
    M = peers.shape[0]
    if has_wp:
        rx, ry, rz = px, py, pz
        if R > 0.0 and M > 0:
            sx, sy, sz_, cnt = 0.0, 0.0, 0.0, 0
            for j in range(M):
                ex, ey, ez = peers[j, 0] - px, peers[j, 1] - py, peers[j, 2] - pz
                if math.sqrt(ex * ex + ey * ey + ez * ez) <= R:
                    sx += peers[j, 0]
                    sy += peers[j, 1]
                    sz_ += peers[j, 2]
                    cnt += 1
            rx, ry, rz = (px + sx) / (1.0 + cnt), (py + sy) / (1.0 + cnt), (pz + sz_) / (1.0 + cnt)
        ex, ey, ez = wp[0] - rx, wp[1] - ry, wp[2] - rz
        d = math.sqrt(ex * ex + ey * ey + ez * ez)
        scale = A_p if A_p * d <= A_0 else A_0 / d
        out[3, 0], out[3, 1], out[3, 2] = scale * ex, scale * ey, scale * ez
    # the lattice: masked vertices and safety spheres
    K = offsets.shape[0]
    for j in range(M):
        qx, qy, qz = peers[j, 0], peers[j, 1], peers[j, 2]
        off = offsets
        if is_hcp:
            kk = np.rint((qz - z_ref) / layer_h)
            if kk % 2.0 == 1.0:
                off = offsets_odd
        for i in range(K):
            vx_, vy_, vz_ = qx + off[i, 0], qy + off[i, 1], qz + off[i, 2]
            if mask_on:
                ok = True
                for k in range(solids.shape[0]):
                    dd, _, _, _ = _solid_dn(vx_, vy_, vz_, solids[k])
                    if not dd > safety:
                        ok = False
                        break
                if ok and has_water:
                    if not vz_ - min_depth > 0.0:
                        ok = False
                    elif has_seabed:
                        dd, _, _, _, _ = seabed_distance_normal(sb_kind, sb_par, sb_depth, vx_, vy_, vz_)
                        if not dd - min_alt > 0.0:
                            ok = False
                if not ok:
                    continue
            ex, ey, ez = vx_ - px, vy_ - py, vz_ - pz
            d2 = ex * ex + ey * ey + ez * ez
            gain = A_c / d_c * math.exp(0.5 - d2 / (2.0 * d_c * d_c))
            out[4, 0] += gain * ex
            out[4, 1] += gain * ey
            out[4, 2] += gain * ez
        ex, ey, ez = px - qx, py - qy, pz - qz
        rho = math.sqrt(ex * ex + ey * ey + ez * ez)
        if rho > 0.0:
            nx, ny, nz = ex / rho, ey / rho, ez / rho
        else:
            nx, ny, nz = 1.0, 0.0, 0.0
        m = _mag(rho - safety, A_peer, a_max, ds_peer)
        out[5, 0] += m * nx
        out[5, 1] += m * ny
        out[5, 2] += m * nz
    if damping != 0.0:
        out[6, 0], out[6, 1], out[6, 2] = -damping * v[0], -damping * v[1], -damping * v[2]
    return out
