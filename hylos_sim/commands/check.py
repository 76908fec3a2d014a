"""``hylos-sim check``: scenarios over seeds, judged by their gates, for CI (docs/gates.md, docs/ci.md).

Exit codes: 0 every gate held (and no regression), 1 a gate broken or a regression, 2 bad input,
3 a run stopped (NaN, instability, tipover, a controller that raised), 130 / 143 interrupted.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import HylosError
from ..gating.check import baseline_notes, prepare, read_baseline, record_again, run_all, summary, to_record
from ..gating.reports import format_table, json_report, junit_xml, markdown, recording_line, regressions, table_rows


def command(args) -> int:
    """``hylos-sim check``: the CLI's entry (cli.py parses the arguments)."""
    from ..config import parse_override
    from ..files import check_output, write_json, write_text
    from ..sweep import batches
    from ..version import versions

    overrides = dict(parse_override(s) for s in args.set or [])
    if args.seeds is not None and not 1 <= args.seeds <= 10_000:
        raise HylosError(f"--seeds {args.seeds}: must be between 1 and 10000")
    if args.workers is not None:
        batches.check_workers(args.workers)
    outputs = [("--junit", args.junit), ("--markdown", args.markdown), ("--json", args.json), ("--save-baseline", args.save_baseline)]
    for flag, path in outputs:
        if path and path != "-":
            check_output(path, flag)
    if [p for _, p in outputs].count("-") > 1:
        raise HylosError("only one of --junit, --markdown, --json, --save-baseline can be - (standard output)")
    base = read_baseline(Path(args.baseline)) if args.baseline else None
    checks = prepare(args.scenarios, args.seeds, overrides, args.set or [], tags=args.tag)
    out_dir = Path(args.out)
    if not args.no_rrd and out_dir.exists() and not out_dir.is_dir():
        raise HylosError(f"--out {out_dir}: is a file, not a folder for the recordings")
    report = sys.stderr if "-" in [p for _, p in outputs] else sys.stdout
    total = sum(len(c.seeds) for c in checks)
    if not args.quiet:
        names = ", ".join(c.name for c in checks)
        print(f"hylos-sim check: {len(checks)} scenario(s) ({names}), {total} run(s)"
              + (f", --set {' '.join(args.set)}" if args.set else ""), file=sys.stderr)
    start = time.perf_counter()
    progress = None if args.quiet else _progress(start, total)
    try:
        run_all(checks, workers=args.workers, progress=progress)
    finally:
        if progress is not None:
            progress.close()
    if base is not None:
        from ..gating.baseline import compare

        cmp = compare([summary(c) for c in checks], base)
        for c in checks:
            c.baseline = cmp.get(c.name)
    if not args.no_rrd:
        record_again(to_record(checks), out_dir, args.workers)
    seconds = time.perf_counter() - start
    stopped = any(c.stopped() for c in checks)
    broken = any(not g.passed for c in checks for g in c.gates) or any(regressions(c) for c in checks)
    code = 3 if stopped else 1 if broken else 0
    status = {0: "passed", 1: "failed", 3: "a run stopped"}[code]
    print(format_table(table_rows(checks), stream=report), file=report)
    v = versions()
    notes = baseline_notes(checks, base, v) if base is not None else []
    notes += [f"{c.name}: seed {k}'s recording was not made ({why})" for c in checks for k, why in c.record_errors.items()]
    for line in notes:
        print(f"note: {line}", file=report)
    fails = [(c, g) for c in checks for g in c.gates if not g.passed]
    for c, g in fails:
        print(f"FAIL {c.name}: {g.message()}\n  reproduce: {c.reproduce(g.worst_seed)}" + recording_line(c, g.worst_seed).replace("\n", "\n  "), file=report)
    for c in checks:
        for m, r in regressions(c):
            print(f"WORSE {c.name}: {m} {r['median_difference']:+.4g} median over {r['n']} paired seeds "
                  f"(Wilcoxon p {r['p_value']:.2g}, Holm {r['p_holm']:.2g})", file=report)
    n_gates = sum(len(c.gates) for c in checks)
    print(f"hylos-sim check: {status}: {n_gates - len(fails)} of {n_gates} gates held over {total} run(s) "
          f"of {len(checks)} scenario(s) in {seconds:.1f} s", file=report)
    if args.junit:
        write_text(args.junit, junit_xml(checks, seconds).decode() + "\n", "--junit")
    if args.markdown:
        write_text(args.markdown, markdown(checks, status, seconds), "--markdown")
    if args.json:
        write_json(args.json, json_report(checks, status, code, seconds, v, base.get("versions") if base else None))
    if args.save_baseline:
        from ..sim.metrics import finite_or_none
        from ..gating.baseline import baseline_data

        write_json(args.save_baseline, finite_or_none(baseline_data([summary(c) for c in checks], v)), "--save-baseline")
    return code


def _progress(start: float, total: int):
    """The check's progress (:class:`hylos_sim.term.Progress`): runs done, the time so far."""
    from ..term import Progress

    bar = Progress(total, "runs")

    def show(done: int, total: int) -> None:
        elapsed = time.perf_counter() - start
        eta = elapsed / max(done, 1) * (total - done)
        bar.update(done, f"{done}/{total} runs, {elapsed:.0f} s, ETA {eta:.0f} s")

    show.close = bar.close
    return show
