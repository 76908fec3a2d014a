"""``hylos-sim inspect``: a recording read back: its scenario, versions and metrics from its traces."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from .common import check_video_options, format_metrics, scenario_from_recording, video_options
from .outputs import FILE, PLOT_SUFFIXES, STREAM, Output, check_distinct, preflight, write_json_output

if TYPE_CHECKING:
    from ..run import VideoOptions


@dataclass(frozen=True)
class InspectOptions:
    """What ``hylos-sim inspect`` is asked to do, one field an option (docs/cli.md); a Python caller
    builds one and calls :func:`inspect_command`."""

    recording: str | Path  # the .rrd file hylos-sim run wrote
    compare: str | Path | None = None  # a second recording, put beside it with the differences
    json: str | Path | None = None  # the summary as JSON (run --json's shape); "-": standard output (the text then on stderr)
    plot: str | Path | None = None  # pitch and roll against the ground slope: .png, .pdf or .svg, "-": a PNG on stdout (needs matplotlib)
    serve: bool = False  # show the recording in Rerun's web viewer served here (loopback), until Ctrl-C
    video: str | Path | None = None  # an .mp4 of the recorded run (its scenario run again, bit for bit)
    video_options: VideoOptions | None = None  # how the video films, its --still included; None: the defaults
    trust_controller: bool = False  # for video: build the recording's controller if it is not built in


def inspect_options(args) -> InspectOptions:
    """The options of parsed ``hylos-sim inspect`` arguments."""
    return InspectOptions(recording=args.recording, compare=args.compare, json=args.json, plot=args.plot,
                          serve=args.serve, video=args.video, video_options=video_options(args),
                          trust_controller=args.trust_controller)


def _print_summary(info: dict, report: TextIO) -> None:
    def say(text: str) -> None:
        print(text, file=report)

    say(f"{info['file']}: scenario {info['scenario']} ({info['status']}, {info['sim_time_s']:.1f} of {info['duration_s']:g} s)")
    if info["description"]:
        say(f"  {info['description']}")
    say("  versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    if not info["footer"] and not info["cut_short"]:  # the end-of-run record is written after every sample
        say("  no Rerun footer (cut after its end-of-run record, or saved by a viewer): its run is whole")
    say("  metrics recomputed from the recorded traces:")
    say(format_metrics(info["metrics"], stream=report))


def command(args) -> int:
    return inspect_command(inspect_options(args))


def inspect_command(opts: InspectOptions) -> int:
    """Read the recording back as ``hylos-sim inspect`` does: the summary printed (on stderr when
    the JSON is on stdout), the outputs written; returns the exit code (2: a recording cut short).
    Bad input raises a :class:`HylosError` before any output is written."""
    from ..record.readback import RecordingReader, plot, summary
    from ..report import inspect_report

    if opts.serve:
        from ..record.webviewer import serve

        return serve(opts, inspect_command, recording_of=lambda o: o.recording)
    checked, replay = _check_outputs(opts)
    report = checked.report
    with RecordingReader(opts.recording) as rec:
        info = summary(rec)
        out = inspect_report(info, rec.scenario)
        if opts.plot:
            plot(rec, checked.path("--plot"))
    _print_summary(info, report)
    if opts.compare:
        _print_comparison(opts.compare, info, out, report)
    if opts.plot:
        print(f"plot: {opts.plot}", file=report)
    if opts.video:  # the recording holds the scenario as run: run it again (the same run, bit for bit) and film it
        from ..run import run_scenario
        from ..sim.simulation import Simulation

        filmed = run_scenario(Simulation(replay), video=opts.video, video_options=opts.video_options)
        print(f"video: {filmed.video} (the recorded scenario run again{', ' + filmed.status if filmed.error else ''})", file=report)
    if opts.json:
        from ..report import finite_or_none

        write_json_output(checked.path("--json"), finite_or_none(out))
    if info["cut_short"]:  # reported above with what is there; not a recording to pass as complete
        print(f"hylos-sim: error: {info['file']}: {info['cut_short']}: the metrics above are of what is there", file=sys.stderr)
        return 2
    return 0


def _check_outputs(opts: InspectOptions):
    """(the preflight, the scenario --video runs again or None): every output checked before the
    recording is read; --video's controller refused now, not after the summary."""
    from ..scenario import input_files

    video = opts.video_options
    outputs = [Output("--json", opts.json, STREAM), Output("--plot", opts.plot, STREAM, suffixes=PLOT_SUFFIXES, needs=("matplotlib",)),
               Output("--video", opts.video, FILE, devices=False, needs=("av",)),
               Output("--still", video.still if video else None, FILE, devices=False)]
    inputs = [("the recording", opts.recording), ("--compare", opts.compare)]
    check_video_options(video, opts.video)
    checked = preflight(outputs, inputs)
    replay = scenario_from_recording(Path(opts.recording), {}, opts.trust_controller) if opts.video else None
    if replay is not None:  # the files it reads, known once the recording is read
        check_distinct([(o.flag, o.path) for o in outputs], inputs + input_files(replay))
    return checked, replay


def _print_comparison(other_path, info: dict, out: dict, report: TextIO) -> None:
    """A second run beside the first: the metrics, their differences, the scenarios' differences."""
    from ..record.readback import RecordingReader, summary
    from ..report import compare_report, inspect_report
    from ..term import table

    with RecordingReader(other_path) as other_rec:
        other = summary(other_rec)
        other_out = inspect_report(other, other_rec.scenario)
    compare_report(out, info, other_out, other)
    print(file=report)
    print(table([("metric", "left"), ("this", "right"), ("other", "right"), ("other - this", "right")],
                [(k, f"{v:.4f}", f"{other['metrics'][k]:.4f}", f"{other['metrics'][k] - v:+.4f}")
                 for k, v in info["metrics"].items()], stream=report), file=report)
    print(f"  (this: {info['file']}, other: {other['file']})", file=report)
    diffs = out["scenario_differences"]
    if diffs:
        print(file=report)
        print(table([("scenario key", "left"), ("this", "right"), ("other", "right")],
                    [(d["key"], _short(d["this"]), _short(d["other"])) for d in diffs], stream=report), file=report)
    else:
        print("  the two runs' scenarios are the same", file=report)


def _short(v) -> str:
    text = json.dumps(v) if not isinstance(v, str) else v
    return text if len(text) <= 40 else text[:37] + "..."
