"""validate == run for experiment files, by Hypothesis (issue 25 item 3).

Generated experiments (``[experiment]`` seeds and mode, ``[grid]`` axes, ``[overrides]``, valid and
invalid values, keys in any order) go through ``auvfleet sweep --dry-run``. The property:

* it exits 2 with one line ``error: FILE: KEY: problem`` (nothing on stdout), or exits 0 and lists
  every run; nothing else (no traceback, no other status);
* it agrees with ``auvfleet validate``'s path on every run: each run's scenario, built independently
  by merging the overrides and the grid point into the scenario file's own TOML and parsing that
  (``config.scenario.parse_scenario``), is valid exactly when the dry run accepts, and then it is the
  very scenario the planner made (same resolved TOML, so the same run key);
* the order of the keys does not matter: the same experiment with its sections, grid axes and
  override keys shuffled is accepted or refused alike, and accepted plans hold the same runs.

A short budget (15 examples) runs in the fast tier; ``test_experiment_property_long`` (slow) runs
1000 examples (``--hypothesis-show-statistics`` prints how many were accepted and refused) and also starts a few ticks of an in-process run of accepted experiments.
"""
from __future__ import annotations

import contextlib
import io
import math
import re
import tempfile
import tomllib
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIM1 = ROOT / "config" / "scenarios" / "sim1.toml"


def open_water() -> str:
    """sim1 without its obstacles: the same blocks and rules, but a scenario check costs ~1 ms
    instead of ~50 ms (the obstacles' distance checks), so the fast budget stays fast."""
    from config.schema import dump_toml
    doc = tomllib.loads(SIM1.read_text())
    doc.pop("obstacles", None)
    return dump_toml(doc)

# (section.key or a plain [grid] channel key, candidate values: valid ones, out of range, non-finite,
# wrong type); the cross-field rules they reach: modem x tick (x guidance.T), loss x burst, t_max x tick
POOL: dict[str, tuple[list, list]] = {     # key -> (valid values, invalid ones)
    "channel.modem": (["ideal", "ideal", "fsk80", "psk1000"], ["warp9", 3]),
    "channel.mac": (["broadcast", "broadcast", "tdma", "event"], ["aloha"]),
    "clock.tick_s": ([0.2, 1.0, 0.4], [0.3, 0.0, -1.0, math.nan, "fast"]),
    "guidance.T": ([0.2, 0.1], [0.0, math.inf]),
    "world.t_max_s": ([30.0, 60.0], [0.1, -5.0, math.nan, "long"]),
    "channel.loss_prob": ([0.0, 0.3, 0.9], [1.5, -0.1]),
    "channel.burst_length": ([1.0, 2.0], [0.5]),
    "channel.delay_s": ([0.0, 2.0], [-1.0, math.inf]),
    "channel.nope": ([], [1.0]),
    "warp.x": ([], [1]),
}
PLAIN = {"loss_prob": POOL["channel.loss_prob"], "delay_s": POOL["channel.delay_s"], "jitter_s": ([0.0, 0.5], [-2.0])}


def value(draw, key):
    """A value for ``key``: a valid one five times in six (when it has any), else an invalid one."""
    valid, invalid = POOL.get(key) or PLAIN[key]
    return draw(st.sampled_from(valid if valid and draw(st.integers(0, 5)) else invalid))


SEEDS = st.one_of(st.lists(st.integers(0, 4), min_size=1, max_size=3, unique=True),      # valid
                  st.lists(st.integers(-1, 4), min_size=0, max_size=3))                   # anything


def toml_value(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v)))
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


@st.composite
def experiments(draw):
    """(seeds, mode, grid {key: [values]}, overrides {section.key: value})."""
    seeds = draw(SEEDS)
    mode = draw(st.sampled_from(["inprocess", "inprocess", "processes", "fast"]))
    grid = {}
    for key in draw(st.lists(st.sampled_from(sorted(POOL) + sorted(PLAIN)), max_size=2, unique=True)):
        values = [value(draw, key) for _ in range(draw(st.integers(1, 2)))]
        grid[key] = list({repr(v): v for v in values}.values())            # distinct
    overrides = {}
    for key in draw(st.lists(st.sampled_from(sorted(POOL)), max_size=3, unique=True)):
        if key not in grid:
            overrides[key] = value(draw, key)
    return seeds, mode, grid, overrides


def write(path: Path, seeds, mode, grid, overrides, order, scenario: str = "sim1") -> Path:
    """The experiment file, its sections and keys in ``order`` (a random permutation source)."""
    exp = f'[experiment]\nname = "fz"\nscenario = "{scenario}"\nseeds = {toml_value(seeds)}\nmode = "{mode}"\n'
    g = "[grid]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in order(list(grid.items())))
    o = "[overrides]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in order(list(overrides.items())))
    path.write_text("".join(order([exp, g, o])))
    return path


def dry_run(path: Path) -> tuple[int, str, str]:
    from world.runtime.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["sweep", str(path), "--dry-run"])
    return rc, out.getvalue(), err.getvalue()


