"""Reference paths u_d(t) = (x_d, y_d, theta_d) in the horizontal plane (paper eq. 21).

Every kind is reduced to one timed trajectory sampled every ``SAMPLE_DT``; ``line``, ``arc``
and ``spline`` take theta_d from the path tangent (eq. 21), ``waypoints`` carries its own
heading per point, so that sideways motion and turns on the spot can be asked for.
The reference starts at the start pose, waits ``start_delay`` s, then moves at ``speed``.
"""

from __future__ import annotations

import bisect

from dataclasses import dataclass

import numpy as np

from ..config import Config, field, load_config
from ..errors import ConfigError
from ..registry import Registry

SAMPLE_DT = 0.01  # s: resolution of the timed reference
MAX_PATH_LENGTH = 5000.0  # m: longer than any terrain allows (1000 m a side)
MAX_PATH_TIME = 40000.0  # s: the reference's length in time (run.duration is at most 36000 s)


# every path kind, by ``path.kind``: ``@PATH_KINDS.register("name")`` on its config class
PATH_KINDS: Registry[type["PathBase"]] = Registry("path kind")


class PathTooLong(ValueError):
    """A path whose reference would take too much memory to sample (the Simulation names the key)."""


@dataclass
class StartConfig(Config):
    """Where the robot starts (``[start]``): the platform centre over the terrain and its heading."""

    x: float = field(0.0, unit="m", doc="platform centre's x in the world")
    y: float = field(0.0, unit="m", doc="platform centre's y in the world")
    yaw_deg: float = field(0.0, unit="deg", doc="heading theta at the start (0: along +x)")


@dataclass
class PathBase(Config):
    """The keys every path kind has (``[path]``): how the reference u_d(t) = (x_d, y_d, theta_d) of
    eq. 21 moves along the path's shape, which the subclass gives. ``speed`` is the speed along
    the path, ``start_delay`` the time held at the start pose, ``turn_rate_deg`` the heading rate
    of a waypoint's turn on the spot."""

    kind: str = field("line", doc="path kind (PATH_KINDS): 'line', 'arc', 'spline', 'waypoints' or a registered one")
    speed: float = field(0.15, unit="m/s", doc="path speed (paper: 0.15 m/s)", gt=0.0, le=2.0)
    start_delay: float = field(1.0, unit="s", doc="time at rest before the reference moves", ge=0.0, le=36000.0)
    turn_rate_deg: float = field(20.0, unit="deg/s", doc="heading rate on turns on the spot", gt=0.0, le=360.0)

    def reference(self, start: tuple[float, float, float]) -> "ReferencePath":
        """The timed reference from ``start = (x, y, yaw)`` (m, m, rad): a kind's shape, timed by
        :func:`along_tangent` (theta_d the tangent) or :func:`timed` (poses of its own)."""
        raise NotImplementedError(f"path kind {self.kind!r} has no reference()")

    def path_length(self, start: tuple[float, float]) -> float | None:
        """The path's length (m) from ``start``, for refusing one longer than MAX_PATH_LENGTH
        before sampling it; None: not known before (:func:`timed` still refuses a path that takes
        longer than MAX_PATH_TIME to follow)."""
        return None


@PATH_KINDS.register("line")
@dataclass
class LinePath(PathBase):
    """A straight line of ``length`` m from the start, ``heading_deg`` off the start yaw; theta_d
    is its direction (eq. 21's tangent)."""

    length: float = field(5.0, unit="m", doc="length of the line", gt=0.0, le=MAX_PATH_LENGTH)
    heading_deg: float = field(0.0, unit="deg", doc="direction relative to the start yaw")

    def path_length(self, start):
        return self.length

    def reference(self, start):
        x0, y0, yaw0 = start
        a = yaw0 + np.radians(self.heading_deg)
        s = np.linspace(0.0, self.length, max(2, int(self.length / 0.01) + 1))
        xy = np.stack([x0 + s * np.cos(a), y0 + s * np.sin(a)], axis=1)
        return along_tangent(xy, self.speed, self.start_delay)


