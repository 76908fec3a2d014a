"""Baselines: a check's per-seed metrics saved, and a later check compared with them seed by seed.

The comparison is paired (seed k against seed k). For each scenario and each metric that has a better
direction, the per-seed differences (this run minus the baseline, oriented so that positive is
worse) are summarised by their median and tested with the Wilcoxon signed-rank test
(``scipy.stats.wilcoxon``, two-sided). A change is called only when both hold:

- the difference is significant after Holm's correction over every (scenario, metric) pair compared
  in the check (a neutral change to a chaotic system moves many metrics a little; without the
  correction one comparison in twenty would be called a change by chance), at ``ALPHA``;
- the median paired difference is at least the metric's minimum effect: ``MIN_EFFECT_REL`` of the
  baseline's median magnitude, and never less than its unit's floor (``MIN_EFFECT_ABS``).

Otherwise the metric is the ``same``. The two-sided test's smallest p-value is 2 / 2^n for n paired
seeds, and after Holm over m comparisons the smallest must fall below ``ALPHA`` / m: so a check of m
comparisons needs n with 2 / 2^n < ALPHA / m (:func:`seeds_needed`: 11 seeds for one scenario's 32
metrics, 14 for the nine shipped scenarios); below 6 paired seeds nothing is called a change at all. Identical code gives
identical runs (the simulation is deterministic), every difference 0, and every metric ``same``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..config import scenario_differences
from ..errors import HylosError
from ..sim.metrics import METRICS

FORMAT = "hylos-sim baseline 1"
ALPHA = 0.05
MIN_EFFECT_REL = 0.05  # of the baseline's median |value|
MIN_EFFECT_ABS = {"deg": 0.02, "m": 0.002, "mm": 0.05, "s": 0.02, "m/s": 0.002, "N": 0.5, "N m": 0.5,
                  "J": 0.5, "J/m": 0.5, "": 0.005}
MIN_SEEDS = 6


def baseline_data(scenarios: list[dict], versions: dict) -> dict:
    """What ``--save-baseline`` writes: per scenario its name, the scenario as run, and per seed its
    metrics. ``scenarios``: dicts with ``name``, ``as_run``, ``seeds`` and ``metrics`` (a list, one
    dict per seed)."""
    return {"format": FORMAT, "versions": versions,
            "scenarios": {s["name"]: {"as_run": s["as_run"], "seeds": list(s["seeds"]),
                                      "metrics": [dict(m) for m in s["metrics"]]} for s in scenarios}}


def load_baseline(data: Any, source: str) -> dict:
    """Check a baseline file's shape (one-line HylosError naming the file and what is wrong)."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise HylosError(f"--baseline {source}: not a hylos-sim baseline (no \"format\": \"{FORMAT}\"; "
                         "write one with hylos-sim check --save-baseline)")
    scen = data.get("scenarios")
    if not isinstance(scen, dict):
        raise HylosError(f"--baseline {source}: scenarios: must be a table of scenarios")
    for name, s in scen.items():
        if not (isinstance(s, dict) and isinstance(s.get("seeds"), list) and isinstance(s.get("metrics"), list)
                and len(s["seeds"]) == len(s["metrics"]) and all(isinstance(m, dict) for m in s["metrics"])
                and all(isinstance(k, int) and not isinstance(k, bool) for k in s["seeds"])):
            raise HylosError(f"--baseline {source}: scenarios.{name}: needs seeds (integers) and metrics (a table per seed), as many of each")
    if not isinstance(data.get("versions", {}), dict):
        raise HylosError(f"--baseline {source}: versions: must be a table")
    return data


def seeds_needed(comparisons: int, alpha: float = ALPHA) -> int:
    """The fewest paired seeds with which a change can be called among ``comparisons`` (Holm):
    the smallest n with 2 / 2^n < alpha / comparisons."""
    return max(MIN_SEEDS, math.ceil(math.log2(2.0 * max(comparisons, 1) / alpha) + 1e-12))


