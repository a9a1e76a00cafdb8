"""Ocean currents: the ``[ocean]`` parameters, the registry of fields and their numpy evaluation.

A field is the inertial water velocity ``V_c(x, y, z, t)`` (NED, m/s) that the world owns and
every vehicle's plant evaluates at its own position (issue 21). ``build_field(params, context)``
turns the ``[ocean]`` block into a :class:`CurrentField`: its numpy :meth:`~CurrentField.velocity`
(the reference) and its :meth:`~CurrentField.packed` form for the compiled evaluation
(``comms/ocean/current_kernel.py``), evaluated at every RK4 stage of the plant.

Kinds (``current =``; one builder per kind in :data:`BUILDERS`):
- ``none``: still water (the default; every code path of a still-water run is today's).
- ``uniform``: ``speed_m_s`` towards ``direction_deg`` (clockwise from north, the direction the
  water flows TO, oceanographic convention), plus ``vertical_m_s`` (down positive).
- ``shear``: the speed varies linearly with depth: ``max(0, speed_m_s + shear_per_m (z - shear_ref_depth_m))``.
- ``tidal``: ``reversing`` ``speed cos(2 pi t / period + phase)`` along the direction, or ``rotating``
  (constant speed, direction turning once per period).
- ``gauss_markov``: first-order Gauss-Markov speed and direction (Fossen 2021, ch. 8):
  ``V' = -mu (V - V_mean) + w``, clamped to ``[gm_min_m_s, gm_max_m_s]``, direction likewise with its
  own white noise; integrated (Euler, ``gm_dt_s``) from the named stream ``("ocean", "current")`` of
  the run seed, so every vehicle process draws the same path; uniform in space, linear in time.
- ``double_gyre``: Shadden, Lekien & Marsden (2005), scaled to the scenario: the domain
  ``[0, 2 L] x [0, L]`` (east x north) laid from ``gyre_origin`` (default: the scenario area's
  south-west corner, ``L`` the larger of its north extent and half its east extent); ``speed_m_s``
  is the peak speed ``pi A``.
- ``file``: u, v (and optional w) of a CF-convention NetCDF file (``comms/ocean/current_file.py``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from comms.ocean import current_kernel as ck
from config.fields import param
from config.seeding import rng

CURRENT_KINDS = ("none", "uniform", "shear", "tidal", "gauss_markov", "double_gyre", "file")
_FOSSEN = "Fossen 2021, Handbook of Marine Craft Hydrodynamics, ch. 8"
_SHADDEN = "Shadden, Lekien & Marsden 2005 (A = 0.1, eps = 0.25, w = 2 pi / 10)"


@dataclass(frozen=True, kw_only=True)
class OceanParams:
    """The ``[ocean]`` block: which current field, and its constants."""

    current: str = param("none", "-", "issue 21", f"current field, one of {list(CURRENT_KINDS)}")
    speed_m_s: float = param(0.0, "m/s", "issue 21",
                             "uniform/shear (at the reference depth)/tidal amplitude/Gauss-Markov mean/"
                             "double-gyre peak speed")
    direction_deg: float = param(0.0, "deg", "oceanographic convention",
                                 "direction the water flows towards, clockwise from north (x)")
    vertical_m_s: float = param(0.0, "m/s", "MSS npsauv.m (w_c)", "uniform/shear: vertical current, down positive")
    shear_per_m: float = param(0.0, "1/s", "issue 21", "shear: change of speed per metre of depth")
    shear_ref_depth_m: float = param(0.0, "m", "issue 21", "shear: depth at which the speed is speed_m_s")
    tidal_period_s: float = param(44714.0, "s", "M2 tide (12.42 h)", "tidal: period")
    tidal_phase_deg: float = param(0.0, "deg", "issue 21", "tidal: phase at t = 0")
    tidal_mode: str = param("reversing", "-", "DAVE tides (flood/ebb)", '"reversing" or "rotating"')
    gm_mu: float = param(0.005, "1/s", f"{_FOSSEN}; gym-auv, DAVE: 0.005-0.01", "Gauss-Markov: 1 / time constant")
    gm_sigma_m_s: float = param(0.01, "m/s/sqrt(s)", "design choice",
                                "Gauss-Markov: white-noise density of the speed")
    gm_direction_sigma_deg: float = param(0.5, "deg/sqrt(s)", "design choice",
                                          "Gauss-Markov: white-noise density of the direction")
    gm_min_m_s: float = param(0.0, "m/s", _FOSSEN, "Gauss-Markov: lower speed clamp")
    gm_max_m_s: float = param(0.5, "m/s", f"{_FOSSEN}; gym-auv, DAVE", "Gauss-Markov: upper speed clamp")
    gm_dt_s: float = param(1.0, "s", "design choice", "Gauss-Markov: step of the path (linear in between)")
    gyre_A: float = param(0.1, "-", _SHADDEN, "double gyre: stream-function amplitude (shape only)")
    gyre_eps: float = param(0.25, "-", _SHADDEN, "double gyre: oscillation amplitude")
    gyre_period_s: float = param(600.0, "s", f"{_SHADDEN}, scaled", "double gyre: period of the oscillation")
    gyre_length_m: float = param(0.0, "m", "issue 21 (scaled to the scenario)",
                                 "double gyre: L (north extent; east 2 L); 0 = the scenario area's")
    gyre_origin: tuple[float, float] | None = param(None, "m", "issue 21",
                                                    "double gyre: south-west corner (x, y); default the area's")
    file: str = param("", "-", "CF conventions 1.8", "file: NetCDF path (relative to the scenario file)")
    file_origin_lat_deg: float = param(0.0, "deg", "design choice",
                                       "file with lon/lat axes: latitude of the scenario's origin (x = y = 0)")
    file_origin_lon_deg: float = param(0.0, "deg", "design choice",
                                       "file with lon/lat axes: longitude of the scenario's origin")
    area_margin_m: float = param(100.0, "m", "design choice",
                                 "the scenario's area: starts and way-point, grown by this (what a file must cover)")

    def __post_init__(self) -> None:
        if self.current not in CURRENT_KINDS:
            raise ValueError(f"current must be one of {list(CURRENT_KINDS)}, got {self.current!r}")
        for name in ("speed_m_s", "gm_sigma_m_s", "gm_min_m_s", "gm_max_m_s", "area_margin_m",
                     "gm_direction_sigma_deg", "gm_mu"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not self.gm_min_m_s <= self.gm_max_m_s:
            raise ValueError("gm_min_m_s must be <= gm_max_m_s")
        for name in ("tidal_period_s", "gm_dt_s", "gyre_period_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if not self.gyre_length_m >= 0:
            raise ValueError("gyre_length_m must be >= 0")
        if not self.gyre_A > 0:
            raise ValueError("gyre_A must be > 0")
        if self.tidal_mode not in ("reversing", "rotating"):
            raise ValueError(f'tidal_mode must be "reversing" or "rotating", got {self.tidal_mode!r}')
        if self.current == "file" and not self.file:
            raise ValueError('current = "file" needs file = "PATH.nc"')

    @property
    def active(self) -> bool:
        """Whether the water moves (any kind but ``none``)."""
        return self.current != "none"


@dataclass(frozen=True)
class FieldContext:
    """What a field needs to know of its scenario: seed, area (x0, x1, y0, y1), depths, run time and
    the directory relative file paths start from."""

    seed: int
    area: tuple[float, float, float, float]
    depth_range: tuple[float, float]
    t_max_s: float
    base_dir: str = "."


class CurrentField:
    """A built field: ``cf`` the compiled tuple, evaluated in numpy by :meth:`velocity`."""

    def __init__(self, kind: str, p: np.ndarray, axes: tuple[np.ndarray, ...] | None = None,
                 grid: np.ndarray | None = None) -> None:
        one = np.zeros(1)
        ax = axes if axes is not None else (one, one, one, one)
        g = grid if grid is not None else np.zeros((3, 1, 1, 1, 1))
        self.kind = kind
        arrs = [np.ascontiguousarray(a, dtype=np.float64) for a in (p, *ax)]
        for a in arrs:
            a.setflags(write=False)
        g = np.ascontiguousarray(g, dtype=np.float64)
        g.setflags(write=False)
        self._cf = (arrs[0], arrs[1], arrs[2], arrs[3], arrs[4], g)

    @property
    def packed(self) -> tuple:
        """``(p, ax_n, ax_e, ax_z, ax_t, grid)`` for ``comms.ocean.current_kernel.velocity``."""
        return self._cf

    @property
    def active(self) -> bool:
        return self.kind != "none"

    def velocity(self, points, t: float) -> np.ndarray:
        """Inertial current (..., 3) (north, east, down; m/s) at NED ``points`` (..., 3), time ``t``."""
        P = np.asarray(points, dtype=float)
        flat = P.reshape(-1, 3)
        out = _velocity_numpy(self._cf, flat[:, 0], flat[:, 1], flat[:, 2], float(t))
        return out.reshape(P.shape)

    def velocity_compiled(self, points, t: float) -> np.ndarray:
        """The compiled evaluation of :meth:`velocity` (the same numbers to rounding)."""
        P = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        return ck.velocities(self._cf, P, float(t)).reshape(np.shape(points))


def _bracket_np(ax: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = ax.shape[0]
    if n == 1:
        return np.zeros(v.shape, dtype=int), np.zeros(v.shape)
    i = np.clip(np.searchsorted(ax, v, side="right") - 1, 0, n - 2)
    w = np.clip((v - ax[i]) / (ax[i + 1] - ax[i]), 0.0, 1.0)
    return i, w


def _velocity_numpy(cf, x, y, z, t: float) -> np.ndarray:
    """The numpy reference of ``current_kernel.velocity`` over arrays of points."""
    p = cf[0]
    kind = int(p[0])
    out = np.zeros((x.shape[0], 3))
    if kind == ck.UNIFORM:
        out[:] = p[1:4]
    elif kind == ck.SHEAR:
        s = np.maximum(p[3] + p[4] * (z - p[5]), 0.0)
        out[:, 0], out[:, 1], out[:, 2] = s * p[1], s * p[2], p[6]
    elif kind == ck.TIDAL:
        ph = p[3] * t + p[4]
        if p[5] > 0.5:
            out[:, 0], out[:, 1] = p[1] * math.cos(p[2] + ph), p[1] * math.sin(p[2] + ph)
        else:
            s = p[1] * math.cos(ph)
            out[:, 0], out[:, 1] = s * math.cos(p[2]), s * math.sin(p[2])
    elif kind == ck.DOUBLE_GYRE:
        A, eps, st = p[1], p[2], math.sin(p[3] * t)
        X, Y = (y - p[5]) / p[6], (x - p[4]) / p[6]
        a, b = eps * st, 1.0 - 2.0 * eps * st
        f = a * X * X + b * X
        u_nd = -math.pi * A * np.sin(math.pi * f) * np.cos(math.pi * Y)
        v_nd = math.pi * A * np.cos(math.pi * f) * np.sin(math.pi * Y) * (2.0 * a * X + b)
        out[:, 0], out[:, 1] = p[7] * v_nd, p[7] * u_nd
    elif kind in (ck.SERIES, ck.GRID):
        g = cf[5]
        it, wt = _bracket_np(cf[4], np.full(x.shape, t))
        iz, wz = _bracket_np(cf[3], z)
        i_n, wn = _bracket_np(cf[1], x)
        ie, we = _bracket_np(cf[2], y)
        n1 = [s - 1 for s in g.shape[1:]]
        for a in (0, 1):
            fa = wt if a else 1.0 - wt
            for b in (0, 1):
                fb = fa * (wz if b else 1.0 - wz)
                for c in (0, 1):
                    fc = fb * (wn if c else 1.0 - wn)
                    for d in (0, 1):
                        fd = fc * (we if d else 1.0 - we)
                        idx = (np.minimum(it + a, n1[0]), np.minimum(iz + b, n1[1]),
                               np.minimum(i_n + c, n1[2]), np.minimum(ie + d, n1[3]))
                        for comp in range(3):
                            out[:, comp] += fd * g[comp][idx]
    return out


# -- builders ------------------------------------------------------------------------------------
def _p(kind: int, *values: float) -> np.ndarray:
    return np.array([float(kind), *values], dtype=float)


def _dir(params: OceanParams) -> tuple[float, float]:
    b = math.radians(params.direction_deg)
    return math.cos(b), math.sin(b)


def _none(params: OceanParams, ctx: FieldContext) -> CurrentField:
    return CurrentField("none", _p(ck.NONE))


def _uniform(params: OceanParams, ctx: FieldContext) -> CurrentField:
    c, s = _dir(params)
    return CurrentField("uniform", _p(ck.UNIFORM, params.speed_m_s * c, params.speed_m_s * s, params.vertical_m_s))


def _shear(params: OceanParams, ctx: FieldContext) -> CurrentField:
    c, s = _dir(params)
    return CurrentField("shear", _p(ck.SHEAR, c, s, params.speed_m_s, params.shear_per_m,
                                    params.shear_ref_depth_m, params.vertical_m_s))


def _tidal(params: OceanParams, ctx: FieldContext) -> CurrentField:
    return CurrentField("tidal", _p(ck.TIDAL, params.speed_m_s, math.radians(params.direction_deg),
                                    2.0 * math.pi / params.tidal_period_s, math.radians(params.tidal_phase_deg),
                                    1.0 if params.tidal_mode == "rotating" else 0.0))


def gauss_markov_path(params: OceanParams, seed: int, t_max_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, speed, direction rad) of the Gauss-Markov current on ``[0, t_max_s]`` (Fossen ch. 8):
    Euler steps of ``V' = -mu (V - V_mean) + w``, clamped, from the stream ``("ocean", "current")``."""
    h = params.gm_dt_s
    n = int(math.ceil(t_max_s / h)) + 2
    g = rng(seed, "ocean", "current")
    w = g.standard_normal((n, 2))
    V = np.empty(n)
    B = np.empty(n)
    V[0] = min(max(params.speed_m_s, params.gm_min_m_s), params.gm_max_m_s)
    B[0] = b0 = math.radians(params.direction_deg)
    sq = math.sqrt(h)
    sb = math.radians(params.gm_direction_sigma_deg)
    for k in range(n - 1):
        v = V[k] + h * (-params.gm_mu * (V[k] - params.speed_m_s)) + sq * params.gm_sigma_m_s * w[k, 0]
        V[k + 1] = min(max(v, params.gm_min_m_s), params.gm_max_m_s)
        B[k + 1] = B[k] + h * (-params.gm_mu * (B[k] - b0)) + sq * sb * w[k, 1]
    return h * np.arange(n), V, B


