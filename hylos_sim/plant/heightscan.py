"""The terrain height scan (``[sensors.heightscan]``): MuJoCo ray casts from the platform to the ground ahead.

One ray to each point of a grid fixed to the platform's heading: yaw only, level (the yaw-aligned
height scanner of Isaac Lab and mjlab), ``offset`` to ``offset + length`` m ahead of G and
``width`` m across, every ``spacing`` m, on the level plane ``aim_depth`` m below G. One
``mujoco.mj_multiRay`` call casts them all, downward from one origin ``height`` m above G over
the grid's centre, against the geoms of the terrain's group in the world body only (the robot's
geoms sit in groups 2 and 3 and are never hit). An idealisation of a scanner on the robot: seen
from above, nothing occludes the ground, and a hit lies within a few millimetres of its grid point
(rising ground 5 cm above the aim plane moves a hit 0.6 m from the centre by 1.3 cm toward it).
Steep rays are cheap: MuJoCo walks the heightfield cells under a ray's footprint, so rays from the
sensor's own height (0.15 m above G, to 1.2 m ahead) cost nearly 3 times as much (the default 39
rays in one mj_multiRay call: 156 against 58 us, best of 3 x 1000 calls, mujoco 4.1.0).

A hit's offset from the true pose is placed at the pose the localisation gives (its noise and
drift move the map with it), and the height gets white noise (``noise``, its own seeded stream).
A hit farther than ``range`` from the sensor (at ``mount`` in R), or none, reads NaN. Scans are taken at ``rate``
(0: every control tick) and handed out ``latency`` s late (the newest scan at least that old); the
reading carries the time it was taken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..config import Config, field
from ..control.ports import HeightScan
from ..errors import ConfigError
from .sensors import SENSORS

RAY_TIME_TOLERANCE = 1e-9  # s: a scan due at t is taken at a tick at t - this or later


@dataclass
class HeightScanConfig(Config):
    """The terrain height scan (``[sensors.heightscan]``, ``hylos_sim/plant/heightscan.py``): rays cast
    by MuJoCo downward from above the robot to a grid of points fixed to the heading (yaw only, level),
    against the terrain alone; each hit's height, with seeded noise, a range limit, an update rate and a
    latency, placed where the localisation believes the robot is. Off by default."""

    enabled: bool = field(False, doc="give the controller measurement.heightscan")
    offset: float = field(0.0, unit="m", doc="the grid's first row, ahead of G along the heading", ge=-2.0, le=5.0)
    length: float = field(1.2, unit="m", doc="the grid's extent ahead, first row to last", ge=0.0, le=10.0)
    width: float = field(0.44, unit="m", doc="the grid's extent across the heading, centred on G", ge=0.0, le=10.0)
    spacing: list[float] = field([0.1, 0.22], unit="m", doc="[along, across] between grid points", length=2, gt=0.0, le=10.0)
    mount: list[float] = field([0.2, 0.0, 0.15], unit="m", doc="the sensor's position in R: the range is measured "
                               "from it", length=3, ge=-2.0, le=2.0)
    height: float = field(2.0, unit="m", doc="the rays' common origin: this far above G, over the grid's centre (it "
                          "must be above the terrain there)", gt=0.0, le=100.0)
    aim_depth: float = field(0.3, unit="m", doc="each ray aims at its grid point on the level plane this far below G",
                             ge=0.0, le=10.0)
    noise: float = field(0.0, unit="m", doc="white noise std on each height", ge=0.0, le=1.0)
    range: float = field(3.0, unit="m", doc="farthest hit from the sensor; beyond it a point reads NaN", gt=0.0, le=100.0)
    rate: float = field(0.0, unit="Hz", doc="scans per second (0: one at every control tick); a scan is taken at the "
                        "first tick at or after each multiple of 1/rate", ge=0.0, le=1000.0)
    latency: float = field(0.0, unit="s", doc="age of the reading handed out: the newest scan taken at least this "
                           "long before the tick (NaN heights until there is one)", ge=0.0, le=10.0)

    def validate(self, source: str, prefix: str) -> None:
        """Refuse a grid of more than MAX_POINTS points."""
        n = self.shape[0] * self.shape[1]
        if n > HEIGHTSCAN_MAX_POINTS:
            where = f"{prefix}.spacing" if prefix else "spacing"
            raise ConfigError(source, where, f"gives {n} points, more than {HEIGHTSCAN_MAX_POINTS}: use a larger spacing")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows along the heading, columns across it) of the grid."""
        return int(round(self.length / self.spacing[0])) + 1, int(round(self.width / self.spacing[1])) + 1


HEIGHTSCAN_MAX_POINTS = 1000  # rays per scan


def grid_offsets(cfg: HeightScanConfig) -> np.ndarray:
    """The grid's points (n, 2) in the heading frame (x ahead, y left), m: row after row from the
    nearest, right to left in a row."""
    rows, cols = cfg.shape
    xs = cfg.offset + cfg.spacing[0] * np.arange(rows)
    ys = (np.arange(cols) - (cols - 1) / 2) * cfg.spacing[1]
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def terrain_group(m: mujoco.MjModel) -> np.ndarray:
    """The ray casts' geom-group mask: the groups of the world body's geoms (the terrain), and only
    those; a robot geom in one of them would be an error in the model."""
    static = np.flatnonzero(m.geom_bodyid == 0)
    groups = sorted({int(m.geom_group[g]) for g in static})
    robot = {int(m.geom_group[g]) for g in np.flatnonzero(m.geom_bodyid != 0)}
    if not groups or robot & set(groups):
        raise ValueError(f"the height scan needs the terrain's geoms in a group of their own (terrain {groups}, "
                         f"robot {sorted(robot)})")
    mask = np.zeros(6, np.uint8)
    mask[[g for g in groups if g < 6]] = 1
    return mask


