"""The one run path: a scenario end to end, with its controller, its recording and a per-tick callback.

The CLI, sweeps, scripts and benchmarks all run scenarios through :func:`run_scenario`, so a run
means the same everywhere: the same stop conditions, the same recording, the same bound checks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Callable

from ..scenario import Scenario
from .metrics import BoundFailure, check_bounds, finite_or_none
from .simulation import RunResult, Simulation

EXIT_INTERRUPTED = 130


@dataclass
class RunOutcome:
    """How a run ended: its result, the bounds it broke, the recording written, its status."""

    result: RunResult
    recording: Path | None = None
    video: Path | None = None
    status: str = "complete"  # "complete", "stopped: <why>" or "interrupted at t = <s> s"
    interrupted: bool = False
    wall: float = 0.0  # s of wall time, start to end
    interrupt_code: int = EXIT_INTERRUPTED  # 130 Ctrl-C, 143 SIGTERM
    output_error: str | None = None  # the recording or the video could not be written (disk full, ...)

    @cached_property
    def failures(self) -> list[BoundFailure]:
        """The scenario's ``[bounds]`` the run broke."""
        b = self.result.scenario.bounds
        return check_bounds(self.result.metrics, self.result.series, b.max, b.min)

    @property
    def error(self) -> str | None:
        """Why the run ended early (None when it ran its whole duration)."""
        if self.interrupted:
            return self.status
        return None if self.result.error is None else str(self.result.error)

    @property
    def exit_code(self) -> int:
        """0 complete; 3 stopped by the simulation (NaN, instability, tipover, controller); 130 interrupted."""
        if self.interrupted:
            return self.interrupt_code
        return 0 if self.result.error is None else self.result.error.exit_code

    def metrics_json(self) -> dict[str, float | None]:
        """The metrics with NaN and infinities as None (JSON has no NaN)."""
        return finite_or_none(self.result.metrics)


def status_of(result: RunResult) -> str:
    """How a run that was not interrupted ended: ``complete`` or ``stopped: <why>``."""
    return "complete" if result.error is None else f"stopped: {result.error}"


def run_scenario(scenario: Scenario | Simulation, *, controller: Any = None, rrd: str | Path | None = None,
                 spawn: bool = False, connect: str | None = None, video: str | Path | None = None,
                 on_tick: Callable[[Simulation], None] | None = None) -> RunOutcome:
    """Run a scenario to its end, the first stop, or Ctrl-C; record it where asked.

    ``scenario``: a :class:`Scenario`, or a :class:`Simulation` already built from one.
    ``controller``: a controller instance to run instead of the scenario's (see
    :mod:`hylos_sim.control.ports`). ``rrd``: the recording to write; ``spawn`` / ``connect``:
    stream to a new or a running Rerun viewer. ``video``: an .mp4 to film the run into
    (:class:`hylos_sim.record.video.RunFilm`; needs an OpenGL backend). ``on_tick(sim)`` is called after every control
    tick. A Ctrl-C ends the run with what was simulated so far (``interrupted``); the recording
    is closed and valid either way.
    """
    sim = scenario if isinstance(scenario, Simulation) else Simulation(scenario, controller=controller)
    film = None
    if video is not None:
        from ..record.video import RunFilm, gl_backend

        gl_backend()  # no OpenGL: a one-line error before the run, not after it
        film = RunFilm(sim.log, video)
    recorder = None
    if rrd is not None or spawn or connect:
        from ..record.recording import Recorder  # Rerun only when a recording is asked for

        recorder = Recorder(sim.log, rrd, spawn=spawn, connect=connect)
    try:
        return _run(sim, recorder, film, on_tick)
    except BaseException:
        if recorder is not None:  # an error before the recording was closed: no temporary file stays
            recorder.abort()
        if film is not None:
            film.abort()
        raise


def _run(sim: Simulation, recorder, film, on_tick) -> RunOutcome:

    def tick(s: Simulation) -> None:
        if recorder is not None:
            recorder.update()
        if film is not None:
            film.update()
        if on_tick is not None:
            on_tick(s)

    start = time.perf_counter()
    interrupted, code = False, EXIT_INTERRUPTED
    try:
        result = sim.run(tick)
        status = status_of(result)
    except KeyboardInterrupt as exc:
        from ..signals import deferred, exit_code

        with deferred():  # a second Ctrl-C does not cut the clean-up short
            code = exit_code(exc)
            why = "interrupted" if code == EXIT_INTERRUPTED else f"terminated ({exc})"
            result = sim.result(None, time.perf_counter() - start)
            interrupted, status = True, f"{why} at t = {sim.time:.3f} s"
    written, output_error = None, None
    if recorder is not None:
        from ..errors import HylosError

        try:
            written = recorder.close(status)
        except HylosError as exc:  # the results are kept and reported; the recording is not
            output_error = str(exc)
    filmed = None
    if film is not None:
        try:
            filmed = film.close()["path"]
        except Exception as exc:  # a full disk, say: the results are kept and reported; the video is not
            why = f"--video {film.video.path}: not written: {getattr(exc, 'strerror', None) or exc}"
            output_error = why if output_error is None else f"{output_error}; {why}"
    return RunOutcome(result, recording=written, video=filmed, status=status, interrupted=interrupted,
                      wall=time.perf_counter() - start, interrupt_code=code, output_error=output_error)
