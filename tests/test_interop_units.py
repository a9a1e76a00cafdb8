"""Pure pieces of world/interop on hand-made logs: the Parquet table layout, events and the
'missing' lines of an incomplete folder, the belief ellipse, the MCAP decimation."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from comms.runlog import ProcessLog
from world.analysis.rundata import RunLogs
from world.interop.records import _events, _missing

pytestmark = pytest.mark.unit


def logs(world_kinds=None, vehicles=None, unread=0) -> RunLogs:
    world = ProcessLog("world", world_kinds, 0) if world_kinds is not None else None
    return RunLogs(run_dir=None, world=world,   # type: ignore[arg-type]
                   vehicles={v: ProcessLog(f"vehicle-{v}", k, unread if v == 1 else 0)
                             for v, k in (vehicles or {}).items()})


def step(t, peers):
    return {"kind": "step", "t": t, "x": [float(i) + t for i in range(12)], "Pxy": 0.1, "peers": peers,
            "peer_pos": [[1.0, 2.0]] * len(peers)}


def test_parquet_table_layout():
    pa = pytest.importorskip("pyarrow", reason="the interop extra (pyarrow) is not installed")
    from world.interop.parquet_export import kinds, table
    lg = logs({"truth": [{"kind": "truth", "k": 0, "t": 0.5, "ids": [0, 1], "x": [[0.0] * 12, [1.0] * 12]}],
               "death": [{"kind": "death", "vehicle": 1, "t": 0.5, "reason": "tick timeout"}]},
              {0: {"step": [step(0.1, [1]), step(0.2, [])],
                   "rx": [{"kind": "rx", "t": 0.2, "seq": 7, "sender": 1, "t_arrive": math.inf}]}})
    assert kinds(lg) == ["death", "rx", "step", "truth"]
    st = table(lg, "step").to_pydict()
    assert st["t_ns"] == [100_000_000, 200_000_000] and st["seq"] == [0, 1] and st["vehicle_id"] == [0, 0]
    assert st["x_11"] == [11.1, 11.2] and "x" not in st
    assert st["peers"] == [[1], []] and st["peer_pos"] == [[[1.0, 2.0]], []]
    tr = table(lg, "truth")
    assert tr.num_rows == 2 and tr.to_pydict()["vehicle_id"] == [0, 1] and tr.to_pydict()["x_3"] == [0.0, 1.0]
    assert str(tr.schema.field("t_ns").type) == "int64"
    d = table(lg, "death").to_pydict()
    assert d["vehicle_id"] == [1] and d["source"] == ["world"]            # a world record about vehicle 1
    rx = table(lg, "rx").to_pydict()
    assert rx["msg_seq"] == [7] and rx["seq"] == [0] and rx["t_arrive"] == [math.inf]
    with pytest.raises(KeyError):
        table(lg, "tx")
    assert isinstance(tr, pa.Table)


def test_events_and_missing_lines():
    a = SimpleNamespace(logs=logs(
        {"world_start": [{"kind": "world_start", "ids": [0, 1, 2]}],
         "death": [{"kind": "death", "vehicle": 1, "t": 12.0, "reason": "liveliness lost"}]},
        {0: {"step": [step(0.1, [])], "end": [{"kind": "end"}]}, 1: {"step": [step(0.1, []), step(3.0, [])]}},
        unread=17))
    ev = _events(a)
    assert [(e.t_ns, e.level, e.vehicle) for e in ev] == [(0, "info", None), (12_000_000_000, "error", 1)]
    assert "vehicle 1 died: liveliness lost" in ev[1].message
    assert _missing(a) == ["logs/world.msgpack: no world_end record (the world stopped early)",
                           "logs/vehicle-1.msgpack: 17 bytes at the tail unreadable (truncated)",
                           "logs/vehicle-1.msgpack: cut after 3.0 s (no end record)",
                           "logs/vehicle-2.msgpack: missing"]
    assert _missing(SimpleNamespace(logs=logs(None, {0: {"end": [{"kind": "end"}]}}))) == [
        "logs/world.msgpack: missing (no truth ticks, deaths or obstacles)"]


def test_belief_ellipse():
    pytest.importorskip("foxglove", reason="the interop extra (foxglove-sdk) is not installed")
    from world.interop.foxglove_scene import ellipse_points
    pts = ellipse_points(10.0, 5.0, 1.0, 0.0, 1.0, z=2.0)
    assert len(pts) == 33 and pts[0] == pytest.approx(pts[-1])
    assert all(math.hypot(x - 10.0, y - 5.0) == pytest.approx(2.0) and z == 2.0 for x, y, z in pts)
    long = ellipse_points(0.0, 0.0, 4.0, 0.0, 1.0)                # 2 sigma: semi-axes 4 (x) and 2 (y)
    assert max(abs(p[0]) for p in long) == pytest.approx(4.0) and max(abs(p[1]) for p in long) == pytest.approx(2.0)
    assert ellipse_points(0.0, 0.0, -1.0, 0.0, 1.0) == [] and ellipse_points(math.nan, 0.0, 1.0, 0.0, 1.0) == []


def test_mcap_decimation():
    pytest.importorskip("foxglove", reason="the interop extra (foxglove-sdk) is not installed")
    from world.interop.mcap_export import _keep
    t = [int(k * 1e8) for k in range(25)]                        # 10 Hz for 2.4 s
    assert _keep(t, 0.0) == list(range(25))
    assert _keep(t, 1.0) == [0, 10, 20]
