"""A sweep's orchestration: its points not yet done, on the campaign engine
(:func:`hylos_sim.campaign.execute`), each finished run appended to the journal as it comes back.

The parts: :mod:`.spec` (the sweep file and its points), :mod:`.journal` (``runs.jsonl``),
:mod:`.results` (the table and summary); the batches and executors are the campaign engine's
(:mod:`hylos_sim.campaign`). The runs themselves are the run path's
(:func:`hylos_sim.run.run_batch`), handed in from above.
"""

from __future__ import annotations

from concurrent.futures import Executor
from pathlib import Path
from typing import Callable

from ..campaign import ExecutorLost, Run, RunRecord, execute, run_id
from ..files import lock_folder, unlock_folder
from . import journal
from .journal import sweep_identity
from .results import jsonable, preload_writer
from .spec import Sweep


class SweepRun:
    """Runs a sweep's points on an executor, appending each finished run to ``runs.jsonl``."""

    def __init__(self, sweep: Sweep, out_dir: Path, rrd: bool = False, retry_failed: bool = False):
        """``retry_failed``: runs that failed (raised, stopped) are done again on resume, as lost
        runs (a worker that died, a scheduler gone) always are."""
        self.sweep, self.out_dir, self.rrd, self.retry_failed = sweep, Path(out_dir), rrd, retry_failed
        self.log_path = self.out_dir / "runs.jsonl"
        self.identity = sweep_identity(sweep)
        self.redo: dict[str, int] = {}  # why finished rows are done again: "lost", "failed", "stale"
        self._status: tuple[list[dict], list[str], dict[str, RunRecord]] | None = None

    def status(self) -> tuple[list[dict], list[str], dict[str, RunRecord]]:
        """The sweep's points, their run ids and the finished records by run id (:meth:`done`),
        made once for the command and the run that follows (the journal read once, each point's
        id hashed once: a resume of 100k runs read and hashed them twice and six times)."""
        if self._status is None:
            points = self.sweep.points()
            self._status = (points, [run_id(p) for p in points], self.done())
        return self._status

    def done(self) -> dict[str, RunRecord]:
        """Runs already finished (an interrupted sweep's), by run id, read in one pass.

        A line that is not a run's row (not JSON, not UTF-8, a row without its keys, a run id
        that does not match its overrides) is skipped and listed in ``self.skipped`` as
        ``(line number, why)``. A row is not reused, and its run is done again (counted in
        ``self.redo``), when it was lost, when it failed and ``retry_failed`` is set, or when it is
        stale: made by another scenario as run, controller code or versions (:func:`sweep_identity`).
        """
        out, self.skipped = journal.read_rows(self.log_path)
        self.redo = {}
        for rid, row in list(out.items()):
            why = self._redo(row)
            if why:
                self.redo[why] = self.redo.get(why, 0) + 1
                del out[rid]
        return out

    def _redo(self, row: RunRecord) -> str:
        """Why a finished row is not reused ("" : it is)."""
        if row.is_lost():
            return "lost"
        if (row.identity or self.identity) != self.identity:  # none: a row from before identities, reused
            return "stale"
        if self.retry_failed and row.error:
            return "failed"
        return ""

    def runs(self, points: list[dict]) -> list[Run]:
        """The points as the campaign's runs (the sweep's scenario; --rrd: into ``<out>/rrd``)."""
        rrd_dir = str(self.out_dir / "rrd") if self.rrd else None
        # only the durations' ratios matter (the batches' order, the ETA): a sweep that does not vary
        # run.duration runs every point for as long, whatever the scenario says
        return [Run(str(self.sweep.scenario), p, self.seconds(p), rrd_dir) for p in points]

    @staticmethod
    def seconds(point: dict) -> float:
        """A point's simulated duration, as far as the plan and the ETA need it (its ratio to the others')."""
        return _seconds(point.get("run.duration", 1.0))

    def execute(self, executor: Executor | None, run_batch: Callable[[str, list[dict], str | None, int], list[RunRecord]],
                progress: Callable[[int, int, RunRecord], None] | None = None,
                batch: int | None = None, nthread: int | None = None) -> list[RunRecord]:
        """Run the points not yet done on the campaign engine: ``batch`` runs a batch at most
        (default: :func:`hylos_sim.campaign.plan` for this machine), ``nthread`` physics threads
        each. ``run_batch(scenario, points, rrd_dir, nthread)`` runs a batch in a worker and returns
        its records: the run path's :func:`hylos_sim.run.run_batch`, handed in from above (a
        module-level function: the executor pickles it by name). ``executor`` None: a local pool,
        opened and closed here. The output folder is locked meanwhile
        (:func:`hylos_sim.files.lock_folder`)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        locked = lock_folder(self.out_dir)  # two sweeps into one folder ran every run twice
        try:
            return self._execute(executor, run_batch, progress, batch, nthread)
        finally:
            if locked:  # taken here (the command takes it for the whole sweep)
                unlock_folder(self.out_dir)

    def _execute(self, executor, run_batch, progress, batch, nthread) -> list[RunRecord]:
        points, ids, finished = self.status()
        self._status = None  # another execute reads the journal again
        todo = [p for p, rid in zip(points, ids) if rid not in finished]
        if self.rrd:
            (self.out_dir / "rrd").mkdir(exist_ok=True)
        rows = dict(finished)
        journal.repair(self.log_path)
        k = 0
        with self.log_path.open("a") as log:
            def keep(_i: int, row: RunRecord) -> None:
                nonlocal k
                k += 1
                row.identity = self.identity
                journal.append(log, row, default=jsonable)
                rows[row.run_id] = row
                if progress:
                    progress(len(finished) + k, len(points), row)

            try:
                execute(self.runs(todo), run_batch, executor=executor, batch=batch, nthread=nthread,
                        on_record=keep, preload=preload_writer)
            except ExecutorLost as exc:  # the finished rows are kept: a resume does the rest
                done = sum(1 for rid in ids if rid in rows)
                raise ExecutorLost(f"{exc}; {done} of {len(ids)} runs finished, kept in {self.log_path}: "
                                   "run the sweep again to do the rest") from None
        return [rows[rid] for rid in ids if rid in rows]


def _seconds(v) -> float:
    try:
        return max(float(v), 1e-3)
    except (TypeError, ValueError):  # a bad value is the run's to report
        return 1.0
