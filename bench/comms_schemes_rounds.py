"""Run the comms_schemes experiment seed-major, so a deadline leaves every cell with as many seeds.

    python bench/comms_schemes_rounds.py --out runs/sweep-comms_schemes --jobs 2 --until 15:05 \
        [--sim2-after 2 --sim2-seeds 3]

Round k runs every cell of ``config/experiments/comms_schemes.toml`` for seed k (the sweep resumes:
finished runs are skipped), so after any round all cells have the same seeds. After
``--sim2-after`` rounds it picks from the sim1 results the best fsk80 cell and the worst cell
(success rate, then mean final formation error) and runs Simulation 2 for both with
``--sim2-seeds`` seeds (``runs/sweep-comms_schemes_sim2``). No new round starts after ``--until``
(UTC, HH:MM). ``--broadcast-seeds N`` keeps the broadcast cells to the first N rounds. Each round
rewrites results.csv / summary.csv over the runs of its plan (the seeds so far).
"""
from __future__ import annotations

import argparse
import datetime as dt
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from world.runtime.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "config" / "experiments" / "comms_schemes.toml"
AXES = ("channel.mac", "channel.modem", "peers.predictor")


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _with_seeds(text: str, seeds: list[int]) -> str:
    return re.sub(r"(?m)^seeds = \[.*\]$", f"seeds = {seeds}", text, count=1)


def _without_broadcast(text: str) -> str:
    return re.sub(r'(?m)^channel\.mac = \["broadcast", ', 'channel.mac = [', text, count=1)


def _rank(sweep: Path) -> tuple[tuple, tuple]:
    """(best fsk80 cell, worst cell) of the sim1 runs so far: success rate, then mean final
    formation error."""
    from comms_schemes_report import cells, load
    cs = cells(load(sweep))

    def score(rs):
        succ = sum(1.0 for r in rs if r.get("success") in (True, 1, "1", "True")) / len(rs)
        fe = [float(r["formation_error_final"]) for r in rs if r.get("formation_error_final") is not None]
        return (succ, -(sum(fe) / len(fe)) if fe else -9.9)
    ranked = sorted(cs, key=lambda c: score(cs[c]))
    best_fsk = max((c for c in cs if c[1] == "fsk80"), key=lambda c: score(cs[c]))
    return best_fsk, ranked[0]


def sim2_experiment(cell: tuple, label: str, seeds: list[int]) -> str:
    """The Simulation 2 experiment of one sim1 cell: the cell's values as overrides, no grid."""
    base = EXP.read_text()
    head = base.split("[grid]")[0]
    head = head.replace('name = "comms_schemes"', f'name = "comms_schemes_sim2_{label}"')
    head = _with_seeds(head.replace('scenario = "sim1"', 'scenario = "sim2"'), seeds)
    cell_lines = "".join(f'{a} = "{v}"\n' for a, v in zip(AXES, cell))
    return head + "[overrides]\n" + cell_lines + base.split("[overrides]\n")[1]


def _sim2(cells: dict[str, tuple], seeds: list[int], root: Path, jobs: int) -> int:
    for label, cell in cells.items():
        out = root.parent / f"{root.name}_sim2_{label}"
        out.mkdir(parents=True, exist_ok=True)
        p = out / "experiment.sim2.toml"
        p.write_text(sim2_experiment(cell, label, seeds))
        print(f"rounds: sim2 {label} cell {cell} -> {out}", flush=True)
        if run_sweep(p, out, jobs) == 130:
            return 130
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/sweep-comms_schemes"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--until", default="23:59", help="UTC HH:MM: no round starts after it")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--sim2-after", type=int, default=2)
    ap.add_argument("--sim2-seeds", type=int, default=3)
    ap.add_argument("--sim2-worst-seeds", type=int, default=1)
    ap.add_argument("--broadcast-seeds", type=int, default=10,
                    help="broadcast cells only in the first N rounds (on a physical modem every "
                         "vehicle sends in step: every frame is lost to half-duplex, a blind fleet)")
    a = ap.parse_args(argv)
    hh, mm = map(int, a.until.split(":"))
    until = _now().replace(hour=hh, minute=mm, second=0, microsecond=0)
    a.out.mkdir(parents=True, exist_ok=True)
    text = EXP.read_text()
    done: list[int] = []
    for k in range(1, a.rounds + 1):
        if _now() >= until:
            print(f"rounds: {_now():%H:%M} past {a.until}: no round {k}", flush=True)
            break
        p = a.out / "experiment.round.toml"
        body = _with_seeds(text, [*done, k])
        p.write_text(body if k <= a.broadcast_seeds else _without_broadcast(body))
        rc = run_sweep(p, a.out, a.jobs)
        if rc == 130:
            return rc
        done.append(k)
        if k == a.sim2_after and a.sim2_seeds > 0:
            best, worst = _rank(a.out)
            if _sim2({"best": best}, list(range(1, a.sim2_seeds + 1)), a.out, a.jobs) == 130:
                return 130
            if a.sim2_worst_seeds > 0 and _sim2({"worst": worst}, list(range(1, a.sim2_worst_seeds + 1)),
                                               a.out, a.jobs) == 130:
                return 130
    print(f"rounds: seeds finished by every cell: {done}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
