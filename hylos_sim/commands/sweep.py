"""``hylos-sim sweep``: a sweep file's points in lock-step batches, one results table (docs/sweeps.md).

The sweep itself is :func:`hylos_sim.sweep.run_sweep`'s; this module turns the arguments into its
options, checks the outputs first (:mod:`.outputs`), prints and gives the exit code.
"""

from __future__ import annotations

import sys

from ..errors import EXIT_BOUNDS, EXIT_OK
from .outputs import check_distinct, check_plot, probe


def options(args):
    from ..sweep import SweepOptions

    return SweepOptions(args.sweep, out=args.out, address=args.address, workers=args.workers, batch=args.batch,
                        csv=args.csv, rrd=args.rrd, plot=args.plot, fresh=args.fresh,
                        retry_failed=args.retry_failed, progress=not args.quiet)


def command(args) -> int:
    import dataclasses

    from ..campaign.batches import check_options
    from ..run import run_batch
    from ..scenario import input_files, load_scenario
    from ..signals import exit_code
    from ..sweep import api

    opts = options(args)
    check_options(opts.workers, opts.batch)
    spec, out = api.load(opts)
    if opts.address:
        probe(opts.address, "--address", 8786)
    if opts.plot:
        check_plot(opts.plot)  # before the first run, not after the last
    api.preflight(opts, out)
    check_distinct([("--plot", opts.plot), ("--out", out / "runs.jsonl"), ("--out", out / "results.parquet"),
                    ("--csv", out / "results.csv" if opts.csv else None)],
                   [("the sweep", spec.source), ("its scenario", spec.scenario), *input_files(load_scenario(spec.scenario, spec.fixed))])
    try:
        result = api.run_sweep(dataclasses.replace(opts, sweep=spec, out=out), run_batch,
                               notify=lambda line: print(line, file=sys.stderr))
    except KeyboardInterrupt as exc:  # told already; the finished runs are kept
        return exit_code(exc)
    print(result.summary)
    print("results: " + ", ".join(map(str, result.written)))
    return EXIT_BOUNDS if (args.check and not result.passed) else EXIT_OK
