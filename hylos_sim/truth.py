"""Ground truth sampled from the simulator at ``run.sample_rate``, for metrics and telemetry.

Sampling copies raw state into preallocated arrays (about ten array copies, no loop over
contacts: the model's ``<leg>_contact`` sensors give each wheel's net contact force and point);
derived quantities (normal force, slip, power) are computed vectorised afterwards.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .kinematics import LEGS, cross
from .model import Indices

N_LEGS = 4
CONTACT_FOUND_EPS = 0.5  # the sensor's 'found' count: at least one contact
MIN_FORCE = 1e-6  # N: below this a found contact carries no load


class TruthLog:
    """Preallocated ground-truth arrays; ``n`` rows filled so far."""

    FIELDS = ("time", "qpos", "qvel", "xmat", "wheel_pos", "wheel_cvel", "com", "contact", "act_force")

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
        self.wheel_cvel = z(N_LEGS, 6)  # (rot, lin) about the robot's COM, world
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
        cv = self.wheel_cvel[rows]
        r = self.contact[rows, :, 4:7] - self.com[rows][:, None, :]
        v = cv[..., 3:] + cross(cv[..., :3], r)
        return np.where(self.in_contact(rows), np.linalg.norm(v, axis=-1), np.nan)

    def power(self, rows=None) -> np.ndarray:
        """Sum over actuators of |force x joint speed| (W)."""
        rows = self._rows(rows)
        return np.abs(self.act_force[rows] * self.qvel[rows][:, self.act_dof]).sum(axis=1)


class TruthSampler:
    def __init__(self, m: mujoco.MjModel, idx: Indices, log: TruthLog):
        self.idx, self.log = idx, log
        adr = [m.sensor(f"{leg}_contact").adr[0] for leg in LEGS]
        if any(m.sensor(f"{leg}_contact").dim[0] != 7 for leg in LEGS):
            raise ValueError("the <leg>_contact sensors must give data='found force pos'")
        self.contact_adr = np.array(adr)[:, None] + np.arange(7)

    def sample(self, d: mujoco.MjData) -> None:
        log, idx = self.log, self.idx
        if log.n == log.capacity:
            log.grow()
        k = log.n
        log.time[k] = d.time
        log.qpos[k] = d.qpos
        log.qvel[k] = d.qvel
        log.xmat[k] = d.xmat[idx.platform].reshape(3, 3)
        log.wheel_pos[k] = d.xpos[idx.wheel_bodies]
        log.wheel_cvel[k] = d.cvel[idx.wheel_bodies]
        log.com[k] = d.subtree_com[idx.platform]
        log.contact[k] = d.sensordata[self.contact_adr]
        log.act_force[k] = d.actuator_force[idx.ctrl]
        log.n = k + 1
