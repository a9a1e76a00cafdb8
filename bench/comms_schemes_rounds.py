"""Run the comms_schemes experiment seed-major in worker processes, so that a deadline leaves every
cell with as many seeds as possible (issue 12).

    python bench/comms_schemes_rounds.py --out runs/sweep-comms_schemes --jobs 2 --until 14:55 \
        [--rounds 10 --broadcast-seeds 1 --sim2-after 1 --sim2-seeds 3 --sim2-worst-seeds 1]

Round k runs every cell of ``config/experiments/comms_schemes.toml`` for seed k: the fsk80 cells
first (the issue's targets), the broadcast cells last and only in the first ``--broadcast-seeds``
rounds (on a physical modem the broadcast MAC keeps every vehicle in step, so every frame is lost to
half-duplex: a blind fleet whatever the predictor). When the fsk80 cells of round ``--sim2-after``
are done, Simulation 2 of the best fsk80 cell (success rate, then mean final formation error) goes
to the front of the queue, and that of the worst cell so far after the rest of that round
(``OUT_sim2_best``, ``OUT_sim2_worst``). No run starts after ``--until``
(UTC HH:MM); runs in progress finish. A run folder holding completed metrics is skipped, so the
command resumes. Each run is ``world.runtime.sweep.execute`` with the in-process runner, one run
per worker process (threads would share one GIL).

Tables and the figure: ``bench/comms_schemes_report.py OUT``.
"""
from __future__ import annotations

import argparse
import datetime as dt
import multiprocessing as mp
import re
import sys
import tempfile
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "config" / "experiments" / "comms_schemes.toml"
AXES = ("channel.mac", "channel.modem", "peers.predictor")
MAC_ORDER = ("tdma", "event", "poll", "broadcast")


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _with_seeds(text: str, seeds: list[int]) -> str:
    return re.sub(r"(?m)^seeds = \[.*\]$", f"seeds = {seeds}", text, count=1)


def sim2_experiment(cell: tuple, label: str, seeds: list[int], exp: Path = EXP) -> str:
    """The Simulation 2 experiment of one sim1 cell: the cell's values as overrides, no grid."""
    base = exp.read_text()
    head = base.split("[grid]")[0]
    head = head.replace('name = "comms_schemes"', f'name = "comms_schemes_sim2_{label}"')
    head = _with_seeds(head.replace('scenario = "sim1"', 'scenario = "sim2"'), seeds)
    cell_lines = "".join(f'{a} = "{v}"\n' for a, v in zip(AXES, cell))
    # the cell after the base overrides: a physical modem needs clock.tick_s set first
    return head + "[overrides]\n" + base.split("[overrides]\n")[1].rstrip("\n") + "\n" + cell_lines


def run_one(exp_text: str, slug: str, out: str) -> tuple[str, str]:
    """Worker: plan the experiment text, run the spec called ``slug`` into ``out/runs/slug``.
    Never raises (an exception comes back as its text: some do not pickle)."""
    try:
        return _run_one(exp_text, slug, out)
    except Exception as exc:  # noqa: BLE001
        return slug, f"error {type(exc).__name__}: {exc}"


def _completed(run_dir: Path) -> bool:
    import json
    try:
        return json.loads((run_dir / "metrics.json").read_text()).get("status") == "completed"
    except (OSError, ValueError):
        return False


def _run_one(exp_text: str, slug: str, out: str) -> tuple[str, str]:
    import shutil

    from world.analysis.metrics import compute_metrics, write_metrics
    from world.runtime.sweep import load_experiment, plan, run_here
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "experiment.toml"
        p.write_text(exp_text)
        spec = next(s for s in plan(load_experiment(p)) if s.slug == slug)
    run_dir = Path(out) / "runs" / slug
    if _completed(run_dir):
        return slug, "skipped"
    if run_dir.exists():
        shutil.rmtree(run_dir)        # a stale partial run: its logs would be appended to
    run_dir.mkdir(parents=True)
    try:
        record = run_here(spec.scenario, run_dir) or {}
    except Exception as exc:  # noqa: BLE001 - a failing run is a result, not the end
        record = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    status = str(record.get("status", "failed"))
    metrics = compute_metrics(run_dir)
    if metrics.get("status") != status:
        metrics["status"] = status
        metrics.setdefault("run", {})["error"] = record.get("error")
        write_metrics(run_dir, metrics)
    return slug, status


def sim1_tasks(out: Path, k: int, broadcast: bool, exp: Path = EXP) -> list[tuple[str, str, str]]:
    """(experiment text, slug, out) of round k, fsk80 first, broadcast last."""
    from world.runtime.sweep import load_experiment, plan
    text = _with_seeds(exp.read_text(), [k])
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "e.toml"
        p.write_text(text)
        specs = plan(load_experiment(p))
    specs = [s for s in specs if broadcast or s.point["channel.mac"] != "broadcast"]
    specs.sort(key=lambda s: (s.point["channel.modem"] != "fsk80", MAC_ORDER.index(s.point["channel.mac"]),
                              s.point["peers.predictor"]))
    return [(text, s.slug, str(out)) for s in specs]


