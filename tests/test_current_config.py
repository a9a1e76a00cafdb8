"""Bad ``[ocean]`` / ``[sensors]`` input is refused by ``auvfleet validate`` with one line
``FILE: KEY: problem`` and exit 2 (issue 21); good input is accepted; the scenario files of the
issue load and name their current."""
from __future__ import annotations

import numpy as np
import pytest

from comms.ocean.current_file import write_test_file
from config.scenario import builtin_scenario, load_scenario
from world.runtime.cli import main

pytestmark = pytest.mark.unit

SIM1 = builtin_scenario("sim1").read_text()
# sim1's area: x -130..700 m, y -100..130 m (starts and way-point + 100 m), depth 5..15 m, 0..1200 s
NORTH, EAST = np.linspace(-200.0, 800.0, 6), np.linspace(-200.0, 200.0, 5)
DEPTH, TIMES = np.array([0.0, 20.0]), np.array([0.0, 1300.0])


def _grid(value=0.2):
    return np.full((TIMES.size, DEPTH.size, NORTH.size, EAST.size), value)


def _file(tmp_path, name="c.nc", **kw):
    args = dict(north=NORTH, east=EAST, u=_grid(), v=_grid(), depth=DEPTH, times=TIMES)
    args.update(kw)
    write_test_file(tmp_path / name, args.pop("north"), args.pop("east"), args.pop("u"), args.pop("v"), **args)
    return name


def _ocean(body: str) -> str:
    return SIM1 + "\n[ocean]\n" + body + "\n"


def _validate(tmp_path, capsys, text: str) -> tuple[int, str]:
    f = tmp_path / "s.toml"
    f.write_text(text)
    rc = main(["validate", str(f)])
    cap = capsys.readouterr()
    return rc, cap.err if rc else cap.out


def _refused(tmp_path, capsys, text, key, problem):
    rc, err = _validate(tmp_path, capsys, text)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert str(tmp_path / "s.toml") in lines[0] and key in lines[0] and problem.lower() in lines[0].lower(), lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize("body, key, problem", [
    ('current = "uniform"\nspeed_m_s = -0.3', "ocean", "speed_m_s must be finite and >= 0"),
    ('current = "uniform"\nspeed_m_s = inf', "ocean.speed_m_s", "finite"),
    ('current = "uniform"\nspeed_m_s = nan', "ocean.speed_m_s", "NaN"),
    ('current = "gulf_stream"', "ocean", "current must be one of"),
    ('current = "file"', "ocean", "needs file"),
    ('current = "tidal"\ntidal_period_s = 0.0', "ocean", "tidal_period_s"),
])
def test_bad_current_parameters(tmp_path, capsys, body, key, problem):
    _refused(tmp_path, capsys, _ocean(body), key, problem)


def test_bad_dvl_mode(tmp_path, capsys):
    _refused(tmp_path, capsys, SIM1 + '\n[sensors]\ndvl_mode = "sonar"\n', "sensors", "dvl_mode")


@pytest.mark.slow
def test_bad_current_files(tmp_path, capsys):
    cases = [
        ({}, "missing.nc", "no such NetCDF file"),
        (dict(name="nov.nc"), None, "lacks v"),
        (dict(name="cms.nc", units="cm/s"), None, "not m/s"),
        (dict(name="nan.nc", u=np.where(np.arange(5)[None, None, None, :] == 2, np.nan, _grid())), None, "NaN"),
        (dict(name="small.nc", north=np.linspace(-200.0, 500.0, 6)), None, "does not cover the scenario's area"),
        (dict(name="shallow.nc", depth=np.array([0.0, 10.0])), None, "does not cover the depth range"),
        (dict(name="short.nc", times=np.array([0.0, 600.0])), None, "does not cover the run"),
    ]
    for kw, fname, problem in cases:
        if fname is None:
            fname = _file(tmp_path, **kw)
            if fname == "nov.nc":                       # rewrite without v
                import xarray as xr
                with xr.open_dataset(tmp_path / fname) as ds:
                    d = ds.drop_vars("v").load()
                d.to_netcdf(tmp_path / fname, engine="scipy")
        _refused(tmp_path, capsys, _ocean(f'current = "file"\nfile = "{fname}"'), "ocean.file", problem)
    # NaNs outside the area are fine (land beyond the scenario), a good file is accepted
    v = np.full((2, 2, 12, 5), 0.1)
    v[:, :, 11, :] = np.nan                             # north 900 m: beyond the area's 700 m and its cell
    name = _file(tmp_path, name="ok.nc", north=np.linspace(-200.0, 900.0, 12), u=np.full((2, 2, 12, 5), 0.2), v=v)
    rc, out = _validate(tmp_path, capsys, _ocean(f'current = "file"\nfile = "{name}"'))
    assert rc == 0, out
    sc = load_scenario(tmp_path / "s.toml")
    assert sc.ocean.file == str((tmp_path / name).resolve())    # absolute in the resolved copy
    assert 'file = "' + str((tmp_path / name).resolve()) in sc.to_toml()


def test_issue_scenarios_load():
    for n in (1, 2):
        sc = load_scenario(builtin_scenario(f"sim{n}_current"))
        assert (sc.ocean.current, sc.ocean.speed_m_s, sc.ocean.direction_deg) == ("uniform", 0.3, 90.0)
        base = load_scenario(builtin_scenario(f"sim{n}"))
        assert sc.vehicles == base.vehicles and sc.obstacles == base.obstacles
        assert base.ocean.current == "none"


def test_a_time_varying_field_gets_a_snapshot_every_30_s(tmp_path):
    from world.analysis.view.data import current_layer
    text = builtin_scenario("sim1").read_text() + '\n[ocean]\ncurrent = "double_gyre"\nspeed_m_s = 0.3\n'
    (tmp_path / "scenario.toml").write_text(text)
    samples = [{"t": float(t), "v": {"0": [float(t), 0.0]}} for t in range(0, 121, 10)]
    cur = current_layer(tmp_path, samples, (600.0, 15.0))
    assert cur["kind"] == "double_gyre" and cur["t"] == [0.0, 30.0, 60.0, 90.0, 120.0]
    a0, a1 = np.array(cur["arrows"][0], float), np.array(cur["arrows"][2], float)
    assert a0.shape == a1.shape and np.abs(a0[:, 2:] - a1[:, 2:]).max() > 1e-3     # the gyre moves
    assert np.hypot(a0[:, 2], a0[:, 3]).max() <= 0.3 + 1e-3
