"""Experiment files: TOML -> a checked :class:`Experiment` (``[experiment]``, ``[grid]``, ``[overrides]``).

Format (unknown keys and bad values are :class:`config.schema.ConfigError`, one line ``FILE: KEY: problem``)::

    [experiment]
    name = "loss_delay"
    scenario = "sim1"            # built-in name, or a path (relative to this file or the cwd)
    seeds = [1, 2, 3]
    mode = "processes"           # default runner: "processes" (real fleet) or "inprocess"
    report = false               # also write each run's figures and report.md
    [grid]                       # any of these, each a list; the full cartesian product is run
    loss_prob = [0.0, 0.3]
    delay_s = [0.0, 2.0]         # (burst_length, jitter_s, range_m too)
    channel.modem = ["ideal", "fsk80"]    # or any scenario block's section.key
    [overrides]                  # section.key = value, applied to every run (as one change)
    world.t_max_s = 600.0

This module checks the file itself (sections, keys, types); :func:`world.runtime.sweep.plan.plan`
applies it to the scenario and checks every run's scenario.
"""
from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from config.fields import param
from config.schema import ConfigError, build

GRID_KEYS = ("loss_prob", "burst_length", "delay_s", "jitter_s", "range_m")   # ChannelParams fields
SLUG_NAMES = {"loss_prob": "loss", "burst_length": "burst", "delay_s": "delay", "jitter_s": "jitter",
              "range_m": "range"}
MODES = ("processes", "inprocess")


@dataclass(frozen=True, kw_only=True)
class ExperimentInfo:
    name: str = param("sweep", "-", "-", "name of the experiment (default output folder runs/sweep-NAME)")
    scenario: str = param("sim1", "-", "-", "built-in scenario name or path of a scenario TOML")
    seeds: tuple[int, ...] = param((1,), "-", "-", "master seeds; every grid point runs once per seed")
    mode: str = param("processes", "-", "issue 7",
                      "default runner (--runner overrides it): 'processes', a real multi-process fleet "
                      "per run; 'inprocess', one process per run (identical trajectories)")
    report: bool = param(False, "-", "-", "also write each run's figures and report.md")
    description: str = param("", "-", "-", "free text")

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        if any(s < 0 for s in self.seeds) or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and >= 0, got {list(self.seeds)}")
        if not self.name or any(c in self.name for c in "/\\"):
            raise ValueError(f"name must be a non-empty folder name, got {self.name!r}")


@dataclass(frozen=True, kw_only=True)
class GridSpec:
    loss_prob: tuple[float, ...] | None = param(None, "-", "comms.channel", "message loss probabilities")
    burst_length: tuple[float, ...] | None = param(None, "messages", "comms.channel", "mean loss-burst lengths")
    delay_s: tuple[float, ...] | None = param(None, "s", "comms.channel", "fixed propagation delays")
    jitter_s: tuple[float, ...] | None = param(None, "s", "comms.channel", "delay jitters")
    range_m: tuple[float, ...] | None = param(None, "m", "comms.channel", "acoustic ranges")

    def __post_init__(self) -> None:
        for k in GRID_KEYS:
            v = getattr(self, k)
            if v is not None and (not v or len(set(v)) != len(v)):
                raise ValueError(f"{k} must be a non-empty list of distinct values, got {list(v)}")

    # section.key axes (issue 12), appended after the channel keys above; set by load_experiment
    dotted: tuple[tuple[str, tuple[Any, ...]], ...] = param((), "-", "issue 12",
                                                            "(section.key, values) axes of any scenario block")

    def axes(self) -> dict[str, tuple[Any, ...]]:
        out: dict[str, tuple[Any, ...]] = {k: getattr(self, k) for k in GRID_KEYS if getattr(self, k) is not None}
        out.update(dict(self.dotted))
        return out


def _dotted_axes(table: dict, file: str) -> tuple[dict, tuple[tuple[str, tuple[Any, ...]], ...]]:
    """Split ``[grid]`` into the plain channel keys and the ``section.key`` axes (validated)."""
    from config.scenario import SECTIONS, section_class
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    axes = []
    for key, values in _flatten({k: v for k, v in table.items() if isinstance(v, dict)}, file).items():
        section, _, name = key.partition(".")
        if section not in SECTIONS or not name or "." in name:
            raise ConfigError(file, f"grid.{key}", f"expected section.key with section one of {sorted(SECTIONS)}")
        if name not in {f.name for f in dataclasses.fields(section_class(section))}:
            raise ConfigError(file, f"grid.{key}", f"[{section}] has no key {name!r}")
        if not isinstance(values, list) or not values or len(set(map(repr, values))) != len(values):
            raise ConfigError(file, f"grid.{key}", "must be a non-empty list of distinct values")
        if section == "channel" and name in plain:
            raise ConfigError(file, f"grid.{key}", f"the same key as grid.{name} (a key is swept once)")
        axes.append((key, tuple(values)))
    return plain, tuple(axes)


@dataclass(frozen=True)
class Experiment:
    path: Path
    info: ExperimentInfo
    grid: GridSpec
    overrides: dict[str, dict[str, Any]]     # section -> {key: value}
    scenario_path: Path


def _flatten(table: dict, file: str, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(v, file, key))
        else:
            out[key] = v
    return out


def _resolve_scenario_path(name: str, base: Path, file: str) -> Path:
    from config.scenario import builtin_scenario
    for p in (base / name, Path(name)):
        if p.is_file():
            return p
    if name.endswith(".toml") or "/" in name:
        raise ConfigError(file, "experiment.scenario", f"no such scenario file {name!r}")
    try:
        return builtin_scenario(name)
    except ConfigError:
        raise ConfigError(file, "experiment.scenario",
                          f"{name!r} is neither a scenario file nor a built-in scenario") from None


def load_experiment(path: str | Path) -> Experiment:
    path = Path(path)
    file = str(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(file, "", f"cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(file, "", f"not valid TOML: {exc}") from None
    for key in doc:
        if key not in ("experiment", "grid", "overrides"):
            raise ConfigError(file, key, "unknown section (expected [experiment], [grid], [overrides])")
        if not isinstance(doc[key], dict):
            raise ConfigError(file, key, f"must be a table ([{key}])")
    if "experiment" not in doc:
        raise ConfigError(file, "experiment", "missing section [experiment]")
    info = build(ExperimentInfo, doc["experiment"], file=file, where="experiment")
    plain_grid, dotted = _dotted_axes(doc.get("grid", {}), file)
    grid = dataclasses.replace(build(GridSpec, plain_grid, file=file, where="grid"), dotted=dotted)
    from config.scenario import SECTIONS
    overrides: dict[str, dict[str, Any]] = {}
    for key, value in _flatten(doc.get("overrides", {}), file).items():
        section, _, name = key.partition(".")
        if section not in SECTIONS or not name or "." in name:
            raise ConfigError(file, f"overrides.{key}",
                              f"expected section.key with section one of {sorted(SECTIONS)}")
        overrides.setdefault(section, {})[name] = value
    return Experiment(path=path, info=info, grid=grid, overrides=overrides,
                      scenario_path=_resolve_scenario_path(info.scenario, path.parent, file))

