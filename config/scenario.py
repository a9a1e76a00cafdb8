"""Scenario files: TOML -> one frozen :class:`Scenario` holding every parameter block.

Format (every section optional except ``[[vehicles]]``; unknown keys are errors)::

    [run]        name, seed, description
    [mission]    waypoint = [x, y] (m, NED), depth_m
    [[vehicles]] id, position = [x, y], depth_m, heading_deg, speed
    [[obstacles]] kind = "circle" | "rectangle" | "ellipse" and its fields (see comms/obstacles.py)
    [[faults]]   kind = "sensor" (default): vehicle, channels = ["x", "y"], start_s, duration_s
                 kind = "modem_outage": vehicle, direction = "tx" | "rx" | "both", start_s, duration_s
                 kind = "partition": groups = [[0, 1], [2, 3]], start_s, duration_s
    [clock] [world] [plant] [measurement_noise] [process_noise] [estimator] [control]
    [guidance] [peers] [channel] [logging] [zenoh]    -> the parameter dataclasses, see SECTIONS

Errors are :class:`config.schema.ConfigError`, one line: ``FILE: KEY: problem``.
"""
from __future__ import annotations

import dataclasses
import importlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from config.fields import param
from config.schema import ConfigError, build, dump_toml, resolve_dataclass
from vehicle.state import STATE_NAMES

# section name -> "module:Class" of its parameter dataclass (imported lazily)
SECTIONS: dict[str, str] = {
    "clock": "world.clock:ClockParams",
    "world": "world.model:WorldParams",
    "plant": "vehicle.dynamics:AUVParams",
    "measurement_noise": "vehicle.noise:MeasurementNoiseParams",
    "process_noise": "vehicle.noise:ProcessNoiseParams",
    "estimator": "vehicle.estimation:UKFParams",
    "control": "vehicle.control:ControllerGains",
    "guidance": "vehicle.guidance.params:GuidanceParams",
    "peers": "vehicle.peers:PeerParams",
    "channel": "comms.channel:ChannelParams",
    "logging": "comms.runlog:LogParams",
    "zenoh": "comms.zenoh_config:ZenohParams",
}


def section_class(name: str) -> type:
    module, cls = SECTIONS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def _default_block(name: str):
    cls = section_class(name)
    factory = getattr(cls, "default", None)
    return factory() if callable(factory) else cls()


@dataclass(frozen=True, kw_only=True)
class RunInfo:
    name: str = param("scenario", "-", "-", "name of the scenario")
    seed: int = param(1, "-", "-", "master seed; every random stream derives from it")
    description: str = param("", "-", "-", "free text")

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError("seed must be >= 0")


@dataclass(frozen=True, kw_only=True)
class Mission:
    waypoint: tuple[float, float] = param((500.0, 0.0), "m", "sec. 6", "way-point (x north, y east)")
    depth_m: float = param(10.0, "m", "sec. 1 'flight ceiling'", "commanded depth of every vehicle")

    def __post_init__(self) -> None:
        if not all(np.isfinite(self.waypoint)):
            raise ValueError("waypoint must be finite")
        if not self.depth_m >= 0:
            raise ValueError("depth_m must be >= 0")


@dataclass(frozen=True, kw_only=True)
class VehicleSpec:
    id: int = param(0, "-", "-", "vehicle id (0..1023), unique")
    position: tuple[float, float] = param((0.0, 0.0), "m", "-", "start position (x north, y east)")
    depth_m: float = param(10.0, "m", "-", "start depth")
    heading_deg: float = param(0.0, "deg", "-", "start heading")
    speed: float = param(0.5, "m/s", "-", "start surge speed")

    def __post_init__(self) -> None:
        if not 0 <= self.id <= 1023:
            raise ValueError("id must be in 0..1023")
        if not all(np.isfinite(self.position)):
            raise ValueError("position must be finite")
        if not self.depth_m >= 0:
            raise ValueError("depth_m must be >= 0")
        if not 0 <= self.speed <= 2.5:
            raise ValueError("speed must be in [0, 2.5] m/s")


