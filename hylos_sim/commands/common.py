"""What several commands share: the overrides of ``--set``, the metrics table, the real-time
factor, the viewer options, ``--video``'s options and a recording's scenario run again."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from ..config import apply_overrides, parse_override
from ..errors import ConfigError, HylosError
from .outputs import probe


def parse_overrides(items: list[str] | None) -> dict:
    """``--set KEY=VALUE`` words as a dict of overrides (TOML value syntax)."""
    return dict(parse_override(s) for s in items or [])


def check_viewer(args) -> None:
    if args.connect:
        probe(args.connect, "--connect", 9876)
    if args.spawn and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise HylosError("--spawn: no display (DISPLAY and WAYLAND_DISPLAY are unset): "
                         "write the recording and open it elsewhere, or --connect to a viewer")


def format_metrics(metrics: dict[str, float], failures=(), stream=None) -> str:
    """The metrics table (:func:`hylos_sim.term.table`: plain text when ``stream`` is not a
    terminal); a DC motor's metrics are left out where they have no value (other servos): the JSON
    keeps them, as null."""
    from ..sim.metrics import DC_METRICS, METRICS
    from ..term import table

    broken = {f.name: f for f in failures}
    metrics = {k: v for k, v in metrics.items() if not (k in DC_METRICS and v != v)}
    rows = [(name, f"{value:.4f}", METRICS[name].unit if name in METRICS else "",
             f"BROKEN: {broken[name]}" if name in broken else "") for name, value in metrics.items()]
    return table([("metric", "left"), ("value", "right"), ("unit", "left"), ("", "left")], rows, stream=stream)


def real_time(simulated: float, wall: float) -> str:
    """The real-time factor with sensible digits: ``12x``, ``3.4x``, ``0.58x``, ``0.0061x``."""
    rtf = simulated / max(wall, 1e-9)
    return f"{rtf:.0f}x" if rtf >= 9.95 else f"{rtf:.1f}x" if rtf >= 0.995 else f"{rtf:.2g}x"


def scenario_from_recording(path: Path, overrides: dict, trusted: bool = False):
    """The scenario a recording carries; a controller that is not built in only when ``trusted``."""
    from ..control.loading import PAPER_CLASS, check_trusted
    from ..record.readback import RecordingReader
    from ..scenario import options_for_class, scenario_from_dict

    with RecordingReader(path) as rec:
        data = rec.scenario
        cut = rec.cut_short(("/posture/pitch/true",))  # a run again of a cut recording would not be the run it holds
    if cut is not None:
        raise HylosError(f"{path}: {cut}: it is not replayed")
    if overrides:
        data = apply_overrides(options_for_class(data, overrides), overrides, f"{path} (--set)")
    ctl = data.get("controller") if isinstance(data, dict) else None
    external = str(ctl.get("external") or ctl.get("external_address") or "") if isinstance(ctl, dict) else ""
    check_trusted(ctl.get("class", PAPER_CLASS) if isinstance(ctl, dict) else PAPER_CLASS, str(path), trusted,
                  external=external)  # a received command or address is run or reached only when trusted
    terrain = data.get("terrain") if isinstance(data, dict) else None
    named = terrain.get("name") if isinstance(terrain, dict) else None
    if isinstance(named, str) and Path(named).is_absolute():  # a recording inlines its terrain: a path here is planted
        raise ConfigError(str(path), "terrain.name", f"is a path ({named!r}): a recording's terrain is inlined; "
                          "a received one names no file to read")
    return scenario_from_dict(data, str(path))


def video_options(args):
    """The :class:`hylos_sim.run.VideoOptions` of ``--video-*`` and ``--still``; a size that is not
    WIDTHxHEIGHT is a one-line error (the ranges: :func:`check_video_options`)."""
    from ..run import VideoOptions

    try:
        width, height = (int(v) for v in args.video_size.lower().split("x"))
    except ValueError:
        raise ConfigError("hylos-sim", "--video-size", f"{args.video_size!r}: give WIDTHxHEIGHT, e.g. 640x480") from None
    return VideoOptions(args.video_fps, args.video_speed, width, height, args.video_start, args.still, args.still_time)


def check_video_options(options, video) -> None:
    """Refuse :class:`hylos_sim.run.VideoOptions` out of range, and a still without the ``video`` it
    is a state of (one-line errors naming the option); None (the defaults) passes."""
    if options is None:
        return
    width, height = options.width, options.height
    if width <= 0 or height <= 0 or width % 2 or height % 2 or width > 8192 or height > 8192:
        raise ConfigError("hylos-sim", "--video-size", f"'{width}x{height}': both even, between 2 and 8192")
    for key, v, ok in (("--video-fps", options.fps, 0 < options.fps <= 240),
                       ("--video-speed", options.speed, 0 < options.speed <= 1000),
                       ("--video-start", options.start, options.start >= 0)):
        if not (ok and math.isfinite(v)):
            raise ConfigError("hylos-sim", key, f"{v:g} is out of range")
    if options.still is not None and not video:
        raise ConfigError("hylos-sim", "--still", "films a state of the --video: give --video OUT.mp4 too")