def _gauss_markov(params: OceanParams, ctx: FieldContext) -> CurrentField:
    t, V, B = gauss_markov_path(params, ctx.seed, ctx.t_max_s)
    grid = np.zeros((3, t.shape[0], 1, 1, 1))
    grid[0, :, 0, 0, 0] = V * np.cos(B)
    grid[1, :, 0, 0, 0] = V * np.sin(B)
    one = np.zeros(1)
    return CurrentField("gauss_markov", _p(ck.SERIES), axes=(one, one, one, t), grid=grid)


def _double_gyre(params: OceanParams, ctx: FieldContext) -> CurrentField:
    x0, x1, y0, y1 = ctx.area
    L = params.gyre_length_m or max(x1 - x0, 0.5 * (y1 - y0))
    n0, e0 = params.gyre_origin if params.gyre_origin is not None else (x0, y0)
    A = params.gyre_A
    return CurrentField("double_gyre", _p(ck.DOUBLE_GYRE, A, params.gyre_eps, 2.0 * math.pi / params.gyre_period_s,
                                          n0, e0, L, params.speed_m_s / (math.pi * A)))


def _file(params: OceanParams, ctx: FieldContext) -> CurrentField:
    from comms.ocean.current_file import load_field
    return load_field(params, ctx)


BUILDERS: dict[str, Callable[[OceanParams, FieldContext], CurrentField]] = {
    "none": _none,
    "uniform": _uniform,
    "shear": _shear,
    "tidal": _tidal,
    "gauss_markov": _gauss_markov,
    "double_gyre": _double_gyre,
    "file": _file,
}


def build_field(params: OceanParams, ctx: FieldContext) -> CurrentField:
    """The field of ``params`` in its scenario ``ctx`` (raises ``ValueError`` on a bad file)."""
    return BUILDERS[params.current](params, ctx)


def still_water() -> CurrentField:
    return _none(OceanParams(), FieldContext(0, (0.0, 0.0, 0.0, 0.0), (0.0, 0.0), 1.0))


__all__ = ["CURRENT_KINDS", "OceanParams", "FieldContext", "CurrentField", "BUILDERS", "build_field",
           "gauss_markov_path", "still_water"]
