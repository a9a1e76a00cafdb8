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

from config.schema import ConfigError, build, resolve_dataclass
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


def apply_changes(scenario, changes: dict[str, dict[str, Any]], file: str, where: str):
    """``scenario`` with ``changes`` (section -> {key: value}) applied as ONE change: each block
    type-checked and validated by its class (with all its changed keys at once), then the whole
    scenario's cross-field rules checked once, so the order of the keys never matters.

    A broken rule is a :class:`ConfigError` located in the experiment file at ``where``
    (``FILE: WHERE.SECTION: problem`` for a block, ``FILE: WHERE: KEY: problem`` for a scenario rule)."""
    import dataclasses

    from config.scenario import section_class
    blocks = {}
    for section, ch in changes.items():
        block = scenario.blocks[section]
        checked = build(section_class(section), {**resolve_dataclass(block), **ch}, file=file,
                        where=f"{where}.{section}" if where == "overrides" else where)
        blocks[section] = dataclasses.replace(block, **{k: getattr(checked, k) for k in ch})
    if not blocks:
        return scenario
    try:
        return dataclasses.replace(scenario, **blocks)        # Scenario.check: every cross-field rule
    except ConfigError as err:
        raise ConfigError(file, where, f"{err.path}: {err.problem}" if err.path else err.problem) from None


def _merge(*changes: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Section -> {key: value} of several change sets, later ones winning key by key."""
    out: dict[str, dict[str, Any]] = {}
    for ch in changes:
        for section, kv in ch.items():
            out.setdefault(section, {}).update(kv)
    return out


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
    """Every run of the experiment, each scenario built and checked (so bad values fail up front).

    A run's scenario is the experiment's scenario with the ``[overrides]`` and its grid point applied
    together (:func:`apply_changes`; the grid point wins a key both set). The overrides alone must
    make a valid scenario unless the grid completes them (e.g. ``channel.modem = "fsk80"`` in
    ``[overrides]`` and ``clock.tick_s = [0.2]`` in ``[grid]``); a rule broken by the overrides is
    reported at ``overrides`` when no grid point completes them, else at the first grid point
    that breaks a rule, ``grid (<cell>)``."""
    from config.scenario import load_scenario
    file = str(exp.path)
    scenario = load_scenario(exp.scenario_path)
    points = grid_points(exp.grid)
    overrides_error: ConfigError | None = None
    try:
        apply_changes(scenario, exp.overrides, file, "overrides")
    except ConfigError as err:
        if points == [{}]:
            raise
        overrides_error = err                  # a grid point may complete the overrides
    specs = []
    first_error: ConfigError | None = None
    for point in points:
        slug = slug_of(point)
        try:
            sc = apply_changes(scenario, _merge(exp.overrides, _point_changes(point)), file, f"grid ({slug})")
        except ConfigError as err:
            first_error = first_error or err
            continue
        for seed in exp.info.seeds:
            run_sc = sc.with_seed(seed)
            specs.append(RunSpec(point=point, seed=seed, slug=f"{slug}-s{seed}", scenario=run_sc,
                                 key=run_key(run_sc)))
    if first_error is not None:     # no grid point completes broken overrides: they are the problem
        raise overrides_error if overrides_error is not None and not specs else first_error
    return specs


def run_key(scenario) -> str:
    """The run's identity: sha256 of its resolved scenario TOML (every default filled in, seed included)."""
    return hashlib.sha256(scenario.to_toml().encode()).hexdigest()


def scenario_from_text(text: str, file: str = "<resolved scenario>"):
    """The scenario of a resolved TOML text (what :func:`run_task` gets, on whatever host)."""
    from config.scenario import parse_scenario
    return parse_scenario(tomllib.loads(text), file=file)


def describe_plan(exp: Experiment, specs: list[RunSpec], runner: str | None = None) -> str:
    """The dry-run listing: a header line, then one line per run (folder name and grid point) in the
    order a sweep starts them (seed by seed, cells in grid order)."""
    n_points = len({s.slug.rsplit("-s", 1)[0] for s in specs})
    n_seeds = len({s.seed for s in specs})
    lines = [f"sweep {exp.info.name}: {len(specs)} runs ({n_points} grid points x {n_seeds} seeds) of "
             f"{exp.scenario_path}, runner {runner or exp.info.mode}; every run's scenario checked, none started"]
    if exp.overrides:
        lines.append("  overrides: " + ", ".join(f"{sec}.{k} = {v!r}" for sec, kv in exp.overrides.items()
                                                 for k, v in kv.items()))
    rank = {seed: i for i, seed in enumerate(exp.info.seeds)}
    for s in sorted(specs, key=lambda s: rank[s.seed]):
        point = ", ".join(f"{k} = {_slug_value(v)}" for k, v in s.point.items()) or "(no grid)"
        lines.append(f"  runs/{s.name}  {point}, seed {s.seed}")
    return "\n".join(lines)

