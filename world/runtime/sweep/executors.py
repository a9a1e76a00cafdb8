"""``--jobs N``: the executor that runs a sweep on this machine without Dask. Its interface
(submit / poll / pending / running / close, ``dashboard``, ``notes``) is the one
:class:`world.runtime.cluster.DaskExecutor` implements for ``--cluster``."""
from __future__ import annotations

import multiprocessing
import threading
from concurrent.futures import (
    FIRST_COMPLETED,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from world.runtime.sweep.task import Outcome, Runner, RunTask, failed_outcome, run_task


class LocalExecutor:
    """``--jobs N`` without Dask. The multi-process runner runs in threads (its fleets are child
    processes); the in-process runner in N spawned processes (never forked). A pool process that
    dies breaks the pool: a new pool is made and every run in flight is resubmitted, unless it has
    already been started ``max_attempts`` times (counted by its attempt folders); then it is
    recorded as failed. A run lost ``LOSSES_PER_ATTEMPT * max_attempts`` times is failed too, even
    without attempt folders: pool processes that die before they start a run (a script calling
    run_sweep without ``if __name__ == "__main__":``, which spawned processes re-import) would
    otherwise break pool after pool for ever."""

    LOSSES_PER_ATTEMPT = 5

    dashboard: str | None = None

    def __init__(self, jobs: int, runner: str, work_root: Path, custom: Runner | None = None,
                 max_attempts: int = 3) -> None:
        self.jobs, self.runner, self.work_root, self.custom = jobs, runner, work_root, custom
        self.max_attempts = max_attempts
        self.losses: dict[str, int] = {}     # task key -> pools lost with it in flight
        self.stop = threading.Event()
        self.use_processes = custom is None and runner == "inprocess"
        self.pool = self._new_pool()
        self.futures: dict[Future, RunTask] = {}
        self._started = 0
        self.notes: list[str] = []          # events worth a line (drained by the sweep)
        self._lock = threading.Lock()

    def _new_pool(self):
        if self.use_processes:
            return ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("spawn"))
        return ThreadPoolExecutor(self.jobs, thread_name_prefix="sweep")

    def _thread_task(self, task: RunTask) -> Outcome:
        with self._lock:
            self._started += 1
        try:
            return run_task(task, self.work_root, self.custom, self.stop)
        finally:
            with self._lock:
                self._started -= 1

    def submit(self, task: RunTask) -> None:
        if self.use_processes:
            try:
                fut = self.pool.submit(run_task, task, self.work_root)
            except BrokenProcessPool as exc:
                # the pool broke between its creation and this call (its processes died at start):
                # a future that has already failed, so poll() counts the loss like any other
                fut = Future()
                fut.set_exception(exc)
        else:
            fut = self.pool.submit(self._thread_task, task)
        self.futures[fut] = task

    def running(self) -> int:
        if self.use_processes:     # a queued call counts as "running" before a process takes it
            return min(self.jobs, sum(f.running() for f in self.futures))
        return self._started

    def pending(self) -> int:
        return len(self.futures)

    def poll(self, timeout: float) -> list[tuple[RunTask, Outcome]]:
        if not self.futures:
            return []
        done, _ = wait(list(self.futures), timeout=timeout, return_when=FIRST_COMPLETED)
        out, lost = [], []
        for fut in done:
            task = self.futures.pop(fut)
            try:
                out.append((task, fut.result()))
            except BrokenProcessPool:
                lost.append(task)
            except Exception as exc:        # run_task does not raise for a run; this is a bug or a crash
                out.append((task, failed_outcome(task, f"{type(exc).__name__}: {exc}")))
        if lost:         # a pool process died: every future of the pool is lost; new pool, resubmit
            lost += list(self.futures.values())
            self.notes.append(f"a pool process died; {len(lost)} runs in flight are resubmitted to a new pool")
            self.futures.clear()
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new_pool()
            for task in lost:
                started = len(list(self.work_root.glob(f"{task.name}.*")))    # one folder per attempt
                self.losses[task.key] = self.losses.get(task.key, 0) + 1
                if started >= self.max_attempts:
                    out.append((task, failed_outcome(task, f"its process died in {started} attempts")))
                elif self.losses[task.key] >= self.LOSSES_PER_ATTEMPT * self.max_attempts:
                    out.append((task, failed_outcome(
                        task, f"pool processes died {self.losses[task.key]} times before starting it (a script "
                              "that calls run_sweep needs if __name__ == '__main__': spawned processes "
                              "re-import it)")))
                else:
                    self.submit(task)
        return out

    def close(self, cancel: bool = False) -> None:
        if cancel:
            self.stop.set()                      # threads: the fleets stop at their next event
            if self.use_processes:               # pool processes cannot see the event: end them
                for proc in list(getattr(self.pool, "_processes", {}).values()):
                    proc.terminate()
                self.pool.shutdown(wait=False, cancel_futures=True)
                return
        self.pool.shutdown(wait=True, cancel_futures=cancel)

