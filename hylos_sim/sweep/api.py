"""A whole sweep for a Python caller (:func:`run_sweep`), as ``hylos-sim sweep`` runs it: the
output folder locked, a resume of the runs already in ``runs.jsonl``, the executor (local worker
processes or a Dask scheduler), Ctrl-C, the lost runs, the results table and the plot.

    from hylos_sim.run import run_batch
    from hylos_sim.sweep import SweepOptions, run_sweep

    result = run_sweep(SweepOptions("noise_vs_speed", out="results/n"), run_batch)
    print(result.summary, result.passed)

The runner is handed in (the run path's :func:`hylos_sim.run.run_batch`): the sweep imports
nothing of the composition layer above it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..campaign import RunRecord, local_pool, plan, remote_executor
from ..campaign.batches import check_options
from ..campaign.engine import Runner, Ticker
from ..errors import HylosError
from .engine import SweepRun
from .spec import Sweep

REDO = {"lost": "lost (a worker or the scheduler died)", "failed": "failed (--retry-failed)",
        "stale": "stale (made by another scenario, controller code or versions)"}


@dataclass(frozen=True)
class SweepOptions:
    """What ``hylos-sim sweep`` takes: the sweep (a file, a shipped name, or one loaded already),
    the output folder (default ``results/<sweep name>``), a Dask scheduler's ``address`` (default:
    ``workers`` local processes), ``batch`` runs a batch at most, the results as CSV too, each
    run's recording (``rrd``), a ``plot`` file, ``fresh`` (forget finished runs), ``retry_failed``
    and ``progress`` (the progress line on standard error)."""

    sweep: str | Path | Sweep
    out: str | Path | None = None
    address: str | None = None
    workers: int | None = None
    batch: int | None = None
    csv: bool = False
    rrd: bool = False
    plot: str | Path | None = None
    fresh: bool = False
    retry_failed: bool = False
    progress: bool = False


@dataclass
class SweepResult:
    """A finished sweep: every run's record (in the sweep's order), the files written, how many
    runs were lost (a worker or the scheduler died: run the sweep again to do them), the summary."""

    rows: list[RunRecord]
    out: Path
    written: list[Path] = field(default_factory=list)
    lost: int = 0
    summary: str = ""
    already: int = 0  # runs found done in runs.jsonl (a resume)

    @property
    def passed(self) -> bool:
        """Every run kept its bounds (``hylos-sim sweep --check``)."""
        return all(r.passed for r in self.rows)


def load(options: SweepOptions) -> tuple[Sweep, Path]:
    """The sweep and its output folder; a one-line error for a sweep file that cannot be used."""
    from ..data import sweep_path
    from .spec import load_sweep

    spec = options.sweep if isinstance(options.sweep, Sweep) else load_sweep(sweep_path(str(options.sweep)))
    out = Path(options.out or Path("results") / spec.name)
    if out.exists() and not out.is_dir():
        raise HylosError(f"--out {out}: is a file, not a folder")
    return spec, out


def preflight(options: SweepOptions, out: Path) -> None:
    """The sweep's outputs refused now, not after the runs: the journal and results files, the
    recordings' folder, the plot's package."""
    from ..files import check_output, need_matplotlib

    check_options(options.workers, options.batch)
    check_output(out / "runs.jsonl", "--out", create_parent=True, devices=False)  # it creates the folder
    check_output(out / "results.parquet", "--out")
    if options.csv:
        check_output(out / "results.csv", "--csv")
    if options.plot:
        check_output(options.plot, "--plot")
        need_matplotlib(f"--plot {options.plot}")
    if options.rrd and (out / "rrd").exists() and not (out / "rrd").is_dir():
        raise HylosError(f"--rrd: {out / 'rrd'} is a file, not a folder for the recordings")


def run_sweep(options: SweepOptions, runner: Runner, notify: Callable[[str], None] | None = None) -> SweepResult:
    """The whole sweep; ``notify(line)``: what the command prints on standard error (the resume,
    the plan, an interruption, the lost runs). Ctrl-C: KeyboardInterrupt, the finished runs kept in
    runs.jsonl (run it again to resume)."""
    from ..files import lock_folder, unlock_folder

    say = notify or (lambda line: None)
    spec, out = load(options)
    preflight(options, out)
    locked = lock_folder(out)  # before anything in it is read or removed: one sweep a folder
    try:
        return _run(options, spec, out, runner, say)
    finally:
        if locked:
            unlock_folder(out)


def _run(options: SweepOptions, spec: Sweep, out: Path, runner: Runner, say) -> SweepResult:
    from .plots import plot_summary
    from .results import summarise, write_results

    if options.fresh and (out / "runs.jsonl").exists():
        (out / "runs.jsonl").unlink()
    sweep = SweepRun(spec, out, rrd=options.rrd, retry_failed=options.retry_failed)
    points, ids, finished = sweep.status()  # one pass over runs.jsonl, kept for the run
    already = sum(1 for rid in ids if rid in finished)
    _resume_notes(sweep, say)
    how = plan(len(points) - already, workers=options.workers, batch=options.batch)
    where = options.address or f"this machine, {how.workers} worker process(es)"
    say(f"hylos-sim sweep {spec.name}: {len(points)} runs of {spec.scenario.name} on {where}, in lock-step batches "
        f"of up to {how.batch}" + (f", {already} already done (resuming)" if already else ""))
    executor, close = remote_executor(options.address) if options.address else local_pool(how.workers)
    ticker = Ticker(sweep.runs([p for p, rid in zip(points, ids) if rid not in finished]), already, options.progress)
    interrupted = False
    try:
        rows = sweep.execute(executor, runner, lambda done, n, row: ticker.tick(sweep.seconds(row.overrides), row),
                             batch=how.batch, nthread=how.nthread)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the finished runs are in runs.jsonl already
        interrupted = True
        say(f"\nhylos-sim: sweep interrupted; finished runs are kept in {sweep.log_path}: run it again to resume")
        raise
    finally:
        close(abort=interrupted)  # interrupted: the running batches are stopped, not waited for
        ticker.close()
    result = SweepResult(rows, out, already=already, lost=sum(1 for r in rows if r.lost))
    if result.lost:
        say(f"hylos-sim: warning: {result.lost} run(s) were lost (a worker or the scheduler died): run the sweep "
            "again to do them")
    result.written = write_results(rows, out, csv=options.csv)
    result.summary = summarise(rows)
    if options.plot:
        plot_summary(rows, Path(options.plot), spec)
        result.written.append(Path(options.plot))
    return result


def _resume_notes(sweep: SweepRun, say) -> None:
    """The finished rows done again, and the journal's lines that are not runs."""
    if sweep.redo:
        say(f"hylos-sim: {sweep.log_path}: finished runs done again: " + ", ".join(
            f"{n} {REDO[why]}" for why, n in sorted(sweep.redo.items())))
    if sweep.skipped:
        n, why = sweep.skipped[0]
        say(f"hylos-sim: warning: {sweep.log_path}: skipped {len(sweep.skipped)} line(s) that are not runs "
            f"(line {n}: {why}); those runs are done again")

