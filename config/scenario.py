"""Scenario files: TOML -> one frozen :class:`Scenario` holding every parameter block.

Format (every section optional except ``[[vehicles]]``; unknown keys are errors)::

    [run]        name, seed, description
    [mission]    waypoint = [x, y] (m, NED; required), depth_m
    [criteria]   success criteria (defaults: Simulation 1's), see :class:`Criteria`
    [[vehicles]] id, position = [x, y], depth_m, heading_deg, speed
    [fleet]      generate = { n, layout = "grid" | "line", spacing_m, columns, origin, ... } instead of
                 [[vehicles]] (config/fleet.py; the resolved scenario lists the vehicles)
    [[obstacles]] kind = "circle" | "rectangle" | "ellipse" and its fields (see comms/obstacles.py)
    [[faults]]   kind = "sensor" (default): vehicle, channels = ["x", "y"], start_s, duration_s
                 kind = "modem_outage": vehicle, direction = "tx" | "rx" | "both", start_s, duration_s
                 kind = "partition": groups = [[0, 1], [2, 3]], start_s, duration_s
    [clock] [world] [plant] [measurement_noise] [process_noise] [estimator] [control]
    [guidance] [escape] [peers] [channel] [logging] [zenoh] [sonar] [tracking] [ocean] [sensors]  -> the parameter dataclasses, see SECTIONS

Errors are :class:`config.schema.ConfigError`, one line: ``FILE: KEY: problem``. Every cross-field
rule is checked when a :class:`Scenario` is built (:meth:`Scenario.check`), so a scenario that
loads is one that runs. This module is the one composition root of the layers: it alone names
every package's parameter classes.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comms.acoustic.rules import channel_problems
from comms.channel import ChannelParams
from comms.obstacles import Obstacle, obstacle_from_dict
from comms.ocean.sonar import SonarParams
from comms.ocean.currents import FieldContext, OceanParams, build_field
from comms.runlog import LogParams
from comms.zenoh_config import ZenohParams
from config.fields import param
from config.schema import ConfigError, build, dump_toml, resolve_dataclass
from vehicle.control import ControllerGains
from vehicle.dynamics import AUVParams
from vehicle.estimation import UKFParams
from vehicle.guidance.escape import EscapeParams
from vehicle.guidance.laws.flocking_params import FlockingParams
from vehicle.guidance.params import GuidanceParams
from vehicle.noise import MeasurementNoiseParams, ProcessNoiseParams
from vehicle.peers import PeerParams
from vehicle.sensors import SensorParams
from vehicle.state import STATE_NAMES
from vehicle.tracking import TrackerParams
from world.clock import ClockParams
from world.model import WorldParams

# The composition root: the one module that names every package's parameter classes (layers,
# ARCHITECTURE.md). Section name -> its parameter dataclass.
SECTIONS: dict[str, type] = {
    "clock": ClockParams,
    "world": WorldParams,
    "plant": AUVParams,
    "measurement_noise": MeasurementNoiseParams,
    "process_noise": ProcessNoiseParams,
    "estimator": UKFParams,
    "control": ControllerGains,
    "guidance": GuidanceParams,
    "escape": EscapeParams,
    "flocking": FlockingParams,
    "peers": PeerParams,
    "channel": ChannelParams,
    "logging": LogParams,
    "zenoh": ZenohParams,
    "sonar": SonarParams,
    "tracking": TrackerParams,
    "ocean": OceanParams,        # issue 21: the current field
    "sensors": SensorParams,     # issue 21: the DVL's reference (bottom lock / water track)
}

MAX_PLANT_SUBSTEPS = 10_000       # plant RK4 steps per sample T
MAX_SAMPLES_PER_TICK = 100_000    # samples T per world tick
MAX_TICKS = 2**31                 # ticks of one run


def section_class(name: str) -> type:
    return SECTIONS[name]


def _default_block(name: str):
    cls = section_class(name)
    factory = getattr(cls, "default", None)
    return factory() if callable(factory) else cls()


def _block(name: str):
    return field(default_factory=lambda: _default_block(name))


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
    waypoint: tuple[float, float] = param(None, "m", "sec. 6",
                                          "way-point (x north, y east); required: the one source of truth")
    depth_m: float = param(10.0, "m", "sec. 1 'flight ceiling'", "commanded depth of every vehicle")

    def __post_init__(self) -> None:
        if self.waypoint is None:
            raise ValueError("waypoint is required (waypoint = [x, y], m)")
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
                      '"partition" (two groups cannot hear each other)',
                      choices=FAULT_KINDS)
    vehicle: int = param(0, "-", "issues 6, 12", "vehicle whose sensors fault / whose modem is out")
    channels: tuple[str, ...] = param(("x", "y"), "-", "issue 6",
                                      f"measurement channels forced to the fault state, of {STATE_NAMES}")
    direction: str = param("both", "-", "issue 12", 'modem_outage: "tx", "rx" or "both"',
                           choices=("tx", "rx", "both"))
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
        if not (math.isfinite(self.start_s) and self.start_s + self.duration_s > self.start_s):
            # issue 25 (found by the property test): start 1e300 swallows any duration
            raise ValueError(f"start_s + duration_s must end after start_s (got {self.start_s!r} + {self.duration_s!r})")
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
class Criteria:
    """Success criteria of a run (issue 7), as data. The defaults are Simulation 1's; sim2.toml sets
    Simulation 2's (all reach the region, no collision)."""

    region_f: float = param(3.0, "f (cell size)", "sec. 6 outcomes", "radius of the way-point region")
    all_end_in_region: bool = param(True, "-", "issue 7 (sim1)",
                                    "every vehicle alive and within the region at the end")
    all_reach_region: bool = param(False, "-", "issue 7 (sim2)", "every vehicle came within the region")
    final_formation_max_f: float = param(0.15, "f", "issue 7 (sim1)",
                                         "final formation error (mean over final_window_s) below this; "
                                         "0 = not a criterion")
    final_window_s: float = param(60.0, "s", "issue 7", "window of the final formation error")
    no_collision: bool = param(True, "-", "issue 7", "no vehicle-vehicle or vehicle-obstacle collision")
    clearance_positive: bool = param(True, "-", "issue 7 (sim1)", "minimum obstacle clearance > 0")

    def __post_init__(self) -> None:
        if not 0 < self.region_f < 1e6:
            raise ValueError("region_f must be in (0, 1e6)")
        if not 0 <= self.final_formation_max_f < 1e6:
            raise ValueError("final_formation_max_f must be in [0, 1e6)")
        if not 0 < self.final_window_s < 1e9:
            raise ValueError("final_window_s must be > 0")


