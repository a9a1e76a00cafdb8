"""Planning: an :class:`~world.runtime.sweep.experiment.Experiment` -> every run's checked scenario and key.

Each run's scenario is the experiment's scenario with the ``[overrides]`` and the run's grid point
applied as ONE change (so the order of the keys in the file never matters), then checked by
:meth:`config.scenario.Scenario.check`; a bad experiment fails here, before any run starts.
"""
from __future__ import annotations

import hashlib
import itertools
import tomllib
from dataclasses import dataclass
from typing import Any

from config.schema import build, resolve_dataclass
from world.runtime.sweep.experiment import SLUG_NAMES, Experiment, GridSpec

@dataclass(frozen=True)
class RunSpec:
    point: dict[str, float]     # swept parameter -> value
    seed: int
    slug: str                   # "<cell>-s<seed>"
    scenario: Any               # config.scenario.Scenario
    key: str = ""               # sha256 of the resolved scenario TOML (seed included)

    @property
    def name(self) -> str:
        """The run's folder name under ``runs/``."""
        return f"{self.slug}-{self.key[:8]}"



def _replace(scenario, section: str, changes: dict[str, Any], file: str, where: str):
    """``scenario`` with ``changes`` to one block, type-checked and validated by the block's class."""
    from config.scenario import section_class
    block = scenario.blocks[section]
    checked = build(section_class(section), {**resolve_dataclass(block), **changes}, file=file, where=where)
    return scenario.replace_block(section, **{k: getattr(checked, k) for k in changes})


def _slug_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def slug_of(point: dict[str, Any]) -> str:
    if not point:
        return "base"
    return "_".join(f"{SLUG_NAMES[k]}{_slug_value(v)}" if k in SLUG_NAMES
                    else f"{k.partition('.')[2]}-{_slug_value(v)}" for k, v in point.items())


def _point_changes(point: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Grid point -> section -> {key: value} (plain keys are [channel] keys)."""
    out: dict[str, dict[str, Any]] = {}
    for k, v in point.items():
        section, _, name = k.partition(".") if "." in k else ("channel", "", k)
        out.setdefault(section, {})[name] = v
    return out


def grid_points(grid: GridSpec) -> list[dict[str, float]]:
    """Full cartesian product of the grid axes, in GRID_KEYS order (last axis fastest)."""
    axes = grid.axes()
    return [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())]


def plan(exp: Experiment) -> list[RunSpec]:
    """Every run of the experiment, each scenario built and validated (so bad values fail up front)."""
    from config.scenario import load_scenario
    file = str(exp.path)
    base = load_scenario(exp.scenario_path)
    for section, changes in exp.overrides.items():
        base = _replace(base, section, changes, file, f"overrides.{section}")
    specs = []
    for point in grid_points(exp.grid):
        slug = slug_of(point)
        sc = base
        for section, changes in _point_changes(point).items():
            sc = _replace(sc, section, changes, file, f"grid ({slug})")
        for seed in exp.info.seeds:
            run_sc = sc.with_seed(seed)
            specs.append(RunSpec(point=point, seed=seed, slug=f"{slug}-s{seed}", scenario=run_sc,
                                 key=run_key(run_sc)))
    return specs


def run_key(scenario) -> str:
    """The run's identity: sha256 of its resolved scenario TOML (every default filled in, seed included)."""
    return hashlib.sha256(scenario.to_toml().encode()).hexdigest()


def scenario_from_text(text: str, file: str = "<resolved scenario>"):
    """The scenario of a resolved TOML text (what :func:`run_task` gets, on whatever host)."""
    from config.scenario import parse_scenario
    return parse_scenario(tomllib.loads(text), file=file)

