"""``hylos-sim check``: scenarios over seeds, judged by their gates, for CI (docs/gates.md, docs/ci.md).

Every scenario named (default: every shipped one) runs over N seeds on the campaign engine
(:mod:`hylos_sim.campaign`: lock-step batches on local processes or a Dask scheduler), its per-run
bounds are applied to every seed and its seed gates to the distribution (:mod:`.gates`), and,
against a baseline, every metric is compared seed by seed (:mod:`.baseline`). The failing and the worst runs are run again with a recording
(the simulation is deterministic: the same run), for ``hylos-sim inspect``.

Exit codes: 0 every gate held (and no regression), 1 a gate broken or a regression, 2 bad input,
3 a run stopped (NaN, instability, tipover, a controller that raised), 130 / 143 interrupted.
"""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..campaign import Run, RunRecord
from ..campaign.engine import Runner
from ..errors import ConfigError, HylosError
from .gates import GateResult, judge, seed_overrides

BASELINE_LIMIT = 256 << 20  # bytes: a baseline file larger than this is refused (10 000 seeds of nine scenarios fit)


@dataclass
class ScenarioCheck:
    """One scenario of a check: what ran (its seeds and rows) and how it was judged."""

    label: str  # as the user named it (a shipped name, or a path): used in the reproduce command
    path: Path
    scenario: Any  # the Scenario, loaded with the check's overrides
    seeds: list[int]
    overrides: dict = field(default_factory=dict)  # the check's --set overrides
    sets: list[str] | None = None  # the --set words as the user gave them (for the reproduce command)
    rows: list[RunRecord] = field(default_factory=list)  # a run's record per seed, in seed order
    gates: list[GateResult] = field(default_factory=list)
    baseline: dict | None = None  # compare()'s entry for this scenario
    recordings: dict[int, str] = field(default_factory=dict)  # seed -> .rrd
    record_errors: dict[int, str] = field(default_factory=dict)  # seed -> why its recording was not made

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def metrics(self) -> list[dict]:
        return [r.metrics or {} for r in self.rows]

    def point(self, seed: int) -> dict:
        return {**self.overrides, **seed_overrides(self.scenario, seed)}

    def stopped(self) -> list[tuple[int, str]]:
        """(seed, why) of the runs that stopped early."""
        return [(k, r.error) for k, r in zip(self.seeds, self.rows) if r.error]

    def reproduce(self, seed: int) -> str:
        """The one command that runs seed ``seed`` again."""
        given = self.sets if self.sets is not None else [f"{k}={_toml(v)}" for k, v in self.overrides.items()]
        sets = given + [f"{k}={_toml(v)}" for k, v in seed_overrides(self.scenario, seed).items()]
        return "hylos-sim run " + shlex.quote(self.label) + "".join(f" --set {shlex.quote(s)}" for s in sets)

    def as_run(self) -> dict:
        return self.scenario.as_run()


def _toml(v: Any) -> str:
    from ..config import toml_value

    return toml_value(v)


def resolve(items: list[str], tags: list[str] | None = None) -> list[tuple[str, Path]]:
    """Scenario files from names, files and folders (a folder: its ``*.toml``); none: every shipped one.
    ``tags``: only those carrying any of them (the scenario's ``tags``); a tag none of them carries
    is an error (a misspelt tag would otherwise select nothing, or too little, and pass)."""
    from ..data import SCENARIO_DIR, scenario_path

    if not items:
        out = [(p.stem, p) for p in sorted(SCENARIO_DIR.glob("*.toml"))]
        return select_tagged(out, tags, "shipped") if tags else out
    out: list[tuple[str, Path]] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
            if not found:
                raise HylosError(f"{item}: a folder with no scenario (*.toml) in it")
            out += [(str(f), f) for f in found]
        else:
            out.append((item, Path(scenario_path(item))))
    seen: dict[str, str] = {}
    for label, path in out:
        key = str(path.resolve())
        if key in seen:
            raise HylosError(f"{label}: named twice (also as {seen[key]})")
        seen[key] = label
    return select_tagged(out, tags, "named") if tags else out


def select_tagged(found: list[tuple[str, Path]], tags: list[str], which: str = "named") -> list[tuple[str, Path]]:
    """The scenarios of ``found`` that carry any of ``tags``; HylosError naming a tag none carries."""
    from ..scenario import scenario_tags

    carried = {label: set(scenario_tags(path)) for label, path in found}
    have = set().union(*carried.values())
    for tag in tags:
        if tag not in have:
            raise HylosError(f"--tag {tag}: no {which} scenario carries it (their tags: {', '.join(sorted(have)) or 'none'})")
    return [(label, path) for label, path in found if carried[label] & set(tags)]


