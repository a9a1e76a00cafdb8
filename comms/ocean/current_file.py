"""``current = "file"``: u, v (and optional w) from a CF-convention NetCDF file, read with xarray.

The format ROMS, HYCOM and Copernicus Marine distribute their output in. Accepted layout:
- velocity variables ``u`` / ``uo`` / ``eastward_sea_water_velocity`` (east), ``v`` / ``vo`` /
  ``northward_sea_water_velocity`` (north), optional ``w`` / ``wo`` (CF: upward positive; the
  field stores it down positive), every one with ``units`` m/s (``m s-1``, ``m/s``, ``m s**-1``...);
- horizontal axes either ``x`` (east, m) and ``y`` (north, m) in the scenario's frame, or
  ``lon``/``longitude`` and ``lat``/``latitude`` (degrees), mapped to the scenario's local north/east
  about ``file_origin_lat_deg``/``file_origin_lon_deg`` (equirectangular, R = 6 371 km);
- optional ``depth`` (m, down positive) and ``time`` (s from the run's start, or CF datetimes taken
  from the file's first time), each strictly increasing;
- one value per time/depth/north/east point (extra length-1 dimensions are squeezed).

It is evaluated by ``comms.ocean.current_kernel`` (kind GRID): trilinear in (north, east, depth),
linear in time, compiled, since the plant asks for it at every RK4 stage.

:func:`load_field` refuses (``ValueError``, one line) a missing file, one without u or v, units
that are not m/s, NaNs inside the scenario's area (over its depth range and run time), and a grid
that does not cover the area, the depth range or the run time.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from comms.ocean import current_kernel as ck
from comms.ocean.currents import CurrentField, FieldContext, OceanParams

EARTH_RADIUS_M = 6_371_000.0
U_NAMES = ("u", "uo", "eastward_sea_water_velocity", "water_u")
V_NAMES = ("v", "vo", "northward_sea_water_velocity", "water_v")
W_NAMES = ("w", "wo", "upward_sea_water_velocity")
MS_UNITS = {"m/s", "m s-1", "m s^-1", "m s**-1", "m.s-1", "meter second-1", "meters/second",
            "metre/second", "m*s-1", "meter/second", "meters second-1", "metres second-1"}
X_NAMES, Y_NAMES = ("x",), ("y",)
LON_NAMES, LAT_NAMES = ("lon", "longitude"), ("lat", "latitude")
DEPTH_NAMES, TIME_NAMES = ("depth", "z", "deptht"), ("time", "t")


def _pick(names, pool) -> str | None:
    for n in names:
        if n in pool:
            return n
    return None


def _units_ok(units: str) -> bool:
    return " ".join(str(units).strip().lower().split()) in MS_UNITS


def _increasing(name: str, a: np.ndarray) -> np.ndarray:
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"axis {name!r} must be 1-D and finite")
    if a.size > 1 and not np.all(np.diff(a) > 0):
        raise ValueError(f"axis {name!r} must be strictly increasing")
    return a


def resolve_path(params: OceanParams, ctx: FieldContext) -> Path:
    p = Path(params.file)
    return p if p.is_absolute() else Path(ctx.base_dir) / p


def load_field(params: OceanParams, ctx: FieldContext) -> CurrentField:
    """The GRID field of ``params.file`` checked against the scenario ``ctx``."""
    path = resolve_path(params, ctx)
    if not path.is_file():
        raise ValueError(f"no such NetCDF file: {path}")
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - the [ocean] extra
        raise ValueError('current = "file" needs xarray: pip install "auvfleet[ocean]"') from None
    try:
        ds = xr.open_dataset(path, decode_times=True)
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file
        raise ValueError(f"cannot read {path.name} as NetCDF: {type(exc).__name__}: {exc}") from None
    with ds:
        return _from_dataset(ds, params, ctx, path.name)


def _from_dataset(ds, params: OceanParams, ctx: FieldContext, name: str) -> CurrentField:
    vars_ = set(ds.data_vars)
    un, vn, wn = _pick(U_NAMES, vars_), _pick(V_NAMES, vars_), _pick(W_NAMES, vars_)
    if un is None or vn is None:
        raise ValueError(f"{name} lacks {'u' if un is None else 'v'} (looked for "
                         f"{list(U_NAMES if un is None else V_NAMES)})")
    for var in (un, vn, wn):
        if var is None:
            continue
        units = ds[var].attrs.get("units", "")
        if not _units_ok(units):
            raise ValueError(f"{name}: variable {var!r} has units {units!r}, not m/s")
    dims = set(ds[un].dims)
    xd, yd = _pick(X_NAMES, dims), _pick(Y_NAMES, dims)
    lond, latd = _pick(LON_NAMES, dims), _pick(LAT_NAMES, dims)
    if xd and yd:
        east = _increasing(xd, np.asarray(ds[xd].values, float))
        north = _increasing(yd, np.asarray(ds[yd].values, float))
        hdims = (yd, xd)
    elif lond and latd:
        lon = _increasing(lond, np.asarray(ds[lond].values, float))
        lat = _increasing(latd, np.asarray(ds[latd].values, float))
        lat0 = math.radians(params.file_origin_lat_deg)
        north = np.radians(lat - params.file_origin_lat_deg) * EARTH_RADIUS_M
        east = np.radians(lon - params.file_origin_lon_deg) * EARTH_RADIUS_M * math.cos(lat0)
        hdims = (latd, lond)
    else:
        raise ValueError(f"{name}: u needs horizontal axes x/y (m) or lon/lat (deg), has {sorted(dims)}")
    zd, td = _pick(DEPTH_NAMES, dims), _pick(TIME_NAMES, dims)
    depth = _increasing(zd, np.asarray(ds[zd].values, float)) if zd else np.zeros(1)
    if td:
        tv = np.asarray(ds[td].values)
        if np.issubdtype(tv.dtype, np.datetime64):
            secs = (tv - tv[0]) / np.timedelta64(1, "s")
        else:
            secs = tv.astype(float)
        times = _increasing(td, np.asarray(secs, float))
    else:
        times = np.zeros(1)
    order = tuple(d for d in (td, zd, *hdims) if d)

    def cube(var: str) -> np.ndarray:
        da = ds[var]
        extra = [d for d in da.dims if d not in order]
        for d in extra:
            if da.sizes[d] != 1:
                raise ValueError(f"{name}: variable {var!r} has an extra dimension {d!r} of size {da.sizes[d]}")
        da = da.squeeze(extra, drop=True).transpose(*order)
        a = np.asarray(da.values, float)
        return a.reshape(times.size, depth.size, north.size, east.size)

    g = np.zeros((3, times.size, depth.size, north.size, east.size))
    g[0] = cube(vn)
    g[1] = cube(un)
    if wn is not None:
        g[2] = -cube(wn)                     # CF w is upward; NED down
    _check_cover(name, ctx, north, east, depth, times, bool(zd), bool(td))
    _check_nan(name, ctx, g, north, east, depth, times)
    return CurrentField("file", np.array([float(ck.GRID)]), axes=(north, east, depth, times), grid=g)


def _check_cover(name, ctx: FieldContext, north, east, depth, times, has_z: bool, has_t: bool) -> None:
    x0, x1, y0, y1 = ctx.area
    tol = 1e-6
    if north.size < 2 or east.size < 2 or north[0] > x0 + tol or north[-1] < x1 - tol \
            or east[0] > y0 + tol or east[-1] < y1 - tol:
        raise ValueError(f"{name}: the grid (north {north[0]:.0f}..{north[-1]:.0f} m, east {east[0]:.0f}.."
                         f"{east[-1]:.0f} m) does not cover the scenario's area (x {x0:.0f}..{x1:.0f} m, "
                         f"y {y0:.0f}..{y1:.0f} m)")
    z0, z1 = ctx.depth_range
    if has_z and (depth[0] > z0 + tol or depth[-1] < z1 - tol):
        raise ValueError(f"{name}: depth {depth[0]:g}..{depth[-1]:g} m does not cover the depth range "
                         f"{z0:g}..{z1:g} m")
    if has_t and (times[0] > tol or times[-1] < ctx.t_max_s - tol):
        raise ValueError(f"{name}: time {times[0]:g}..{times[-1]:g} s does not cover the run (0..{ctx.t_max_s:g} s)")


def _span(ax: np.ndarray, lo: float, hi: float) -> slice:
    """Indices of ``ax`` an interpolation over [lo, hi] touches."""
    if ax.size == 1:
        return slice(0, 1)
    i0 = max(int(np.searchsorted(ax, lo, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(ax, hi, side="left")), ax.size - 1)
    return slice(i0, i1 + 1)


def _check_nan(name, ctx: FieldContext, g, north, east, depth, times) -> None:
    x0, x1, y0, y1 = ctx.area
    z0, z1 = ctx.depth_range
    sub = g[:, _span(times, 0.0, ctx.t_max_s), _span(depth, z0, z1), _span(north, x0, x1), _span(east, y0, y1)]
    bad = ~np.isfinite(sub)
    if bad.any():
        raise ValueError(f"{name}: {int(bad.sum())} NaN or non-finite values inside the scenario's area "
                         f"(depth {z0:g}..{z1:g} m, time 0..{ctx.t_max_s:g} s)")


def write_test_file(path, north, east, u, v, *, depth=None, times=None, w=None, units="m s-1",
                    lonlat: bool = False) -> None:
    """Write a small CF NetCDF file (netCDF3 via scipy; for tests, benchmarks and examples).
    ``u`` / ``v`` / ``w`` (nt?, nz?, n_north, n_east); ``north``/``east`` metres, or lat/lon degrees."""
    import xarray as xr
    dims: list[str] = []
    coords: dict[str, tuple] = {}
    if times is not None:
        dims.append("time")
        coords["time"] = ("time", np.asarray(times, float), {"units": "s"})
    if depth is not None:
        dims.append("depth")
        coords["depth"] = ("depth", np.asarray(depth, float), {"units": "m", "positive": "down"})
    hn, he = ("lat", "lon") if lonlat else ("y", "x")
    dims += [hn, he]
    coords[hn] = (hn, np.asarray(north, float))
    coords[he] = (he, np.asarray(east, float))
    data = {"u": (dims, np.asarray(u, float), {"units": units, "standard_name": "eastward_sea_water_velocity"}),
            "v": (dims, np.asarray(v, float), {"units": units, "standard_name": "northward_sea_water_velocity"})}
    if w is not None:
        data["w"] = (dims, np.asarray(w, float), {"units": units})
    xr.Dataset(data, coords=coords, attrs={"Conventions": "CF-1.8"}).to_netcdf(path, engine="scipy")


__all__ = ["load_field", "write_test_file", "resolve_path"]