@PATH_KINDS.register("arc")
@dataclass
class ArcPath(PathBase):
    """A circular arc tangent to the start heading: ``radius`` m, ``angle_deg`` swept (positive
    turns left); theta_d follows the tangent (eq. 21)."""

    radius: float = field(2.0, unit="m", doc="radius of the arc", gt=0.0, le=1000.0)
    angle_deg: float = field(90.0, unit="deg", doc="swept angle; positive turns left", ge=-3600.0, le=3600.0)

    def validate(self, source, prefix):
        """Refuse an arc that sweeps no angle."""
        if self.angle_deg == 0:
            raise ConfigError(source, f"{prefix}.angle_deg", "must not be zero")

    def path_length(self, start):
        return abs(np.radians(self.angle_deg)) * self.radius

    def reference(self, start):
        x0, y0, yaw0 = start
        sweep = np.radians(self.angle_deg)
        sign = np.sign(sweep)
        cx, cy = x0 - sign * self.radius * np.sin(yaw0), y0 + sign * self.radius * np.cos(yaw0)
        n = max(2, int(abs(sweep) * self.radius / 0.01) + 1)
        phi = yaw0 - sign * np.pi / 2 + np.linspace(0.0, sweep, n)
        xy = np.stack([cx + self.radius * np.cos(phi), cy + self.radius * np.sin(phi)], axis=1)
        return along_tangent(xy, self.speed, self.start_delay)


def _check_points(points: list, width: int, form: str, source, prefix: str) -> None:
    """At least one point, each of ``width`` numbers (``form``: their names), else the ConfigError naming it."""
    if len(points) < 1:
        raise ConfigError(source, f"{prefix}.points", "needs at least one point")
    for i, p in enumerate(points):
        if len(p) != width:
            raise ConfigError(source, f"{prefix}.points[{i}]", f"must be {form} (got {p})")


@PATH_KINDS.register("spline")
@dataclass
class SplinePath(PathBase):
    """A cubic spline from the start through ``points`` (world [x, y], m), parametrised by chord
    length; theta_d follows its tangent (eq. 21)."""

    points: list[list[float]] = field([], unit="m", doc="[[x, y], ...] world points after the start")

    def validate(self, source, prefix):
        """Refuse an empty list, or a point that is not [x, y]."""
        _check_points(self.points, 2, "[x, y]", source, prefix)

    def path_length(self, start):
        return _polyline_length(start, self.points)

    def reference(self, start):
        x0, y0, yaw0 = start
        pts = np.vstack([[x0, y0], np.asarray(self.points, float)])
        chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        keep = np.concatenate([[True], np.diff(chord) > 1e-9])
        pts, chord = pts[keep], chord[keep]
        if len(pts) < 2:
            return timed(pts[:1].repeat(2, 0), np.array([yaw0, yaw0]), np.array([SAMPLE_DT]), self.start_delay)
        from scipy.interpolate import CubicSpline  # scipy only for a spline path

        spline = CubicSpline(chord, pts, bc_type="natural" if len(pts) > 2 else "not-a-knot")
        u = np.linspace(0.0, chord[-1], max(2, int(chord[-1] / 0.005) + 1))
        return along_tangent(spline(u), self.speed, self.start_delay)


@PATH_KINDS.register("waypoints")
@dataclass
class WaypointsPath(PathBase):
    """Straight legs between world poses ``points`` ([x, y, yaw_deg]), each pose's heading its own
    (theta_d is not the tangent: sideways moves and turns on the spot); a leg takes the longer of
    its distance at ``speed`` and its turn at ``turn_rate_deg``."""

    points: list[list[float]] = field([], doc="[[x, y, yaw_deg], ...] world poses after the start")

    def validate(self, source, prefix):
        """Refuse an empty list, or a point that is not [x, y, yaw_deg]."""
        _check_points(self.points, 3, "[x, y, yaw_deg]", source, prefix)

    def path_length(self, start):
        return _polyline_length(start, self.points)

    def reference(self, start):
        x0, y0, yaw0 = start
        pts = np.vstack([[x0, y0, yaw0], [[p[0], p[1], np.radians(p[2])] for p in self.points]])
        yaw = np.unwrap(pts[:, 2])
        dist = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        turn = np.abs(np.diff(yaw))
        durations = np.maximum(dist / self.speed, turn / np.radians(self.turn_rate_deg))
        durations = np.maximum(durations, SAMPLE_DT)
        return timed(pts[:, :2], yaw, durations, self.start_delay)


