"""Hypothesis strategies for scenario files, generated from the typed blocks themselves (issue 25).

Every field of every block the scenario loader builds (``config.scenario.SECTIONS`` and the
``[run]``, ``[mission]``, ``[criteria]``, ``[[vehicles]]``, ``[[faults]]`` tables) gets a strategy
read from its declaration: the annotation gives the type (``float``, ``int``, ``bool``, ``str``,
fixed and variable tuples, nested tuples), ``param(..., choices=...)`` the options, the default the
scale of a plausible value. Each strategy mixes plausible values (the default, scaled defaults,
the choices) with bad ones: out of range (negative, zero, huge, tiny), non-finite (nan, +-inf),
wrong type (string, bool, list, table, float for int), wrong length, a choice that is not one.
A scenario document is a small valid base fleet plus a random combination of the acoustic
options (modem x mac x predictor x layout x sample period x tick x guard) plus a few random field
mutations, missing keys and unknown keys.

``[zenoh]`` is left out: the property runs in-process (no zenoh session), and its rules are
exercised by tests/test_zenoh_config.py.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

from hypothesis import strategies as st

from config.scenario import SECTIONS, Criteria, FaultSpec, Mission, RunInfo, VehicleSpec
from config.schema import _hints

# the tables of a scenario file and the dataclass each one is built into
TABLES: dict[str, type] = {"run": RunInfo, "mission": Mission, "criteria": Criteria,
                           **{k: v for k, v in SECTIONS.items() if k != "zenoh"}}
ARRAYS: dict[str, type] = {"vehicles": VehicleSpec, "faults": FaultSpec}

NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
WRONG_TYPE = st.one_of(st.text(max_size=4), st.booleans(), st.just([1.0, 2.0]), st.just({"a": 1}))


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


def _plain(v: Any) -> Any:
    return [_plain(x) for x in v] if isinstance(v, (tuple, list)) else v


def floats_like(default: Any) -> st.SearchStrategy:
    """A float near the scale of ``default``, or an edge (0, negative, huge, tiny, non-finite)."""
    scale = abs(float(default)) if isinstance(default, (int, float)) and not isinstance(default, bool) \
        and math.isfinite(default) and default != 0 else 1.0
    plausible = st.one_of(st.just(float(default) if isinstance(default, (int, float)) and
                                  not isinstance(default, bool) else 1.0),
                          st.floats(0.0, 4.0).map(lambda k: k * scale))
    edges = st.one_of(st.just(0.0), st.floats(-4.0, -1e-9).map(lambda k: k * scale),
                      st.sampled_from([1e300, -1e300, 1e-300, 5e-324]), NON_FINITE,
                      st.integers(-3, 10))
    return st.one_of(plausible, plausible, edges)


def ints_like(default: Any) -> st.SearchStrategy:
    d = default if isinstance(default, int) and not isinstance(default, bool) else 1
    return st.one_of(st.just(d), st.integers(-2, max(3, 2 * abs(d) + 3)),
                     st.sampled_from([2**31, 2**63 - 1, -(2**63)]), st.floats(0.0, 3.0))


def value_for(tp: Any, default: Any, choices: tuple | None = None, depth: int = 0) -> st.SearchStrategy:
    """Values for a field of annotation ``tp`` (and default / choices): mostly plausible, some bad."""
    if choices:
        return st.one_of(st.sampled_from(choices), st.sampled_from(choices),
                         st.sampled_from(["", "none", choices[0].upper(), choices[0] + " "]), WRONG_TYPE)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        # ``X | None``: TOML has no None (absent is how a file says it), so values of X
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return value_for(inner[0], default, choices, depth)
    if tp is bool:
        return st.one_of(st.booleans(), st.booleans(), st.sampled_from([0, 1, "true"]))
    if tp is int:
        return st.one_of(ints_like(default), ints_like(default), WRONG_TYPE)
    if tp is float:
        return st.one_of(floats_like(default), floats_like(default), floats_like(default), WRONG_TYPE)
    if tp is str:
        return st.one_of(st.just(default if isinstance(default, str) else ""), st.text(max_size=8),
                         WRONG_TYPE)
    if (origin is tuple or tp is tuple) and depth < 4:
        base = list(default) if isinstance(default, (tuple, list)) else []
        if args and len(args) == 2 and args[1] is Ellipsis:
            elem = args[0]
            elems = base or [None]
            one = value_for(elem, elems[0], None, depth + 1)
        elif args:
            elems = base or [None] * len(args)
            one = value_for(args[0], elems[0], None, depth + 1)
        else:   # bare ``tuple`` (the UKF matrices): perturb within the default's shape
            one = floats_like(_first_scalar(base))
        return st.one_of(st.just(_plain(base)), _perturb(base, one), st.just(_plain(base[:-1])),
                         st.just(_plain(base + base[-1:])) if base else st.just([]),
                         floats_like(1.0), WRONG_TYPE)
    if default is None:
        return WRONG_TYPE
    return st.one_of(st.just(_plain(default)), WRONG_TYPE)


def _first_scalar(v: Any) -> Any:
    while isinstance(v, (list, tuple)) and v:
        v = v[0]
    return v if isinstance(v, (int, float)) else 1.0


@st.composite
def _perturb(draw, base: list, one: st.SearchStrategy) -> list:
    """``base`` with one (possibly nested) element replaced by a drawn value."""
    out = _plain(base)
    if not out:
        return [draw(one)]
    ref = out
    i = draw(st.integers(0, len(ref) - 1))
    while isinstance(ref[i], list) and ref[i] and draw(st.booleans()):
        ref = ref[i]
        i = draw(st.integers(0, len(ref) - 1))
    ref[i] = draw(one) if not isinstance(ref[i], list) else draw(floats_like(_first_scalar(ref[i])))
    return out


def field_strategies(cls: type) -> dict[str, st.SearchStrategy]:
    """Field name -> strategy of every init field of block ``cls``, from its declaration."""
    hints = _hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        out[f.name] = value_for(hints.get(f.name, Any), _default(f), f.metadata.get("choices"))
    return out


FIELD_STRATEGIES = {name: field_strategies(cls) for name, cls in {**TABLES, **ARRAYS}.items()}
ALL_FIELDS = sorted((t, k) for t, fs in FIELD_STRATEGIES.items() for k in fs)


def _choices(cls: type, name: str) -> tuple:
    return next(f.metadata["choices"] for f in dataclasses.fields(cls) if f.name == name)


def base_doc() -> dict:
    """A small fleet that runs: three vehicles in a row, one obstacle off the track."""
    return {"run": {"name": "fuzz", "seed": 1},
            "mission": {"waypoint": [300.0, 0.0], "depth_m": 10.0},
            "vehicles": [{"id": i, "position": [0.0, 30.0 * i]} for i in range(3)],
            "obstacles": [{"kind": "circle", "center": [150.0, -200.0], "radius": 20.0}],
            "world": {"t_max_s": 100.0}}


@st.composite
def acoustic_combination(draw) -> dict:
    """A random combination of the options that interact: modem x mac x predictor x layout x
    sample period T x tick x plant step x TDMA guard (the values on both sides of each rule)."""
    from comms.channel import ChannelParams
    from vehicle.peers import PeerParams
    T = draw(st.sampled_from([0.1, 0.2, 0.25, 0.5, 1.0]))
    k = draw(st.sampled_from([1, 1, 2, 3, 0.5, 1.5]))
    channel = {"modem": draw(st.sampled_from(_choices(ChannelParams, "modem"))),
               "mac": draw(st.sampled_from(_choices(ChannelParams, "mac"))),
               "report_layout": draw(st.sampled_from(_choices(ChannelParams, "report_layout"))),
               "tdma_guard_s": draw(st.sampled_from([0.0, 0.5 * T, T, T + 0.05, 0.3, 1.0]))}
    return {"guidance": {"T": T},
            "clock": {"tick_s": T * k, "plant_dt_s": T / draw(st.sampled_from([1, 2, 4, 3.5]))},
            "channel": channel,
            "peers": {"predictor": draw(st.sampled_from(_choices(PeerParams, "predictor")))}}


@st.composite
def scenario_docs(draw, max_mutations: int = 4) -> dict:
    """A scenario document: the base fleet, maybe an acoustic combination, maybe a fault, and up to
    ``max_mutations`` field values drawn from the fields' own strategies, missing or unknown keys."""
    doc = base_doc()
    if draw(st.booleans()):
        for table, values in draw(acoustic_combination()).items():
            doc.setdefault(table, {}).update(values)
    if draw(st.integers(0, 3)) == 0:
        doc["faults"] = [{"kind": draw(st.sampled_from(_choices(FaultSpec, "kind"))), "vehicle": 1,
                          "start_s": 1.0, "duration_s": 10.0}]
        if doc["faults"][0]["kind"] == "partition":
            doc["faults"][0].pop("vehicle")
            doc["faults"][0]["groups"] = [[0], [1, 2]]
    for _ in range(draw(st.integers(0, max_mutations))):
        table, key = draw(st.sampled_from(ALL_FIELDS))
        value = draw(FIELD_STRATEGIES[table][key])
        if table in ARRAYS:
            rows = doc.setdefault(table, [{"vehicle": 0}] if table == "faults" else [])
            if not rows:
                continue
            rows[draw(st.integers(0, len(rows) - 1))][key] = value
        else:
            doc.setdefault(table, {})[key] = value
    what = draw(st.integers(0, 15))
    if what == 0:     # a missing required key or table
        victim = draw(st.sampled_from(["mission.waypoint", "vehicles", "vehicles[0].id", "mission"]))
        if victim == "mission.waypoint":
            doc["mission"].pop("waypoint", None)
        elif victim == "vehicles[0].id":
            doc["vehicles"][0].pop("id", None)
        else:
            doc.pop(victim, None)
    elif what == 1:   # an unknown key
        table = draw(st.sampled_from(sorted(TABLES)))
        doc.setdefault(table, {})[draw(st.sampled_from(["tick", "typo_s", "T2"]))] = 1.0
    return doc
