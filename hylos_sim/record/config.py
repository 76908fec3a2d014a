"""What a recording holds and how often (``[recording]``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..config import Config, field


@dataclass
class RecordingConfig(Config):
    """What a recording holds and how often (``[recording]``): the ground-truth series' rate, the
    3D scene and its rate, and how much simulated time goes between batches sent to the sinks."""

    truth_rate: float = field(100.0, unit="Hz", doc="ground-truth series in the recording (divides run.sample_rate)", gt=0.0, le=1000.0)
    scene_rate: float = field(20.0, unit="Hz", doc="3D scene: body poses, contacts", gt=0.0, le=1000.0)
    scene: bool = field(True, doc="log the 3D scene (terrain mesh, robot bodies, contacts)")
    flush_period: float = field(30.0, unit="s", doc="simulated time between batches sent to the sinks (1 s when streaming to a viewer)", gt=0.0)