def prepare(items: list[str], seeds: int | None, overrides: dict, sets: list[str] | None = None,
            tags: list[str] | None = None) -> list[ScenarioCheck]:
    """Load every scenario with the overrides (bad input: one ConfigError line, before anything runs);
    ``sets``: the overrides as the user typed them, for the reproduce commands; ``tags``: only the
    scenarios carrying any of them (:func:`resolve`)."""
    from ..scenario import load_scenario

    checks = []
    for label, path in resolve(items, tags):
        sc = load_scenario(path, overrides)
        n = seeds if seeds is not None else (sc.bounds.seeds.count if sc.bounds.seeds is not None else 1)
        if not (sc.bounds.max or sc.bounds.min or sc.bounds.seeds):
            raise ConfigError(str(path), "bounds", "has no bounds to check: give [bounds.max], [bounds.min] or [bounds.seeds]")
        c = ScenarioCheck(label, path, sc, list(range(n)), dict(overrides), sets=list(sets) if sets is not None else None)
        load_scenario(path, c.point(c.seeds[-1]))  # the seeds differ only in a seed: the largest must make a scenario too
        checks.append(c)
    names: dict[str, str] = {}
    for c in checks:
        if c.name in names:
            raise HylosError(f"{c.label}: scenario name {c.name!r} is also {names[c.name]}'s (results are keyed by name)")
        names[c.name] = c.label
    return checks


def runs_of(checks: list[ScenarioCheck], rrd_dir=None) -> list[tuple[ScenarioCheck, int, Run]]:
    """Every seed of every scenario as the campaign's runs: (check, seed, run)."""
    return [(c, k, Run(str(c.path), c.point(k), float(c.scenario.run.duration), rrd_dir)) for c in checks for k in c.seeds]


def run_all(checks: list[ScenarioCheck], runner: Runner, workers: int | None = None, batch: int | None = None,
            address: str | None = None, progress: bool = False) -> None:
    """Every seed of every scenario on the campaign engine (:func:`hylos_sim.campaign.execute`:
    lock-step batches, longest first, on local worker processes or the Dask scheduler at
    ``address``), then each scenario judged. ``runner``: the run path's
    :func:`hylos_sim.run.run_batch`, handed in from above. A seed lost with a dead worker is run
    again alone, once; lost again, it is a stopped run."""
    from ..campaign import execute

    todo = runs_of(checks)
    records = execute([r for _, _, r in todo], runner, address=address, workers=workers, batch=batch, show=progress,
                      preload=preload_judgement)
    rows: dict[int, dict[int, RunRecord]] = {id(c): {} for c in checks}
    for (c, k, _), record in zip(todo, records):
        rows[id(c)][k] = record
    for c in checks:
        c.rows = [rows[id(c)][k] for k in c.seeds]
        c.gates = judge(c.scenario, c.seeds, c.metrics)


def preload_judgement() -> "threading.Thread":  # noqa: F821
    """Import what the judgement and the reports need once the runs are done (scipy.stats for the
    exceed gates' binomial test: 1.8 s of a check's serial tail on a 2-core machine, the package
    versions) on a background thread while the runs go on; the engine starts it once its workers
    are forked and joins it before it forks any other. A daemon: a check that stops early does
    not wait for it."""
    import threading

    def load() -> None:
        try:
            from ..version import versions

            versions()
            import scipy.stats  # noqa: F401
        except Exception:  # the judgement will say what is missing
            pass

    t = threading.Thread(target=load, name="hylos-sim judgement", daemon=True)
    t.start()
    return t


def to_record(checks: list[ScenarioCheck]) -> list[tuple[ScenarioCheck, int]]:
    """The runs to keep a recording of: each failing gate's worst seed and each stopped run, and
    per scenario its worst seed by the platform's tilt (the largest max pitch or roll error)."""
    out: list[tuple[ScenarioCheck, int]] = []
    for c in checks:
        want = [g.worst_seed for g in c.gates if not g.passed] + [k for k, _ in c.stopped()]
        tilts = [_tilt(m) for m in c.metrics]
        want.append(c.seeds[max(range(len(c.seeds)), key=tilts.__getitem__)])
        for k in dict.fromkeys(want):
            out.append((c, k))
    return out


