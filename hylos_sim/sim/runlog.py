"""A run's log: what the metrics and the telemetry read, apart from the simulation that fills it.

The fields are typed loosely on purpose: this module imports none of the layers whose objects it
holds, so that every layer may read a log.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class RunLog:
    """Everything a run wrote, with what is needed to read it: the scenario, its terrain, path,
    robot parameters and model addresses, the ground-truth and tick logs, and the time reached.

    ``time`` (s) is MuJoCo's clock after the last tick, kept when a divergence made MuJoCo reset
    its state; the simulation updates it as it runs.
    """

    scenario: Any  # hylos_sim.scenario.Scenario
    model: Any  # mujoco.MjModel: the telemetry draws its geoms
    terrain: Any  # hylos_sim.world.terrain.Terrain
    path: Any  # hylos_sim.world.paths.ReferencePath
    params: Any  # hylos_sim.control.kinematics.RobotParams
    idx: Any  # hylos_sim.plant.model.Indices
    truth: Any  # hylos_sim.sim.truth.TruthLog
    ticks: Any  # hylos_sim.sim.ticks.TickLog
    time: float = 0.0
    external: Any = None  # an external controller's handshake (a dict, filled at the first tick), or None