@dataclass(frozen=True, kw_only=True)
class VehicleBlocks:
    """What one vehicle's model takes from a scenario (``Scenario.for_vehicle``): its own spec and
    faults and the blocks a vehicle uses, under the scenario's attribute names."""

    id: int
    seed: int
    ids: tuple[int, ...]
    vehicles: tuple[VehicleSpec, ...]     # this vehicle's spec only
    faults: tuple[FaultSpec, ...]         # this vehicle's faults, and every partition
    mission: Mission
    clock: ClockParams
    plant: AUVParams
    measurement_noise: MeasurementNoiseParams
    process_noise: ProcessNoiseParams
    estimator: UKFParams
    control: ControllerGains
    guidance: GuidanceParams
    flocking: FlockingParams
    peers: PeerParams
    channel: ChannelParams
    logging: LogParams
    sonar: SonarParams
    tracking: TrackerParams
    escape: EscapeParams = field(default_factory=EscapeParams)   # concave-trap escape (issue 24)
    ocean: OceanParams = field(default_factory=OceanParams)          # issue 21
    sensors: SensorParams = field(default_factory=SensorParams)
    ocean_context: FieldContext | None = None

    @property
    def spec(self) -> VehicleSpec:
        return self.vehicles[0]


@dataclass(frozen=True, kw_only=True)
class WorldBlocks:
    """What the referee (``world.core.WorldCore``) takes from a scenario (``Scenario.for_world``)."""

    ids: tuple[int, ...]
    vehicles: tuple[VehicleSpec, ...]
    obstacles: tuple[Obstacle, ...]
    mission: Mission
    clock: ClockParams
    world: WorldParams
    guidance: GuidanceParams      # the cell size f (the default arrival radius is 3 f)
    sonar: SonarParams
    seed: int


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A whole, checked scenario: every block typed, every cross-field rule holds (see
    :meth:`check`; a Scenario that breaks one cannot be built, ``replace_block`` included)."""

    run: RunInfo
    mission: Mission
    vehicles: tuple[VehicleSpec, ...]
    obstacles: tuple[Obstacle, ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    criteria: Criteria = field(default_factory=Criteria)
    clock: ClockParams = _block("clock")
    world: WorldParams = _block("world")
    plant: AUVParams = _block("plant")
    measurement_noise: MeasurementNoiseParams = _block("measurement_noise")
    process_noise: ProcessNoiseParams = _block("process_noise")
    estimator: UKFParams = _block("estimator")
    control: ControllerGains = _block("control")
    guidance: GuidanceParams = _block("guidance")
    escape: EscapeParams = _block("escape")
    flocking: FlockingParams = _block("flocking")
    peers: PeerParams = _block("peers")
    channel: ChannelParams = _block("channel")
    logging: LogParams = _block("logging")
    zenoh: ZenohParams = _block("zenoh")
    sonar: SonarParams = _block("sonar")
    tracking: TrackerParams = _block("tracking")
    ocean: OceanParams = _block("ocean")
    sensors: SensorParams = _block("sensors")
    source: str = ""

    def __post_init__(self) -> None:
        self.check()

    @property
    def blocks(self) -> dict[str, Any]:
        """Section name -> parameter block (read-only view)."""
        return {name: getattr(self, name) for name in SECTIONS}

    @property
    def seed(self) -> int:
        return self.run.seed

    @property
    def ids(self) -> list[int]:
        return [v.id for v in self.vehicles]

    def with_seed(self, seed: int) -> "Scenario":
        return dataclasses.replace(self, run=dataclasses.replace(self.run, seed=int(seed)))

    def replace_block(self, name: str, **changes) -> "Scenario":
        if name not in SECTIONS and name not in ("run", "mission", "criteria"):
            raise KeyError(name)
        return dataclasses.replace(self, **{name: dataclasses.replace(getattr(self, name), **changes)})

    def for_vehicle(self, vid: int) -> VehicleBlocks:
        spec = tuple(v for v in self.vehicles if v.id == vid)
        if not spec:
            raise KeyError(f"no vehicle with id {vid}")
        return VehicleBlocks(id=vid, seed=self.seed, ids=tuple(self.ids), vehicles=spec,
                             faults=tuple(f for f in self.faults
                                          if f.vehicle == vid or f.kind == "partition"),
                             mission=self.mission,
                             clock=self.clock, plant=self.plant, measurement_noise=self.measurement_noise,
                             process_noise=self.process_noise, estimator=self.estimator,
                             control=self.control, guidance=self.guidance, flocking=self.flocking,
                             peers=self.peers, channel=self.channel, logging=self.logging, sonar=self.sonar,
                             tracking=self.tracking, escape=self.escape, ocean=self.ocean,
                             sensors=self.sensors, ocean_context=self.field_context())

    def field_context(self) -> FieldContext:
        """What the current field needs of this scenario (issue 21): the seed, the area (starts and
        way-point grown by ``ocean.area_margin_m``), the depth range (+-5 m about the vehicles' and
        mission's depths) and the run time."""
        pts = np.array([v.position for v in self.vehicles] + [self.mission.waypoint], float)
        m = self.ocean.area_margin_m
        depths = [v.depth_m for v in self.vehicles] + [self.mission.depth_m]
        return FieldContext(seed=self.seed,
                            area=(float(pts[:, 0].min() - m), float(pts[:, 0].max() + m),
                                  float(pts[:, 1].min() - m), float(pts[:, 1].max() + m)),
                            depth_range=(max(0.0, min(depths) - 5.0), max(depths) + 5.0),
                            t_max_s=float(self.world.t_max_s))

    def for_world(self) -> WorldBlocks:
        return WorldBlocks(ids=tuple(self.ids), vehicles=self.vehicles, obstacles=self.obstacles,
                           mission=self.mission, clock=self.clock, world=self.world, guidance=self.guidance,
                           sonar=self.sonar, seed=self.seed)

    # -- the cross-field rules ---------------------------------------------------------------
    def check(self) -> None:
        """Every rule a run depends on, so that ``auvfleet validate`` accepts exactly what
        ``auvfleet run`` can run. Raises :class:`ConfigError` (``FILE: KEY: problem``)."""
        file = self.source or "<scenario>"

        def fail(key: str, problem: str) -> None:
            raise ConfigError(file, key, problem)

        if not self.vehicles:
            fail("vehicles", "at least one [[vehicles]] entry is required")
        ids = self.ids
        if len(set(ids)) != len(ids):
            fail("vehicles", f"ids must be unique, got {ids}")
        for i, f in enumerate(self.faults):
            if f.kind == "partition":
                unknown = sorted(set(f.groups[0] + f.groups[1]) - set(ids))
                if unknown:
                    fail(f"faults[{i}].groups", f"no vehicles with ids {unknown}")
            elif f.vehicle not in ids:
                fail(f"faults[{i}].vehicle", f"no vehicle with id {f.vehicle}")
        T, clock, w = self.guidance.T, self.clock, self.world
        for key, value in (("guidance.T", T), ("clock.tick_s", clock.tick_s),
                           ("clock.plant_dt_s", clock.plant_dt_s), ("world.t_max_s", w.t_max_s)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                fail(key, f"must be a finite number > 0, got {value!r}")
        ratio = clock.tick_s / T
        if ratio > MAX_SAMPLES_PER_TICK:
            fail("clock.tick_s", f"{clock.tick_s} s is more than {MAX_SAMPLES_PER_TICK} samples of "
                 f"guidance.T = {T} s")
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            fail("clock.tick_s", f"{clock.tick_s} s must be a whole multiple of guidance.T = {T} s")
        sub = T / clock.plant_dt_s
        if sub > MAX_PLANT_SUBSTEPS:
            fail("clock.plant_dt_s", f"{clock.plant_dt_s} s gives more than {MAX_PLANT_SUBSTEPS} plant "
                 f"steps per sample T = {T} s")
        if abs(sub - round(sub)) > 1e-9 * max(1.0, sub) or round(sub) < 1:
            fail("clock.plant_dt_s", f"{clock.plant_dt_s} s must divide guidance.T = {T} s into whole steps")
        if w.t_max_s < clock.tick_s:
            fail("world.t_max_s", f"{w.t_max_s} s is shorter than one tick ({clock.tick_s} s)")
        if w.t_max_s / clock.tick_s > MAX_TICKS:
            fail("world.t_max_s", f"more than {MAX_TICKS} ticks of {clock.tick_s} s")
        if self.channel.min_interval_s < 0 or not np.isfinite(self.channel.min_interval_s):
            fail("channel.min_interval_s", "must be finite and >= 0")
        if self.channel.modem != "ideal":
            # a physical modem's receptions are decided on tick boundaries (PLAN decision 1)
            if abs(clock.tick_s - T) > 1e-9 * max(1.0, T):
                fail("clock.tick_s", f"modem = {self.channel.modem!r} needs [clock] tick_s = guidance.T "
                     f"({T} s), got {clock.tick_s} s: a reception is decided at the first tick "
                     f"boundary after it ends, so a longer tick adds latency")
            if max(ids) > 255:
                fail("vehicles", "the acoustic payload carries vehicle ids 0..255")
        # the MACs' slot rule and the modem's frame limit (issue 25: checked here, not at start-up)
        for key, problem in channel_problems(self.channel, T, intent=self.peers.predictor == "intent"):
            fail(key, problem)
        if self.ocean.current == "file":
            try:
                build_field(self.ocean, self.field_context())
            except ValueError as exc:
                fail("ocean.file", str(exc))
        # geometric sanity: nothing may start inside an obstacle, the way-point must be free
        wp = np.asarray(self.mission.waypoint, float)
        for i, ob in enumerate(self.obstacles):
            d = float(np.atleast_1d(ob.distance_normal(wp[None, :])[0])[0])
            if d <= 0:
                fail(f"obstacles[{i}]", f"covers the way-point {tuple(float(c) for c in wp)}")
            starts = np.array([v.position for v in self.vehicles], float)    # one call per obstacle
            dv = np.atleast_1d(ob.distance_normal(starts)[0])
            for v, dvi in zip(self.vehicles, dv):
                if dvi <= 0:
                    fail(f"obstacles[{i}]", f"covers the start of vehicle {v.id}")
        R = self.peers.interaction_radius_m
        if 0 < R < self.guidance.waypoint_group_radius:
            fail("peers.interaction_radius_m", f"{R} m is shorter than guidance.waypoint_group_radius "
                 f"({self.guidance.waypoint_group_radius} m): the group centroid would lose members")

    def to_dict(self) -> dict:
        """Plain, TOML-able dict of the whole resolved scenario (defaults filled in)."""
        d: dict[str, Any] = {"run": resolve_dataclass(self.run), "mission": resolve_dataclass(self.mission),
                             "criteria": resolve_dataclass(self.criteria)}
        for name in SECTIONS:
            d[name] = resolve_dataclass(getattr(self, name))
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


def _generated_fleet(fleet: Any, listed: tuple, file: str) -> tuple[VehicleSpec, ...]:
    """``[fleet] generate = {...}`` (config/fleet.py) -> vehicle specs with ids 0..n-1."""
    from config.fleet import FleetLayout, start_positions
    if not isinstance(fleet, dict):
        raise ConfigError(file, "fleet", "must be a table ([fleet])")
    for key in fleet:
        if key != "generate":
            raise ConfigError(file, f"fleet.{key}", "unknown key (the one key is generate)")
    if not isinstance(fleet.get("generate"), dict):
        raise ConfigError(file, "fleet.generate", "must be a table: generate = { n = 128, layout = \"grid\" }")
    if listed:
        raise ConfigError(file, "fleet.generate", "give either [[vehicles]] or [fleet] generate, not both")
    fl = build(FleetLayout, fleet["generate"], file=file, where="fleet.generate")
    return tuple(VehicleSpec(id=i, position=p, depth_m=fl.depth_m, heading_deg=fl.heading_deg, speed=fl.speed)
                 for i, p in enumerate(start_positions(fl)))


def parse_scenario(doc: dict, *, file: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document."""
    if not isinstance(doc, dict):
        raise ConfigError(file, "", "top level must be a table")
    known = {"run", "mission", "criteria", "vehicles", "obstacles", "faults", "fleet", *SECTIONS}
    for key in doc:
        if key not in known:
            import difflib
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(file, key, f"unknown section{hint}")
    for key in ("run", "mission", "criteria", *SECTIONS):
        if key in doc and not isinstance(doc[key], dict):
            raise ConfigError(file, key, f"must be a table ([{key}])")

    run = build(RunInfo, doc.get("run", {}), file=file, where="run")
    mission = build(Mission, doc.get("mission", {}), file=file, where="mission")
    criteria = build(Criteria, doc.get("criteria", {}), file=file, where="criteria")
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
    if "fleet" in doc:
        vehicles = _generated_fleet(doc["fleet"], vehicles, file)
    obstacles = []
    for i, t in enumerate(_array_of_tables(doc, "obstacles", file)):
        try:
            obstacles.append(obstacle_from_dict(t))
        except (ValueError, TypeError, KeyError) as exc:
            raise ConfigError(file, f"obstacles[{i}]", str(exc)) from None
    faults = tuple(build(FaultSpec, t, file=file, where=f"faults[{i}]")
                   for i, t in enumerate(_array_of_tables(doc, "faults", file)))
    ocean = blocks["ocean"]
    if ocean.file and not Path(ocean.file).is_absolute() and file != "<scenario>":
        # a current file is found next to its scenario; the resolved copy carries the absolute path
        blocks["ocean"] = dataclasses.replace(ocean, file=str((Path(file).parent / ocean.file).resolve()))
    return Scenario(run=run, mission=mission, criteria=criteria, vehicles=vehicles,
                    obstacles=tuple(obstacles), faults=faults, source=file, **blocks)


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
