"""The paper's controller: decoupled posture and trajectory control (paper Sec. III, Fig. 5).

Per control tick, from sensor measurements only (this module imports nothing from MuJoCo):

1. forward kinematics of the legs from the encoders (eq. 16), contact normals (Sec. III-D);
2. measured and desired posture (Sec. IV), posture feedback p_dot = Kp (p_d - p) (eq. 19-20);
   and, beyond the paper, contact keeping: the average-plane model sees three of the four contact
   heights' modes (zg, phi, psi); the fourth, the diagonal twist, is left by eq. 19 to drift
   after every twisted stretch of ground until two diagonal wheels carry the robot. With wheel
   force sensors the diagonal load imbalance is fed back (``load_gain``), without them the
   contacts can be pulled onto the average plane (``contact_gain``, off by default): the n row of
   eq. 10 gets a right-hand side, orthogonal to zg, phi and psi;
3. trajectory feedback v_t = Kt R_theta^T (u_d - u) (eq. 21-23);
4. the operational velocity (eq. 24): omega = D (phi_dot, psi_dot, theta_dot) (eq. 17-18),
   v = (Ry(psi) Rx(phi))^T (v_tx, v_ty, zg_dot), x_dot_i = p_dot[x_i];
5. the inverse velocity model per leg (eq. 12-15): alpha_dot, beta_dot, omega, gamma;
6. saturation: one common scale on every leg's (alpha_dot, beta_dot, omega) so that none exceeds
   its actuator's speed limit; each leg's command keeps its direction and the legs stay consistent
   with one rigid platform motion. The steering follows its eq. 15 angle through a servo.

With ``controller.posture = false`` the legs are held at their nominal angles by a servo and the
same trajectory control drives and steers the wheels: the baseline that shows what posture
control buys.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config, field, load_config, to_dict
from ..errors import ConfigError
from . import vec3
from .inverse_velocity import inverse_velocity
from .levelling import GRAVITY, TwistLevelling, fill_unread, forces_from_efforts, gain_bound, normal_forces
from .kinematics import decoupling_rows, ground_angles, leg_kinematics, wheel_axle
from .posture import TWIST_MODE, Posture, desired_posture, estimate_normals, measure_posture, plane_residual, tilt_matrix, tilt_rows, twist_load
from .ports import CONTROLLERS, ControlOutput, ControllerContext, Measurement
from .trajectory import trajectory_feedback, wrap_angle


@dataclass
class PaperConfig(Config):
    """The paper's controller's options: the scenario's ``[controller.options]`` table (the short
    form of earlier versions, these keys in ``[controller]`` itself, is read too)."""

    posture: bool = field(True, doc="posture loop on (paper) or legs held at the nominal angles")
    kp: list[float] = field([2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0], unit="1/s",
                            doc="diagonal of Kp for (phi, psi, zg, x1..x4), eq. 19", length=7, ge=0.0, le=100.0)
    kt: list[float] = field([1.0, 1.0, 1.0], unit="1/s", doc="diagonal of Kt for (x, y, theta), eq. 23", length=3, ge=0.0, le=100.0)
    height: float | None = field(None, unit="m", doc="desired zg (default: the model's home posture)", gt=0.0, le=2.0)
    normals: str = field("average_plane", doc="contact normal estimate", choices=("average_plane", "per_wheel"))
    desired_posture: str = field("paper", doc="rule for the desired wheelbases: centre of mass over the contacts (paper), "
                                 "force-angle stability, or the measured centre of pressure on the contacts' centre "
                                 "(force_balance: the paper's Sec. IV force criterion; forces as levelling_source)",
                                 choices=("paper", "stability", "force_balance"))
    feedforward_path: bool = field(False, doc="add the path velocity to the trajectory loop (beyond the paper)")
    feedforward_slope: bool = field(False, doc="add the ground slope rate to the posture loop (beyond the paper)")
    steer_gain: float = field(5.0, unit="1/s", doc="steering servo gain toward the eq. 15 angle: 5/s closes half the "
                              "angle error a 10 Hz tick, a gain margin of 2 against a tick's delay (10/s, one whole "
                              "error a tick, limit-cycled on the DC motor servos: docs/plant.md)", gt=0.0, le=1000.0)
    hold_gain: float = field(5.0, unit="1/s", doc="leg servo gain holding nominal angles (posture off)", ge=0.0, le=1000.0)
    contact_gain: float = field(0.0, unit="1/s", doc="pulls the contacts onto their average plane (0: the paper as printed)", ge=0.0, le=100.0)
    load_gain: float = field(0.0, unit="m/s", doc="diagonal load balancing from wheel force sensors (0: off; needs sensors.force.enabled)", ge=0.0, le=10.0)
    levelling: str = field("off", doc="twist-mode force levelling (docs/levelling.md): off, from the wheel force "
                           "sensors, or from the leg servos' torques", choices=("off", "sensors", "torques"))
    levelling_gain: float | None = field(None, doc="twist loop gain K, stable below 2 / (1 + 2 c / (k T)) (1.0 at 10 Hz, "
                                         "0.33 at 50 Hz); default half that bound at the control period", ge=0.0, le=20.0)
    levelling_stiffness: float | None = field(None, unit="N/m", doc="the legs' stiffness along the normal k (default: "
                                              "the model's leg suspension, as the robot's parameters give it)", gt=0.0)
    levelling_damping: float | None = field(None, unit="N s/m", doc="the legs' damping along the normal c (default: "
                                            "the model's leg suspension)", ge=0.0)
    force_source: str = field("auto", doc="forces for force_balance when levelling is off: auto (sensors if "
                              "present, else torques), sensors, torques", choices=("auto", "sensors", "torques"))
    min_contact_speed: float = field(0.02, unit="m/s", doc="below this contact speed the steering is held", ge=0.0)


PAPER_KEYS = tuple(PaperConfig.__dataclass_fields__)


def check_paper_sensors(cfg: PaperConfig, force_enabled: bool, source: str, prefix: str = "controller.options") -> None:
    """What the paper's controller is told to read must be there: the wheel force sensors for
    ``normals = 'per_wheel'``, ``levelling = 'sensors'`` and ``force_source = 'sensors'`` (with the
    force balance and no levelling). Refused when the scenario is loaded, not at the first tick."""
    if force_enabled:
        return
    if cfg.normals == "per_wheel":
        raise ConfigError(source, f"{prefix}.normals", "'per_wheel' needs sensors.force.enabled = true")
    if cfg.levelling == "sensors":
        raise ConfigError(source, f"{prefix}.levelling", "'sensors' reads the wheel force sensors: set "
                          "sensors.force.enabled = true, or levelling = 'torques' (the servos' torques) or 'off'")
    if cfg.desired_posture == "force_balance" and cfg.levelling == "off" and cfg.force_source == "sensors":
        raise ConfigError(source, f"{prefix}.force_source", "'sensors' reads the wheel force sensors: set "
                          "sensors.force.enabled = true, or force_source = 'torques' or 'auto'")


def paper_options(cfg: PaperConfig) -> dict[str, Any]:
    """The paper's keys of a config (the scenario's ``[controller]`` table) as the controller's options."""
    d = to_dict(cfg)
    return {k: d[k] for k in PAPER_KEYS if k in d}


