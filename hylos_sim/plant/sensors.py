"""Sensors: the only things the controller sees.

* :class:`Imu`: 3-axis gyro and accelerometer at the ``imu`` site, in R, sampled at
  ``run.sample_rate``, with noise, bias and bias random walk (``measurement.gyro``, ``.accel``).
* :class:`Inclinometer`: 2-axis (roll phi, pitch psi) from the simulated accelerometer at the
  ``imu`` site, sampled at ``run.sample_rate``, first-order low-pass, white noise and bias; or
  ``complementary``: gyro-aided; or ``ideal``: the true angles.
* :class:`Encoders`: alpha, beta, gamma per leg from the ``jointpos`` sensors, quantised, noisy.
* :class:`Localisation`: (x_p, y_p, theta) from ground truth, with noise and random-walk drift.
* :class:`ForceSensors`: 3-axis wheel-ground force at each wheel, in the platform frame.
* the motor currents (``measurement.currents``, DC motor servos only): the servos' torques over
  eta K (the motor's current behind its gear) plus white noise ``sensors.currents.noise`` (A).
* the servos' output torques (``measurement.efforts``): on the DC motor servos derived from the
  measured currents, eta K i, so their noise is the current sensor's through eta K; on the other
  servo options ``d.actuator_force`` plus white noise ``sensors.efforts.noise`` (N m).

MuJoCo's sensor ``noise`` attribute does nothing since 3.1.4: noise is added here, from one
seeded ``np.random.Generator``.

A new sensor is one class registered with ``@SENSORS.register("name")``: its config (the table
``[sensors.<NAME>]``), built as ``Cls(model, cfg, sample_dt, rng)`` where the scenario enables it
(``cfg.enabled``; its noise from a generator of its own, spawned from the run's after the built-in
ones', so that theirs stay what they were), read each tick as ``read(d, idx, measurement)`` into
``measurement.<NAME>`` (docs/extending.md).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import mujoco
import numpy as np

from ..control.kinematics import GRAVITY, LEGS, euler_from_matrix
from ..control.ports import SENSOR_FIELDS, Measurement
from ..registry import Registry
from .model import Indices, dc_current_scale, dc_servos_of
from .config import SensorsConfig
from .views import DataViews, grid_view



class NormalBlocks:
    """A generator's standard normal draws, made ``block`` at a time and handed out in order.

    ``standard_normal(size)`` gives what ``rng.standard_normal(size)`` gives (times ``scale``,
    when one is set: the block is scaled once, each product the one a caller would compute):
    numpy's Generator fills an array one draw after another from its bit stream, so n numbers
    taken from blocks are the n numbers that calls for them would have drawn, in the same order
    (tests/test_sensors.py holds it). The sensors draw a few numbers each, every tick; on the
    loop's cold caches a call into the generator costs several microseconds, a slice of a block
    a fraction of that. What is handed out is a read-only view of the block. The generator is
    drawn ahead of what was taken: nothing else may draw from it.
    """

    def __init__(self, rng: np.random.Generator, block: int = 4096, scale: float | None = None):
        self.rng, self.block, self.scale = rng, block, scale
        self._buf = np.empty(0)
        self._at = 0

    def standard_normal(self, size=None):
        n = 1 if size is None else size if type(size) is int else math.prod(size)
        a = self._at
        b = a + n
        if b > len(self._buf):
            fresh = self.rng.standard_normal(max(self.block, n))
            if self.scale is not None:
                fresh = self.scale * fresh
            self._buf = np.concatenate([self._buf[a:], fresh])  # what was drawn and not taken comes first
            self._buf.flags.writeable = False
            a, b = 0, n
        self._at = b
        if size is None:
            return float(self._buf[a])
        out = self._buf[a:b]
        return out if type(size) is int else out.reshape(size)


def tilt_from_specific_force(f: np.ndarray) -> tuple[float, float]:
    """(phi, psi) from the specific force in the platform frame at rest: f = R^T (0, 0, g).

    With R = Rz Ry(psi) Rx(phi), R^T e_z = (-sin psi, sin phi cos psi, cos phi cos psi).
    """
    fx, fy, fz = f.tolist()
    return math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz))


def _sensor_block(d: mujoco.MjData, adr: np.ndarray):
    """A function giving ``d.sensordata[adr]`` for a 2-D ``adr``: a view made once where the
    addresses step evenly (:func:`.grid_view`; the encoders' and the wheel force sensors' do), a
    gather otherwise."""
    data = d.sensordata
    view = grid_view(data, adr)
    if view is not None:
        return lambda: view
    adr = np.ascontiguousarray(adr)
    return lambda: data[adr]


def true_attitude(d: mujoco.MjData, idx: Indices) -> tuple[float, float, float]:
    """(theta, psi, phi) of the platform from the simulator state."""
    return euler_from_matrix(d.xmat[idx.platform].reshape(3, 3))


class Imu:
    """3-axis gyro and accelerometer at the ``imu`` site, in the platform frame R, at the sample rate.

    Each reading is the truth plus a bias and white noise (``[sensors.imu]``); the bias is the
    configured constant, a turn-on offset drawn once from the run's generator, and a random walk
    advanced at every sample. The accelerometer's truth is the specific force averaged over the
    sample period (an integrating ADC, as the inclinometer's); the gyro's the angular velocity at
    the sample instant. ``gyro`` and ``accel`` hold the latest readings (the one at the last read).
    """

    def __init__(self, cfg, sample_dt: float, rng: np.random.Generator):
        self.cfg, self.rng, self.sample_dt = cfg, rng, sample_dt
        self.gyro_bias = np.asarray(cfg.gyro_bias, float) + cfg.gyro_bias_sigma * rng.standard_normal(3)
        self.accel_bias = np.asarray(cfg.accel_bias, float) + cfg.accel_bias_sigma * rng.standard_normal(3)
        root = math.sqrt(sample_dt)
        self._scale = np.array([cfg.gyro_bias_walk * root, cfg.accel_bias_walk * root, cfg.gyro_noise, cfg.accel_noise])
        self.gyro: np.ndarray | None = None
        self.accel: np.ndarray | None = None

    def sample(self, w: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Readings of k samples: true angular velocity ``w`` (k, 3) rad/s and specific force ``f``
        (k, 3) m/s^2, both in R; returns the measured (k, 3) arrays, oldest first."""
        draws = self.rng.standard_normal((len(w), 4, 3)) * self._scale[None, :, None]
        gb = self.gyro_bias + np.cumsum(draws[:, 0], axis=0)
        ab = self.accel_bias + np.cumsum(draws[:, 1], axis=0)
        self.gyro_bias, self.accel_bias = gb[-1].copy(), ab[-1].copy()
        wm, fm = w + gb + draws[:, 2], f + ab + draws[:, 3]
        self.gyro, self.accel = wm[-1].copy(), fm[-1].copy()
        return wm, fm


class _SampleBuffers:
    """:meth:`Inclinometer._samples`' buffers for one length and layout of its inputs, and the views
    of them it reads and writes, made once: the velocities ``v`` (k + 2, 3), orientations ``R``
    (k + 1, 3, 3) and velocity differences ``dv`` (k + 1, 3)."""

    __slots__ = ("v", "R", "dv", "v_mid", "v_last", "v_head", "v_tail", "R_head", "R_last", "dv_rows")

    def __init__(self, v: np.ndarray, R: np.ndarray, dv: np.ndarray):
        self.v, self.R, self.dv = v, R, dv
        self.v_mid, self.v_last, self.v_head, self.v_tail = v[1:-1], v[-1], v[:-1], v[1:]
        self.R_head, self.R_last = R[:-1], R[-1]
        self.dv_rows = dv[:, None, :]


class Inclinometer:
    """Roll and pitch: from the accelerometer at the ``imu`` site, or gyro-aided, or the truth.

    Each accelerometer sample is the reading averaged over the sample period, as an integrating ADC
    gives it: the mean of (a - g) over the period is (v1 - v0) / dt - g, so contact chatter above
    the sample rate is not aliased into the band.

    * ``filtered`` (the paper's): a first-order low-pass with cut-off ``cutoff_hz`` on the
      (noise-free) specific force, then the tilt; noise and bias are added at read-out.
    * ``complementary``: at every sample the attitude is propagated with the IMU's gyro (Euler
      angle rates from the body rates, trapezoidal) and pulled towards the accelerometer's tilt:
      x += dt rate; x = a x + (1 - a) tilt(f), a = tau / (tau + dt), tau = ``time_constant``: the
      integrated gyro high-passed, the accelerometer low-passed. Gyro and accelerometer readings
      carry the IMU's noise and bias (:class:`Imu`); the read-out noise and bias are added too.
    * ``ideal``: the true angles (plus the read-out noise and bias).

    The samples between two reads come from the simulator's probes (:meth:`feed`); the sample
    at the instant of a read is taken then, from the state.
    """

    def __init__(self, cfg, sample_dt: float, rng: np.random.Generator, imu: Imu | None = None):
        self.cfg = cfg
        self.rng = rng
        self.sample_dt = sample_dt
        self.imu = imu
        if cfg.mode == "complementary" and imu is None:
            raise ValueError("the complementary inclinometer needs an Imu")
        self.keep = np.exp(-2 * np.pi * cfg.cutoff_hz * sample_dt)  # first-order low-pass: y += (1 - keep)(f - y)
        self.blend = cfg.time_constant / (cfg.time_constant + sample_dt)  # complementary: weight of the gyro path
        self.filtered: np.ndarray | None = None
        self.estimate: np.ndarray | None = None  # complementary: (phi, psi)
        self._w_prev: np.ndarray | None = None
        self._v_prev: np.ndarray | None = None
        self._pending: tuple | None = None
        self._g = np.array([0.0, 0.0, GRAVITY])
        self._weights: dict[int, tuple[np.ndarray, float]] = {}  # filter weights and keep**k per number of samples
        self._work: dict[tuple, _SampleBuffers] = {}  # _samples' buffers by their inputs
        self._inv_dt = 1.0 / sample_dt
        self._still = cfg.noise_deg == 0 and not np.any(cfg.bias_deg)  # no noise or bias to add
        self._bias, self._noise = [math.radians(b) for b in cfg.bias_deg], math.radians(cfg.noise_deg)
        self._sampling = cfg.mode != "ideal" or imu is not None  # whether the samples are needed
        self._mode = cfg.mode  # read once: the loop's caches are cold
        # the imu site is at the platform's origin, aligned with it (checked in Indices): the free
        # joint's linear velocity (world frame) is the site's, its angular velocity (body frame) the site's
        self._views = DataViews(lambda d, idx: (d.qvel[idx.root_qvel: idx.root_qvel + 3],
                                                d.qvel[idx.root_qvel + 3: idx.root_qvel + 6],
                                                d.site_xmat[idx.imu_site].reshape(3, 3)))

    def feed(self, v: np.ndarray, R: np.ndarray, w: np.ndarray | None = None) -> None:
        """The samples since the last read, oldest first: the imu site's velocity (k, 3), world
        frame, its orientation (k, 3, 3) and (for the IMU) its angular velocity (k, 3) in R, at each
        sample instant."""
        if self._sampling:
            self._pending = (v, R, w)

    def _update(self, f: np.ndarray) -> None:
        """Run the filter over k samples at once: y_k = keep^k y_0 + sum_j (1 - keep) keep^(k-1-j) f_j."""
        k = len(f)
        weights = self._weights.get(k)
        if weights is None:
            weights = self._weights[k] = ((1.0 - self.keep) * self.keep ** np.arange(k - 1, -1, -1), self.keep**k)
        w, decay = weights
        self.filtered = decay * self.filtered + w @ f

    def _complementary(self, w: np.ndarray, f: np.ndarray) -> None:
        """Propagate the estimate over the k samples of gyro ``w`` and specific force ``f`` (measured)."""
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        tilt_phi, tilt_psi = np.arctan2(fy, fz), np.arctan2(-fx, np.hypot(fy, fz))
        if self.estimate is None:  # powered on at rest: start at the accelerometer's tilt
            self.estimate = np.array([tilt_phi[0], tilt_psi[0]])
            self._w_prev = w[0]
            w, tilt_phi, tilt_psi = w[1:], tilt_phi[1:], tilt_psi[1:]
        phi, psi = self.estimate.tolist()
        a, dt = self.blend, self.sample_dt
        w_prev = self._w_prev
        for j in range(len(w)):
            p, q, r = (0.5 * (w_prev + w[j])).tolist()
            s, c = math.sin(phi), math.cos(phi)
            phi_dot = p + (q * s + r * c) * math.tan(psi)
            psi_dot = q * c - r * s
            phi = a * (phi + dt * phi_dot) + (1.0 - a) * tilt_phi[j]
            psi = a * (psi + dt * psi_dot) + (1.0 - a) * tilt_psi[j]
            w_prev = w[j]
        self._w_prev = w_prev
        self.estimate = np.array([phi, psi])

    def _samples(self, d: mujoco.MjData, idx: Indices) -> tuple[np.ndarray, np.ndarray | None]:
        """True specific force (k, 3) and angular velocity (k, 3) in R of the samples since the last
        read and of this one (at the first read: this one only, at rest: f = R^T g); the angular
        velocity None after the first read when there is no IMU to read it."""
        v_now, w_now, R_now = self._views.get(d, idx)
        if self._v_prev is None:
            f, w = (R_now.T @ self._g)[None], w_now[None].copy()
            self._v_prev = v_now.copy()  # MjData's memory changes as MuJoCo steps
        else:
            v, R, w = self._pending or (np.empty((0, 3)), np.empty((0, 3, 3)), np.empty((0, 3)))
            # the velocities v_prev, v..., v_now (k + 2, 3), the orientations R..., R_now (k + 1, 3, 3)
            # and dv = (v[1:] - v[:-1]) / dt + g (k + 1, 3), in buffers kept from the first read with
            # inputs of this length and layout and refilled in place (nothing else keeps a view of
            # them). The orientations' buffer runs sample after sample for each entry (a (3, 3, k + 1)
            # array transposed), whatever the layout R comes in: numpy computes the product below on
            # that layout with its own loop rather than BLAS, and its rounding is the readings'.
            key = (len(v), v.strides, R.strides)
            buf = self._work.get(key)
            if buf is None:
                vs = np.concatenate([self._v_prev[None], v, v_now[None]])
                Rs = np.empty((3, 3, len(R) + 1)).transpose(2, 0, 1)
                Rs[:-1], Rs[-1] = R, R_now
                buf = self._work[key] = _SampleBuffers(vs, Rs, (vs[1:] - vs[:-1]) * self._inv_dt + self._g)
            else:
                buf.v[0] = self._v_prev  # first: v_prev may be this buffer's last row
                buf.v_mid[...], buf.v_last[...] = v, v_now
                buf.R_head[...], buf.R_last[...] = R, R_now
                np.subtract(buf.v_tail, buf.v_head, out=buf.dv)
                buf.dv *= self._inv_dt
                buf.dv += self._g
            f = (buf.dv_rows @ buf.R)[:, 0]  # R^T (a - g): the specific force in the site frame
            if self.imu is None:  # the gyro samples are the IMU's only
                w = None
            else:
                if w is None:
                    w = np.full((len(R), 3), np.nan)  # fed without gyro samples
                w = np.concatenate([w, w_now[None]])
            self._v_prev = buf.v_last  # the next read copies it out before refilling the buffer
        self._pending = None
        return f, w

    def read(self, d: mujoco.MjData, idx: Indices) -> tuple[float, float]:
        if self._sampling:
            f, w = self._samples(d, idx)
            if self.imu is not None:
                wm, fm = self.imu.sample(w, f)
        if self._mode == "ideal":
            _, psi, phi = true_attitude(d, idx)
        elif self._mode == "complementary":
            self._complementary(wm, fm)
            phi, psi = self.estimate.tolist()
        else:
            if self.filtered is None:  # powered on at rest: the filter starts at the gravity reading
                self.filtered = f[0]
            else:
                self._update(f)
            phi, psi = tilt_from_specific_force(self.filtered)
        if self._still:
            return phi, psi
        z_phi, z_psi = self.rng.standard_normal(2).tolist()  # scaled as floats: the same products as numpy's
        return phi + self._bias[0] + self._noise * z_phi, psi + self._bias[1] + self._noise * z_psi


class Encoders:
    def __init__(self, cfg, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self._views = DataViews(lambda d, idx: _sensor_block(d, idx.encoder.reshape(4, 4)[:, :3]))
        self._noise, self._step = cfg.noise, cfg.resolution  # read once: the loop's caches are cold
        self._per_step = 1.0 / cfg.resolution if cfg.resolution > 0 else 0.0

    def read(self, d: mujoco.MjData, idx: Indices) -> np.ndarray:
        """(4, 3) alpha, beta, gamma per leg (a new array)."""
        q = self._views.get(d, idx)()  # the readings, in MjData (a view) or gathered
        if self._noise > 0:
            q = q + self._noise * self.rng.standard_normal(q.shape)
        if self._step > 0:
            q = np.rint(q * self._per_step) * self._step
        elif self._noise == 0:
            q = np.array(q)  # the readings as they are: a copy, not MjData's memory
        return q


class Localisation:
    def __init__(self, cfg, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self.drift = np.zeros(2)
        self.last_time = 0.0
        self._views = DataViews(lambda d, idx: (d.xmat[idx.platform].reshape(3, 3), d.xpos[idx.platform]))
        self._exact = cfg.drift_xy == 0 and cfg.noise_xy == 0 and cfg.noise_yaw_deg == 0  # the truth, nothing drawn

    def read(self, d: mujoco.MjData, idx: Indices) -> tuple[float, float, float]:
        R, pos = self._views.get(d, idx)
        theta, _, _ = euler_from_matrix(R)
        x, y, _ = pos.tolist()
        t = d.time
        dt = max(t - self.last_time, 0.0)
        self.last_time = t
        if self._exact:
            return x, y, theta
        c = self.cfg
        if c.drift_xy > 0:
            self.drift += c.drift_xy * np.sqrt(dt) * self.rng.standard_normal(2)
        if c.drift_xy > 0 or c.noise_xy > 0:
            nxy = self.drift + (c.noise_xy * self.rng.standard_normal(2) if c.noise_xy > 0 else 0.0)
            x, y = x + float(nxy[0]), y + float(nxy[1])
        if c.noise_yaw_deg > 0:
            theta += math.radians(c.noise_yaw_deg) * float(self.rng.standard_normal())
        return x, y, theta


class ForceSensors:
    """3-axis force sensor at each wheel: the ground's force on the wheel, in the platform frame.

    Read from the model's ``<leg>_contact`` sensors (net contact force, world-aligned, as the
    wheel pushes on the ground), with white noise.
    """

    def __init__(self, m: mujoco.MjModel, cfg, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self.adr = np.array([m.sensor(f"{leg}_contact").adr[0] for leg in LEGS])[:, None] + np.arange(1, 4)
        self._views = DataViews(lambda d, idx: (_sensor_block(d, self.adr), d.xmat[idx.platform].reshape(3, 3)))
        self._noise = cfg.noise

    def read(self, d: mujoco.MjData, idx: Indices) -> np.ndarray:
        forces, R = self._views.get(d, idx)
        f = -forces() @ R  # world -> platform frame: R^T f
        return f + self._noise * self.rng.standard_normal((len(LEGS), 3))


def _sensor(name: str, cls: type) -> None:
    """A sensor's name is its table ``[sensors.<name>]`` and its field ``measurement.<name>``
    (``cls.NAME``, set here); ``cls.CONFIG`` its config class (a :class:`Config` with an
    ``enabled`` key); ``cls(model, cfg, sample_dt, rng)`` builds it and
    ``read(d, idx, measurement) -> value`` reads it each control tick, after the built-in sensors
    (``measurement`` holds their readings: the localisation's pose, say)."""
    taken = {f.name for f in dataclasses.fields(SensorsConfig)} | {f.name for f in dataclasses.fields(Measurement)}
    if name in taken or not name.isidentifier():
        raise ValueError(f"sensor name {name!r} is taken or not an identifier")
    if cls.__dict__.get("NAME", name) != name:
        raise ValueError(f"sensor {name!r}: {cls.__name__}.NAME is {cls.NAME!r}")
    if not isinstance(getattr(cls, "CONFIG", None), type):
        raise ValueError(f"sensor {name!r}: {cls.__name__} has no CONFIG class")
    cls.NAME = name
    SensorsConfig.TABLES[name] = cls.CONFIG
    SENSOR_FIELDS.add(name)


# the registered sensors by name, in registration order: ``@SENSORS.register("name")`` on the class
SENSORS: Registry[type] = Registry("sensor", _sensor)


def register_sensor(cls: type) -> type:
    """``SENSORS.register(cls.NAME)(cls)``: the decorator of earlier versions, by the class's ``NAME``."""
    return SENSORS.register(cls.NAME, cls)


class SensorSuite:
    """All sensors of a scenario, seeded from one generator.

    The sensors draw their noise from ``rng`` through one :class:`NormalBlocks` (the same numbers
    in the same order as drawing from ``rng`` itself), the servo torques' from a stream of their own.
    """

    def __init__(self, m: mujoco.MjModel, cfg: SensorsConfig, sample_dt: float, rng: np.random.Generator):
        # the torques' noise has its own stream, spawned from the run's seed (spawning draws nothing
        # from ``rng``: the other sensors' noise is what it was before the efforts had any), and
        # spawned whatever the noise, so that the streams spawned after it (the currents', the
        # registered sensors') are the same with and without the torques' noise
        effort_rng = rng.spawn(1)[0]
        dc = dc_servos_of(m) is not None  # the DC motors' torques come from their currents, noise included
        self._effort_draws = NormalBlocks(effort_rng, scale=cfg.efforts.noise) if cfg.efforts.noise > 0 and not dc else None
        # the motor currents (DC motor servos only): torque / (eta K) per servo, their noise from a
        # stream of their own, spawned after the torques'
        current_rng = rng.spawn(1)[0] if dc else None
        spawner = rng
        rng = NormalBlocks(rng)
        use_imu = cfg.imu.enabled or cfg.inclinometer.mode == "complementary"
        self.imu = Imu(cfg.imu, sample_dt, rng) if use_imu else None
        self.imu_enabled = cfg.imu.enabled
        self.inclinometer = Inclinometer(cfg.inclinometer, sample_dt, rng, self.imu)
        self.encoders = Encoders(cfg.encoders, rng)
        self.localisation = Localisation(cfg.localisation, rng)
        self.force = ForceSensors(m, cfg.force, rng) if cfg.force.enabled else None
        self._views = DataViews(lambda d, idx: (d.actuator_force, idx.ctrl_slice))
        self.current_scale = None if current_rng is None else dc_current_scale(m).reshape(4, 4)
        self._current_draws = (NormalBlocks(current_rng, scale=cfg.currents.noise)
                               if current_rng is not None and cfg.currents.noise > 0 else None)
        # the registered sensors the scenario enables, each with a generator of its own (spawned
        # last: the built-in sensors' noise is what it was); the others read None
        self.registered: dict[str, Any] = {}
        for name, cls in SENSORS.items():
            scfg = cfg.registered.get(name)
            if scfg is not None and getattr(scfg, "enabled", False):
                self.registered[name] = cls(m, scfg, sample_dt, spawner.spawn(1)[0])
            else:
                self.registered[name] = None

    def feed(self, v: np.ndarray, R: np.ndarray, w: np.ndarray | None = None) -> None:
        """IMU samples taken since the last read (see :meth:`Inclinometer.feed`)."""
        self.inclinometer.feed(v, R, w)

    def read(self, d: mujoco.MjData, idx: Indices) -> Measurement:
        phi, psi = self.inclinometer.read(d, idx)
        q = self.encoders.read(d, idx)
        x, y, theta = self.localisation.read(d, idx)
        forces = self.force.read(d, idx) if self.force is not None else None
        gyro = accel = None
        if self.imu_enabled:
            gyro, accel = self.imu.gyro.copy(), self.imu.accel.copy()
        torques, servos = self._views.get(d, idx)
        true = torques[servos].reshape(4, 4)  # the servos' torques; a view of MjData's when a slice
        if self.current_scale is not None:  # the DC motors: the current sensor's reading, and its torque eta K i
            currents = true * self.current_scale
            if self._current_draws is not None:
                currents = currents + self._current_draws.standard_normal((4, 4))
            efforts = currents / self.current_scale
        else:
            currents = None
            efforts = true.copy() if self._effort_draws is None else true + self._effort_draws.standard_normal((4, 4))
        meas = Measurement(float(d.time), phi, psi, q[:, 0], q[:, 1], q[:, 2], x, y, theta, forces, gyro, accel,
                           efforts=efforts, currents=currents)
        for name, sensor in self.registered.items():
            meas.readings[name] = None if sensor is None else sensor.read(d, idx, meas)
        return meas
