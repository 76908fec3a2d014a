"""The campaign engine: a list of runs (:class:`.batches.Run`) in lock-step batches on an executor,
a record each (:class:`.record.RunRecord`), the one worker-pool loop under sweep and check.

:func:`execute` plans the batches (:func:`.batches.plan`, :func:`.batches.schedule`: longest first,
the last ones split), hands them to a local process pool or a Dask scheduler (:mod:`.executors`),
gives each record to the caller as it comes back (``on_record``: a sweep journals it there), and
draws one progress line with an ETA (:class:`hylos_sim.term.Progress`).

A worker that dies takes its batch with it (a local pool: every batch in flight): each point of
those is run again alone, in a fresh worker process of its own (on Dask: a task of its own), once;
lost again, it is recorded as lost (:data:`.record.LOST`). An executor that is gone itself (a Dask
scheduler lost) raises :class:`.executors.ExecutorLost`, the records so far given already. Ctrl-C
(KeyboardInterrupt) stops the workers at once, the records so far given already.

The runs themselves are the runner's, handed in from above: ``runner(scenario, points, rrd_dir,
nthread) -> list[RunRecord]`` (the run path's :func:`hylos_sim.run.run_batch`, a module-level
function the executors pickle by name).
"""

from __future__ import annotations

import time
from concurrent.futures import FIRST_COMPLETED, Executor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable

from .batches import Run, plan, schedule
from .executors import ExecutorLost, local_pool, lost, remote_executor
from .record import LOST, RunRecord

Runner = Callable[[str, list, "str | None", int], list]
KILLED_AGAIN = f"{LOST}: it killed its worker process (run alone, it did again)"


class Ticker:
    """The campaign's one progress line: runs done of all, those not passing, the time so far and
    left (by simulated seconds: a long run counts for more than a short one)."""

    def __init__(self, runs: list[Run], already: int = 0, show: bool = True):
        from ..term import Progress

        self.total, self.done, self.failed = len(runs) + already, already, 0
        self.cost, self.cost_done = sum(r.duration for r in runs), 0.0
        self.start = time.perf_counter()
        self.bar = Progress(self.total, "runs") if show else None

    def tick(self, duration: float, record: RunRecord) -> None:
        """One more run done, of ``duration`` simulated seconds."""
        self.done += 1
        self.failed += not record.passed
        self.cost_done += duration
        if self.bar is not None:
            elapsed = time.perf_counter() - self.start
            eta = elapsed / max(self.cost_done, 1e-9) * max(self.cost - self.cost_done, 0.0)
            self.bar.update(self.done, f"{self.done}/{self.total} runs, {self.failed} not passing, "
                            f"{elapsed:.0f} s, ETA {eta:.0f} s")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def execute(runs: list[Run], runner: Runner, *, executor: Executor | None = None, address: str | None = None,
            workers: int | None = None, batch: int | None = None, nthread: int | None = None,
            on_record: Callable[[int, RunRecord], None] | None = None, show: bool = False, already: int = 0,
            preload: Callable[[], object] | None = None) -> list[RunRecord | None]:
    """Run ``runs``; their records in the same order (None: not done, Ctrl-C or the executor lost).

    ``executor``: one to use (its owner closes it); otherwise one is opened and closed here, on the
    Dask scheduler at ``address`` or as a local pool of ``workers`` processes (default: the plan's).
    ``batch``: runs a batch at most; ``nthread``: physics threads a batch (defaults: the plan's).
    ``on_record(i, record)``: each record as it comes back, in this process. ``show``: the
    progress line, counting ``already`` runs done before. ``preload()``: called once the workers
    are started (a thread importing what comes after); what it returns is joined before any
    further worker is forked."""
    how = plan(len(runs), workers=workers or getattr(executor, "workers", None), batch=batch)
    close = None
    if executor is None:
        executor, close = remote_executor(address) if address else local_pool(how.workers)
    ticker = Ticker(runs, already, show)
    out: list[RunRecord | None] = [None] * len(runs)

    def keep(i: int, record: RunRecord) -> None:
        out[i] = record
        ticker.tick(runs[i].duration, record)
        if on_record is not None:
            on_record(i, record)

    aborted = True
    try:
        _run(runs, runner, executor, how, nthread, keep, preload)
        aborted = False
    finally:
        if close is not None:
            close(abort=aborted)  # Ctrl-C: the running batches are stopped, not waited for
        ticker.close()
    return out


def _run(runs, runner, executor, how, nthread, keep, preload) -> None:
    """The batches on ``executor``, then the points of the lost ones alone."""
    jobs = schedule(runs, how.workers, how.batch)
    futures = {}
    try:
        for job in jobs:
            points = [runs[i].overrides for i in job.runs]
            futures[executor.submit(runner, job.scenario, points, job.rrd_dir, nthread or how.nthread)] = job
    except Exception as exc:  # the executor went away before the batches were all given to it
        _gone(executor, exc)
        raise
    # after the submits: a local pool forks its workers at the first, and a fork must not catch
    # another thread inside an import (the child would inherit its module locks held)
    loading = preload() if preload is not None else None
    broken: list[int] = []  # points of batches that died with a broken local pool
    elsewhere: list[int] = []  # points of batches whose worker died on Dask (KilledWorker)
    for fut in as_completed(futures):
        job = futures[fut]
        try:
            records = fut.result()
        except BrokenProcessPool:  # a local worker died: every batch in flight fails with it
            broken += job.runs
            continue
        except Exception as exc:  # the batch killed its worker (KilledWorker), or the executor is gone
            _gone(executor, exc)
            elsewhere += job.runs
            continue
        for i, record in zip(job.runs, records):
            keep(i, record)
    if loading is not None and hasattr(loading, "join"):
        loading.join()  # before forking again
    if broken:
        _alone(runs, runner, broken, keep, how.workers, None)
    if elsewhere:
        _alone(runs, runner, elsewhere, keep, how.workers, executor)


def _alone(runs, runner, todo: list[int], keep, workers: int, executor) -> None:
    """Each point of ``todo`` again, alone: in a fresh local worker process of its own (``executor``
    None), at most ``workers`` at once, or as a task of its own on ``executor``; a point lost again
    is recorded as lost."""
    pending = sorted(todo)
    running: dict = {}  # future -> (index, close of its own pool or None)
    try:
        while pending or running:
            while pending and len(running) < workers:
                i = pending.pop(0)
                run = runs[i]
                ex, close = (executor, None) if executor is not None else local_pool(1)
                running[ex.submit(runner, run.scenario, [run.overrides], run.rrd_dir, 1)] = (i, close)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                i, close = running.pop(fut)
                try:
                    (record,) = fut.result()
                except BrokenProcessPool:
                    record = RunRecord.failed(runs[i].overrides, KILLED_AGAIN)
                except Exception as exc:
                    _gone(executor, exc)
                    record = RunRecord.failed(runs[i].overrides, f"{LOST}: {type(exc).__name__}: {exc}")
                finally:
                    if close is not None:
                        close()
                keep(i, record)
    finally:
        for _, close in running.values():  # Ctrl-C meanwhile: the lone workers stopped
            if close is not None:
                close(abort=True)


def _gone(executor, exc: BaseException) -> None:
    """Raise :class:`ExecutorLost` (one line, exit 3) when ``exc`` means the executor itself is gone."""
    why = lost(executor, exc) if executor is not None else None
    if why:
        raise ExecutorLost(why) from None