@dataclass
class PaperOutput(ControlOutput):
    """The paper controller's targets, and what it computed on the way (its diagnostics)."""

    posture: Posture = None
    desired: Posture = None
    normals: np.ndarray = None  # (4, 3) in R
    contacts: np.ndarray = None  # (4, 3) estimated contact points in R
    gamma_target: np.ndarray = None  # (4,) rad
    tracking_error: np.ndarray = None  # (3,) Delta zeta (eq. 22)
    reference: np.ndarray = None  # (3,) u_d
    scale: float = 1.0  # saturation scale applied (1: none)
    twist_force: float = 0.0  # N, the twist (internal) force the levelling read (0: off)

    def __post_init__(self):
        self.diagnostics = {"posture": self.posture.vector(), "desired": (self.desired.phi, self.desired.psi, self.desired.zg),
                            "normals": self.normals, "gamma_target": self.gamma_target,
                            "tracking_error": self.tracking_error, "reference": self.reference, "scale": self.scale,
                            "twist_force": self.twist_force}


@CONTROLLERS.register("paper")
class PaperController:
    """Decoupled posture and trajectory controller of Grand et al. (ICRA 2004).

    Built as ``PaperController(context)``; its options are :class:`PaperConfig`'s keys.
    """

    @classmethod
    def paper_config(cls, options, source: str = "controller options", prefix: str = "") -> PaperConfig:
        """The options (``[controller.options]``) as the paper's config: checked when the scenario
        loads, each error naming ``<prefix>.<key>``. A subclass with keys of its own checks
        those too, and returns the paper's part (the preview controller's does)."""
        return load_config(PaperConfig, dict(options), source, prefix)

    def __init__(self, context: ControllerContext):
        cfg = context.options
        if not isinstance(cfg, PaperConfig):
            cfg = load_config(PaperConfig, dict(cfg), "controller options")
        params = context.params
        self.params = params
        self.cfg = cfg
        self.path = context.path
        self.ctrl_dt = context.dt
        home = leg_kinematics(params, params.home[:, 0], params.home[:, 1])
        self.x_nominal = home.centre[:, 0].copy()
        self.height = cfg.height if cfg.height is not None else float(-(home.centre[:, 2] - params.rw).mean())
        self.kp = np.asarray(cfg.kp, float)
        self._kp = self.kp.tolist()
        self.kt = np.asarray(cfg.kt, float)
        self._limits = params.speed_limit[:, [0, 1, 3]].tolist()  # alpha, beta, omega per leg
        self._steer_limit = params.speed_limit[:, 2].tolist()
        self.gamma_target: np.ndarray | None = None
        self.prev_slope: tuple[float, float] | None = None
        self.levelling = None
        if cfg.levelling != "off":
            stiffness, damping = self._leg_compliance(params, cfg)
            bound = gain_bound(stiffness, damping, self.ctrl_dt)
            gain = 0.5 * bound if cfg.levelling_gain is None else cfg.levelling_gain
            self.levelling = TwistLevelling(gain, stiffness, damping, self.ctrl_dt)
        source = cfg.levelling if cfg.levelling != "off" else cfg.force_source
        self.force_source = source if (cfg.levelling != "off" or cfg.desired_posture == "force_balance") else None

    def estimate(self, meas: Measurement):
        """What a tick's commands start from: the legs' kinematics (eq. 5-8), the contact normals, the
        measured posture and contact points (Sec. III-D), the wheels' normal forces, the desired
        posture (Sec. IV), the trajectory feedback v_t, its error Delta zeta and the reference u_d
        (eq. 21-23), and the tilt rows of the measured attitude. Shared with the controllers built on this one."""
        p, cfg = self.params, self.cfg
        if self.gamma_target is None:
            self.gamma_target = meas.gamma.copy()
        legs = leg_kinematics(p, meas.alpha, meas.beta)
        sigma = wheel_axle(legs, p, meas.gamma) if cfg.normals == "per_wheel" else None
        normals = estimate_normals(p, legs, meas.phi, meas.psi, cfg.normals, meas.forces, sigma)
        posture, points = measure_posture(p, legs, normals, meas.phi, meas.psi)
        fn = self._normal_forces(meas, legs, normals)
        desired = desired_posture(p, legs, points, posture, self.height, self.x_nominal, cfg.desired_posture, fn)

        u = np.array([meas.x, meas.y, meas.theta])
        u_d, u_d_dot = self.path.sample(meas.time)
        vt, err = trajectory_feedback(u, u_d, u_d_dot, self.kt, cfg.feedforward_path)
        return legs, normals, posture, points, fn, desired, vt, err, u_d, tilt_rows(meas.phi, meas.psi)

    def step(self, meas: Measurement) -> PaperOutput:
        p, cfg = self.params, self.cfg
        legs, normals, posture, points, fn, desired, vt, err, u_d, tilt = self.estimate(meas)
        vx, vy, theta_dot = vt.tolist()
        if cfg.posture:
            # eq. 19: p_dot = Kp (p_d - p), p = (phi, psi, zg, x_1..x_4)
            error = [desired.phi - posture.phi, desired.psi - posture.psi, desired.zg - posture.zg]
            error += (desired.x - posture.x).tolist()
            p_dot = list(map(operator.mul, self._kp, error))
            if cfg.feedforward_slope:
                p_dot[0], p_dot[1] = np.add(p_dot[:2], self._slope_rate(normals[0], tilt)).tolist()
            rates = (p_dot[0], p_dot[1], theta_dot)
            v = vec3.tmatvec(tilt, (vx, vy, p_dot[2]))  # zg_dot ~ v_z (eq. 20)
            x_dot, leg_rates = p_dot[3:], None
            normal_rate = self._contact_keeping(points, normals, meas.forces)
            level = self.levelling.rate(fn, points) if self.levelling is not None else None
            if level is not None:
                normal_rate = level if normal_rate is None else normal_rate + level
        else:
            rates = (0.0, 0.0, theta_dot)
            v = vec3.tmatvec(tilt, (vx, vy, 0.0))
            hold = cfg.hold_gain * (p.home - np.stack([meas.alpha, meas.beta], -1))
            x_dot, leg_rates, normal_rate = None, hold, None
        w = vec3.matvec(decoupling_rows(meas.phi, meas.psi), rates)  # eq. 17-18, 24
        sol = inverse_velocity(p, legs, normals, v, w, x_dot, self.gamma_target, cfg.min_contact_speed, leg_rates,
                               normal_rate)
        self.gamma_target = sol.gamma

        # one common scale keeps every leg's command within its speed limits (alpha, beta, omega);
        # the steering follows its angle through a rate-limited servo
        cmd = list(zip(sol.alpha_dot.tolist(), sol.beta_dot.tolist(), sol.omega.tolist()))
        peak = 0.0
        for (a, b, om), (limit_a, limit_b, limit_w) in zip(cmd, self._limits):
            peak = max(peak, abs(a) / limit_a, abs(b) / limit_b, abs(om) / limit_w)
        scale = 1.0 if peak <= 1.0 else 1.0 / peak
        rows = []
        for (a, b, om), g, g_meas, lim in zip(cmd, sol.gamma.tolist(), meas.gamma.tolist(), self._steer_limit):
            g_dot = cfg.steer_gain * wrap_angle(g - g_meas)
            rows.append((a * scale, b * scale, lim if g_dot > lim else -lim if g_dot < -lim else g_dot, om * scale))
        targets = np.array(rows)
        twist = self.levelling.force if self.levelling is not None else 0.0
        return PaperOutput(targets, None, posture, desired, normals, points, sol.gamma.copy(), err, u_d, scale, twist)

    @staticmethod
    def _leg_compliance(params, cfg: PaperConfig) -> tuple[float, float]:
        """The twist loop's k and c: the options where set, else the robot's leg suspension."""
        stiffness = params.suspension_stiffness if cfg.levelling_stiffness is None else cfg.levelling_stiffness
        damping = params.suspension_damping if cfg.levelling_damping is None else cfg.levelling_damping
        if stiffness <= 0.0:
            raise ValueError(f"levelling = {cfg.levelling!r} needs the legs' stiffness, and the robot's legs are rigid "
                             "(no suspension): set levelling_stiffness (and levelling_damping), or levelling = 'off'")
        return stiffness, damping

    def _normal_forces(self, meas: Measurement, legs, normals: np.ndarray) -> np.ndarray | None:
        """The wheels' normal forces (4,) N for levelling and force_balance, from the chosen source."""
        source = self.force_source
        if source is None:
            return None
        if source == "auto":
            source = "sensors" if meas.forces is not None else "torques"
        if source == "sensors":
            if meas.forces is None:
                raise ValueError("levelling = 'sensors' needs the wheel force sensors (sensors.force.enabled = true)")
            return normal_forces(meas.forces, normals)
        if meas.efforts is None:
            raise ValueError("levelling = 'torques' needs the servos' torques (Measurement.efforts)")
        f, ok = forces_from_efforts(self.params, legs, normals, meas.efforts, meas.phi, meas.psi, meas.alpha, meas.beta)
        g_n = float(normals[0] @ tilt_matrix(meas.phi, meas.psi)[2]) * GRAVITY  # g along the normal
        return fill_unread(normal_forces(f, normals), ok, self.params.total_mass * g_n)

    def _contact_keeping(self, points: np.ndarray, normals: np.ndarray, forces: np.ndarray | None) -> np.ndarray | None:
        """Normal speeds (m/s) of the contacts that keep all four wheels on the ground.

        With wheel force sensors: the overloaded diagonal retracts and the other extends, in
        proportion to the diagonal load imbalance (``load_gain``, m/s per unit imbalance): the
        paper's future work, meant for twisted ground too, but on this rigid model the load flips
        between diagonals within a millimetre and it limit-cycles (README). Without: each contact
        is pulled back onto the average plane (``contact_gain``), right on planar ground, wrong on
        twisted. Both are off by default.
        """
        cfg = self.cfg
        if cfg.load_gain <= 0 and cfg.contact_gain <= 0:
            return None
        rate = np.zeros(4)
        if forces is not None and cfg.load_gain > 0:
            rate += cfg.load_gain * twist_load(forces, normals) * TWIST_MODE * 2.0
        if cfg.contact_gain > 0:
            rate -= cfg.contact_gain * plane_residual(points, normals)
        return rate if np.any(rate) else None

    def _slope_rate(self, normal: np.ndarray, tilt: vec3.Mat) -> np.ndarray:
        """Feedforward (beyond the paper): the rate of the ground's roll and pitch from the contact plane."""
        pitch, roll = ground_angles(np.array(vec3.matvec(tilt, tuple(normal.tolist()))))  # ground normal in the yaw-aligned world frame
        slope = (float(roll), float(pitch))
        prev, self.prev_slope = self.prev_slope, slope
        if prev is None:
            return np.zeros(2)
        # keeping the platform level while the ground turns needs the legs to counter-rotate
        return -np.array([slope[0] - prev[0], slope[1] - prev[1]]) / self.ctrl_dt
