"""A whole check for a Python caller (:func:`run_check`), as ``hylos-sim check`` runs it: the
scenarios over their seeds on the campaign engine, judged by their gates, compared with a
baseline, the failing and worst runs recorded again, the reports written.

    from hylos_sim.run import run_batch
    from hylos_sim.gating import CheckOptions, run_check

    result = run_check(CheckOptions(("flat_line",), seeds=4, record=False), run_batch)
    print(result.status, [g.message() for c in result.checks for g in c.gates if not g.passed])

The runner is handed in (the run path's :func:`hylos_sim.run.run_batch`): gating imports nothing
of the composition layer above it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..campaign.engine import Runner
from ..errors import EXIT_BOUNDS, EXIT_OK, EXIT_STOPPED, HylosError
from .check import ScenarioCheck, baseline_notes, prepare, read_baseline, record_again, run_all, summary, to_record
from .reports import json_report, junit_xml, markdown, regressions

STATUS = {EXIT_OK: "passed", EXIT_BOUNDS: "failed", EXIT_STOPPED: "a run stopped"}


@dataclass(frozen=True)
class CheckOptions:
    """What ``hylos-sim check`` takes: scenario names, files or folders (none: every shipped one),
    the ``tags`` to keep (``--tag``), seeds a scenario (default: its ``bounds.seeds.count``), ``--set`` overrides as ``KEY=VALUE``,
    a baseline to compare with or to save, the report files (``-``: standard output, one of them
    at most), ``workers`` local processes or a Dask scheduler's ``address``, the recordings'
    folder (``record`` False: none) and ``progress`` (the progress line on standard error)."""

    scenarios: tuple[str, ...] = ()
    tags: tuple[str, ...] = ()  # only the scenarios carrying any of them (none: all named)
    seeds: int | None = None
    sets: tuple[str, ...] = ()
    baseline: str | None = None
    save_baseline: str | None = None
    junit: str | None = None
    markdown: str | None = None
    json: str | None = None
    workers: int | None = None
    address: str | None = None
    out: str = "check-results"
    record: bool = True
    progress: bool = False

    def outputs(self) -> list[tuple[str, str | None]]:
        return [("--junit", self.junit), ("--markdown", self.markdown), ("--json", self.json),
                ("--save-baseline", self.save_baseline)]


@dataclass
class CheckResult:
    """A finished check: each scenario judged (:class:`.check.ScenarioCheck`: its records, gates,
    baseline comparison, recordings), the exit code (0 every gate held, 1 a gate broken or a
    regression, 3 a run stopped), the notes and the time it took."""

    checks: list[ScenarioCheck]
    code: int
    seconds: float
    notes: list[str] = field(default_factory=list)
    versions: dict = field(default_factory=dict)
    baseline: dict | None = None

    @property
    def status(self) -> str:
        return STATUS[self.code]

    @property
    def passed(self) -> bool:
        return self.code == EXIT_OK

    @property
    def total(self) -> int:
        return sum(len(c.seeds) for c in self.checks)


def preflight(options: CheckOptions) -> None:
    """The options refused in one line before anything runs: seeds, workers, the report files."""
    from ..campaign.batches import check_workers
    from ..files import check_output

    if options.seeds is not None and not 1 <= options.seeds <= 10_000:
        raise HylosError(f"--seeds {options.seeds}: must be between 1 and 10000")
    if options.workers is not None:
        check_workers(options.workers)
    for flag, path in options.outputs():
        if path and path != "-":
            check_output(path, flag)
    if [p for _, p in options.outputs()].count("-") > 1:
        raise HylosError("only one of --junit, --markdown, --json, --save-baseline can be - (standard output)")


def load(options: CheckOptions) -> tuple[list[ScenarioCheck], dict | None]:
    """The scenarios, loaded with the overrides, and the baseline (bad input: one line, nothing run)."""
    from ..config import parse_override

    overrides = dict(parse_override(s) for s in options.sets)
    base = read_baseline(Path(options.baseline)) if options.baseline else None
    checks = prepare(list(options.scenarios), options.seeds, overrides, list(options.sets), tags=list(options.tags) or None)
    out_dir = Path(options.out)
    if options.record and out_dir.exists() and not out_dir.is_dir():
        raise HylosError(f"--out {out_dir}: is a file, not a folder for the recordings")
    return checks, base


def run_check(options: CheckOptions, runner: Runner, notify: Callable[[str], None] | None = None) -> CheckResult:
    """The whole check, its report files written; ``notify(line)``: the banner the command prints
    on standard error. Ctrl-C: KeyboardInterrupt, the workers stopped."""
    from ..version import versions

    preflight(options)
    checks, base = load(options)
    total = sum(len(c.seeds) for c in checks)
    if notify is not None:
        notify(f"hylos-sim check: {len(checks)} scenario(s) ({', '.join(c.name for c in checks)}), {total} run(s)"
               + (f", --set {' '.join(options.sets)}" if options.sets else ""))
    start = time.perf_counter()
    run_all(checks, runner, workers=options.workers, address=options.address, progress=options.progress)
    if base is not None:
        from .baseline import compare

        cmp = compare([summary(c) for c in checks], base)
        for c in checks:
            c.baseline = cmp.get(c.name)
    if options.record:  # on this machine, with --address too: the recordings are to land here
        record_again(to_record(checks), Path(options.out), runner, options.workers)
    stopped = any(c.stopped() for c in checks)
    broken = any(not g.passed for c in checks for g in c.gates) or any(regressions(c) for c in checks)
    result = CheckResult(checks, EXIT_STOPPED if stopped else EXIT_BOUNDS if broken else EXIT_OK,
                         time.perf_counter() - start, versions=versions(), baseline=base)
    result.notes = baseline_notes(checks, base, result.versions) if base is not None else []
    result.notes += [f"{c.name}: seed {k}'s recording was not made ({why})" for c in checks for k, why in c.record_errors.items()]
    write_reports(options, result)
    return result


def write_reports(options: CheckOptions, result: CheckResult) -> None:
    """The report files asked for: JUnit XML, markdown, JSON, the baseline to save."""
    from ..files import write_json, write_text

    checks, seconds = result.checks, result.seconds
    if options.junit:
        write_text(options.junit, junit_xml(checks, seconds).decode() + "\n", "--junit")
    if options.markdown:
        write_text(options.markdown, markdown(checks, result.status, seconds), "--markdown")
    if options.json:
        base_versions = result.baseline.get("versions") if result.baseline else None
        write_json(options.json, json_report(checks, result.status, result.code, seconds, result.versions, base_versions))
    if options.save_baseline:
        from ..sim.metrics import finite_or_none
        from .baseline import baseline_data

        write_json(options.save_baseline, finite_or_none(baseline_data([summary(c) for c in checks], result.versions)),
                   "--save-baseline")