def min_effect(metric: str, base_values: np.ndarray) -> float:
    """The smallest median paired difference that counts as a change of ``metric``."""
    finite = base_values[np.isfinite(base_values)]
    scale = float(np.median(np.abs(finite))) if finite.size else 0.0
    return max(MIN_EFFECT_REL * scale, MIN_EFFECT_ABS.get(METRICS[metric].unit, 0.0))


def _values(metrics: list[dict], metric: str) -> np.ndarray:
    return np.array([m.get(metric) if m.get(metric) is not None else np.nan for m in metrics], dtype=float)


def paired(current: dict, base: dict, metric: str) -> dict:
    """One metric of one scenario against the baseline, on the seeds both have: the median paired
    difference (current - baseline, in the metric's unit), its orientation, the raw p-value."""
    bi = {k: i for i, k in enumerate(base["seeds"])}
    ci = {k: i for i, k in enumerate(current["seeds"])}
    seeds = [k for k in current["seeds"] if k in bi]
    cur = _values([current["metrics"][ci[k]] for k in seeds], metric)
    old = _values([base["metrics"][bi[k]] for k in seeds], metric)
    both = np.isfinite(cur) & np.isfinite(old)
    d = cur[both] - old[both]
    sign = -1.0 if METRICS[metric].better == "higher" else 1.0
    med = float(np.median(d)) if d.size else math.nan
    worse = sign * med if d.size else 0.0  # the median difference oriented: positive is worse
    out = {"n": int(both.sum()), "seeds_missing": int(len(seeds) - both.sum()),
           "has_values": bool(np.isfinite(cur).any() or np.isfinite(old).any()),
           "median_difference": med, "median_worse": worse, "direction": int(np.sign(worse)),
           "min_effect": min_effect(metric, old), "p_value": 1.0}
    if np.any(d != 0.0):
        from scipy.stats import wilcoxon

        res = wilcoxon(sign * d, zero_method="wilcox", alternative="two-sided")
        out["p_value"] = float(res.pvalue) if np.isfinite(res.pvalue) else 1.0
    return out


def holm(pvalues: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the order given."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    adj = [1.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adj[i] = running
    return adj


def compare(current: list[dict], baseline: dict) -> dict[str, dict]:
    """Every scenario of ``current`` (as for :func:`baseline_data`) against ``baseline``: per
    scenario, ``scenario_differs`` (keys whose values differ from the baseline's as-run scenario),
    ``missing`` (no such scenario in the baseline) and per metric a dict with ``change`` ("better",
    "same" or "worse"), ``median_difference``, ``p_value`` (raw), ``p_holm`` and ``min_effect``."""
    out: dict[str, dict] = {}
    tests: list[tuple[str, str]] = []
    for cur in current:
        name = cur["name"]
        base = baseline["scenarios"].get(name)
        if base is None:
            out[name] = {"missing": True, "metrics": {}}
            continue
        base_seeds = set(base["seeds"])
        diffs = scenario_differences(_without_seed(base.get("as_run", {})), _without_seed(cur["as_run"]))
        entry = {"missing": False, "scenario_differs": [d["key"] for d in diffs],
                 "seeds": [k for k in cur["seeds"] if k in base_seeds], "metrics": {}}
        for metric, info in METRICS.items():
            if info.better is None:
                continue
            r = paired(cur, base, metric)
            if not r["has_values"]:  # no value on either side (a metric of another plant): nothing to compare
                continue
            entry["metrics"][metric] = r
            tests.append((name, metric))
        out[name] = entry
    adjusted = holm([out[s]["metrics"][m]["p_value"] for s, m in tests])
    for (s, m), p in zip(tests, adjusted):
        r = out[s]["metrics"][m]
        r["p_holm"] = p
        big = abs(r["median_worse"]) >= r["min_effect"] and r["n"] >= MIN_SEEDS
        r["change"] = ("worse" if r["direction"] > 0 else "better") if (p < ALPHA and big and r["direction"]) else "same"
    return out


def _without_seed(as_run: dict) -> dict:
    """The as-run scenario without the keys that a check varies per seed."""
    import copy

    d = copy.deepcopy(as_run) if isinstance(as_run, dict) else {}
    for table in ("run", "terrain"):
        if isinstance(d.get(table), dict):
            d[table].pop("seed", None)
    return d
