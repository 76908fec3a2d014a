"""The sensors' configs (``[sensors.*]``): noise, bias, resolution, which sensors exist."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

from ..config import Config, field, registered_attr, registered_tables
from ..errors import ConfigError


@dataclass
class InclinometerConfig(Config):
    """The inclinometer (``[sensors.inclinometer]``): the roll and pitch the posture feedback
    (eq. 19) is closed on, from the accelerometer low-passed as on the robot, or ideal, or
    gyro-aided; plus white noise and a constant bias."""

    mode: str = field("filtered", doc="'filtered': accelerometer and low-pass (the paper's); 'ideal': the true angles; "
                      "'complementary': gyro-aided (integrated gyro high-passed, accelerometer low-passed, at the sample rate)",
                      choices=("filtered", "ideal", "complementary"))
    cutoff_hz: float = field(5.0, unit="Hz", doc="'filtered': first-order low-pass cut-off", gt=0.0, le=500.0)
    time_constant: float = field(1.0, unit="s", doc="'complementary': crossover time constant (gyro above 1/(2 pi tau), accelerometer below)", gt=0.0, le=100.0)
    noise_deg: float = field(0.1, unit="deg", doc="white noise std on each angle", ge=0.0, le=10.0)
    bias_deg: list[float] = field([0.0, 0.0], unit="deg", doc="constant [roll, pitch] bias", length=2, ge=-10.0, le=10.0)


@dataclass
class ImuConfig(Config):
    """The IMU at the ``imu`` site (G, aligned with R): 3-axis gyro and accelerometer, sampled at
    ``run.sample_rate``. Each reading = truth + bias + white noise; the bias = ``*_bias`` + a turn-on
    offset drawn from the run's seed (std ``*_bias_sigma``) + a random walk (``*_bias_walk``).
    The complementary inclinometer uses it whether or not ``enabled``."""

    enabled: bool = field(False, doc="give the controller measurement.gyro and measurement.accel")
    gyro_noise: float = field(0.003, unit="rad/s", doc="gyro white noise std per sample (at run.sample_rate)", ge=0.0, le=1.0)
    gyro_bias: list[float] = field([0.0, 0.0, 0.0], unit="rad/s", doc="gyro constant bias [x, y, z]", length=3, ge=-1.0, le=1.0)
    gyro_bias_sigma: float = field(0.002, unit="rad/s", doc="gyro turn-on bias std per axis (drawn from run.seed)", ge=0.0, le=1.0)
    gyro_bias_walk: float = field(1e-4, unit="rad/s/sqrt(s)", doc="gyro bias random-walk intensity", ge=0.0, le=0.1)
    accel_noise: float = field(0.02, unit="m/s^2", doc="accelerometer white noise std per sample", ge=0.0, le=10.0)
    accel_bias: list[float] = field([0.0, 0.0, 0.0], unit="m/s^2", doc="accelerometer constant bias [x, y, z]", length=3, ge=-5.0, le=5.0)
    accel_bias_sigma: float = field(0.02, unit="m/s^2", doc="accelerometer turn-on bias std per axis (drawn from run.seed)", ge=0.0, le=5.0)
    accel_bias_walk: float = field(1e-3, unit="m/s^2/sqrt(s)", doc="accelerometer bias random-walk intensity", ge=0.0, le=1.0)


@dataclass
class EncoderConfig(Config):
    """The joint encoders (``[sensors.encoders]``): the 16 joint angles the controller's kinematics
    (eq. 8-16) are evaluated at, quantised and noisy."""

    resolution: float = field(0.0015, unit="rad", doc="quantisation step (0: none)", ge=0.0, le=0.1)
    noise: float = field(0.0, unit="rad", doc="white noise std", ge=0.0, le=0.1)


@dataclass
class LocalisationConfig(Config):
    """The localisation (``[sensors.localisation]``): the pose u = (x, y, theta) the trajectory
    feedback (eq. 21-23) compares with u_d, with white noise and a random-walk drift."""

    noise_xy: float = field(0.0, unit="m", doc="white noise std on x and y", ge=0.0, le=1.0)
    noise_yaw_deg: float = field(0.0, unit="deg", doc="white noise std on yaw", ge=0.0, le=30.0)
    drift_xy: float = field(0.0, unit="m/sqrt(s)", doc="random-walk drift intensity on x and y", ge=0.0, le=1.0)


@dataclass
class ForceConfig(Config):
    """The wheel force sensors (``[sensors.force]``): the contact forces at each wheel, off by
    default (the paper's robot had none; its conclusion asks for them)."""

    enabled: bool = field(False, doc="3-axis force sensor at each wheel (needed by normals = 'per_wheel')")
    noise: float = field(0.2, unit="N", doc="white noise std per axis", ge=0.0, le=100.0)


@dataclass
class EffortConfig(Config):
    """The servos' output torques (``measurement.efforts``), as a motor-current sensor gives them: on
    the DC motor servos derived from the measured currents (``[sensors.currents]``), on the other
    servo options the simulator's torques with this noise."""

    noise: float = field(0.2, unit="N m", doc="white noise std on each servo torque, servo options other than "
                         "'dcmotor' (0: the simulator's exact torques; the DC motors' come from the currents)",
                         ge=0.0, le=100.0)


@dataclass
class CurrentConfig(Config):
    """The motor currents (``measurement.currents``), as the amplifiers' current sensors give them:
    filled under ``plant.servo = "dcmotor"`` only (None otherwise)."""

    noise: float = field(0.01, unit="A", doc="white noise std on each motor current (0: the simulator's exact currents)",
                         ge=0.0, le=10.0)


@dataclass
class SensorsConfig(Config):
    """All the sensors (``[sensors]``): one table each."""

    inclinometer: InclinometerConfig = dataclasses.field(default_factory=InclinometerConfig)
    encoders: EncoderConfig = dataclasses.field(default_factory=EncoderConfig)
    localisation: LocalisationConfig = dataclasses.field(default_factory=LocalisationConfig)
    force: ForceConfig = dataclasses.field(default_factory=ForceConfig)
    imu: ImuConfig = dataclasses.field(default_factory=ImuConfig)
    efforts: EffortConfig = dataclasses.field(default_factory=EffortConfig)
    currents: CurrentConfig = dataclasses.field(default_factory=CurrentConfig)
    # the registered sensors' tables ([sensors.<name>], hylos_sim.plant.sensors.SENSORS), by name
    registered: dict[str, Any] = registered_tables()
    TABLES: ClassVar[dict[str, type]] = {}

    __getattr__ = registered_attr  # sc.sensors.<name>: a registered sensor's config


@dataclass
class PlantConfig(Config):
    """The plant's idealisations and physical options (``[plant]``); the defaults are the model's own."""

    suspension_stiffness: float | None = field(None, unit="N/m", doc="each leg's suspension along the shank (0: rigid legs, an idealisation; default: models/hylos.xml)", ge=0.0, le=1e6)
    suspension_damping: float | None = field(None, unit="N s/m", doc="each leg's suspension damping (default: models/hylos.xml)", ge=0.0, le=1e5)
    servo: str = field("dcmotor", doc="'dcmotor' (the default): MuJoCo's DC motor from the datasheet figures of "
                       "models/servos.toml (torque-speed line, current limit, winding temperature, current sensing); "
                       "'first_order' (an idealisation): the gearmotor servos of models/hylos.xml, a 10 ms first-order "
                       "velocity loop with fixed speed and torque limits ('model': its old name); 'ideal' (an "
                       "idealisation): the old plant's servos, no velocity-loop filter, kv 300 on the legs, armature "
                       "0.05, the old limits",
                       choices=("first_order", "model", "dcmotor", "ideal"))
    supply_voltage: float | None = field(None, unit="V", doc="'dcmotor': the battery's voltage (a weak battery lowers "
                                         "the speed limit; default: models/servos.toml, 24 V)", gt=0.0, le=100.0)
    ambient_temperature: float | None = field(None, unit="degC", doc="'dcmotor': the air around the motors, where the "
                                              "winding temperature starts (default: models/servos.toml, 25 C)",
                                              ge=-40.0, le=100.0)

    # the link from the controller to the amplifiers (hylos_sim/remote/transport.py, docs/protocol.md)
    transport_latency: float = field(0.0, unit="s", doc="a command's delay to the amplifiers, which latch one a control "
                                     "tick: rounded up to whole control periods (the delay within a tick: run.latency)",
                                     ge=0.0, le=10.0)
    transport_jitter: float = field(0.0, unit="s", doc="a uniform extra delay in [0, jitter) drawn per tick from the "
                                    "run's seed", ge=0.0, le=10.0)
    transport_drop: float = field(0.0, doc="the probability that a tick's command is lost (drawn from the run's seed); "
                                  "a late or lost command leaves the last one in force", ge=0.0, lt=1.0)

    @property
    def transport_on(self) -> bool:
        return bool(self.transport_latency or self.transport_jitter or self.transport_drop)

    def validate(self, source: str, prefix: str) -> None:
        """Refuse the DC motor's keys with another servo, and a supply too low to reach a servo's current limit."""
        for key in ("supply_voltage", "ambient_temperature"):
            if getattr(self, key) is not None and self.servo != "dcmotor":
                where = f"{prefix}.{key}" if prefix else key
                raise ConfigError(source, where, f"applies to servo = 'dcmotor' only (servo is {self.servo!r})")
        if self.servo == "dcmotor" and self.supply_voltage is not None:
            from .model import dc_figures  # the figures of models/servos.toml

            for sv in dc_figures().servos.values():
                need = sv.R * sv.torque_limit / sv.K  # the copper's drop at the current limit, at stall
                if self.supply_voltage <= need:
                    where = f"{prefix}.supply_voltage" if prefix else "supply_voltage"
                    raise ConfigError(source, where, f"{self.supply_voltage:g} V cannot hold a {sv.joint_class} servo at its "
                                      f"current limit (needs more than {need:.3g} V)")
