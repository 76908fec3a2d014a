"""``hylos-sim``: run scenarios, list what there is. A thin layer over the library.

Exit codes: 0 done; 1 ``--check`` found broken bounds; 2 bad input (one line, no traceback);
3 the simulation stopped (NaN, instability, tipover; what was recorded is kept); 130 Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from .config import parse_override, read_toml
from .errors import ConfigError, HylosError, SimulationError
from .metrics import METRICS, check_bounds, compute_series

PROGRESS_EVERY = 2.0  # s of wall time between progress lines


def _overrides(items: list[str]) -> dict:
    return dict(parse_override(s) for s in items or [])


def _write_json(path: Path, data: dict) -> None:
    """Write atomically: a results file is never left half-written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def format_metrics(metrics: dict[str, float], failures=()) -> str:
    broken = {f.name: f for f in failures}
    width = max(len(k) for k in metrics)
    rows = []
    for name, value in metrics.items():
        unit = METRICS.get(name, ("", ""))[0]
        mark = f"  BROKEN: {broken[name]}" if name in broken else ""
        rows.append(f"  {name:<{width}}  {value:>11.4f} {unit}{mark}")
    return "\n".join(rows)


def _progress(sim, state: dict) -> None:
    now = time.perf_counter()
    if now - state["last"] < PROGRESS_EVERY:
        return
    state["last"] = now
    total = sim.scenario.run.duration
    rtf = sim.time / max(now - state["start"], 1e-9)
    print(f"  t = {sim.time:6.1f} / {total:.1f} s  ({100 * sim.time / total:3.0f} %, {rtf:.0f}x real time)", file=sys.stderr, flush=True)


def cmd_run(args) -> int:
    from .recording import Recorder
    from .simulation import Simulation

    overrides = _overrides(args.set)
    sim = Simulation.from_file(args.scenario, overrides)
    sc = sim.scenario
    rrd = None if args.no_rrd else Path(args.rrd or f"{sc.name}.rrd")
    if args.json:
        json_path = Path(args.json)
        if json_path.is_dir():
            raise ConfigError("--json", str(json_path), "is a directory")
    recorder = Recorder(sc, rrd, spawn=args.spawn, connect=args.connect) if (rrd or args.spawn or args.connect) else None
    print(f"hylos-sim: {sc.name}: {sc.run.duration:g} s on terrain '{sc.terrain.name or sc.terrain.kind}', "
          f"posture control {'on' if sc.controller.posture else 'off'}", file=sys.stderr)
    state = {"start": time.perf_counter(), "last": time.perf_counter()}
    error, code = None, 0
    ticks_per_flush = max(1, int(sc.run.control_rate))
    try:
        while sim.step_control():
            if recorder is not None and sim.tick % ticks_per_flush == 0:
                recorder.update(sim)
            if not args.quiet:
                _progress(sim, state)
    except SimulationError as exc:
        error, code = exc, exc.exit_code
    except KeyboardInterrupt:
        error, code = "interrupted", 130
    wall = time.perf_counter() - state["start"]
    if recorder is not None:
        recorder.update(sim)
        written = recorder.close()
    else:
        written = None
    metrics, series = compute_series(sim)
    b = sc.bounds
    failures = check_bounds(metrics, series, b.max, b.min)
    print(f"\n{sc.name}: {metrics['sim_time_s']:.1f} s simulated in {wall:.1f} s ({metrics['sim_time_s'] / max(wall, 1e-9):.0f}x real time)")
    print(format_metrics(metrics, failures))
    if failures:
        print(f"{len(failures)} bound(s) broken: " + "; ".join(map(str, failures)))
    if written:
        print(f"recording: {written}")
    if args.json:
        _write_json(Path(args.json), {"scenario": sc.name,
                                      "metrics": {k: (v if math.isfinite(v) else None) for k, v in metrics.items()},
                                      "bounds_broken": [str(f) for f in failures],
                                      "error": None if error is None else str(error)})
    if error is not None:
        print(f"hylos-sim: {error}", file=sys.stderr)
        return code
    return 1 if (args.check and failures) else 0


def _describe(path: Path) -> str:
    try:
        data = read_toml(path)
    except ConfigError as exc:
        return f"(unreadable: {exc.message})"
    return data.get("description", data.get("terrain", {}).get("description", "")) if isinstance(data, dict) else ""


def cmd_list(args) -> int:
    from .scenario import SCENARIO_DIR, TERRAIN_DIR

    if args.metrics:
        for name, (unit, doc) in METRICS.items():
            print(f"  {name:<24} {unit:<5} {doc}")
        return 0
    for title, folder in (("scenarios", SCENARIO_DIR), ("terrains", TERRAIN_DIR)):
        print(f"{title} ({folder}):")
        for p in sorted(folder.glob("*.toml")):
            print(f"  {p.stem:<18} {_describe(p)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hylos-sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario, print its metrics, write a recording")
    run.add_argument("scenario", help="scenario TOML file")
    run.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key (TOML value syntax); repeatable")
    out = run.add_mutually_exclusive_group()
    out.add_argument("--rrd", metavar="PATH", help="recording to write (default: <scenario>.rrd)")
    out.add_argument("--no-rrd", action="store_true", help="write no recording")
    run.add_argument("--spawn", action="store_true", help="stream to a newly spawned Rerun viewer")
    run.add_argument("--connect", metavar="URL", help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    run.add_argument("--json", metavar="PATH", help="write the metrics as JSON")
    run.add_argument("--check", action="store_true", help="exit 1 when a [bounds] entry is broken")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.set_defaults(func=cmd_run)
    ls = sub.add_parser("list", help="list scenarios and terrains")
    ls.add_argument("--metrics", action="store_true", help="list the metric names instead")
    ls.set_defaults(func=cmd_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except HylosError as exc:
        print(f"hylos-sim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("hylos-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
