"""``hylos-sim run``: one scenario, its metrics printed, a recording written (docs/cli.md)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from ..errors import EXIT_BOUNDS, EXIT_INPUT, EXIT_OK, ConfigError
from ..term import is_terminal
from .common import check_viewer, format_metrics, parse_overrides, real_time, scenario_from_recording, video_options
from .outputs import check_distinct, write_json_output

PROGRESS_EVERY = 2.0  # s of wall time between progress lines
BAR_EVERY = 0.25  # s of wall time between redraws of a terminal's progress bar


def _progress(sim, state: dict) -> None:
    """A run's progress: a rich bar on a terminal, a line every PROGRESS_EVERY s elsewhere."""
    now = time.perf_counter()
    tty = state.setdefault("tty", is_terminal(sys.stderr))
    if now - state["last"] < (BAR_EVERY if tty else PROGRESS_EVERY):
        return
    state["last"] = now
    total = sim.scenario.run.duration
    text = (f"t = {sim.time:6.1f} / {total:.1f} s  ({100 * sim.time / total:3.0f} %, "
            f"{real_time(sim.time, now - state['start'])} real time)")
    bar = state.get("bar")
    if bar is None and tty:
        from ..term import Progress

        bar = state["bar"] = Progress(total, "simulated")
    if bar is not None:
        bar.update(sim.time, text)
    else:
        print(f"  {text}", file=sys.stderr, flush=True)


def banner(sc) -> str:
    """The run's first line: what runs where, naming the controller (and, for the paper's, whether
    its posture control is on: a key only it has)."""
    posture = f", posture control {'on' if sc.controller.paper.posture else 'off'}" if sc.controller.is_paper else ""
    return (f"hylos-sim: {sc.name}: {sc.run.duration:g} s on terrain '{sc.terrain.label}', "
            f"controller {sc.controller.cls}{posture}")


def quiet_line(sc, out) -> str:
    """``--quiet``'s one line for a run that ended normally: its status and the bounds it broke."""
    bounds = len(sc.bounds.max) + len(sc.bounds.min)
    failures = out.failures
    if failures:
        held = f"{len(failures)} of {bounds} bound(s) broken: " + "; ".join(map(str, failures))
    else:
        held = f"all {bounds} bound(s) held" if bounds else "no bounds"
    return f"{sc.name}: {out.status} ({out.result.metrics['sim_time_s']:.1f} s), {held}"


def command(args) -> int:
    if args.serve:
        from ..record.webviewer import serve

        return serve(args, command)
    from ..run import run_scenario
    from ..sim.simulation import Simulation

    overrides = parse_overrides(args.set)
    if args.from_rrd:
        sim = Simulation(scenario_from_recording(Path(args.from_rrd), overrides, args.trust_controller))
    elif args.scenario:
        from ..data import scenario_path
        from ..scenario import load_scenario

        sim = Simulation(load_scenario(scenario_path(args.scenario), overrides))
    else:
        raise ConfigError("hylos-sim run", "SCENARIO", "give a scenario file or --from-rrd RUN.rrd")
    from ..files import check_output
    from ..scenario import input_files

    sc = sim.scenario
    # a video alone writes no recording: filming never replaces <name>.rrd unless --rrd asks for one
    rrd = None if args.no_rrd or (args.video and not args.rrd) else Path(args.rrd or f"{sc.name}.rrd")
    if rrd is not None and args.from_rrd and rrd.resolve() == Path(args.from_rrd).resolve():
        rrd = rrd.with_name(f"{rrd.stem}-rerun.rrd")  # never write over the recording being replayed
    # every output is checked before the run: a run's results are never lost to a bad path after it
    if rrd is not None:
        check_output(rrd, "--rrd")
    if args.json:
        check_output(args.json, "--json", streams=True)
    if args.video:
        check_output(args.video, "--video", devices=False)
    options = video_options(args)
    if args.still:
        check_output(args.still, "--still", devices=False)
    check_distinct([("--rrd", rrd), ("--json", args.json), ("--video", args.video), ("--still", args.still)],
                    [("the scenario", sc.source), ("--from-rrd", args.from_rrd), *input_files(sc)])
    check_viewer(args)
    report = sys.stderr if args.json == "-" else sys.stdout  # --json -: stdout holds the JSON alone
    # where the user meant it, whatever folder a controller moves the process to
    json_path = Path(args.json if args.json in (None, "-") else os.path.abspath(args.json)) if args.json else None
    if not args.quiet:
        print(banner(sc), file=sys.stderr)
    state = {"start": time.perf_counter(), "last": time.perf_counter()}
    try:
        out = run_scenario(sim, rrd=rrd, spawn=args.spawn, connect=args.connect, video=args.video, video_options=options,
                           on_tick=None if args.quiet else (lambda s: _progress(s, state)))
    finally:
        if state.get("bar") is not None:  # the bar's last state stays on the terminal
            state["bar"].close()
    if out.error is not None:  # why the run stopped: the first line after the progress, before any metric
        print(f"hylos-sim: {out.error}", file=sys.stderr, flush=True)
    metrics, failures = out.result.metrics, out.failures
    if args.quiet:  # one line a run: a stopped run's is the one above
        if out.error is None:
            print(quiet_line(sc, out), file=report)
    else:
        print(f"\n{sc.name}: {metrics['sim_time_s']:.1f} s simulated in {out.wall:.1f} s "
              f"({real_time(metrics['sim_time_s'], out.wall)} real time)", file=report)
        print(format_metrics(metrics, failures, stream=report), file=report)
        if failures:
            print(f"{len(failures)} bound(s) broken: " + "; ".join(map(str, failures)), file=report)
        if out.recording:
            print(f"recording: {out.recording}", file=report)
        if out.video:
            print(f"video: {out.video}", file=report)
    if args.json:
        from ..report import run_report

        write_json_output(json_path, run_report(sc, out))
    if out.error is not None:
        return out.exit_code
    if out.output_error is not None:
        print(f"hylos-sim: error: {out.output_error}", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_BOUNDS if (args.check and failures) else EXIT_OK
