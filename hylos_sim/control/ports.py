"""The controller port: what a controller is given, what it sees each tick, what it returns.

A controller is the robot's software. It is built once as ``Cls(context)`` and then called once
per control tick with the sensors' readings; it never sees the simulator. Any class with this
shape plugs in (scenario key ``controller.class = "package.module:Name"``, or
``Simulation(scenario, controller=obj)``)::

    class MyController:
        def __init__(self, context: ControllerContext): ...
        def step(self, measurement: Measurement) -> np.ndarray | ControlOutput: ...

``step`` returns the (4, 4) actuator targets, leg after leg in the order ``LEGS`` (fl, fr, rl,
rr), per leg (alpha_dot, beta_dot, gamma_dot, omega) in rad/s: hip, knee and steering joint
speeds and the wheel's spin rate. Or a :class:`ControlOutput` with those targets and a mapping
of named diagnostics (floats or small arrays) that the recording logs under
``/controller/<name>``.

Frames and units as in the paper (Sec. II): platform frame R = (G, x forward, y left, z up);
attitude R = Rz(theta) Ry(psi) Rx(phi), so positive pitch psi is nose down and positive roll phi
is left side up; angles in radians, lengths in metres, forces in newtons.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from ..registry import Registry
from .kinematics import RobotParams

TARGET_SHAPE = (4, 4)  # legs x (alpha_dot, beta_dot, gamma_dot, omega)
def _controller(name: str, cls: Any) -> None:
    """A controller's short name is an identifier (``controller.class = "paper"``), never of the
    ``package.module:Name`` form; what it names is a class with a ``step(measurement)`` method."""
    if not name.isidentifier():
        raise ValueError(f"controller name {name!r} is not an identifier")
    if not isinstance(cls, type) or not callable(getattr(cls, "step", None)):
        raise ValueError(f"controller {name!r} must be a class with a step(measurement) method (got {cls!r})")


# the controllers named by a short name (``controller.class = "paper"``) as well as by
# ``package.module:Name``: ``@CONTROLLERS.register("name")`` on the class (hylos_sim.control.loading)
CONTROLLERS: Registry[type] = Registry("controller", _controller)

SENSOR_FIELDS: set[str] = set()  # the registered sensors' names (hylos_sim.plant.sensors.SENSORS adds them)


@dataclass
class Measurement:
    """One control tick's sensor readings: everything a controller may see.

    Attributes:
        time: s, the robot's clock at the tick.
        phi: rad, roll read by the inclinometer (left side up positive).
        psi: rad, pitch read by the inclinometer (nose down positive).
        alpha: (4,) rad, hip encoders: the thigh's angle below the platform's horizontal.
        beta: (4,) rad, knee encoders: the shank's angle from the thigh.
        gamma: (4,) rad, steering encoders (positive turns the wheel to the left).
        x, y: m, localisation: the platform centre G in the world frame.
        theta: rad, localisation: heading (yaw) in the world frame.
        forces: (4, 3) N or None: the ground's force on each wheel in R, where the scenario
            enables the wheel force sensors (``sensors.force.enabled``).
        gyro: (3,) rad/s or None: platform angular velocity in R, where the scenario enables it.
        accel: (3,) m/s^2 or None: specific force at the IMU in R (reads +g up at rest), where
            the scenario enables it.
        efforts: (4, 4) N m or None: the servos' output torques (alpha, beta, gamma, omega per
            leg), as a motor-current sensor gives them; the plant fills it every tick.
        currents: (4, 4) A or None: the motor currents (alpha, beta, gamma, omega per leg), as the
            amplifiers' current sensors give them (``sensors.currents.noise``), where the servos
            are DC motors (``plant.servo = "dcmotor"``); None under the other servo options.
        readings: the registered sensors' readings by name (:data:`hylos_sim.plant.sensors.SENSORS`),
            each also ``measurement.<name>``: None where the sensor is off in the scenario; a name
            no sensor registered is an AttributeError, as a misspelt field is. The height scan
            (``[sensors.heightscan]``, hylos_sim/plant/heightscan.py) gives ``measurement.heightscan``,
            a :class:`HeightScan`.
    """

    time: float
    phi: float
    psi: float
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    x: float
    y: float
    theta: float
    forces: np.ndarray | None = None
    gyro: np.ndarray | None = None
    accel: np.ndarray | None = None
    efforts: np.ndarray | None = None
    currents: np.ndarray | None = None
    readings: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str):
        """``measurement.<name>``: a registered sensor's reading (None when it is off)."""
        readings = self.__dict__.get("readings") or {}  # copy and pickle ask before the fields are set
        if name in readings:
            return readings[name]
        if name in SENSOR_FIELDS:  # registered, not read (off, or a measurement made by hand)
            return None
        raise AttributeError(f"'Measurement' has no field or registered sensor {name!r}")


@dataclass
class HeightScan:
    """A height scan (``sensors.heightscan``): terrain points ahead of the robot, in the world frame.

    Attributes:
        time: s, when the scan was taken (earlier than the tick by the sensor's latency; NaN: no
            scan yet).
        points: (n, 3) m: each ray's hit (x, y, z) in the world as the robot believes it is: the
            hits' offsets from the true pose, placed at the localisation's pose (its error moves the
            map); z with the sensor's noise. NaN rows: no hit within the sensor's range.
    """

    time: float
    points: np.ndarray


class ReferencePathLike(Protocol):
    """The reference path a controller follows (:class:`hylos_sim.world.paths.ReferencePath`)."""

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(u_d, u_d_dot) at time ``t``: (x_d, y_d, theta_d) in m, m, rad and their rates."""
        ...


@dataclass(frozen=True)
class ControllerContext:
    """What a controller is built with.

    Attributes:
        params: the robot's geometry, limits and masses, read from the compiled model
            (:class:`hylos_sim.control.kinematics.RobotParams`).
        path: the reference path (``path.sample(t)`` gives u_d and its rate, eq. 21).
        dt: s, the control period.
        options: the scenario's ``[controller.options]`` table (for the paper's controller: its
            keys in ``[controller]``), a plain dict.
    """

    params: RobotParams
    path: ReferencePathLike
    dt: float
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class ControlOutput:
    """A tick's actuator targets, and what the controller wants recorded.

    ``targets`` (4, 4) rad/s as described in the module docstring; ``diagnostics`` name -> float
    or array, the same names and shapes every tick, logged under ``/controller/<name>``.
    """

    targets: np.ndarray
    diagnostics: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """The port: ``Cls(context)``, then ``step(measurement)`` once per control tick."""

    def step(self, measurement: Measurement) -> np.ndarray | ControlOutput:
        ...


class ControllerOutputError(ValueError):
    """A controller returned something that is not (4, 4) finite targets."""


def as_output(result: Any, name: str = "controller") -> ControlOutput:
    """A controller's return value as a :class:`ControlOutput`, its targets a (4, 4) float array.

    Raises :class:`ControllerOutputError` when the targets do not have that shape.
    """
    if not isinstance(result, ControlOutput):
        if hasattr(result, "targets"):
            result = ControlOutput(result.targets, getattr(result, "diagnostics", None) or {})
        else:
            result = ControlOutput(result)
    targets = np.asarray(result.targets, dtype=float)
    if targets.shape != TARGET_SHAPE:
        raise ControllerOutputError(f"{name}.step returned targets of shape {targets.shape}, expected {TARGET_SHAPE}")
    result.targets = targets
    return result
