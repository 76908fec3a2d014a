"""Rerun recording of a run: pitch and roll traces on a ``sim_time`` timeline.

Entity paths (a public interface, listed in the README):
``/posture/pitch/true``, ``/posture/pitch/measured``, ``/posture/roll/true``,
``/posture/roll/measured`` (degrees). The scenario as run (TOML) and the software versions are
logged as static data under ``/meta``.

The recording is batched: :meth:`Recorder.update` sends the rows logged since the last call with
``send_columns``. A file sink writes ``<path>.tmp`` and :meth:`Recorder.close` renames it over
``path``, so an existing recording is never left half-written.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from . import __version__
from .config import dumps_toml
from .metrics import platform_angles

APP_ID = "hylos_sim"


def versions() -> dict[str, str]:
    return {"hylos_sim": __version__, "mujoco": mujoco.__version__, "rerun_sdk": rr.__version__,
            "numpy": np.__version__}


class Recorder:
    """Streams a simulation's traces to Rerun sinks: a file, a spawned viewer, a running viewer."""

    def __init__(self, scenario, rrd_path: str | Path | None = None, spawn: bool = False,
                 connect: str | None = None):
        self.path = Path(rrd_path) if rrd_path else None
        self.tmp = self.path.with_name(self.path.name + ".tmp") if self.path else None
        self.rec = rr.RecordingStream(APP_ID, recording_id=f"{scenario.name}-seed{scenario.run.seed}", send_properties=False)
        sinks = []
        if self.tmp is not None:
            self.tmp.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.tmp)))
        if spawn:
            self.rec.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        if connect:
            sinks.append(rr.GrpcSink(connect))
        self.rec.set_sinks(*sinks)
        self._truth_sent = 0
        self._ticks_sent = 0
        self.rec.log("/meta/scenario", rr.TextDocument(dumps_toml(scenario.to_dict()), media_type="text/plain"), static=True)
        self.rec.log("/meta/versions", rr.TextDocument("\n".join(f"{k} = {v}" for k, v in versions().items())), static=True)

    def _scalars(self, path: str, times: np.ndarray, values: np.ndarray) -> None:
        if len(times):
            self.rec.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=times)],
                                  columns=rr.Scalars.columns(scalars=values))

    def update(self, sim) -> None:
        """Send what the simulation logged since the last call."""
        log, ticks = sim.truth, sim.ticks
        a, b = self._truth_sent, log.n
        if b > a:
            _, psi, phi = platform_angles(log.xmat[a:b])
            t = log.time[a:b]
            self._scalars("/posture/pitch/true", t, np.degrees(psi))
            self._scalars("/posture/roll/true", t, np.degrees(phi))
            self._truth_sent = b
        a, b = self._ticks_sent, len(ticks)
        if b > a:
            t = np.asarray(ticks.time[a:b])
            m = np.degrees(np.asarray(ticks.measured[a:b]))
            self._scalars("/posture/roll/measured", t, m[:, 0])
            self._scalars("/posture/pitch/measured", t, m[:, 1])
            self._ticks_sent = b

    def close(self) -> Path | None:
        """Flush, close the sinks and move the finished file into place."""
        self.rec.flush()
        self.rec.disconnect()
        if self.tmp is not None and self.tmp.exists():
            os.replace(self.tmp, self.path)
            return self.path
        return None

    def abort(self) -> None:
        """Drop a recording that never started (nothing written over an existing file)."""
        self.rec.disconnect()
        if self.tmp is not None and self.tmp.exists():
            self.tmp.unlink()