def _tilt(m: dict) -> float:
    """A run's largest max pitch or roll error; no value counts as the largest."""
    vals = [v for v in (m.get("pitch_error_max_deg"), m.get("roll_error_max_deg")) if v is not None]
    return max(vals) if vals else math.inf


def record_again(runs: list[tuple[ScenarioCheck, int]], out_dir: Path, runner: Runner, workers: int | None = None,
                 address: str | None = None) -> None:
    """Run again, with a recording, the runs listed (``<out_dir>/<scenario>-seed<k>.rrd``), on the
    campaign engine with the runner handed in (a record's recording is written as
    ``<rrd_dir>/<run_id>.rrd``: a folder a scenario inside ``out_dir``, moved into place after).
    A recording is a courtesy: one not made is noted (``record_errors``), the check's results stand."""
    import os
    import shutil

    from ..campaign import execute
    from ..files import check_output

    if not runs:
        return
    targets = [(c, k, out_dir / f"{c.name}-seed{k}.rrd") for c, k in runs]
    for _, _, path in targets:
        check_output(path, "--out", create_parent=True)
    folders = {id(c): out_dir / f".recording-{c.name}" for c, _, _ in targets}
    todo = [Run(str(c.path), c.point(k), float(c.scenario.run.duration), str(folders[id(c)])) for c, k, _ in targets]
    for folder in folders.values():
        folder.mkdir(exist_ok=True)
    try:
        records = execute(todo, runner, address=address, workers=workers, batch=1)
        for (c, k, path), run, record in zip(targets, todo, records):
            made = Path(str(run.rrd_dir)) / f"{record.run_id}.rrd" if record is not None else None
            if made is not None and made.is_file() and record.output_error is None:
                os.replace(made, path)
                c.recordings[k] = str(path)
            else:
                c.record_errors[k] = (record.output_error or record.error if record is not None else None) or "not written"
    finally:
        for folder in folders.values():
            shutil.rmtree(folder, ignore_errors=True)


def summary(c: ScenarioCheck) -> dict:
    return {"name": c.name, "as_run": c.as_run(), "seeds": c.seeds, "metrics": c.metrics}


def read_baseline(path: Path) -> dict:
    from .baseline import load_baseline

    from ..files import read_regular

    try:
        text = read_regular(path, BASELINE_LIMIT).decode("utf-8")
    except FileNotFoundError:
        raise HylosError(f"--baseline {path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: not a regular file, or too large
        raise HylosError(f"--baseline {path}: cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise HylosError(f"--baseline {path}: not JSON ({exc})") from None
    except RecursionError:
        raise HylosError(f"--baseline {path}: nested too deep to be a baseline") from None
    return load_baseline(data, str(path))


def baseline_notes(checks: list[ScenarioCheck], base: dict, now: dict) -> list[str]:
    """What differs between this check and the baseline's, beyond the code: versions, scenarios, seeds."""
    notes = []
    diff = sorted(k for k in set(now) | set(base.get("versions", {})) if now.get(k) != base.get("versions", {}).get(k))
    if diff:
        notes.append("versions differ from the baseline's: " + ", ".join(
            f"{k} {base.get('versions', {}).get(k, '(none)')} -> {now.get(k, '(none)')}" for k in diff))
    for c in checks:
        b = c.baseline or {}
        if b.get("missing"):
            notes.append(f"{c.name}: not in the baseline (not compared)")
            continue
        if b.get("scenario_differs"):
            keys = b["scenario_differs"]
            notes.append(f"{c.name}: the scenario differs from the baseline's at {', '.join(keys[:6])}"
                         + (f" and {len(keys) - 6} more" if len(keys) > 6 else ""))
        if len(b.get("seeds", [])) < len(c.seeds):
            notes.append(f"{c.name}: {len(b.get('seeds', []))} of {len(c.seeds)} seeds are in the baseline (only those are compared)")
    from .baseline import seeds_needed

    compared = [c.baseline for c in checks if c.baseline and not c.baseline.get("missing")]
    m = sum(len(b["metrics"]) for b in compared)
    fewest = min((len(b["seeds"]) for b in compared), default=0)
    if compared and fewest < seeds_needed(m):
        notes.append(f"{fewest} paired seed(s) cannot show a change among {m} comparisons (Holm): "
                     f"give at least {seeds_needed(m)} seeds (--seeds) to detect a regression")
    return notes