@SENSORS.register("heightscan")
class HeightScanner:
    """Casts the scan's rays (:meth:`cast`) and hands out the reading due at a tick (:meth:`read`):
    the registered sensor ``measurement.heightscan`` (:data:`hylos_sim.plant.sensors.SENSORS`)."""

    CONFIG = HeightScanConfig

    def __init__(self, m: mujoco.MjModel, cfg: HeightScanConfig, sample_dt: float, rng: np.random.Generator):
        self.cfg, self.model, self.rng, self.platform = cfg, m, rng, int(m.body("platform").id)
        self.grid = grid_offsets(cfg)
        n = len(self.grid)
        self.mask = terrain_group(m)
        self._mount = tuple(float(v) for v in cfg.mount)
        self._noise = cfg.noise
        self._work = np.empty((n, 3))
        self._centre = tuple(self.grid.mean(axis=0).tolist())
        reach = float(np.max(np.hypot(*(self.grid - self.grid.mean(axis=0)).T)))
        self._cutoff = 2.0 * (cfg.height + cfg.aim_depth + reach) + 10.0  # m: past any hit below the origin
        self._vec = np.empty(3 * n)
        self._dist = np.empty(n)
        self._geomid = np.empty(n, np.int32)
        self._period = 0.0 if cfg.rate == 0 else 1.0 / cfg.rate
        self._next = -math.inf  # time the next scan is due
        self._scans: list[HeightScan] = []  # taken, not yet handed out or the one handed out last
        self._empty = HeightScan(math.nan, np.full((n, 3), np.nan))

    def cast(self, d: mujoco.MjData, belief: tuple[float, float, float]) -> HeightScan:
        """One scan now: the hits (n, 3) placed at the believed pose ``belief`` = (x, y, theta).

        Written for the loop's cold caches: a few whole-array operations, no per-ray Python.
        """
        r = d.xmat[self.platform].tolist()  # the platform's orientation, row-major
        gx, gy, gz = d.xpos[self.platform].tolist()
        yaw = math.atan2(r[3], r[0])
        c, s = math.cos(yaw), math.sin(yaw)
        cx, cy = self._centre
        origin = np.array([gx + c * cx - s * cy, gy + s * cx + c * cy, gz + self.cfg.height])
        vec = self._work
        # the grid's points on the aim plane, less the origin: the rays' directions, then made unit
        np.matmul(self.grid, np.array([[c, s], [-s, c]]), out=vec[:, :2])
        vec[:, 0] += gx - origin[0]
        vec[:, 1] += gy - origin[1]
        vec[:, 2] = -(self.cfg.height + self.cfg.aim_depth)
        vec /= np.sqrt((vec * vec).sum(axis=1))[:, None]
        self._vec[:] = vec.ravel()
        n = len(vec)
        mujoco.mj_multiRay(self.model, d, origin, self._vec, self.mask, 1, -1, self._geomid, self._dist, None,
                           n, self._cutoff)
        dist = self._dist
        dist[(self._geomid < 0) | (dist < 0)] = np.nan
        hit = origin + dist[:, None] * vec
        # the range: from the sensor on the platform to the hit
        mx, my, mz = self._mount
        sensor = (gx + r[0] * mx + r[1] * my + r[2] * mz, gy + r[3] * mx + r[4] * my + r[5] * mz,
                  gz + r[6] * mx + r[7] * my + r[8] * mz)
        far = ((hit - sensor) ** 2).sum(axis=1) > self.cfg.range ** 2
        hit[far] = np.nan
        # the hit's offset from the true pose, placed at the believed pose: a turn by the yaw error
        bx, by, bth = belief
        cb, sb = math.cos(bth - yaw), math.sin(bth - yaw)
        points = np.empty((n, 3))
        hit[:, 0] -= gx
        hit[:, 1] -= gy
        np.matmul(hit[:, :2], np.array([[cb, sb], [-sb, cb]]), out=points[:, :2])
        points[:, 0] += bx
        points[:, 1] += by
        points[:, 2] = hit[:, 2]
        if self._noise > 0:
            points[:, 2] += self._noise * self.rng.standard_normal(n)
        return HeightScan(float(d.time), points)

    def read(self, d: mujoco.MjData, idx, measurement) -> HeightScan:
        """The reading of the tick at ``d.time``: a scan is taken when one is due (placed at the
        localisation's pose in ``measurement``), and the newest scan taken at least ``latency`` s
        before is handed out (all NaN, time NaN, before the first)."""
        t = float(d.time)
        belief = (measurement.x, measurement.y, measurement.theta)
        if self._period == 0.0:
            self._scans.append(self.cast(d, belief))
        elif t >= self._next - RAY_TIME_TOLERANCE:
            self._scans.append(self.cast(d, belief))
            self._next = t + self._period if self._next == -math.inf else self._next + self._period
            while self._next <= t + RAY_TIME_TOLERANCE:  # a rate above the control rate: one scan a tick
                self._next += self._period
        due = t - self.cfg.latency + RAY_TIME_TOLERANCE
        scans = self._scans
        k = -1
        for i, scan in enumerate(scans):
            if scan.time <= due:
                k = i
        if k < 0:
            return self._empty
        del scans[:k]  # the older ones will never be handed out again
        return HeightScan(scans[0].time, scans[0].points.copy())  # the controller's own copy
