"""The seabed (issue 19, item 1): height-field gradients by finite differences, the distance against
a brute-force minimum on a fine grid, the bathymetry files and their refusals."""
from __future__ import annotations

import numpy as np
import pytest

from comms.ocean import seabed as sb
from comms.ocean.bathymetry_file import load_bathymetry
from comms.ocean.water_column import WaterColumn
from config.seeding import rng

pytestmark = pytest.mark.unit


def _grid_seabed():
    x = np.linspace(-200.0, 200.0, 41)
    y = np.linspace(-150.0, 250.0, 41)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    h = 80.0 - 40.0 * np.exp(-((gx - 20) ** 2 + (gy - 30) ** 2) / (2 * 60.0 ** 2)) + 0.02 * gx
    return sb.grid(x, y, h)


SEABEDS = {
    "flat": sb.flat(70.0),
    "slope": sb.slope(60.0, (0.05, -0.03)),
    "seamount": sb.seamount(90.0, 40.0, (10.0, -5.0), 50.0),
    "ridge": sb.ridge(80.0, 45.0, (0.0, 20.0), 0.6, 35.0),
    "grid": _grid_seabed(),
}


def _points(n, z=(20.0, 75.0)):
    g = rng(19, "test", "seabed")
    return np.column_stack((g.uniform(-90, 90, n), g.uniform(-90, 90, n), g.uniform(*z, n)))


@pytest.mark.parametrize("name", SEABEDS)
def test_height_gradient_is_finite_difference(name):
    s = SEABEDS[name]
    xy = _points(200)[:, :2]
    _, grad = s.depth_at(xy)
    e = 1e-5
    fd = np.stack([(s.depth_at(xy + e * v)[0] - s.depth_at(xy - e * v)[0]) / (2 * e) for v in np.eye(2)], axis=1)
    assert np.max(np.abs(fd - grad)) < 1e-6


@pytest.mark.parametrize("name", SEABEDS)
def test_distance_gradient_is_the_normal(name):
    s = SEABEDS[name]
    p = _points(200)
    d, n = s.distance_normal(p)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    e = 1e-5
    fd = np.stack([(s.distance_normal(p + e * v)[0] - s.distance_normal(p - e * v)[0]) / (2 * e)
                   for v in np.eye(3)], axis=1)
    assert np.max(np.abs(fd - n)) < 1e-4


def _brute_distance(s, p):
    """min |p - (x, y, h(x, y))| over a 1 m grid of the square of half-side |altitude| + 1, refined
    on 5 mm and then 0.2 mm grids around the best node (signed by the altitude)."""
    alt = float(s.altitude(p)[0])
    cx, cy, half, spacing = p[0], p[1], abs(alt) + 1.0, 1.0
    dmin = np.inf
    for nxt in (0.005, 0.0002, None):
        xs = np.arange(cx - half, cx + half + spacing, spacing)
        ys = np.arange(cy - half, cy + half + spacing, spacing)
        gx, gy = (a.ravel() for a in np.meshgrid(xs, ys, indexing="ij"))
        h, _ = s.depth_at(np.column_stack((gx, gy)))
        dist = np.sqrt((gx - p[0]) ** 2 + (gy - p[1]) ** 2 + (np.asarray(h) - p[2]) ** 2)
        k = int(np.argmin(dist))
        cx, cy, dmin = gx[k], gy[k], float(dist[k])
        if nxt is not None:
            half, spacing = 2.0 * spacing, nxt
    return np.sign(alt) * dmin


@pytest.mark.slow
@pytest.mark.parametrize("name", ["seamount", "ridge", "grid", "slope"])
def test_distance_matches_brute_force_fine_grid(name):
    s = SEABEDS[name]
    p = _points(8, z=(15.0, 60.0))
    d, _ = s.distance_normal(p)
    ref = np.array([_brute_distance(s, pk) for pk in p])
    assert np.max(np.abs(d - ref)) < 1e-3
    # the Euclidean distance is no larger than the vertical altitude, strictly smaller on a slope
    assert np.all(np.abs(d) <= np.abs(s.altitude(p)) + 1e-9)


def test_water_column_margins():
    wc = WaterColumn(seabed=sb.flat(50.0), min_depth_m=2.0, min_altitude_m=5.0)
    d, n = wc.boundaries(np.array([[0.0, 0.0, 10.0]]))
    assert np.allclose(d, [[8.0, 35.0]])
    assert np.allclose(n, [[[0, 0, 1], [0, 0, -1]]])
    assert wc.depth_limits((3.0, 4.0)) == (2.0, 45.0)


def _write_grid(tmp_path, fmt, h=None):
    x = np.linspace(-100, 100, 21)
    y = np.linspace(-50, 150, 11)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    h = 60 + 0.1 * gx + 0.05 * gy if h is None else h
    path = tmp_path / f"bathy.{fmt}"
    if fmt == "npz":
        np.savez(path, x=x, y=y, depth=h)
    elif fmt == "csv":
        rows = np.column_stack((gx.ravel(), gy.ravel(), h.ravel()))
        np.savetxt(path, rows, delimiter=",", header="x,y,depth", comments="")
    else:
        xr = pytest.importorskip("xarray")
        ds = xr.Dataset({"elevation": (("x", "y"), -h, {"standard_name": "height_above_mean_sea_level"})},
                        coords={"x": x, "y": y})
        ds.to_netcdf(path, engine="scipy")
    return path, gx, gy, h


@pytest.mark.parametrize("fmt", ["npz", "csv", pytest.param("nc", marks=pytest.mark.slow)])
def test_bathymetry_files_load_the_same_grid(tmp_path, fmt):
    path, gx, gy, h = _write_grid(tmp_path, fmt)
    s = load_bathymetry(path)
    got, _ = s.depth_at(np.column_stack((gx.ravel(), gy.ravel())))
    assert np.allclose(got, h.ravel())
    assert s.covers((-100, 100), (-50, 150)) and not s.covers((-101, 0), (0, 0))


def test_bathymetry_file_refusals(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_bathymetry(tmp_path / "nope.npz")
    np.savez(tmp_path / "b.npz", x=np.arange(3.0), y=np.arange(3.0), z=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="no depth variable"):
        load_bathymetry(tmp_path / "b.npz")
    h = np.full((21, 11), 50.0)
    h[3, 4] = np.nan
    path, *_ = _write_grid(tmp_path, "npz", h=h)
    with pytest.raises(ValueError, match="NaN"):
        load_bathymetry(path)