def sim2_tasks(out: Path, label: str, cell: tuple, seeds: list[int], exp: Path = EXP) -> list[tuple[str, str, str]]:
    text = sim2_experiment(cell, label, seeds, exp)
    d = out.parent / f"{out.name}_sim2_{label}"
    (d / "runs").mkdir(parents=True, exist_ok=True)
    (d / "experiment.toml").write_text(text)
    return [(text, f"base-s{s}", str(d)) for s in seeds]


def rank(sweep: Path) -> tuple[tuple, tuple]:
    """(best fsk80 cell, worst cell) of the sim1 runs so far: success rate, then final formation error."""
    from comms_schemes_report import cells, load
    cs = cells(load(sweep))

    def score(rs):
        succ = sum(1.0 for r in rs if r.get("success") in (True, 1)) / len(rs)
        fe = [float(r["formation_error_final"]) for r in rs if r.get("formation_error_final") is not None]
        return (succ, -(sum(fe) / len(fe)) if fe else -9.9)
    best_fsk = max((c for c in cs if c[1] == "fsk80"), key=lambda c: score(cs[c]))
    return best_fsk, min(cs, key=lambda c: score(cs[c]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", type=Path, default=EXP)
    ap.add_argument("--out", type=Path, default=Path("runs/sweep-comms_schemes"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--until", default="23:59", help="UTC HH:MM: no run starts after it")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--broadcast-seeds", type=int, default=10)
    ap.add_argument("--sim2-after", type=int, default=1)
    ap.add_argument("--sim2-seeds", type=int, default=3)
    ap.add_argument("--sim2-worst-seeds", type=int, default=1)
    a = ap.parse_args(argv)
    hh, mm = map(int, a.until.split(":"))
    until = _now().replace(hour=hh, minute=mm, second=0, microsecond=0)
    out = a.out.resolve()
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "experiment.toml").write_text(a.experiment.read_text())
    queue: list[tuple[tuple[str, str, str], int]] = []     # (task, round; 0 = sim2)
    for k in range(1, a.rounds + 1):
        tasks = sim1_tasks(out, k, k <= a.broadcast_seeds, a.experiment)
        if k == 1:   # round 1: the broadcast cells after every other cell of the round
            tasks.sort(key=lambda t: "mac-broadcast" in t[1])
        queue += [(t, k) for t in tasks]
    left = {k: sum(1 for _, r in queue if r == k) for k in range(1, a.rounds + 1)}
    # Simulation 2 is queued as soon as the fsk80 cells (broadcast aside) of round a.sim2_after are done
    trigger = {t[1] for t, r in queue if r == a.sim2_after and "modem-fsk80" in t[1]
               and "mac-broadcast" not in t[1]}
    sim2_done = a.sim2_seeds <= 0

    def log(msg: str) -> None:
        print(f"{_now():%H:%M:%S} rounds: {msg}", flush=True)

    pool = ProcessPoolExecutor(max_workers=a.jobs, mp_context=mp.get_context("spawn"))
    running: dict = {}
    try:
        while queue or running:
            while queue and len(running) < a.jobs and _now() < until:
                task, k = queue.pop(0)
                running[pool.submit(run_one, *task)] = (task, k)
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                task, k = running.pop(fut)
                try:
                    slug, status = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker crash is a failed run, not the end
                    slug, status = task[1], f"error {type(exc).__name__}: {exc}"
                log(f"{Path(task[2]).name}/{slug}: {status} (round {k or 'sim2'}; {len(queue)} queued)")
                if k:
                    left[k] -= 1
                    if k == a.sim2_after:
                        trigger.discard(slug)
                if not sim2_done and k and not trigger:
                    sim2_done = True
                    best, worst = rank(out)
                    log(f"sim2: best fsk80 cell {best} first; worst cell so far {worst} after round "
                        f"{a.sim2_after}")
                    queue[:0] = [(t, 0) for t in sim2_tasks(out, "best", best, list(range(1, a.sim2_seeds + 1)),
                                                            a.experiment)]
                    if a.sim2_worst_seeds > 0:
                        at = next((i for i, (_, r) in enumerate(queue) if r > a.sim2_after), len(queue))
                        queue[at:at] = [(t, 0) for t in sim2_tasks(
                            out, "worst", worst, list(range(1, a.sim2_worst_seeds + 1)), a.experiment)]
            if _now() >= until and queue:
                log(f"past {a.until}: {len(queue)} runs not started")
                queue.clear()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    full = [k for k in range(1, a.rounds + 1) if left[k] == 0]
    log(f"rounds complete: {full}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
