"""Rerun recording of a run: sinks, static metadata, the default blueprint, the end-of-run record.

The recording carries the scenario as run (TOML, overrides applied, self-contained) at
``/meta/scenario``, the software versions at ``/meta/versions``, and, written last,
``/meta/run_end`` (status and simulated time): a recording without it was cut short. A file sink
writes a unique temporary file beside ``path`` (``.<name>.<random>.tmp.rrd``), moved over ``path``
by :meth:`Recorder.close` (removed by :meth:`Recorder.abort`), so an existing recording is never
left half-written and two runs writing one recording cannot mix. A symlink is written through; a
device node or FIFO is written into directly. Streams to a viewer are flushed with a timeout
(:data:`NETWORK_FLUSH_TIMEOUT`): a viewer that does not answer costs that long, never a hang.
What is logged is in :mod:`hylos_sim.record.telemetry`.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import rerun as rr

from ..version import versions  # noqa: F401 (versions: re-exported for callers)
from .blueprint import default_blueprint
from ..config import dumps_toml
from ..files import OutputError
from .telemetry import Telemetry

APP_ID = "hylos_sim"
NETWORK_FLUSH_TIMEOUT = 10.0  # s: the longest a close waits for a viewer
FILE_FLUSH_TIMEOUT = 120.0  # s: the longest a close waits for the file (a full disk never lets it finish)
DISK_FULL_MARGIN = 1 << 20  # bytes: less free space than this after the flush, and the recording is not trusted


def _free_bytes(folder: Path) -> int:
    st = os.statvfs(folder)
    return st.f_bavail * st.f_frsize


class Recorder:
    """Streams a simulation to Rerun sinks: a file, a spawned viewer, a running viewer."""

    def __init__(self, log, rrd_path: str | Path | None = None, spawn: bool = False, connect: str | None = None):
        """``log``: the run's log (``Simulation.log``), read at each :meth:`update`."""
        scenario = log.scenario
        from ..files import _special, real_target, unique_temp

        self.path = Path(rrd_path) if rrd_path else None
        self.network = bool(spawn or connect)
        self.tmp = None
        if self.path is not None:
            target = real_target(self.path)
            if _special(target):  # /dev/null, a FIFO: written into, nothing to move
                self.tmp = target
                self._direct = True
            else:
                target.parent.mkdir(parents=True, exist_ok=True)
                self.tmp = unique_temp(target)
                self._direct = False
            self._target = target
        try:
            self._open(log, scenario, spawn, connect)
        except BaseException:
            self.abort()
            raise

    def _open(self, log, scenario, spawn, connect) -> None:
        self.rec = rr.RecordingStream(APP_ID, recording_id=f"{scenario.name}-seed{scenario.run.seed}", send_properties=False)
        sinks = []
        if self.tmp is not None:
            sinks.append(rr.FileSink(str(self.tmp)))
        if spawn:
            self.rec.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        if connect:
            sinks.append(rr.GrpcSink(connect))
        try:
            self.rec.set_sinks(*sinks, default_blueprint=default_blueprint(scenario.recording.scene, log))
        except RuntimeError as exc:  # the file sink writes its header at once: a full disk, a device that refuses it
            if self.tmp is None:
                raise
            why = str(exc).split("Failed to write: ")[-1]
            raise OutputError("--rrd", self._target, f"cannot be written: {why}") from None
        self.flush_period = min(scenario.recording.flush_period, 1.0) if (spawn or connect) else scenario.recording.flush_period
        self._last_flush = 0.0
        self.rec.log("/meta/scenario", rr.TextDocument(dumps_toml(scenario.as_run()), media_type="text/plain"), static=True)
        self.rec.log("/meta/versions", rr.TextDocument("\n".join(f'{k} = "{v}"' for k, v in versions().items())), static=True)
        self.telemetry = Telemetry(log, self.rec)
        self.telemetry.log_static()
        self.log = log

    def update(self, force: bool = False) -> None:
        """Send what the simulation logged since the last batch, once per flush period (or now)."""
        if force or self.log.time - self._last_flush >= self.flush_period - 1e-9:
            self.telemetry.update()
            self._last_flush = self.log.time

    def close(self, status: str = "complete") -> Path | None:
        """Send the rest, write the end-of-run record, flush, and move the file into place.

        Ctrl-C and SIGTERM are held meanwhile: a second one does not cut the clean-up short. A
        viewer that does not take the data within :data:`NETWORK_FLUSH_TIMEOUT` is given up on
        (one warning line); the file is written either way.
        """
        from ..signals import deferred

        with deferred():
            try:
                self.telemetry.update()
                self.rec.log("/meta/run_end", rr.TextDocument(f'status = "{status}"\nsim_time = {self.log.time!r}\n'),
                             static=True)
                try:
                    self.rec.flush(timeout_sec=NETWORK_FLUSH_TIMEOUT if self.network else FILE_FLUSH_TIMEOUT)
                except RuntimeError as exc:
                    why = str(exc).splitlines()[0]
                    if not self.network:  # a full disk: Rerun's writer gives up, or (as seen) never finishes: bounded
                        raise OutputError("--rrd", self.path, f"the recording could not be written ({why}); "
                                          "the file that was there is kept") from None
                    print(f"hylos-sim: warning: the viewer did not take the recording: {why}", file=sys.stderr)
                self.rec.disconnect()
                if self.tmp is None or self._direct:
                    return self.path if self.tmp is not None else None
                if not self.tmp.exists() or self.tmp.stat().st_size == 0:
                    raise OutputError("--rrd", self.path, "the recording could not be written")
                if _free_bytes(self.tmp.parent) < DISK_FULL_MARGIN:  # the sink's writer reports nothing back:
                    # a disk (nearly) full after the flush may have cut the file
                    raise OutputError("--rrd", self.path, "the disk is full: the recording may be incomplete, and "
                                      "the file that was there is kept")
                try:
                    if self._target.exists():
                        os.chmod(self.tmp, os.stat(self._target).st_mode & 0o7777)
                    else:
                        os.chmod(self.tmp, 0o644)
                    os.replace(self.tmp, self._target)
                except OSError as exc:
                    raise OutputError("--rrd", self.path, exc.strerror or str(exc)) from None
                return self.path
            finally:
                self.abort()

    def abort(self) -> None:
        """Remove the temporary file (after a failure; :meth:`close` calls it last)."""
        if self.tmp is not None and not getattr(self, "_direct", False):
            try:
                self.tmp.unlink()
            except FileNotFoundError:
                pass
