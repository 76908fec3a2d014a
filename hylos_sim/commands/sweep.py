"""``hylos-sim sweep``: a sweep file's points in lock-step batches, one results table (docs/sweeps.md)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import EXIT_BOUNDS, EXIT_OK, HylosError
from .outputs import check_distinct, check_plot, probe


REDO = {"lost": "lost (a worker or the scheduler died)", "failed": "failed (--retry-failed)",
        "stale": "stale (made by another scenario, controller code or versions)"}


def command(args) -> int:
    from .. import sweep as sw

    from ..data import sweep_path
    from ..files import check_output

    from ..sweep.batches import check_options

    check_options(args.workers, args.batch)
    spec = sw.load_sweep(sweep_path(args.sweep))
    out = Path(args.out or Path("results") / spec.name)
    if out.exists() and not out.is_dir():
        raise HylosError(f"--out {out}: is a file, not a folder")
    if args.address:
        probe(args.address, "--address", 8786)
    if args.plot:
        check_plot(args.plot)  # before the first run, not after the last
    check_output(out / "runs.jsonl", "--out", create_parent=True, devices=False)  # it creates the folder
    from ..files import lock_folder

    lock_folder(out)  # before anything in it is read or removed: one sweep a folder
    # the results' files, checked now rather than after the runs
    check_output(out / "results.parquet", "--out")
    if args.csv:
        check_output(out / "results.csv", "--csv")
    from ..scenario import input_files, load_scenario

    check_distinct([("--plot", args.plot), ("--out", out / "runs.jsonl"), ("--out", out / "results.parquet"),
                     ("--csv", out / "results.csv" if args.csv else None)],
                    [("the sweep", spec.source), ("its scenario", spec.scenario), *input_files(load_scenario(spec.scenario, spec.fixed))])
    if args.rrd and (out / "rrd").exists() and not (out / "rrd").is_dir():
        raise HylosError(f"--rrd: {out / 'rrd'} is a file, not a folder for the recordings")
    if args.fresh and (out / "runs.jsonl").exists():
        (out / "runs.jsonl").unlink()
    runner = sw.SweepRun(spec, out, rrd=args.rrd, retry_failed=args.retry_failed)
    points, ids, finished = runner.status()  # one pass over runs.jsonl, kept for the run
    total = len(points)
    already = sum(1 for rid in ids if rid in finished)
    if runner.redo:
        print(f"hylos-sim: {runner.log_path}: finished runs done again: " + ", ".join(
            f"{n} {REDO[why]}" for why, n in sorted(runner.redo.items())), file=sys.stderr)
    if runner.skipped:
        n, why = runner.skipped[0]
        print(f"hylos-sim: warning: {runner.log_path}: skipped {len(runner.skipped)} line(s) that are not runs "
              f"(line {n}: {why}); those runs are done again", file=sys.stderr)
    from ..run import run_batch
    from ..sweep.batches import plan
    from ..sweep.executors import local_pool

    how = plan(total - already, workers=args.workers, batch=args.batch)
    where = args.address or f"this machine, {how.workers} worker process(es)"
    print(f"hylos-sim sweep {spec.name}: {total} runs of {spec.scenario.name} on {where}, in lock-step batches of up to "
          f"{how.batch}" + (f", {already} already done (resuming)" if already else ""), file=sys.stderr)
    executor, close = sw.remote_executor(args.address) if args.address else local_pool(how.workers)
    state = {"failed": 0, "start": time.perf_counter()}
    from ..term import Progress

    bar = None if args.quiet else Progress(total, "runs")

    def progress(done, n, row):
        state["failed"] += not row["passed"]
        if bar is not None:
            eta = (time.perf_counter() - state["start"]) / max(done - already, 1) * (n - done)
            bar.update(done, f"{done}/{n} runs, {state['failed']} not passing, ETA {eta:.0f} s")

    interrupted = False
    try:
        rows = runner.execute(executor, run_batch, progress, batch=how.batch, nthread=how.nthread)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the finished runs are in runs.jsonl already
        from ..signals import exit_code

        interrupted = True
        print(f"\nhylos-sim: sweep interrupted; finished runs are kept in {runner.log_path}: run it again to resume",
              file=sys.stderr)
        return exit_code(exc)
    finally:
        close(abort=interrupted)  # interrupted: the running batches are stopped, not waited for
        if bar is not None:
            bar.close()
    lost = sum(1 for r in rows if r.get("lost"))
    if lost:
        print(f"hylos-sim: warning: {lost} run(s) were lost (a worker or the scheduler died): run the sweep again "
              f"to do them", file=sys.stderr)
    written = sw.write_results(rows, out, csv=args.csv)
    print(sw.summarise(rows))
    if args.plot:
        sw.plot_summary(rows, Path(args.plot), spec)
        written.append(Path(args.plot))
    print("results: " + ", ".join(map(str, written)))
    return EXIT_BOUNDS if (args.check and not all(r["passed"] for r in rows)) else EXIT_OK
