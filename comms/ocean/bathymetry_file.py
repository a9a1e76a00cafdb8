"""Bathymetry grids from files (issue 19, item 1): CF-convention NetCDF (xarray), ``.npz`` or CSV.

The grid is in the scenario's local metres (x north, y east), regularly spaced:

- NetCDF (``.nc``, read with xarray; NetCDF-3 needs only scipy, NetCDF-4 the ``netCDF4`` or
  ``h5netcdf`` engine): coordinates ``x`` and ``y`` (or ``north`` / ``east``), and the depth
  variable: ``variable`` if given, else the one whose CF ``standard_name`` is
  ``sea_floor_depth_below_sea_surface`` (positive down), else one named ``depth``, ``bathymetry``
  or ``h`` (positive down), else an ``elevation`` (CF ``height_above_mean_sea_level``, negative
  below the sea: its negative is taken);
- ``.npz``: arrays ``x`` (nx,), ``y`` (ny,), ``depth`` (nx, ny) (or the ``variable`` name);
- CSV (``.csv``): a header ``x,y,depth`` (or the ``variable`` name) and one row per grid node.

Missing file, no depth variable, NaNs, an irregular grid: ValueError naming the problem.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from comms.ocean.seabed import Seabed, grid

DEPTH_NAMES = ("depth", "bathymetry", "h")
DEPTH_STANDARD_NAME = "sea_floor_depth_below_sea_surface"
ELEVATION_NAMES = ("elevation", "height")
ELEVATION_STANDARD_NAMES = ("height_above_mean_sea_level", "height_above_reference_ellipsoid")


def _netcdf(path: Path, variable: str | None):
    try:
        import xarray as xr
    except ImportError as exc:   # pragma: no cover - the ocean extra is not installed
        raise ValueError("reading NetCDF needs xarray (pip install 'auvfleet[ocean]')") from exc
    with xr.open_dataset(path) as ds:
        xname = next((c for c in ("x", "north") if c in ds.variables), None)
        yname = next((c for c in ("y", "east") if c in ds.variables), None)
        if xname is None or yname is None:
            raise ValueError("no x/y (or north/east) coordinate in metres")
        sign = 1.0
        data_vars = [str(v) for v in ds.data_vars]
        if variable is not None:
            if variable not in data_vars:
                raise ValueError(f"no depth variable {variable!r} (has {sorted(data_vars)})")
            name = variable
        else:
            by_std = [v for v in data_vars if ds[v].attrs.get("standard_name") == DEPTH_STANDARD_NAME]
            by_name = [v for v in DEPTH_NAMES if v in data_vars]
            elev = [v for v in data_vars if ds[v].attrs.get("standard_name") in ELEVATION_STANDARD_NAMES]
            elev += [v for v in ELEVATION_NAMES if v in data_vars]
            if by_std or by_name:
                name = (by_std or by_name)[0]
            elif elev:
                name, sign = elev[0], -1.0
            else:
                raise ValueError(f"no depth variable (looked for standard_name {DEPTH_STANDARD_NAME!r}, "
                                 f"names {list(DEPTH_NAMES + ELEVATION_NAMES)}; has {sorted(data_vars)})")
        da = ds[name]
        if set(da.dims) != {xname, yname}:
            raise ValueError(f"depth variable {name!r} has dims {da.dims}, expected ({xname}, {yname})")
        da = da.transpose(xname, yname)
        return (np.asarray(ds[xname].values, float), np.asarray(ds[yname].values, float),
                sign * np.asarray(da.values, float))


def _npz(path: Path, variable: str | None):
    with np.load(path) as z:
        name = variable or "depth"
        for key in ("x", "y"):
            if key not in z.files:
                raise ValueError(f"no array {key!r} (has {sorted(z.files)})")
        if name not in z.files:
            raise ValueError(f"no depth variable {name!r} (has {sorted(z.files)})")
        return np.asarray(z["x"], float), np.asarray(z["y"], float), np.asarray(z[name], float)


def _csv(path: Path, variable: str | None):
    name = variable or "depth"
    with path.open() as fh:
        header = [h.strip() for h in fh.readline().split(",")]
    for key in ("x", "y", name):
        if key not in header:
            raise ValueError(f"no column {key!r} (header {header})" if key != name
                             else f"no depth variable {name!r} (header {header})")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cx, cy, ch = (data[:, header.index(k)] for k in ("x", "y", name))
    xs, ys = np.unique(cx), np.unique(cy)
    if xs.size * ys.size != len(data):
        raise ValueError(f"{len(data)} rows do not form a regular grid of {xs.size} x {ys.size} nodes")
    h = np.full((xs.size, ys.size), np.nan)
    h[np.searchsorted(xs, cx), np.searchsorted(ys, cy)] = ch
    return xs, ys, h


def load_bathymetry(path, variable: str | None = None, base_dir=None) -> Seabed:
    """The grid seabed of a bathymetry file (see the module docstring)."""
    p = Path(path)
    if base_dir is not None and not p.is_absolute():
        p = Path(base_dir) / p
    if not p.is_file():
        raise ValueError(f"bathymetry file {str(path)!r} not found")
    suffix = p.suffix.lower()
    readers = {".nc": _netcdf, ".npz": _npz, ".csv": _csv}
    if suffix not in readers:
        raise ValueError(f"bathymetry file {p.name!r}: unknown format (use .nc, .npz or .csv)")
    try:
        x, y, h = readers[suffix](p, variable)
    except (OSError, KeyError) as exc:
        raise ValueError(f"bathymetry file {p.name!r} unreadable: {exc}") from exc
    spec = {"kind": "file", "path": str(path)}
    if variable is not None:
        spec["variable"] = variable
    return grid(x, y, h, spec=spec)
