"""The link between a controller and the amplifiers, as a robot's bus has it: latency, jitter and
lost commands (``plant.transport_latency``, ``transport_jitter``, ``transport_drop``).

The amplifiers latch a new command at each control tick, as a cyclic bus (EtherCAT, CAN with a
sync frame) delivers it. The command computed at tick k travels ``latency + jitter * u_k`` s
(``u_k`` uniform in [0, 1)) and is lost with probability ``drop``; it is latched at the first tick
whose time is at or after its arrival, unless a newer command has arrived by then. At a tick where
no newer command has arrived the last one latched stays in force, as an amplifier holds its
setpoint (before the first arrival: zero speeds, the amplifiers' state at power-up). A delay is
therefore counted in whole control periods, rounded up; the delay within a tick is ``run.latency``.

The draws come from their own stream of the run's seed (``run.seed``), two per tick whatever
their values, so a run is deterministic and the sensors' noise is the same with the link on or off.
Works for any controller of the port, in process or external.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.ports import ControllerOutputError, ControlOutput, Measurement, as_output

STREAM = 0x7472616E  # the link's stream of the run's seed ("tran")


class TransportLink:
    """A controller seen through the link: ``step`` returns the targets in force at this tick.

    Its output's diagnostics are the controller's, plus ``transport_age`` (control periods since
    the command in force was computed; -1 before the first).
    """

    def __init__(self, controller, dt: float, latency: float, jitter: float, drop: float, seed: int):
        self.controller, self.dt = controller, dt
        self.latency, self.jitter, self.drop = latency, jitter, drop
        self.rng = np.random.default_rng([seed, STREAM])
        self.tick = 0
        self.in_flight: list[tuple[int, int, np.ndarray]] = []  # (tick it arrives at, tick it was computed, targets)
        self.latched: tuple[int, np.ndarray] = (-1, np.zeros((4, 4)))
        self.delivered = 0
        self.dropped = 0

    def __getattr__(self, name: str):  # what the run reads of the controller (its handshake, close)
        if name == "controller":
            raise AttributeError(name)
        return getattr(self.controller, name)

    def arrival(self, delay: float) -> int:
        """The tick a command computed now is latched at, at the earliest."""
        periods = delay / self.dt
        return self.tick + max(0, math.ceil(periods - 1e-9))

    def step(self, meas: Measurement) -> ControlOutput:
        out = as_output(self.controller.step(meas))
        if not np.isfinite(out.targets).all():  # refused when computed, not when latched
            bad = out.targets[~np.isfinite(out.targets)][0]
            raise ControllerOutputError(f"the controller returned a target that is not finite ({bad})")
        u, lost = self.rng.random(), self.rng.random() < self.drop
        if lost:
            self.dropped += 1
        else:
            self.in_flight.append((self.arrival(self.latency + self.jitter * u), self.tick, out.targets))
        came = [c for c in self.in_flight if c[0] <= self.tick]
        if came:
            self.in_flight = [c for c in self.in_flight if c[0] > self.tick]
            newest = max(came, key=lambda c: c[1])
            if newest[1] > self.latched[0]:
                self.latched = (newest[1], newest[2])
                self.delivered += 1
        age = float(self.tick - self.latched[0]) if self.latched[0] >= 0 else -1.0
        self.tick += 1
        return ControlOutput(self.latched[1], {**dict(out.diagnostics), "transport_age": age})
