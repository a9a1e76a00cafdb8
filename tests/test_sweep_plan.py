"""The sweep planner: overrides and grid points applied as one change (the order of the keys in the
file never matters), ``auvfleet sweep --dry-run``, and every shipped experiment dry-running clean.
The Hypothesis property (validate == run for experiment files) is in tests/test_sweep_fuzz.py."""
from __future__ import annotations

from pathlib import Path

import pytest

from config.schema import ConfigError
from world.runtime.sweep import load_experiment, plan

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "config" / "experiments"

HEAD = "[experiment]\nname = 't'\nscenario = 'sim1'\nseeds = [1]\nmode = 'inprocess'\n"


def _write(tmp_path: Path, body: str, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    p.write_text(HEAD + body)
    return p


@pytest.mark.unit
@pytest.mark.parametrize("order", [("modem", "tick"), ("tick", "modem")])
def test_overrides_are_one_change_whatever_their_order(tmp_path, order):
    # a physical modem needs tick_s = guidance.T (0.2 s): valid together, invalid one at a time
    lines = {"modem": 'channel.modem = "fsk80"\n', "tick": "clock.tick_s = 0.2\n"}
    p = _write(tmp_path, "[overrides]\n" + "".join(lines[k] for k in order))
    (spec,) = plan(load_experiment(p))
    assert spec.scenario.channel.modem == "fsk80" and spec.scenario.clock.tick_s == 0.2


@pytest.mark.unit
def test_overrides_completed_by_the_grid_and_keys_independent_of_order(tmp_path):
    a = plan(load_experiment(_write(tmp_path, '[grid]\nclock.tick_s = [0.2]\n[overrides]\nchannel.modem = "fsk80"\n'
                                    'world.t_max_s = 30.0\n', "a.toml")))
    b = plan(load_experiment(_write(tmp_path, '[grid]\nclock.tick_s = [0.2]\n[overrides]\nworld.t_max_s = 30.0\n'
                                    'channel.modem = "fsk80"\n', "b.toml")))
    assert [s.key for s in a] == [s.key for s in b] and a[0].scenario.channel.modem == "fsk80"


@pytest.mark.unit
@pytest.mark.parametrize("body, where", [
    ('[overrides]\nchannel.modem = "fsk80"\n', "overrides"),                  # tick_s stays 1.0
    ('[grid]\nloss_prob = [0.0]\n[overrides]\nchannel.modem = "fsk80"\n', "overrides"),
    ('[grid]\nclock.tick_s = [0.2, 1.0]\n[overrides]\nchannel.modem = "fsk80"\n', "grid (tick_s-1)"),
])
def test_a_cross_field_rule_broken_by_the_experiment_names_the_experiment(tmp_path, body, where):
    p = _write(tmp_path, body)
    with pytest.raises(ConfigError) as ei:
        plan(load_experiment(p))
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"{p}: {where}: clock.tick_s: modem = 'fsk80' needs"), msg


@pytest.mark.unit
def test_dry_run_prints_the_plan_and_starts_nothing(tmp_path, capsys):
    from world.runtime.cli import main
    p = _write(tmp_path, "[grid]\nloss_prob = [0.0, 0.5]\n[overrides]\nworld.t_max_s = 30.0\n")
    p.write_text(p.read_text().replace("seeds = [1]", "seeds = [1, 2]"))
    out_dir = tmp_path / "out"
    assert main(["sweep", str(p), "--dry-run", "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("sweep t: 4 runs (2 grid points x 2 seeds)") and "none started" in out[0]
    assert out[1] == "  overrides: world.t_max_s = 30.0"
    assert [line.split()[0].rsplit("-", 1)[0] for line in out[2:]] == [
        "runs/loss0-s1", "runs/loss0.5-s1", "runs/loss0-s2", "runs/loss0.5-s2"]
    assert not out_dir.exists()                                       # nothing started, nothing written
    assert main(["sweep", str(p), "--dry-run", "--seeds", "1"]) == 0
    assert capsys.readouterr().out.startswith("sweep t: 2 runs (2 grid points x 1 seeds)")


@pytest.mark.unit
def test_dry_run_refuses_a_bad_experiment_with_one_line_exit_2(tmp_path, capsys):
    from world.runtime.cli import main
    p = _write(tmp_path, '[overrides]\nchannel.modem = "fsk80"\n')
    assert main(["sweep", str(p), "--dry-run"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.strip().splitlines()
    assert line.startswith(f"error: {p}: overrides: clock.tick_s: modem = 'fsk80' needs")


@pytest.mark.unit
def test_a_channel_key_swept_twice_is_refused(tmp_path):
    """Found by the long property test: `delay_s` and `channel.delay_s` in one [grid] name the same
    key; the plan used to report a problem of one of them although the other set it."""
    from world.runtime.sweep import load_experiment
    p = tmp_path / "twice.toml"
    p.write_text('[experiment]\nname = "twice"\nscenario = "sim1"\nseeds = [1]\n\n'
                 '[grid]\ndelay_s = [1.0]\nchannel.delay_s = [0.0]\n')
    with pytest.raises(ConfigError, match="grid.channel.delay_s: the same key as grid.delay_s"):
        load_experiment(p)
