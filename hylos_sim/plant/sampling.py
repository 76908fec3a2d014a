"""The simulator's sample clock: probes that MuJoCo itself samples, read once per control tick.

Ground truth and the inclinometer's accelerometer input are wanted at ``run.sample_rate``
(100 Hz), ten times the control rate. Stopping the physics at every sample to copy state from
Python cost more than the controller; instead the model carries *probe* sensors with a history
(MuJoCo >= 3.5: ``interval`` = the sample period, ``nsample`` = samples per control tick), so one
``mj_step(nstep=...)`` per tick samples them on the sample grid and the tick's samples are read
back in one gather, straight into the ground-truth log.

A probe computed in the step that starts at time t reads the state at t, so the samples of the
tick [t0, t0 + T) are at t0, t0 + dt_s, ..., t0 + T - dt_s: the first is the state the
controller saw at the tick's start.

The probes are instrumentation of the testbed, not sensors of the robot; they are added to the
compiled model here (``add_probes``), next to the robot's own sensors of ``models/hylos.xml``.

MuJoCo computes every sensor at every step, a probe with an interval too (between its samples it
copies its last sample back out of its history), which cost about 5 % of the physics. So the loop
steps a tick in segments (:func:`tick_segments`) and turns the sensor stage off
(``mjDSBL_SENSOR``) on the steps where nothing is sampled: sensors are computed on the sample
steps, where the probes take their samples, and on the tick's last step, whose values are what
the robot's own sensors (encoders, wheel forces) read at the next tick. The trajectory and every
reading are bit for bit those of computing them at every step: sensors do not act on the physics.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..control.kinematics import JOINTS, LEGS
from .views import DataViews, as_slice

PREFIX = "probe_"
SUSPENSION = "fl_susp"  # one of the legs' suspension slides (models/hylos.xml)
_S, _O = mujoco.mjtSensor, mujoco.mjtObj


def has_suspension(spec_or_model) -> bool:
    """Whether the legs have their suspension slides (``set_compliance`` on a spec can remove them)."""
    if isinstance(spec_or_model, mujoco.MjSpec):
        return spec_or_model.joint(SUSPENSION) is not None
    try:
        spec_or_model.joint(SUSPENSION)
    except KeyError:
        return False
    return True


def probe_list(suspension: bool = True) -> list[tuple[str, mujoco.mjtSensor, mujoco.mjtObj, str]]:
    """(name, sensor type, object type, object name) of every probe, in column order; the legs'
    suspension slides (not actuated, not measured by the robot) last, when the model has them."""
    xb = _O.mjOBJ_XBODY  # the body's own frame (mjOBJ_BODY would be its inertial frame)
    out = [("platform_pos", _S.mjSENS_FRAMEPOS, xb, "platform"),
           ("platform_quat", _S.mjSENS_FRAMEQUAT, xb, "platform"),
           ("platform_xaxis", _S.mjSENS_FRAMEXAXIS, xb, "platform"),
           ("platform_yaxis", _S.mjSENS_FRAMEYAXIS, xb, "platform"),
           ("platform_zaxis", _S.mjSENS_FRAMEZAXIS, xb, "platform"),
           ("platform_vel", _S.mjSENS_FRAMELINVEL, xb, "platform"),  # world frame
           ("platform_gyro", _S.mjSENS_GYRO, _O.mjOBJ_SITE, "imu"),  # platform frame (the imu site is aligned)
           ("com", _S.mjSENS_SUBTREECOM, _O.mjOBJ_BODY, "platform")]
    for leg in LEGS:
        out += [(f"{leg}_wheel_pos", _S.mjSENS_FRAMEPOS, xb, f"{leg}_wheel"),
                (f"{leg}_wheel_vel", _S.mjSENS_FRAMELINVEL, xb, f"{leg}_wheel"),
                (f"{leg}_wheel_angvel", _S.mjSENS_FRAMEANGVEL, xb, f"{leg}_wheel"),
                (f"{leg}_contact", _S.mjSENS_CONTACT, _O.mjOBJ_GEOM, f"{leg}_wheel_collision")]
    for leg in LEGS:
        for j in JOINTS:
            out += [(f"{leg}_{j}_pos", _S.mjSENS_JOINTPOS, _O.mjOBJ_JOINT, f"{leg}_{j}"),
                    (f"{leg}_{j}_vel", _S.mjSENS_JOINTVEL, _O.mjOBJ_JOINT, f"{leg}_{j}"),
                    (f"{leg}_{j}_force", _S.mjSENS_ACTUATORFRC, _O.mjOBJ_ACTUATOR, f"{leg}_{j}")]
    if suspension:
        for leg in LEGS:
            out += [(f"{leg}_susp_pos", _S.mjSENS_JOINTPOS, _O.mjOBJ_JOINT, f"{leg}_susp"),
                    (f"{leg}_susp_vel", _S.mjSENS_JOINTVEL, _O.mjOBJ_JOINT, f"{leg}_susp")]
    return out


def add_probes(spec: mujoco.MjSpec, sample_dt: float, per_tick: int) -> None:
    """Add the probes to ``spec``: sampled every ``sample_dt`` s, ``per_tick`` samples kept.

    A contact probe copies the robot's own ``<leg>_contact`` sensor (found, force, point; net force).
    MuJoCo samples when the time passes phase + k * period; the phase of minus half a physics step
    puts those instants between steps, so the time accumulated in floating point cannot make a
    sample slip one step late (it did, at phase 0, in about one tick in four).
    """
    half_step = 0.5 * spec.option.timestep
    for name, typ, objtype, objname in probe_list(has_suspension(spec)):
        kw = {}
        if typ == _S.mjSENS_CONTACT:  # probe "<leg>_contact" copies the robot's sensor of that name
            kw["intprm"] = spec.sensor(name).intprm
        s = spec.add_sensor(name=PREFIX + name, type=typ, objtype=objtype, objname=objname, **kw)
        s.nsample = per_tick
        s.interval = [sample_dt, -half_step]


SENSORS_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


def tick_segments(steps: int, latency: int, sample_steps: int) -> tuple[tuple[int, bool, bool], ...]:
    """A control tick of ``steps`` physics steps cut into segments ``(n, sensors on, write targets
    first)``: the sensors computed on the sample steps (every ``sample_steps`` from the tick's
    first) and on the tick's last step, off on the others; the targets written before step
    ``latency``. The segments' ``n`` add up to ``steps``.
    """
    if steps < 1 or sample_steps < 1 or not 0 <= latency <= steps:
        raise ValueError(f"tick_segments({steps}, {latency}, {sample_steps}): need steps, sample_steps >= 1 "
                         "and 0 <= latency <= steps")
    on = set(range(0, steps, sample_steps)) | {steps - 1}
    cuts = sorted({0, steps, latency} | on | {k + 1 for k in on})
    out = [(b - a, a in on, a == latency) for a, b in zip(cuts, cuts[1:])]
    if latency == steps:  # the targets act from the next tick on
        out.append((0, True, True))
    return tuple(out)


def probe_columns(m: mujoco.MjModel) -> dict[str, slice]:
    """Each probe's components among all probes' values laid end to end in :func:`probe_list`'s
    order (the probe order): name (without the prefix) -> slice."""
    out, k = {}, 0
    for name, *_ in probe_list(has_suspension(m)):
        dim = int(m.sensor(PREFIX + name).dim[0])
        out[name] = slice(k, k + dim)
        k += dim
    return out


class ProbeReader:
    """Reads the last ``per_tick`` samples of every probe in one gather: ``(times (n,), values (n, K))``.

    ``order``: which of the probes' K values (in the probe order, :func:`probe_columns`) each column
    of ``values`` holds, a permutation of range(K) (default: the probe order). A reader whose order
    is the ground-truth log's gathers the tick's rows straight into the log (:meth:`read_tick`'s
    ``out``). ``columns[name]`` gives a probe's components in ``values``: a slice where they are
    contiguous (or evenly spaced), their indices otherwise. All probes share one sample period and
    length, so their ring buffers turn together: the cursor of the first tells where the oldest
    sample of each is.
    """

    def __init__(self, m: mujoco.MjModel, order: np.ndarray | None = None):
        plist = probe_list(has_suspension(m))
        probes = [m.sensor(PREFIX + p[0]) for p in plist]
        n = int(m.sensor_history[probes[0].id, 0])
        if n < 1 or any(int(m.sensor_history[s.id, 0]) != n for s in probes):
            raise ValueError("every probe needs the same nsample (see sampling.add_probes)")
        self.n = n
        self._probes = [(s.id, int(s.dim[0])) for s in probes]
        # each buffer: [last compute time, cursor (newest), n times, n x dim values]; the slot of
        # each sample, oldest first, for each cursor position
        slot = (np.arange(n)[:, None] + 1 + np.arange(n)[None, :]) % n  # (cursor, sample)
        index = []  # per probe: (cursor, sample, dim) addresses into d.history
        for s in probes:
            dim, adr = int(s.dim[0]), int(m.sensor_historyadr[s.id])
            index.append(adr + 2 + n + slot[:, :, None] * dim + np.arange(dim))
        values = np.concatenate(index, axis=-1)  # (cursor, sample, K), the probe order
        width = values.shape[-1]
        order = np.arange(width) if order is None else np.asarray(order)
        if order.shape != (width,) or not np.array_equal(np.sort(order), np.arange(width)):
            raise ValueError(f"ProbeReader: order must be a permutation of the {width} probe values")
        where = np.argsort(order)  # probe value -> its column in ``values``
        in_probe_order = probe_columns(m)
        self.columns: dict[str, slice | np.ndarray] = {name: as_slice(where[sl]) for name, sl in in_probe_order.items()}
        first = int(m.sensor_historyadr[probes[0].id])
        self._cursor = first + 1
        times = first + 2 + slot  # (cursor, sample): the first probe's sample times (all probes share them)
        self._rows = np.ascontiguousarray(np.concatenate([times[..., None], values[..., order]], axis=-1))  # (cursor, n, 1 + K)
        self._history = DataViews(lambda d: d.history)
        self._vel = self.columns["platform_vel"]
        self._gyro = self.columns["platform_gyro"]
        axes = np.r_[tuple(in_probe_order[a] for a in ("platform_xaxis", "platform_yaxis", "platform_zaxis"))]
        self._axes = where[axes]  # R[i, j] = axis j's component i (the axes are R's columns) at self._axes[3 j + i]
        # where the axes fill 9 columns in a row, R is a view of them: R's rows one after the other
        # (the ground-truth order, "rows"), or its columns (the probe order, "columns")
        start = int(self._axes.min())
        block = start + np.arange(9).reshape(3, 3)  # block[i, j]: the column of R[i, j] when R's rows are laid out
        self._R_layout = ("rows" if np.array_equal(self._axes.reshape(3, 3).T, block) else
                          "columns" if np.array_equal(self._axes.reshape(3, 3), block) else None)
        self._R_start = start

    def start(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Make the first sample the state at ``d.time`` (call after setting the initial state).

        A reset leaves the last compute time at the phase, so MuJoCo would sample first one period
        later, and the buffer's newest entry, stamped at the reset time, holds zeros.
        """
        last = d.time - 0.5 * m.opt.timestep
        for sid, dim in self._probes:
            mujoco.mj_initSensorHistory(m, d, sid, None, np.zeros((self.n, dim)), last - m.sensor_interval[sid, 0])

    def read(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The samples' times (n,) and values (n, K), oldest first: views of one new array."""
        return self.read_tick(d)[:2]

    def read_tick(self, d: mujoco.MjData, out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`read` and the platform's orientation R (n, 3, 3) of each sample (:meth:`orientation`),
        in one gather: into ``out`` when given (a C-contiguous (n, 1 + K) array: the log's next
        rows), else into a new array."""
        h = self._history.get(d)
        cursor = int(h.item(self._cursor))
        if out is None:
            rows = h[self._rows[cursor]]
        else:
            rows = h.take(self._rows[cursor], out=out, mode="clip")  # "clip": no buffering (the indices are in range)
        values = rows[:, 1:]
        return rows[:, 0], values, self.orientation(values)

    def orientation(self, values: np.ndarray) -> np.ndarray:
        """The platform's orientation R (k, 3, 3) in samples ``values`` (k, K): its axes are R's columns.
        A view of ``values`` where the axes fill a block of 9 columns (as in the probes' order and
        in the ground-truth log's), a gather otherwise."""
        k, a = len(values), self._R_start
        if self._R_layout == "rows":
            return values[:, a: a + 9].reshape(k, 3, 3)
        if self._R_layout == "columns":
            return values[:, a: a + 9].reshape(k, 3, 3).transpose(0, 2, 1)
        return values[:, self._axes].reshape(-1, 3, 3).transpose(0, 2, 1)

    def platform_motion(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The platform's velocity (k, 3), world frame, and orientation (k, 3, 3) in samples ``values`` (k, K)."""
        return values[:, self._vel], self.orientation(values)

    def imu_motion(self, values: np.ndarray, orientation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`platform_motion` and the platform's angular velocity (k, 3) in its own frame R
        (the ``imu`` site's gyro) in samples ``values`` (k, K); ``orientation``: their R (k, 3, 3)
        when already at hand (:meth:`read_tick`)."""
        R = self.orientation(values) if orientation is None else orientation
        return values[:, self._vel], R, values[:, self._gyro]
