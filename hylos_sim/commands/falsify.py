"""``hylos-sim falsify``: search a scenario's keys for where its controller breaks its
requirements, judged over seeds (docs/falsify.md).

The search itself is :func:`hylos_sim.falsify.run_falsify`'s; this module turns the arguments into
its options, prints the ranked table and gives the exit code: 0 nothing falsified within the
budget, 1 falsified (a counterexample confirmed on fresh seeds), 2 bad input, 3 a run stopped.
"""

from __future__ import annotations

import sys

from .outputs import probe


def options(args):
    from ..falsify import FalsifyOptions

    return FalsifyOptions(args.target, vary=tuple(args.vary or ()), sets=tuple(args.set or ()),
                          bmax=tuple(args.max or ()), bmin=tuple(args.min or ()), optimiser=args.optimiser,
                          seed=args.seed, budget=args.budget, time=args.time, seeds=args.seeds,
                          quantile=args.quantile, population=args.population, confirm=args.confirm,
                          first=args.first, out=args.out, fresh=args.fresh, workers=args.workers,
                          address=args.address, record=args.record, top=args.top, plot=not args.no_plot, progress=not args.quiet)


def command(args) -> int:
    from ..falsify import run_falsify
    from ..falsify.report import format_table
    from ..run import run_batch
    from ..signals import exit_code

    opts = options(args)
    if opts.address:
        probe(opts.address, "--address", 8786)
    notify = None if args.quiet else (lambda line: print(line, file=sys.stderr))
    try:
        result = run_falsify(opts, run_batch, notify)
    except KeyboardInterrupt as exc:
        print("\nhylos-sim: falsify interrupted; the finished runs are kept in the output folder's runs.jsonl: "
              "run it again to resume", file=sys.stderr)
        return exit_code(exc)
    res = result.search
    print(format_table(res, result.files, stream=sys.stdout))
    for c in res.counterexamples[: opts.top]:
        print(f"repeat: hylos-sim run {result.files[id(c)]} --check")
    first = res.first_counterexample_at
    print(f"hylos-sim falsify: {result.status}: {len(res.counterexamples)} counterexample(s) in {res.simulations} "
          f"simulations (+{res.confirmations} on fresh seeds)" + (f", the first after {first}" if first else "")
          + f", {len(res.unconfirmed)} not confirmed on fresh seeds; stopped by {res.stop_reason}; results: "
          f"{result.out / 'results.md'}, {result.out / 'results.json'}")
    return result.code
