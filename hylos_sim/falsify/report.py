"""A falsification's outputs: the ranked table (printed and ``results.md``), ``results.json``, each
counterexample as a standalone scenario file with the command that repeats it, and the plot of the
best robustness against the simulations.

A counterexample's file (``counterexamples/cx-01.toml``) is its base scenario (``base`` = the
scenario's absolute path) with the counterexample's overrides, the seed of its worst fresh run and,
where the problem states its own requirements, those thresholds as numbers in ``[bounds]``:
``hylos-sim run FILE --check`` runs that seed and breaks a bound (exit 1; 3 where the run stops).
"""

from __future__ import annotations

import math
import shlex
from pathlib import Path
from typing import Any

from ..config import apply_overrides, dumps_toml
from ..term import table
from .search import Candidate, SearchResult, overrides_text


def number(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)


def counterexample_data(c: Candidate, scenario: Path, problem_bounds: bool, seed_point: dict) -> dict:
    """The standalone scenario of a counterexample at its worst fresh seed."""
    data: dict[str, Any] = {"base": str(Path(scenario).resolve())}
    data = apply_overrides(data, seed_point, "counterexample")
    if problem_bounds:
        bounds = data.setdefault("bounds", {})
        for kind, table_ in (("max", c.bmax), ("min", c.bmin)):
            if table_:
                bounds[kind] = {**bounds.get(kind, {}), **{k: float(v) for k, v in table_.items()}}
    return data


def repeat_command(path: Path) -> str:
    return f"hylos-sim run {shlex.quote(str(path))} --check"


def entry(c: Candidate, file: Path | None) -> dict:
    """A counterexample (or an unconfirmed candidate) in results.json."""
    fresh, search = c.fresh, c.search
    out = {"overrides": c.overrides, "robustness": number(fresh.robustness), "seeds_failed": fresh.failed,
           "seeds_run": len(fresh.seeds), "seeds": fresh.seeds, "worst_seed": fresh.worst_seed,
           "worst_bound": fresh.worst_bound, "search_robustness": number(search.robustness),
           "search_seeds_failed": search.failed, "search_seeds_run": len(search.seeds),
           "generation": c.generation, "found_at": c.at,
           "bounds": {"max": c.bmax, "min": c.bmin},
           "scenario_file": str(file) if file else None,
           "command": repeat_command(file) if file else None}
    return out


def ranked_rows(result: SearchResult, files: dict[int, Path]) -> list[list[str]]:
    """The counterexamples written out (those with a file), worst first."""
    rows = []
    for rank, c in enumerate([c for c in result.counterexamples if id(c) in files], 1):
        rows.append([str(rank), f"{c.fresh.robustness:+.3f}", f"{c.search.robustness:+.3f}",
                     f"{c.fresh.failed}/{len(c.fresh.seeds)}", f"{c.search.failed}/{len(c.search.seeds)}",
                     c.fresh.worst_bound, overrides_text(c.overrides), str(files.get(id(c), ""))])
    return rows


COLUMNS = [("rank", "right"), ("robustness (fresh)", "right"), ("robustness (search)", "right"),
           ("fresh seeds broken", "right"), ("search seeds broken", "right"), ("worst bound", "left"),
           ("overrides", "left"), ("scenario file", "left")]


def format_table(result: SearchResult, files: dict[int, Path], stream=None) -> str:
    rows = ranked_rows(result, files)
    if not rows:
        return "no counterexample"
    return table(COLUMNS, rows, stream=stream)


def markdown(result: SearchResult, files: dict[int, Path], head: dict) -> str:
    lines = [f"# hylos-sim falsify: {head['problem']}", "",
             f"{head['status']}: {len(result.counterexamples)} counterexample(s) in {result.simulations} simulations "
             f"({result.confirmations} more on fresh seeds), {head['optimiser']} seed {head['seed']}, "
             f"{head['seeds']} seeds a candidate at the {head['quantile']:g} quantile; stopped by {result.stop_reason}.", "",
             f"Space: {head['space']}", ""]
    first = result.first_counterexample_at
    lines.append(f"First counterexample after {first} simulations." if first is not None else "No counterexample.")
    rows = ranked_rows(result, files)
    if rows:
        lines += ["", "| " + " | ".join(c for c, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines += ["", "Repeat one: `hylos-sim run FILE --check` (exit 1: a bound broken)."]
    if result.unconfirmed:
        lines += ["", f"{len(result.unconfirmed)} candidate(s) broke on their search seeds but not on fresh ones "
                  "(not counterexamples):"]
        lines += [f"- {overrides_text(c.overrides)}: search {c.search.robustness:+.3f} "
                  f"({c.search.failed}/{len(c.search.seeds)}), fresh {c.fresh.robustness:+.3f} "
                  f"({c.fresh.failed}/{len(c.fresh.seeds)})" for c in result.unconfirmed]
    return "\n".join(lines) + "\n"


def plot_history(result: SearchResult, path: Path, title: str) -> None:
    """Each candidate's robustness (a dot at the simulations through it) and the best so far (a
    step line), on a symmetric log scale (linear within +-0.5: a stopped run's -1000 fits too)."""
    from ..files import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.scatter([c.at for c in result.candidates], [c.robustness for c in result.candidates], s=10, color="0.6",
               label="a candidate (the quantile over its seeds)")
    ax.step([a for a, _ in result.history], [b for _, b in result.history], where="post", label="the best so far")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=0.5)
    ax.set_xlabel("simulations")
    ax.set_ylabel("robustness (< 0: broken)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_counterexample(c: Candidate, rank: int, folder: Path, scenario: Path, problem_bounds: bool,
                         seed_point: dict) -> Path:
    from ..files import write_text

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"cx-{rank:02d}.toml"
    data = counterexample_data(c, scenario, problem_bounds, seed_point)
    note = (f"# a counterexample of hylos-sim falsify: robustness {c.fresh.robustness:+.4g} at the quantile over "
            f"fresh seeds {c.fresh.seeds} ({c.fresh.failed} of {len(c.fresh.seeds)} broke); this file runs the worst, "
            f"seed {c.fresh.worst_seed} ({c.fresh.worst_bound})\n# repeat: {repeat_command(path)}\n")
    write_text(path, note + dumps_toml(data) + "\n", "counterexample")
    return path
