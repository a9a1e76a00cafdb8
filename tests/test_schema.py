"""Strict TOML -> dataclass builder, resolved-config writer and their round trip."""
from __future__ import annotations

import dataclasses
import math
import tomllib
from typing import Literal

import pytest

from comms.channel import ChannelParams
from comms.zenoh_config import ZenohParams
from config.fields import param
from config.schema import ConfigError, build, dump_toml, resolve_dataclass


@dataclasses.dataclass(frozen=True, kw_only=True)
class Inner:
    gain: float = param(1.0, "", "test")
    count: int = param(3, "", "test")

    def __post_init__(self) -> None:
        if self.gain <= 0:
            raise ValueError(f"gain must be > 0, got {self.gain}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Obstacle:
    kind: Literal["circle", "rectangle"] = param("circle", "", "test")
    center: tuple[float, float] = param((0.0, 0.0), "m", "test")
    size: float = param(1.0, "m", "test")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Outer:
    name: str = param("run", "", "test")
    seed: int = param(0, "", "test")
    dt: float = param(0.1, "s", "test")
    enabled: bool = param(True, "", "test")
    waypoint: tuple[float, float] = param((100.0, 0.0), "m", "test")
    diag: tuple[float, ...] = param((1.0, 2.0, 3.0), "", "test")
    inner: Inner = param(None, "", "test", default_factory=Inner)
    obstacles: tuple[Obstacle, ...] = param((), "", "test")
    labels: dict[str, float] = param(None, "", "test", default_factory=dict)
    note: str | None = param(None, "", "test")
    channel: ChannelParams = param(None, "", "test", default_factory=ChannelParams)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Required:
    x: int


def err(cls, table, where="sim"):
    with pytest.raises(ConfigError) as info:
        build(cls, table, file="scen.toml", where=where)
    text = str(info.value)
    assert "\n" not in text
    return text


def test_build_fills_defaults_and_converts():
    o = build(Outer, {"seed": 4, "dt": 1, "waypoint": [5, 6.5], "inner": {"gain": 2},
                      "obstacles": [{"kind": "rectangle", "center": [1.0, 2.0]}, {}],
                      "labels": {"a": 1}}, file="f.toml", where="sim")
    assert o.seed == 4 and o.dt == 1.0 and type(o.dt) is float
    assert o.waypoint == (5.0, 6.5) and type(o.waypoint) is tuple
    assert o.inner == Inner(gain=2.0) and o.diag == (1.0, 2.0, 3.0)
    assert o.obstacles == (Obstacle(kind="rectangle", center=(1.0, 2.0)), Obstacle())
    assert o.labels == {"a": 1.0} and o.note is None and o.channel == ChannelParams()
    assert build(Outer, {}, file="f", where="") == Outer()


def test_unknown_keys_list_close_matches():
    assert err(Outer, {"sed": 1}) == "scen.toml: sim.sed: unknown key (did you mean 'seed'?)"
    text = err(Outer, {"inner": {"gian": 1.0}})
    assert text.startswith("scen.toml: sim.inner.gian: unknown key") and "'gain'" in text
    text = err(Outer, {"zzzz": 1})
    assert "valid keys" in text and "waypoint" in text
    assert "sim.obstacles[1].sise" in err(Outer, {"obstacles": [{}, {"sise": 2.0}]})


@pytest.mark.parametrize("table,where,problem", [
    ({"seed": 1.0}, "sim.seed", "expected int"),
    ({"seed": True}, "sim.seed", "expected int"),
    ({"seed": "1"}, "sim.seed", "expected int"),
    ({"dt": True}, "sim.dt", "expected float"),
    ({"dt": "0.1"}, "sim.dt", "expected float"),
    ({"dt": math.nan}, "sim.dt", "NaN"),
    ({"enabled": 1}, "sim.enabled", "expected bool"),
    ({"name": 3}, "sim.name", "expected string"),
    ({"waypoint": [1.0]}, "sim.waypoint", "2 elements"),
    ({"waypoint": [1.0, 2.0, 3.0]}, "sim.waypoint", "2 elements"),
    ({"waypoint": 1.0}, "sim.waypoint", "expected array"),
    ({"waypoint": [1.0, "b"]}, "sim.waypoint[1]", "expected float"),
    ({"diag": [1.0, True]}, "sim.diag[1]", "expected float"),
    ({"inner": 3}, "sim.inner", "expected a table"),
    ({"inner": {"count": 2.5}}, "sim.inner.count", "expected int"),
    ({"obstacles": [{"kind": "hexagon"}]}, "sim.obstacles[0].kind", "must be one of"),
    ({"labels": {"a": "x"}}, "sim.labels.a", "expected float"),
    ({"note": 5}, "sim.note", "expected str"),
    ({"channel": {"loss_prob": "high"}}, "sim.channel.loss_prob", "expected float"),
])
def test_type_errors_are_located(table, where, problem):
    text = err(Outer, table)
    assert text.startswith(f"scen.toml: {where}: ") and problem in text


def test_post_init_errors_become_config_errors():
    assert err(Outer, {"inner": {"gain": -1}}) == "scen.toml: sim.inner: gain must be > 0, got -1.0"
    text = err(Outer, {"channel": {"loss_prob": 0.9, "burst_length": 2}})
    assert text.startswith("scen.toml: sim.channel: loss_prob 0.9 is not reachable")
    assert err(ZenohParams, {"transport": "tcp", "host": "8.8.8.8"}, where="zenoh").startswith(
        "scen.toml: zenoh: host '8.8.8.8' is not loopback")


def test_missing_required_key_and_top_level_location():
    assert err(Required, {}, where="") == "scen.toml: x: missing required key"
    assert build(Required, {"x": 2}, file="f", where="") == Required(x=2)
    with pytest.raises(TypeError):
        build(dict, {}, file="f", where="")


def test_dump_toml_writes_what_tomllib_reads():
    data = {
        "title": 'quote " backslash \\ newline \n tab \t bell \x07 é',
        "n": -3, "big": 2**60, "on": False, "x": 0.1, "tiny": 1e-300, "huge": 1.7976931348623157e308,
        "third": 1 / 3, "neg": -0.0, "inf": math.inf, "ninf": -math.inf,
        "list": [1, 2, 3], "nested": [[1.5, 2.5], ["a"]], "empty": [], "mixed_inline": [[{"a": 1}]],
        "weird key": 1, "a.b": 2,
        "table": {"k": 1, "sub": {"deep": [0.25]}, "empty": {}},
        "items": [{"name": "a", "pos": [1.0, 2.0], "extra": {"z": 1}}, {"name": "b"}],
    }
    text = dump_toml(data)
    back = tomllib.loads(text)
    assert back == data
    assert math.copysign(1.0, back["neg"]) == -1.0
    assert math.isnan(tomllib.loads(dump_toml({"v": math.nan}))["v"])
    assert dump_toml({}) == ""
    with pytest.raises(TypeError):
        dump_toml({"s": {1, 2}})


@pytest.mark.parametrize("obj", [
    Outer(),
    Outer(name="sim 2 \"cluttered\"", seed=7, dt=0.05, enabled=False, waypoint=(1e3, -2.5e-7),
          diag=(0.1, 0.2), inner=Inner(gain=0.3, count=9),
          obstacles=(Obstacle(kind="rectangle", center=(3.0, 4.0), size=2.5), Obstacle()),
          labels={"alpha": 1.0, "with space": -2.0}, note="x",
          channel=ChannelParams(loss_prob=0.2, burst_length=5.0, jitter_s=1 / 3)),
    ChannelParams(loss_prob=0.1),
    ZenohParams(transport="tcp", port=7447, lease_ms=500, namespace="a/b"),
])
def test_round_trip(obj):
    text = dump_toml(resolve_dataclass(obj))
    assert build(type(obj), tomllib.loads(text), file="resolved.toml", where="") == obj


def test_resolve_dataclass_is_plain():
    d = resolve_dataclass(Outer(obstacles=(Obstacle(),)))
    assert d["inner"] == {"gain": 1.0, "count": 3}
    assert d["waypoint"] == [100.0, 0.0] and d["obstacles"] == [{"kind": "circle", "center": [0.0, 0.0],
                                                                 "size": 1.0}]
    assert "note" not in d  # None has no TOML spelling: left out, the default restores it
    with pytest.raises(TypeError):
        resolve_dataclass(Outer)


def test_types_fall_back_to_defaults_when_annotations_do_not_resolve():
    @dataclasses.dataclass(frozen=True)
    class Local:
        pass

    @dataclasses.dataclass(frozen=True, kw_only=True)
    class UsesLocal:  # "Local" is not resolvable from the module: get_type_hints fails
        part: Local = dataclasses.field(default_factory=Local)
        k: int = 1
        pair: tuple = (1.0, 2.0)

    assert build(UsesLocal, {"k": 2, "pair": [3, 4.0]}, file="f", where="") == UsesLocal(k=2, pair=(3.0, 4.0))
    assert "expected int" in err(UsesLocal, {"k": 2.0})
    assert "2 elements" in err(UsesLocal, {"pair": [1.0]})
