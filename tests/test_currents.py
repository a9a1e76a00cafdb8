"""Current fields (comms/ocean) and the plant in a current (issue 21).

- every kind: the compiled evaluation equals the numpy one; each kind's defining property
  (uniform constant, shear linear in depth, tidal period, Gauss-Markov clamps and determinism,
  the double gyre divergence-free and Shadden's formula, a file's trilinear interpolation exact on
  a trilinear field, lon/lat axes);
- the plant: in a uniform constant current the trajectory is the still-water one plus V_c t (1e-9 m
  over 600 s, compiled; the numpy oracle over 60 s and equal to the compiled step); the water-frame
  RK4 agrees with the MSS-form derivative (nu_r in the hydrodynamics + the rotation term);
- ``current = "none"`` keeps the still-water step bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from comms.ocean import current_kernel as ck
from comms.ocean.current_file import write_test_file
from comms.ocean.currents import FieldContext, OceanParams, build_field, gauss_markov_path
from vehicle import kernels
from vehicle.dynamics import AUVParams, derivative_in_current
from vehicle.integrator import rk4_step, rk4_step_reference

pytestmark = pytest.mark.unit

CTX = FieldContext(seed=3, area=(-100.0, 700.0, -100.0, 130.0), depth_range=(5.0, 15.0), t_max_s=600.0)
P = AUVParams()


def _points(n=50, seed=0):
    r = np.random.default_rng(seed)
    return np.column_stack([r.uniform(-100, 700, n), r.uniform(-100, 130, n), r.uniform(5, 15, n)])


KINDS = {
    "uniform": dict(speed_m_s=0.3, direction_deg=90.0, vertical_m_s=0.01),
    "shear": dict(speed_m_s=0.3, direction_deg=45.0, shear_per_m=-0.02, shear_ref_depth_m=5.0),
    "tidal": dict(speed_m_s=0.4, direction_deg=30.0, tidal_period_s=300.0, tidal_phase_deg=20.0),
    "tidal_rot": dict(speed_m_s=0.4, direction_deg=30.0, tidal_period_s=300.0, tidal_mode="rotating"),
    "gauss_markov": dict(speed_m_s=0.2, direction_deg=60.0),
    "double_gyre": dict(speed_m_s=0.3),
}


def _field(name, **extra):
    kw = dict(KINDS[name])
    kw.update(extra)
    return build_field(OceanParams(current=name.split("_rot")[0], **kw), CTX)


@pytest.mark.parametrize("name", sorted(KINDS))
def test_compiled_field_equals_numpy(name):
    f = _field(name)
    X = _points()
    for t in (0.0, 37.3, 599.9):
        np.testing.assert_allclose(f.velocity_compiled(X, t), f.velocity(X, t), rtol=1e-13, atol=1e-15)


def test_uniform_and_shear_values():
    u = _field("uniform").velocity(_points(), 12.0)
    np.testing.assert_allclose(u, np.tile([0.0, 0.3, 0.01], (50, 1)), atol=1e-15)
    s = _field("shear").velocity(np.array([[0, 0, 5.0], [0, 0, 10.0], [0, 0, 30.0]]), 0.0)
    c = math.cos(math.radians(45))
    np.testing.assert_allclose(s[:, 0], [0.3 * c, 0.2 * c, 0.0], atol=1e-15)   # clamped at 0 below 20 m


def test_tidal_reverses_and_rotates_with_its_period():
    rev, rot = _field("tidal"), _field("tidal_rot")
    p = np.zeros((1, 3))
    np.testing.assert_allclose(rev.velocity(p, 0.0), rev.velocity(p, 300.0), atol=1e-12)
    np.testing.assert_allclose(rev.velocity(p, 150.0 - 40.0 / 360 * 300), -rev.velocity(p, 300.0 - 40.0 / 360 * 300),
                               atol=1e-12)
    speeds = [np.hypot(*rot.velocity(p, t)[0, :2]) for t in (0.0, 77.0, 190.0)]
    np.testing.assert_allclose(speeds, 0.4, atol=1e-12)


def test_gauss_markov_is_seeded_and_clamped():
    params = OceanParams(current="gauss_markov", speed_m_s=0.45, gm_sigma_m_s=0.05, gm_max_m_s=0.5)
    t1, V1, B1 = gauss_markov_path(params, 7, 600.0)
    _, V2, B2 = gauss_markov_path(params, 7, 600.0)
    _, V3, _ = gauss_markov_path(params, 8, 600.0)
    assert np.array_equal(V1, V2) and np.array_equal(B1, B2)
    assert not np.array_equal(V1, V3)
    assert V1.min() >= 0.0 and V1.max() <= 0.5 and np.any(V1 == 0.5)        # the clamp acts
    f = build_field(params, FieldContext(7, CTX.area, CTX.depth_range, 600.0))
    mid = f.velocity(np.zeros((1, 3)), 10.5)[0]                             # linear between samples
    np.testing.assert_allclose(mid[0],
                               0.5 * (V1[10] * math.cos(B1[10]) + V1[11] * math.cos(B1[11])), atol=1e-14)


def test_double_gyre_matches_shadden_and_is_divergence_free():
    f = _field("double_gyre")
    L = 800.0                                     # the area's north extent (x 700 - -100)
    A, eps, w = 0.1, 0.25, 2 * math.pi / 600.0
    x, y, t = 150.0, 300.0, 123.0                 # north, east
    X, Y = (y + 100.0) / L, (x + 100.0) / L
    a, b = eps * math.sin(w * t), 1 - 2 * eps * math.sin(w * t)
    fx = a * X * X + b * X
    u = -math.pi * A * math.sin(math.pi * fx) * math.cos(math.pi * Y)
    v = math.pi * A * math.cos(math.pi * fx) * math.sin(math.pi * Y) * (2 * a * X + b)
    got = f.velocity(np.array([[x, y, 10.0]]), t)[0]
    scale = 0.3 / (math.pi * A)
    np.testing.assert_allclose(got[:2], [scale * v, scale * u], rtol=1e-12)
    h = 1e-3
    pts = np.array([[x + h, y, 0], [x - h, y, 0], [x, y + h, 0], [x, y - h, 0]])
    V = f.velocity(pts, t)
    div = (V[0, 0] - V[1, 0]) / (2 * h) + (V[2, 1] - V[3, 1]) / (2 * h)
    assert abs(div) < 1e-9


def _linear(t, z, n, e):
    return 0.1 + 1e-4 * n - 2e-4 * e + 3e-3 * z + 1e-4 * t + 1e-7 * n * e


@pytest.mark.slow
def test_file_field_is_trilinear_and_linear_in_time(tmp_path):
    north, east = np.linspace(-200, 800, 11), np.linspace(-200, 200, 9)
    depth, times = np.array([0.0, 10.0, 30.0]), np.array([0.0, 300.0, 700.0])
    T, Z, N, E = np.meshgrid(times, depth, north, east, indexing="ij")
    u = _linear(T, Z, N, E)
    v = -u
    path = tmp_path / "c.nc"
    write_test_file(path, north, east, u, v, depth=depth, times=times)
    f = build_field(OceanParams(current="file", file=str(path)), CTX)
    X = _points()
    for t in (0.0, 150.0, 599.0):
        got = f.velocity(X, t)
        want = _linear(t, X[:, 2], X[:, 0], X[:, 1])   # bilinear n e term: exact under trilinear
        np.testing.assert_allclose(got[:, 1], want, rtol=1e-12)
        np.testing.assert_allclose(got[:, 0], -want, rtol=1e-12)
        np.testing.assert_allclose(f.velocity_compiled(X, t), got, rtol=1e-13, atol=1e-16)


@pytest.mark.slow
def test_file_with_lon_lat_axes(tmp_path):
    lat0, lon0 = 43.0, 5.0
    m_per_deg = math.radians(1.0) * 6_371_000.0
    lat = lat0 + np.linspace(-300, 900, 7) / m_per_deg
    lon = lon0 + np.linspace(-300, 300, 5) / (m_per_deg * math.cos(math.radians(lat0)))
    LA, LO = np.meshgrid(lat, lon, indexing="ij")
    u = 0.2 + 0.0 * LA
    v = 0.05 * (LA - lat0) * m_per_deg / 900.0
    path = tmp_path / "ll.nc"
    write_test_file(path, lat, lon, u, v, lonlat=True)
    f = build_field(OceanParams(current="file", file=str(path), file_origin_lat_deg=lat0, file_origin_lon_deg=lon0),
                    CTX)
    got = f.velocity(np.array([[450.0, 20.0, 10.0]]), 0.0)[0]
    np.testing.assert_allclose(got, [0.025, 0.2, 0.0], rtol=1e-9)


# -- the plant ---------------------------------------------------------------------------------
def _run(field, n, backend, x0=None):
    prev = kernels.set_backend(backend)
    try:
        x = np.zeros(12)
        x[0], x[8] = 1.2, 10.0
        if field is not None:
            x[0:3] += [0.3 * math.cos(math.radians(60)), 0.3 * math.sin(math.radians(60)), 0.0]  # psi = 0
        out = [x]
        for k in range(n):
            u = np.array([0.2 * math.sin(0.013 * k), 0.03 * math.cos(0.007 * k), 110.0 + 20 * math.sin(0.002 * k)])
            x = rk4_step(P.rhs, x, u, 0.1, 1, field=field, t=0.1 * k)
            out.append(x)
        return np.array(out)
    finally:
        kernels.set_backend(prev)


UNIFORM = build_field(OceanParams(current="uniform", speed_m_s=0.3, direction_deg=60.0), CTX)
VC = np.array([0.3 * math.cos(math.radians(60)), 0.3 * math.sin(math.radians(60)), 0.0])


def test_uniform_current_is_still_water_plus_vc_t_compiled():
    still, moving = _run(None, 6000, "numba"), _run(UNIFORM, 6000, "numba")
    t = 0.1 * np.arange(6001)
    assert np.ptp(still[:, 11]) > 0.5                      # it turns: a test of the rotation term
    err = moving[:, 6:9] - still[:, 6:9] - np.outer(t, VC)
    assert np.abs(err).max() < 1e-9
    np.testing.assert_allclose(moving[:, 9:12], still[:, 9:12], atol=1e-9)


@pytest.mark.slow
def test_numpy_oracle_equals_compiled_in_a_current():
    a, b = _run(UNIFORM, 300, "numba"), _run(UNIFORM, 300, "numpy")
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    still = _run(None, 300, "numpy")
    err = b[:, 6:9] - still[:, 6:9] - np.outer(0.1 * np.arange(301), VC)
    assert np.abs(err).max() < 1e-9
    gyre = _field("double_gyre")
    np.testing.assert_allclose(_run(gyre, 200, "numba"), _run(gyre, 200, "numpy"), rtol=0, atol=1e-10)


@pytest.mark.slow
def test_water_frame_step_is_the_mss_form():
    """RK4 of the MSS-form derivative (nu_r in the hydrodynamics, nu_c x omega) over 20 s agrees
    with the water-frame step to RK4's accuracy; without the rotation term it would not."""
    x = np.zeros(12)
    x[0], x[5], x[8] = 1.5, 0.08, 10.0
    u = np.array([0.25, 0.0, 125.0])
    a = x.copy()
    b = x.copy()
    c = x.copy()
    f = lambda s, uu: derivative_in_current(s, uu, P, VC)            # noqa: E731
    def no_rot(s, uu):
        d = derivative_in_current(s, uu, P, VC)
        from vehicle.dynamics import body_from_inertial
        return d - np.concatenate([np.cross(body_from_inertial(s, VC), s[3:6]), np.zeros(9)])
    for k in range(200):
        a = rk4_step(P.rhs, a, u, 0.1, 1, field=UNIFORM, t=0.1 * k)
        b = rk4_step_reference(f, b, u, 0.1, 1)
        c = rk4_step_reference(no_rot, c, u, 0.1, 1)
    assert np.abs(a - b).max() < 1e-6
    assert np.abs(a[6:8] - c[6:8]).max() > 1e-2


