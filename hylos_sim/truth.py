"""Ground truth sampled from the simulator at ``run.sample_rate``, for metrics and telemetry.

Sampling copies raw state into preallocated arrays (cheap, no per-physics-step Python);
derived quantities (attitude, ground slope, slip) are computed vectorised afterwards.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .kinematics import cross
from .model import Indices

N_LEGS = 4


class TruthLog:
    """Preallocated ground-truth arrays; ``n`` rows filled so far."""

    def __init__(self, m: mujoco.MjModel, capacity: int):
        self.capacity = capacity
        self.n = 0
        self.time = np.zeros(capacity)
        self.qpos = np.zeros((capacity, m.nq))
        self.qvel = np.zeros((capacity, m.nv))
        self.xmat = np.zeros((capacity, 3, 3))  # platform orientation
        self.wheel_pos = np.zeros((capacity, N_LEGS, 3))  # wheel centres, world
        self.com = np.zeros((capacity, 3))  # whole robot centre of mass, world
        self.normal_force = np.zeros((capacity, N_LEGS))  # N, 0 when off the ground
        self.contact_pos = np.full((capacity, N_LEGS, 3), np.nan)  # world
        self.slip = np.full((capacity, N_LEGS), np.nan)  # m/s speed of the wheel point at the contact
        self.power = np.zeros(capacity)  # W: sum of |actuator force x joint speed|

    def grow(self) -> None:
        new = max(16, self.capacity * 2)
        for name in ("time", "qpos", "qvel", "xmat", "wheel_pos", "com", "normal_force", "contact_pos", "slip", "power"):
            old = getattr(self, name)
            fill = np.nan if name in ("contact_pos", "slip") else 0.0
            arr = np.full((new,) + old.shape[1:], fill)
            arr[: self.capacity] = old
            setattr(self, name, arr)
        self.capacity = new

    def view(self, name: str) -> np.ndarray:
        return getattr(self, name)[: self.n]


class TruthSampler:
    """Copies one row of ground truth from MjData; vectorised, no loop over contacts in Python."""

    def __init__(self, m: mujoco.MjModel, idx: Indices, log: TruthLog):
        self.m, self.idx, self.log = m, idx, log
        self.leg_of_geom = np.full(m.ngeom, -1)
        self.leg_of_geom[idx.wheel_geoms] = np.arange(N_LEGS)
        if m.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL:
            raise ValueError("truth sampling assumes pyramidal friction cones (normal force = sum of edge forces)")
        act_joint = m.actuator_trnid[idx.ctrl, 0]
        self._act_dof = m.jnt_dofadr[act_joint]

    def sample(self, d: mujoco.MjData) -> None:
        log, idx = self.log, self.idx
        if log.n == log.capacity:
            log.grow()
        k = log.n
        log.time[k] = d.time
        log.qpos[k] = d.qpos
        log.qvel[k] = d.qvel
        log.xmat[k] = d.xmat[idx.platform].reshape(3, 3)
        wheel = d.xpos[idx.wheel_bodies]
        log.wheel_pos[k] = wheel
        com = d.subtree_com[idx.platform]
        log.com[k] = com
        log.power[k] = float(np.abs(d.actuator_force[idx.ctrl] * d.qvel[self._act_dof]).sum())
        ncon = d.ncon
        if ncon == 0:
            return self._done(k)
        con = d.contact
        geom = con.geom[:ncon]
        legs = np.maximum(self.leg_of_geom[geom[:, 0]], self.leg_of_geom[geom[:, 1]])
        adr = con.efc_address[:ncon]
        mine = (legs >= 0) & (adr >= 0)
        if not mine.any():
            return self._done(k)
        legs, adr = legs[mine], adr[mine]
        edges = 2 * (con.dim[:ncon][mine] - 1)
        fn = np.array([d.efc_force[a: a + e].sum() for a, e in zip(adr, edges)]) if len(set(edges)) > 1 else \
            d.efc_force[adr[:, None] + np.arange(edges[0])].sum(axis=1)
        np.add.at(log.normal_force[k], legs, fn)
        log.contact_pos[k, legs] = con.pos[:ncon][mine]
        touching = np.flatnonzero(log.normal_force[k] > 0)
        if touching.size:
            # cvel is (rot, lin) about the root body's subtree COM, world-aligned
            cv = d.cvel[idx.wheel_bodies[touching]]
            r = log.contact_pos[k, touching] - com
            v = cv[:, 3:] + cross(cv[:, :3], r)
            log.slip[k, touching] = np.linalg.norm(v, axis=1)
        self._done(k)

    def _done(self, k: int) -> None:
        self.log.n = k + 1
