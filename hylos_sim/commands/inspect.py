"""``hylos-sim inspect``: a recording read back: its scenario, versions and metrics from its traces."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import format_metrics, scenario_from_recording, video_options
from .outputs import check_distinct, check_plot, write_json_output


def _print_summary(info: dict) -> None:
    print(f"{info['file']}: scenario {info['scenario']} ({info['status']}, {info['sim_time_s']:.1f} of {info['duration_s']:g} s)")
    if info["description"]:
        print(f"  {info['description']}")
    print("  versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    if not info["footer"] and not info["cut_short"]:  # the end-of-run record is written after every sample
        print("  no Rerun footer (cut after its end-of-run record, or saved by a viewer): its run is whole")
    print("  metrics recomputed from the recorded traces:")
    print(format_metrics(info["metrics"]))


def command(args) -> int:
    from ..files import check_output
    from ..record.readback import RecordingReader, plot, summary

    from ..report import compare_report, inspect_report
    from ..scenario import input_files

    if args.serve:
        from ..record.webviewer import serve

        return serve(args, command, recording_of=lambda a: a.recording)
    if args.json:
        check_output(args.json, "--json", streams=True)
    if args.plot:
        check_plot(args.plot)
    if args.video:
        check_output(args.video, "--video", devices=False)
    options = video_options(args)
    if args.still:
        check_output(args.still, "--still", devices=False)
    # --video runs the recorded scenario again: its controller is refused now, not after the summary
    replay = scenario_from_recording(Path(args.recording), {}, args.trust_controller) if args.video else None
    check_distinct([("--json", args.json), ("--plot", args.plot), ("--video", args.video), ("--still", args.still)],
                    [("the recording", args.recording), ("--compare", args.compare),
                     *(input_files(replay) if replay is not None else [])])
    with RecordingReader(args.recording) as rec:
        info = summary(rec)
        out = inspect_report(info, rec.scenario)
        if args.plot:
            plot(rec, Path(args.plot))
    _print_summary(info)
    if args.compare:
        with RecordingReader(args.compare) as other_rec:
            other = summary(other_rec)
            other_out = inspect_report(other, other_rec.scenario)
        compare_report(out, info, other_out, other)
        from ..term import table

        print()
        print(table([("metric", "left"), ("this", "right"), ("other", "right"), ("other - this", "right")],
                    [(k, f"{v:.4f}", f"{other['metrics'][k]:.4f}", f"{other['metrics'][k] - v:+.4f}")
                     for k, v in info["metrics"].items()]))
        print(f"  (this: {info['file']}, other: {other['file']})")
        diffs = out["scenario_differences"]
        if diffs:
            print()
            print(table([("scenario key", "left"), ("this", "right"), ("other", "right")],
                        [(d["key"], _short(d["this"]), _short(d["other"])) for d in diffs]))
        else:
            print("  the two runs' scenarios are the same")
    if args.plot:
        print(f"plot: {args.plot}")
    if args.video:  # the recording holds the scenario as run: run it again (the same run, bit for bit) and film it
        from ..run import run_scenario
        from ..sim.simulation import Simulation

        filmed = run_scenario(Simulation(replay), video=args.video, video_options=options)
        print(f"video: {filmed.video} (the recorded scenario run again{', ' + filmed.status if filmed.error else ''})")
    if args.json:
        from ..report import finite_or_none

        write_json_output(Path(args.json), finite_or_none(out))
    if info["cut_short"]:  # reported above with what is there; not a recording to pass as complete
        print(f"hylos-sim: error: {info['file']}: {info['cut_short']}: the metrics above are of what is there", file=sys.stderr)
        return 2
    return 0


def _short(v) -> str:
    text = json.dumps(v) if not isinstance(v, str) else v
    return text if len(text) <= 40 else text[:37] + "..."
