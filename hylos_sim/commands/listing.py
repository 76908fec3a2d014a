"""``hylos-sim list``: the shipped scenarios, terrains and sweeps, or the metrics."""

from __future__ import annotations

from pathlib import Path

from ..config import read_toml
from ..errors import ConfigError


def _describe(path: Path) -> str:
    try:
        data = read_toml(path)
    except ConfigError as exc:
        return f"(unreadable: {exc.message})"
    if not isinstance(data, dict):
        return ""
    return data.get("description") or data.get("terrain", {}).get("description") or data.get("sweep", {}).get("description", "")


def command(args) -> int:
    from ..data import SCENARIO_DIR, SWEEP_DIR, TERRAIN_DIR
    from ..sim.metrics import METRICS

    if args.metrics:
        from ..term import table

        # of: a broken bound is located at a time (tick), or is a figure of the whole run (run)
        print(table([("metric", "left"), ("unit", "left"), ("better", "left"), ("of", "left"), ("what it is", "left")],
                    [(name, m.unit, m.better or "-", "tick" if m.per_tick else "run", m.doc) for name, m in METRICS.items()]))
        return 0
    for title, folder in (("scenarios", SCENARIO_DIR), ("terrains", TERRAIN_DIR), ("sweeps", SWEEP_DIR)):
        print(f"{title} ({folder}):")
        for p in sorted(folder.glob("*.toml")):
            print(f"  {p.stem:<18} {_describe(p)}")
    return 0