def oracle(seeds, mode, grid, overrides, scenario_text: str) -> list | None:
    """Every run's scenario built the ``auvfleet validate`` way, or None if one of them (or the
    experiment's own fields) is invalid."""
    import itertools

    from config.scenario import parse_scenario
    from config.schema import ConfigError
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0 or mode not in ("inprocess", "processes"):
        return None
    if any(f"channel.{k}" in grid for k in grid if "." not in k):
        return None                      # the same channel key swept twice (plain and dotted)
    base = tomllib.loads(scenario_text)
    out = []
    for combo in itertools.product(*grid.values()) if grid else [()]:
        doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
        for key, value in [*overrides.items(), *zip(grid, combo)]:
            section, _, name = key.partition(".") if "." in key else ("channel", "", key)
            if not isinstance(doc.get(section, {}), dict):
                return None
            doc.setdefault(section, {})[name] = value
        try:
            sc = parse_scenario(doc, file="oracle")
        except ConfigError:
            return None
        out += [sc.with_seed(s).to_toml() for s in seeds]
    return out


ONE_LINE = re.compile(r"^error: (?P<file>[^:]+): (?P<key>[^:]+): (?P<problem>.+)$")


def check(example, order_a, order_b, full: bool = False) -> str:
    """One example through the property; ``full``: on sim1 itself (slow), else on open water."""
    seeds, mode, grid, overrides = example
    with tempfile.TemporaryDirectory() as tmp:
        text = SIM1.read_text() if full else open_water()
        (Path(tmp) / "scen.toml").write_text(text)
        a = write(Path(tmp) / "a.toml", seeds, mode, grid, overrides, order_a, "scen.toml")
        b = write(Path(tmp) / "b.toml", seeds, mode, grid, overrides, order_b, "scen.toml")
        rc, out, err = dry_run(a)
        rc_b, out_b, err_b = dry_run(b)
        assert rc in (0, 2) and rc_b == rc, (rc, rc_b, err, err_b)
        want = oracle(seeds, mode, grid, overrides, text)
        if rc == 2:
            assert out == "" and err.count("\n") == 1, err
            m = ONE_LINE.match(err.strip())
            assert m and m["file"] == str(a), err
            assert want is None, f"refused although every run's scenario validates: {err}"
            return "refused"
        assert err == "" and want is not None, (out, "accepted although a run's scenario is invalid")
        from world.runtime.sweep import load_experiment, plan
        specs = plan(load_experiment(a))
        assert sorted(s.scenario.to_toml() for s in specs) == sorted(want)          # the same scenarios
        assert {s.key for s in specs} == {s.key for s in plan(load_experiment(b))}    # whatever the order
        assert len([ln for ln in out.splitlines() if ln.startswith("  runs/")]) == len(specs)
        return "accepted"


def _orders(draw):
    def shuffler(seed):
        import random
        r = random.Random(seed)
        return lambda xs: r.sample(xs, len(xs))
    return shuffler(draw(st.integers(0, 2**16))), shuffler(draw(st.integers(0, 2**16)))


@st.composite
def cases(draw):
    return draw(experiments()), *_orders(draw)


COUNTS: dict[str, int] = {}


def _run(case, full: bool = False):
    example, oa, ob = case
    verdict = check(example, oa, ob, full)
    COUNTS[verdict] = COUNTS.get(verdict, 0) + 1
    hypothesis.event(verdict)          # pytest --hypothesis-show-statistics reports the counts


@pytest.mark.unit
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(cases())
def test_experiment_property_short(case):
    _run(case)


@pytest.mark.unit
@pytest.mark.slow
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_experiment_property_long(case):
    _run(case, full=sum(COUNTS.values()) % 10 == 0)      # every tenth example on sim1 itself


@pytest.mark.unit
@pytest.mark.parametrize("example", [
    # regression cases: the order-dependent refusal of issue 22, and overrides completed by the grid
    ([1], "inprocess", {}, {"channel.modem": "fsk80", "clock.tick_s": 0.2}),
    ([1], "inprocess", {"clock.tick_s": [0.2]}, {"channel.modem": "fsk80"}),
    ([1, 2], "inprocess", {"clock.tick_s": [0.2, 1.0]}, {"channel.modem": "fsk80"}),        # one cell bad
    ([1], "inprocess", {"loss_prob": [0.9]}, {"channel.burst_length": 2.0}),
    ([0], "inprocess", {"channel.modem": ["fsk80"]}, {"guidance.T": 0.1, "clock.tick_s": 0.1}),
])
def test_experiment_property_cases(example):
    assert check(example, list, lambda xs: xs[::-1]) in ("accepted", "refused")


@pytest.mark.integration
@pytest.mark.slow
def test_accepted_experiments_run(tmp_path):
    """Accepted experiments start and end an in-process run of a few ticks with a documented status."""
    from world.runtime.sweep import load_experiment, plan, run_here
    docs = [({"channel.modem": "fsk80", "clock.tick_s": 0.2, "world.t_max_s": 1.0}, {}),
            ({"world.t_max_s": 2.0}, {"loss_prob": [0.0, 0.9]}),
            ({"world.t_max_s": 1.0, "guidance.T": 0.1, "clock.tick_s": 0.1}, {"channel.modem": ["psk1000"]})]
    for i, (overrides, grid) in enumerate(docs):
        p = write(tmp_path / f"e{i}.toml", [1], "inprocess", grid, overrides, list)
        assert dry_run(p)[0] == 0
        for spec in plan(load_experiment(p)):
            rec = run_here(spec.scenario, tmp_path / spec.name)
            assert rec.get("status") == "completed", rec           # a few seconds, every vehicle alive
