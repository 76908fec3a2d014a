"""Ground truth sampled from the simulator at ``run.sample_rate``, for metrics and telemetry.

The samples come from the model's probes (:mod:`hylos_sim.plant.sampling`), which MuJoCo records on the
sample grid while it steps; once per control tick they are copied into preallocated arrays
(about ten slice copies, no loop over contacts or samples). Derived quantities (normal force,
slip, power) are computed vectorised afterwards.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .columns import ColumnLog, column
from ..control.kinematics import LEGS, cross
from ..plant.model import Indices, joint_names
from ..plant.sampling import ProbeReader
from ..plant.views import as_slice

N_LEGS = 4
CONTACT_FOUND_EPS = 0.5  # the sensor's 'found' count: at least one contact
MIN_FORCE = 1e-6  # N: below this a found contact carries no load


class TruthLog(ColumnLog):
    """Preallocated ground-truth arrays; ``n`` rows filled so far.

    The loop hands over each tick's probe samples as :class:`.ProbeReader` reads them
    (:meth:`append` keeps the block); they are laid out into the fields (``qpos``, ``xmat``,
    ``contact``, ...) a batch at a time: when ``BATCH`` rows are waiting, or when a field is read.
    """

    FIELDS = ("time", "qpos", "qvel", "xmat", "wheel_pos", "wheel_vel", "wheel_angvel", "com", "contact", "act_force")
    SHAPES = {"time": (), "xmat": (3, 3), "wheel_pos": (N_LEGS, 3), "wheel_vel": (N_LEGS, 3),
              "wheel_angvel": (N_LEGS, 3), "com": (3,), "contact": (N_LEGS, 7)}  # and qpos, qvel, act_force
    BATCH = 320  # rows (32 ticks at the default rates)

    def __init__(self, m: mujoco.MjModel, idx: Indices, capacity: int, reader: ProbeReader | None = None):
        """Arrays for ``capacity`` samples, written once so that their memory is resident from the
        start: a run's memory does not grow while it runs (about 1.1 kB a sample). ``reader``: the
        :class:`.ProbeReader` whose samples will be appended (one of ``m``'s by default)."""
        super().__init__({**self.SHAPES, "qpos": (m.nq,), "qvel": (m.nv,), "act_force": (len(idx.ctrl),)}, capacity)
        self.act_dof = m.jnt_dofadr[m.actuator_trnid[idx.ctrl, 0]]
        self._layout = _Layout(reader or ProbeReader(m), idx, {"qpos": m.nq, "qvel": m.nv})

    def append(self, times: np.ndarray, samples: np.ndarray) -> None:
        """Append samples: their times (k,) and probe values (k, K) as :class:`.ProbeReader` reads them
        (kept, not copied: the reader returns new arrays)."""
        self._keep((times, samples), len(times))

    def _fill(self, batch: list[tuple[np.ndarray, np.ndarray]], a: int, b: int) -> None:
        self._arrays["time"][a:b] = np.concatenate([t for t, _ in batch])
        self._layout.fill(self._arrays, np.concatenate([v for _, v in batch]), a, b)

    time = column("time")
    qpos = column("qpos")
    qvel = column("qvel")
    xmat = column("xmat", "platform orientation")
    wheel_pos = column("wheel_pos", "wheel centres, world")
    wheel_vel = column("wheel_vel", "linear velocity of the wheel centres, world")
    wheel_angvel = column("wheel_angvel", "angular velocity of the wheels, world")
    com = column("com", "whole robot centre of mass, world")
    contact = column("contact", "contact sensors: found, force on ground, point")
    act_force = column("act_force")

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


class _Layout:
    """Where each field's components sit in the probes' columns.

    A field whose parts fill all of its components (qpos, qvel) is copied in one gather, its
    components' columns in order; other columns that step evenly are held as slices
    (:func:`.as_slice`), copied without a gather; the legs' probes, a block of columns laid out
    alike for each leg, are read as views of that block (``legs``). Where the columns do not fall
    so, they are gathered with their indices: the same values either way.
    """

    def __init__(self, reader: ProbeReader, idx: Indices, widths: dict[str, int] | None = None):
        """``widths``: the number of components of the fields that parts may fill whole (qpos, qvel)."""
        c = reader.columns

        def leg(part):  # block columns of one probe per leg, leg after leg
            return np.r_[tuple(c[f"{lg}_{part}"] for lg in LEGS)]

        def joints(part):  # block columns of one scalar probe per joint, in actuator order
            return np.array([c[f"{n}_{part}"].start for n in joint_names()])

        self.reader = reader
        r, v = idx.root_qpos, idx.root_qvel
        self.parts = [("qpos", slice(r, r + 3), c["platform_pos"]), ("qpos", slice(r + 3, r + 7), c["platform_quat"]),
                      ("qpos", idx.qpos, joints("pos")),
                      ("qvel", slice(v, v + 3), c["platform_vel"]), ("qvel", slice(v + 3, v + 6), c["platform_gyro"]),
                      ("qvel", idx.qvel, joints("vel")), ("com", slice(None), c["com"]),
                      ("act_force", slice(None), joints("force"))]
        if len(idx.susp_qpos):  # the legs' suspension slides
            self.parts += [("qpos", idx.susp_qpos, np.array([c[f"{lg}_susp_pos"].start for lg in LEGS])),
                           ("qvel", idx.susp_qvel, np.array([c[f"{lg}_susp_vel"].start for lg in LEGS]))]
        self.parts = _merged(self.parts, widths or {}, max(sl.stop for sl in c.values()))
        self.per_leg = {name: leg(name) for name in ("wheel_pos", "wheel_vel", "wheel_angvel", "contact")}
        self.legs = _leg_block({name: c[f"{LEGS[0]}_{name}"] for name in self.per_leg}, self.per_leg)

    def fill(self, arrays: dict[str, np.ndarray], raw: np.ndarray, a: int, b: int) -> None:
        """Rows a:b of the fields from the probe samples ``raw`` (b - a, K)."""
        for name, dst, src in self.parts:
            arrays[name][a:b, dst] = raw[:, src]
        arrays["xmat"][a:b] = self.reader.orientation(raw)
        if self.legs is not None:
            start, stride, fields = self.legs
            legs = raw[:, start: start + N_LEGS * stride].reshape(b - a, N_LEGS, stride)
            for name, cols in fields.items():
                arrays[name][a:b] = legs[:, :, cols]
        else:
            for name, cols in self.per_leg.items():
                arrays[name][a:b] = raw[:, cols].reshape(b - a, N_LEGS, -1)


def _merged(parts: list[tuple[str, object, object]], widths: dict[str, int], ncols: int) -> list[tuple[str, object, object]]:
    """``parts`` (field, components, columns) with the parts of each field of ``widths`` (its number
    of components) merged into one ``(field, slice(None), the column of each component)`` when
    together they fill each component once; every index a slice where it steps evenly."""
    out = []
    for name in dict.fromkeys(p[0] for p in parts):
        mine = [p for p in parts if p[0] == name]
        if name in widths:
            n = widths[name]
            cols, hits = np.zeros(n, dtype=int), np.zeros(n, dtype=int)
            for _, dst, src in mine:
                comp = np.arange(n)[dst]
                cols[comp] = np.arange(ncols)[src]
                hits[comp] += 1
            if np.all(hits == 1):
                mine = [(name, slice(None), cols)]
        out += [(n_, as_slice(dst), as_slice(src)) for n_, dst, src in mine]
    return out


def _leg_block(first: dict[str, slice], per_leg: dict[str, np.ndarray]) -> tuple[int, int, dict[str, slice]] | None:
    """The legs' fields as one block of columns, ``(start, stride, field -> slice within a leg)``:
    leg l's columns of a field are ``start + l * stride`` plus its slice. ``first``: each field's
    columns for the first leg; ``per_leg``: each field's columns for all legs, leg after leg.
    None when the columns do not fall so."""
    start = min(s.start for s in first.values())
    end = max(s.stop for s in first.values())
    stride = end - start
    fields = {name: slice(s.start - start, s.stop - start) for name, s in first.items()}
    for name, cols in per_leg.items():
        f = fields[name]
        want = start + stride * np.arange(N_LEGS)[:, None] + np.arange(f.start, f.stop)
        if cols.shape != (want.size,) or not np.array_equal(cols, want.ravel()):
            return None
    return start, stride, fields
