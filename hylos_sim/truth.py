"""Ground truth sampled from the simulator at ``run.sample_rate``, for metrics and telemetry.

The samples come from the model's probes (:mod:`hylos_sim.sampling`), which MuJoCo records on the
sample grid while it steps; once per control tick they are copied into preallocated arrays
(about ten slice copies, no loop over contacts or samples). Derived quantities (normal force,
slip, power) are computed vectorised afterwards.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .kinematics import LEGS, cross
from .model import Indices, joint_names
from .sampling import ProbeReader

N_LEGS = 4
CONTACT_FOUND_EPS = 0.5  # the sensor's 'found' count: at least one contact
MIN_FORCE = 1e-6  # N: below this a found contact carries no load


class TruthLog:
    """Preallocated ground-truth arrays; ``n`` rows filled so far."""

    FIELDS = ("time", "qpos", "qvel", "xmat", "wheel_pos", "wheel_vel", "wheel_angvel", "com", "contact", "act_force")

    def __init__(self, m: mujoco.MjModel, idx: Indices, capacity: int):
        """Arrays for ``capacity`` samples, written once so that their memory is resident from the
        start: a run's memory does not grow while it runs (about 1.1 kB a sample)."""
        self.capacity = capacity
        self.n = 0
        self.act_dof = m.jnt_dofadr[m.actuator_trnid[idx.ctrl, 0]]
        z = lambda *shape: np.full((capacity,) + shape, 0.0)  # noqa: E731 (written, not lazily mapped)
        self.time = z()
        self.qpos = z(m.nq)
        self.qvel = z(m.nv)
        self.xmat = z(3, 3)  # platform orientation
        self.wheel_pos = z(N_LEGS, 3)  # wheel centres, world
        self.wheel_vel = z(N_LEGS, 3)  # linear velocity of the wheel centres, world
        self.wheel_angvel = z(N_LEGS, 3)  # angular velocity of the wheels, world
        self.com = z(3)  # whole robot centre of mass, world
        self.contact = z(N_LEGS, 7)  # contact sensors: found, force on ground, point
        self.act_force = z(len(idx.ctrl))

    def grow(self) -> None:
        new = max(16, self.capacity * 2)
        for name in self.FIELDS:
            old = getattr(self, name)
            arr = np.zeros((new,) + old.shape[1:])
            arr[: self.capacity] = old
            setattr(self, name, arr)
        self.capacity = new

    def view(self, name: str) -> np.ndarray:
        if name in self.FIELDS:
            return getattr(self, name)[: self.n]
        return getattr(self, name)()

    # --- derived, vectorised; ``rows`` (an index array or slice) defaults to every sample ---

    def _rows(self, rows):
        return slice(0, self.n) if rows is None else rows

    def in_contact(self, rows=None) -> np.ndarray:
        """Wheel touching and pressing on the ground. A contact found within the margin but carrying
        no force has no net contact point (the sensor's force-weighted point reads zero)."""
        c = self.contact[self._rows(rows)]
        return (c[..., 0] > CONTACT_FOUND_EPS) & (np.abs(c[..., 1:4]).sum(axis=-1) > MIN_FORCE)

    def contact_force(self, rows=None) -> np.ndarray:
        """Ground force on each wheel, world frame, (n, 4, 3)."""
        return -self.contact[self._rows(rows), :, 1:4]

    def contact_pos(self, rows=None) -> np.ndarray:
        """Contact point of each wheel (NaN when off the ground), (n, 4, 3)."""
        pos = self.contact[self._rows(rows), :, 4:7].copy()
        pos[~self.in_contact(rows)] = np.nan
        return pos

    def normal_force(self, rows=None) -> np.ndarray:
        """Normal force on each wheel (N), 0 off the ground: along the sphere's radius at the contact."""
        rows = self._rows(rows)
        r = self.wheel_pos[rows] - self.contact[rows, :, 4:7]
        norm = np.linalg.norm(r, axis=-1, keepdims=True)
        n = np.divide(r, norm, out=np.zeros_like(r), where=norm > 1e-9)
        fn = np.einsum("nli,nli->nl", self.contact_force(rows), n)
        return np.where(self.in_contact(rows), np.maximum(fn, 0.0), 0.0)

    def slip(self, rows=None) -> np.ndarray:
        """Speed (m/s) of each wheel's material point at its contact; NaN off the ground."""
        rows = self._rows(rows)
        r = self.contact[rows, :, 4:7] - self.wheel_pos[rows]
        v = self.wheel_vel[rows] + cross(self.wheel_angvel[rows], r)
        return np.where(self.in_contact(rows), np.linalg.norm(v, axis=-1), np.nan)

    def power(self, rows=None) -> np.ndarray:
        """Sum over actuators of |force x joint speed| (W)."""
        rows = self._rows(rows)
        return np.abs(self.act_force[rows] * self.qvel[rows][:, self.act_dof]).sum(axis=1)


class TruthSampler:
    """Copies each tick's probe samples into the log; the first sample is the state at ``d.time``."""

    def __init__(self, m: mujoco.MjModel, d: mujoco.MjData, idx: Indices, log: TruthLog):
        self.idx, self.log = idx, log
        self.reader = ProbeReader(m)
        self.reader.start(m, d)
        c = self.reader.columns
        def leg(part):  # block columns of one probe per leg, leg after leg
            return np.r_[tuple(c[f"{lg}_{part}"] for lg in LEGS)]

        def joints(part):  # block columns of one scalar probe per joint, in actuator order
            return np.array([c[f"{n}_{part}"].start for n in joint_names()])

        r = idx.root_qpos
        self.qpos = [(slice(r, r + 3), c["platform_pos"]), (slice(r + 3, r + 7), c["platform_quat"]), (idx.qpos, joints("pos"))]
        v = idx.root_qvel
        self.qvel = [(slice(v, v + 3), c["platform_vel"]), (slice(v + 3, v + 6), c["platform_gyro"]), (idx.qvel, joints("vel"))]
        self.axes = np.r_[c["platform_xaxis"], c["platform_yaxis"], c["platform_zaxis"]]
        self.wheel = {name: leg(name) for name in ("wheel_pos", "wheel_vel", "wheel_angvel", "contact")}
        self.com = c["com"]
        self.force = joints("force")

    def read_tick(self, d: mujoco.MjData) -> slice:
        """Append the samples of the tick just stepped; returns the rows they went to."""
        times, val = self.reader.read(d)
        log, n = self.log, len(times)
        while log.n + n > log.capacity:
            log.grow()
        a, b = log.n, log.n + n
        log.time[a:b] = times
        for dst, src in self.qpos:
            log.qpos[a:b, dst] = val[:, src]
        for dst, src in self.qvel:
            log.qvel[a:b, dst] = val[:, src]
        log.xmat[a:b] = val[:, self.axes].reshape(n, 3, 3).transpose(0, 2, 1)  # the axes are R's columns
        for name, cols in self.wheel.items():
            getattr(log, name)[a:b] = val[:, cols].reshape(n, N_LEGS, -1)
        log.com[a:b] = val[:, self.com]
        log.act_force[a:b] = val[:, self.force]
        log.n = b
        return slice(a, b)