def test_none_keeps_the_still_water_step_bit_for_bit():
    none = build_field(OceanParams(), CTX)
    x = np.zeros(12)
    x[0], x[8] = 1.0, 10.0
    u = np.array([0.1, 0.0, 120.0])
    assert np.array_equal(rk4_step(P.rhs, x, u, 0.2, 2, field=none, t=5.0), rk4_step(P.rhs, x, u, 0.2, 2))
    assert none.packed[0][0] == ck.NONE


@pytest.mark.slow
def test_netcdf4_copernicus_layout(tmp_path):
    """A NetCDF4 (HDF5) file laid out as Copernicus Marine ships it: uo/vo, latitude/longitude,
    depth, CF datetimes (read through h5netcdf, the [ocean] extra)."""
    xr = pytest.importorskip("xarray")
    shape = (2, 2, 5, 4)
    ds = xr.Dataset({"uo": (("time", "depth", "latitude", "longitude"), np.full(shape, 0.2), {"units": "m s-1"}),
                     "vo": (("time", "depth", "latitude", "longitude"), np.full(shape, -0.1), {"units": "m s-1"})},
                    coords={"time": np.array(["2026-01-01T00:00", "2026-01-01T01:00"], dtype="datetime64[ns]"),
                            "depth": [0.0, 30.0], "latitude": np.linspace(42.99, 43.02, 5),
                            "longitude": np.linspace(4.99, 5.01, 4)})
    path = tmp_path / "cmems.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    assert path.read_bytes()[:4] == b"\x89HDF"
    ctx = FieldContext(seed=1, area=(-100.0, 700.0, -100.0, 130.0), depth_range=(5.0, 15.0), t_max_s=3600.0)
    f = build_field(OceanParams(current="file", file=str(path), file_origin_lat_deg=43.0, file_origin_lon_deg=5.0), ctx)
    np.testing.assert_allclose(f.velocity(np.array([[100.0, 10.0, 10.0]]), 600.0), [[-0.1, 0.2, 0.0]], atol=1e-12)