def _polyline_length(start: tuple[float, float], points: list) -> float:
    """Length (m) of the legs from ``start`` through the points' [x, y]."""
    pts = np.vstack([start, np.asarray([p[:2] for p in points], float)])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


KINDS = PATH_KINDS  # the name earlier versions read


def load_path_config(data: dict, source: str, prefix: str = "path") -> PathBase:
    """The path config of a ``[path]`` table, of the class its ``kind`` names (a ConfigError naming
    ``<prefix>.kind`` for an unknown kind)."""
    cls = PATH_KINDS.lookup(data.get("kind", "line"), source, f"{prefix}.kind")
    return load_config(cls, data, source, prefix)


class ReferencePath:
    """A timed reference: ``sample(t)`` gives the pose and velocity at time t (world frame)."""

    def __init__(self, t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray):
        self.t, self.x, self.y, self.theta = t, x, y, np.unwrap(theta)
        self.vx = np.gradient(x, t) if len(t) > 1 else np.zeros_like(x)
        self.vy = np.gradient(y, t) if len(t) > 1 else np.zeros_like(y)
        self.wz = np.gradient(self.theta, t) if len(t) > 1 else np.zeros_like(x)
        self._pose = np.stack([self.x, self.y, self.theta], axis=1)
        self._rate = np.stack([self.vx, self.vy, self.wz], axis=1)
        self._times, self._poses = self.t.tolist(), self._pose.tolist()  # floats for sample(), once a tick
        self._tree = None

    @property
    def length(self) -> float:
        """Length (m) of the path in the horizontal plane, along the sampled reference."""
        return float(np.sum(np.hypot(np.diff(self.x), np.diff(self.y))))

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x_d, y_d, theta_d) and (dx_d/dt, dy_d/dt, dtheta_d/dt) at time t."""
        times = self._times
        i = bisect.bisect_left(times, t)  # as np.searchsorted(self.t, t)
        if i <= 0 or i >= len(times):  # before the start or after the end: held
            return self._pose[0 if i <= 0 else -1].copy(), np.zeros(3)
        t0, t1 = times[i - 1], times[i]
        f = (t - t0) / (t1 - t0)
        (x0, y0, h0), (x1, y1, h1) = self._poses[i - 1], self._poses[i]
        return np.array((x0 + (x1 - x0) * f, y0 + (y1 - y0) * f, h0 + (h1 - h0) * f)), self._rate[i - 1].copy()

    def _polyline(self) -> tuple[np.ndarray, "cKDTree | None"]:  # noqa: F821 (scipy is imported when needed)
        """The path's distinct vertices and a k-d tree of them, built once; no tree (None) for a
        single point or a straight path, whose vertices are then its two ends (:func:`_straight`)."""
        if self._tree is None:
            pts = np.stack([self.x, self.y], axis=1)
            pts = pts[np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9])]
            ends = _straight(pts)
            if ends is not None or len(pts) < 2:
                self._tree = (pts if ends is None else ends, None)
            else:
                from scipy.spatial import cKDTree  # scipy (0.4 s to import) only for a curved path

                self._tree = (pts, cKDTree(pts))
        return self._tree

    def cross_track(self, x, y) -> np.ndarray:
        """Distance (m) from points (x, y) to the path polyline: nearest vertex, then its two segments.

        Exact where vertices are dense against the distances asked (the timed reference has one every
        SAMPLE_DT, 1.5 mm at 0.15 m/s).
        """
        pts, tree = self._polyline()
        q = np.stack([np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float))], axis=1)
        if len(pts) < 2:
            return np.hypot(*(q - pts[0]).T)
        if tree is None:  # one straight segment: its two ends are "the nearest vertex and the next"
            i = np.ones(len(q), int)
        else:
            _, i = tree.query(q)
        best = np.full(len(q), np.inf)
        for lo in (i - 1, i):  # the two segments at the nearest vertex
            lo = np.clip(lo, 0, len(pts) - 2)
            a, b = pts[lo], pts[lo + 1]
            e = b - a
            ee = np.einsum("ij,ij->i", e, e)  # 0 for a segment between two equal vertices: its point
            s = np.clip(np.einsum("ij,ij->i", q - a, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
            best = np.minimum(best, np.hypot(*(q - (a + s[:, None] * e)).T))
        return best


STRAIGHT_TOL = 1e-9  # m: vertices this close to one line make a straight path


def _straight(pts: np.ndarray) -> np.ndarray | None:
    """The two ends (2, 2) of a polyline whose vertices (k, 2) all lie on one line (within
    STRAIGHT_TOL), back and forth along it included; None for a curved one (or a single point).
    Distances to the polyline are then distances to that one segment, exactly."""
    if len(pts) < 2:
        return None
    d = pts - pts[0]
    far = d[np.argmax(np.einsum("ij,ij->i", d, d))]
    length = float(np.hypot(*far))
    if not length > STRAIGHT_TOL:  # all within the tolerance of one point: a point, not a line
        return None
    u = far / length
    if np.max(np.abs(d[:, 0] * u[1] - d[:, 1] * u[0])) > STRAIGHT_TOL:
        return None
    along = d @ u
    return pts[0] + np.outer([along.min(), along.max()], u)


def timed(s_xy: np.ndarray, heading: np.ndarray, durations: np.ndarray, delay: float) -> ReferencePath:
    """The reference through the poses ``s_xy`` (k, 2) with headings ``heading`` (k,), each leg
    taking ``durations`` (k - 1,) s, after ``delay`` s at the first: resampled every SAMPLE_DT."""
    times = delay + np.concatenate([[0.0], np.cumsum(durations)])
    if not times[-1] <= MAX_PATH_TIME:
        raise PathTooLong(f"takes {times[-1]:.4g} s to follow (start_delay included), more than {MAX_PATH_TIME:g} s")
    t = np.arange(0.0, times[-1] + SAMPLE_DT, SAMPLE_DT)
    t[-1] = max(t[-1], times[-1])
    x = np.interp(t, times, s_xy[:, 0])
    y = np.interp(t, times, s_xy[:, 1])
    th = np.interp(t, times, np.unwrap(heading))
    return ReferencePath(t, x, y, th)


def along_tangent(xy: np.ndarray, speed: float, delay: float) -> ReferencePath:
    """The reference along the polyline ``xy`` (k, 2) at ``speed`` m/s after ``delay`` s, theta_d
    its tangent (eq. 21)."""
    d = np.hypot(*np.diff(xy, axis=0).T)
    tangent = np.arctan2(np.diff(xy[:, 1]), np.diff(xy[:, 0]))
    heading = np.concatenate([tangent, tangent[-1:]])
    return timed(xy, heading, d / speed, delay)


def build_path(cfg: PathBase, start: tuple[float, float, float]) -> ReferencePath:
    """The reference path that ``cfg`` describes, starting at ``start = (x, y, yaw)`` (m, m, rad):
    its kind's :meth:`PathBase.reference`, refused first when longer than MAX_PATH_LENGTH."""
    x0, y0, yaw0 = start
    length = cfg.path_length((x0, y0))
    if length is not None and not length <= MAX_PATH_LENGTH:
        raise PathTooLong(f"is {length:.4g} m long, more than {MAX_PATH_LENGTH:g} m")
    return cfg.reference((x0, y0, yaw0))