FAULT_KINDS = ("sensor", "modem_outage", "partition")


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    kind: str = param("sensor", "-", "issues 6, 12",
                      '"sensor" (forced sensor fault), "modem_outage" (a vehicle\'s modem off), '
                      '"partition" (two groups cannot hear each other)')
    vehicle: int = param(0, "-", "issues 6, 12", "vehicle whose sensors fault / whose modem is out")
    channels: tuple[str, ...] = param(("x", "y"), "-", "issue 6",
                                      f"measurement channels forced to the fault state, of {STATE_NAMES}")
    direction: str = param("both", "-", "issue 12", 'modem_outage: "tx", "rx" or "both"')
    groups: tuple[tuple[int, ...], ...] = param((), "-", "issue 12",
                                                "partition: two disjoint lists of vehicle ids")
    start_s: float = param(0.0, "s", "issue 6", "start of the fault window (sim time)")
    duration_s: float = param(120.0, "s", "issue 6", "length of the fault window")

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"kind must be one of {list(FAULT_KINDS)}, got {self.kind!r}")
        bad = [c for c in self.channels if c not in STATE_NAMES]
        if bad:
            raise ValueError(f"unknown channels {bad}; choose from {list(STATE_NAMES)}")
        if not self.duration_s > 0 or not self.start_s >= 0:
            raise ValueError("start_s must be >= 0 and duration_s > 0")
        if self.direction not in ("tx", "rx", "both"):
            raise ValueError(f'direction must be "tx", "rx" or "both", got {self.direction!r}')
        if self.kind == "partition":
            groups = tuple(tuple(int(v) for v in g) for g in self.groups)
            if len(groups) != 2 or not all(groups) or set(groups[0]) & set(groups[1]):
                raise ValueError("a partition needs groups = [[ids...], [ids...]]: two non-empty, disjoint lists")
            object.__setattr__(self, "groups", groups)
        elif self.groups:
            raise ValueError("groups is only for kind = \"partition\"")

    @property
    def channel_indices(self) -> tuple[int, ...]:
        return tuple(STATE_NAMES.index(c) for c in self.channels)


@dataclass(frozen=True, kw_only=True)
class Scenario:
    run: RunInfo
    mission: Mission
    vehicles: tuple[VehicleSpec, ...]
    obstacles: tuple[Any, ...]          # comms.obstacles shapes
    faults: tuple[FaultSpec, ...] = ()
    blocks: dict[str, Any] = field(default_factory=dict)   # section name -> parameter dataclass
    source: str = ""

    def __getattr__(self, name: str) -> Any:   # scenario.guidance, scenario.plant, ...
        blocks = self.__dict__.get("blocks", {})
        if name in blocks:
            return blocks[name]
        raise AttributeError(name)

    @property
    def seed(self) -> int:
        return self.run.seed

    @property
    def ids(self) -> list[int]:
        return [v.id for v in self.vehicles]

    def with_seed(self, seed: int) -> "Scenario":
        return dataclasses.replace(self, run=dataclasses.replace(self.run, seed=int(seed)))

    def replace_block(self, name: str, **changes) -> "Scenario":
        blocks = dict(self.blocks)
        blocks[name] = dataclasses.replace(blocks[name], **changes)
        return dataclasses.replace(self, blocks=blocks)

    def to_dict(self) -> dict:
        """Plain, TOML-able dict of the whole resolved scenario (defaults filled in)."""
        d: dict[str, Any] = {"run": resolve_dataclass(self.run), "mission": resolve_dataclass(self.mission)}
        for name in SECTIONS:
            d[name] = resolve_dataclass(self.blocks[name])
        d["vehicles"] = [resolve_dataclass(v) for v in self.vehicles]
        d["obstacles"] = [ob.to_dict() for ob in self.obstacles]
        if self.faults:
            d["faults"] = [resolve_dataclass(f) for f in self.faults]
        return d

    def to_toml(self) -> str:
        return dump_toml(self.to_dict())


def _array_of_tables(doc: dict, key: str, file: str) -> list[dict]:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ConfigError(file, key, f"must be an array of tables ([[{key}]])")
    return value


