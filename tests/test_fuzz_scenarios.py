"""validate == run, shown by generated scenarios (issue 25, item 2).

Property: for a scenario document generated from the typed blocks' own declarations
(tests/scenario_strategies.py), either ``auvfleet validate`` refuses it (exit 2, nothing on stdout,
one line ``error: FILE: KEY: problem`` on stderr) or it accepts it (exit 0) and an in-process run of
a few ticks starts and ends with a documented status (``completed`` / ``failed``, world/runtime/
outcome.py) and raises nothing. A short, derandomized budget runs in the fast tier; a long one
(``slow``) prints how many examples it tried and how they ended.
"""
from __future__ import annotations

import io
import re
import tempfile
from collections import Counter
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from scenario_strategies import base_doc, scenario_docs

from config.scenario import load_scenario
from config.schema import dump_toml
from world.runtime.cli import main
from world.runtime.inprocess import run_inprocess
from world.runtime.outcome import outcome

RUN_TICKS = 3
MAX_WORK = 40_000     # vehicle plant sub-steps per example run (beyond it: one tick)
_KEY = r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?(\.[A-Za-z_0-9]+(\[\d+\])*)*"


def validate_or_run(doc: dict, tally: Counter | None = None) -> str:
    """The property for one document; returns "refused", "completed" or "failed"."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fuzz.toml"
        path.write_text(dump_toml(doc))
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err):
            code = main(["validate", str(path)])
        if code == 2:
            lines = err.getvalue().strip().splitlines()
            assert out.getvalue() == "" and len(lines) == 1, err.getvalue()
            assert re.fullmatch(rf"error: {re.escape(str(path))}: {_KEY}: \S.*", lines[0]), lines[0]
            result = "refused"
        else:
            assert code == 0 and "ok" in out.getvalue() and err.getvalue() == ""
            sc = load_scenario(path)
            samples = round(sc.clock.tick_s / sc.guidance.T)
            work = samples * round(sc.guidance.T / sc.clock.plant_dt_s) * len(sc.vehicles)
            ticks = RUN_TICKS if work * RUN_TICKS <= MAX_WORK else 1
            sc = sc.replace_block("world", t_max_s=min(sc.world.t_max_s, ticks * sc.clock.tick_s))
            summary = run_inprocess(sc, Path(d) / "run")       # any exception fails the property
            status, reason = outcome(summary)
            assert status in ("completed", "failed"), (status, reason)
            assert reason in ("time limit", "settled", "no vehicles alive"), reason
            assert summary["ticks"] >= 1
            result = status
    if tally is not None:
        tally[result] += 1
    return result


def test_the_base_document_runs():
    """The strategies' base fleet is itself a scenario that runs (so mutations start from a good one)."""
    assert validate_or_run(base_doc()) == "completed"


# Every failing example the generator found, as it found it (issue 25); each is refused at load now
# (tests/test_load_rules.py names the rule): before, validate said ok and the run raised.
def _found(**tables) -> dict:
    doc = base_doc()
    for table, values in tables.items():
        doc.setdefault(table, {}).update(values)
    return doc


REGRESSIONS = {
    "no_thrust_coefficient": _found(channel={"mac": "tdma"}, plant={"N_vdot": 1e-300, "C_t0": 0.0, "I_xy": 0.0},
                                    measurement_noise={"rate_limit": "per_step"}),    # ZeroDivisionError
    "absurd_coefficient": _found(plant={"X_vp": 1e300}, channel={"mac": "poll"}),      # NaN state -> MessageError
    "huge_length": _found(plant={"L": 1e300}),                             # OverflowError inside validate
    "speed_ref_underflows": _found(process_noise={"speed_ref_mps": 5e-324},
                                   guidance={"unpark_factor": 3.5471917638733252}),   # ZeroDivisionError
    "no_boundary_layer": _found(control={"phi_z": 0, "s_r": 0.0}),                    # ZeroDivisionError
    "vertex_radius_underflows": _found(guidance={"d_c": 5e-324},
                                       plant={"N_vdot": 0.0027719692498619926}),      # ZeroDivisionError
    "propeller_gain_squares_to_zero": _found(plant={"k_prop": 1e-300, "B": 1e-300},
                                             control={"k_q": -5.143}),                # ZeroDivisionError
    "gate_squares_to_overflow": _found(guidance={"hold_speed": 1e300, "park_force": 0.0,
                                                 "waypoint_group_radius": 0.0},
                                       clock={"tick_s": 0.2, "plant_dt_s": 0.05},
                                       channel={"mac": "poll", "tdma_guard_s": 1.0},
                                       estimator={"gate_sigma": 1e300}),              # OverflowError
    # found after the merge of milestone 3's branches (the long run in CI):
    "fault_window_swallowed": {**base_doc(), "faults": [{"vehicle": 0, "start_s": 1e300}]},   # ValueError at start
}


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_examples_the_generator_found_are_refused(name):
    assert validate_or_run(REGRESSIONS[name]) == "refused"


FAST = settings(max_examples=12, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.integration
@FAST
@given(scenario_docs())
def test_validate_refuses_or_the_run_ends_with_a_status(doc):
    validate_or_run(doc)


LONG_EXAMPLES = 2000


@pytest.mark.integration
@pytest.mark.slow
def test_validate_equals_run_long():
    """The long budget: prints how many scenarios were generated and how they ended."""
    tally: Counter = Counter()

    # derandomized: the suite is reproducible; explore further with other seeds
    # (``pytest --hypothesis-seed=N`` after removing derandomize) and keep what fails as a regression
    @settings(max_examples=LONG_EXAMPLES, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(scenario_docs(max_mutations=6))
    def prop(doc):
        validate_or_run(doc, tally)

    prop()
    print(f"\ngenerated scenarios: {sum(tally.values())} ({dict(tally)})")
    assert tally["completed"] > 0 and tally["refused"] > 0


@pytest.mark.unit
def test_an_optional_field_gets_values_toml_can_hold():
    """Found by the long run after the merge: ``[ocean] gyre_origin`` (``tuple | None``, default None)
    was drawn as None, which a TOML file cannot hold; the strategy draws values of the tuple."""
    from hypothesis import find

    from comms.ocean.currents import OceanParams
    from scenario_strategies import field_strategies
    strat = field_strategies(OceanParams)["gyre_origin"]
    with pytest.raises(Exception):                 # hypothesis.errors.NoSuchExample: None is never drawn
        find(strat, lambda v: v is None)