def parse_scenario(doc: dict, *, file: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document."""
    if not isinstance(doc, dict):
        raise ConfigError(file, "", "top level must be a table")
    known = {"run", "mission", "vehicles", "obstacles", "faults", *SECTIONS}
    for key in doc:
        if key not in known:
            import difflib
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(file, key, f"unknown section{hint}")
    for key in ("run", "mission", *SECTIONS):
        if key in doc and not isinstance(doc[key], dict):
            raise ConfigError(file, key, f"must be a table ([{key}])")

    run = build(RunInfo, doc.get("run", {}), file=file, where="run")
    mission = build(Mission, doc.get("mission", {}), file=file, where="mission")
    blocks = {}
    for name in SECTIONS:
        cls = section_class(name)
        if name in doc:
            base = _default_block(name)
            blocks[name] = build(cls, {**resolve_dataclass(base), **doc[name]}, file=file, where=name) \
                if getattr(cls, "default", None) else build(cls, doc[name], file=file, where=name)
        else:
            blocks[name] = _default_block(name)

    vehicles = tuple(build(VehicleSpec, t, file=file, where=f"vehicles[{i}]")
                     for i, t in enumerate(_array_of_tables(doc, "vehicles", file)))
    if not vehicles:
        raise ConfigError(file, "vehicles", "at least one [[vehicles]] entry is required")
    ids = [v.id for v in vehicles]
    if len(set(ids)) != len(ids):
        raise ConfigError(file, "vehicles", f"ids must be unique, got {ids}")

    from comms.obstacles import obstacle_from_dict
    obstacles = []
    for i, t in enumerate(_array_of_tables(doc, "obstacles", file)):
        try:
            obstacles.append(obstacle_from_dict(t))
        except (ValueError, TypeError, KeyError) as exc:
            raise ConfigError(file, f"obstacles[{i}]", str(exc)) from None
    obstacles = tuple(obstacles)

    faults = tuple(build(FaultSpec, t, file=file, where=f"faults[{i}]")
                   for i, t in enumerate(_array_of_tables(doc, "faults", file)))
    for i, f in enumerate(faults):
        if f.kind == "partition":
            unknown = sorted(set(f.groups[0] + f.groups[1]) - set(ids))
            if unknown:
                raise ConfigError(file, f"faults[{i}].groups", f"no vehicles with ids {unknown}")
        elif f.vehicle not in ids:
            raise ConfigError(file, f"faults[{i}].vehicle", f"no vehicle with id {f.vehicle}")
    # a physical modem's receptions are decided on the sample grid (PLAN decision 1)
    ch, clock, T = blocks["channel"], blocks["clock"], blocks["guidance"].T
    if ch.modem != "ideal":
        if abs(clock.tick_s - T) > 1e-9 * max(1.0, T):
            raise ConfigError(file, "clock.tick_s",
                              f"modem = {ch.modem!r} needs [clock] tick_s = guidance.T ({T} s), got "
                              f"{clock.tick_s} s: a reception is decided at the first tick boundary "
                              f"after it ends, so a longer tick adds latency")
        if max(ids) > 255:
            raise ConfigError(file, "vehicles", "the acoustic payload carries vehicle ids 0..255")

    # geometric sanity: nothing may start inside an obstacle, the way-point must be free
    wp = np.asarray(mission.waypoint, float)
    for i, ob in enumerate(obstacles):
        d = float(np.atleast_1d(ob.distance_normal(wp[None, :])[0])[0])
        if d <= 0:
            raise ConfigError(file, f"obstacles[{i}]", f"covers the way-point {tuple(float(c) for c in wp)}")
        for v in vehicles:
            dv = float(np.atleast_1d(ob.distance_normal(np.asarray(v.position, float)[None, :])[0])[0])
            if dv <= 0:
                raise ConfigError(file, f"obstacles[{i}]", f"covers the start of vehicle {v.id}")
    return Scenario(run=run, mission=mission, vehicles=vehicles, obstacles=obstacles, faults=faults,
                    blocks=blocks, source=file)


def load_scenario(path: str | Path, *, seed: int | None = None) -> Scenario:
    """Read and validate a scenario file. ``seed`` overrides ``[run].seed``."""
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(file, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(file, "", f"not valid TOML: {exc}") from None
    scenario = parse_scenario(doc, file=file)
    return scenario.with_seed(seed) if seed is not None else scenario


def builtin_scenario(name: str) -> Path:
    """Path of a scenario shipped in ``config/scenarios`` (e.g. ``"sim1"``)."""
    p = Path(__file__).parent / "scenarios" / f"{name}.toml"
    if not p.exists():
        raise ConfigError(str(p), "", "no such built-in scenario")
    return p
