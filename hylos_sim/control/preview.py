"""A preview posture controller: the paper's controller with a feed-forward planned from the height scan.

A second implementation of the controller port (:mod:`.ports`); the paper's controller
(:mod:`.paper`) is untouched and this one subclasses it: the same measurement of the posture
(Sec. III-D), the same desired posture (Sec. IV), the same posture and trajectory feedback
(eq. 19-23), the same decoupling (eq. 17-18, 24) and inverse velocity model (eq. 12-15), with
three additions (the derivation: ``docs/preview.md``):

1. **A ground map** (:class:`GroundMap`): the height scan's points (``Measurement.heightscan``,
   world frame, as the robot believes it is) of the last ``map_time`` s. The front wheels' ground
   was scanned before they reach it, and the rear wheels drive over what the front wheels drove
   over: by then it is in the map.
2. **A plan over a horizon**: each contact's ground height is predicted at the commanded speed
   (the trajectory command v_t of eq. 23, and its yaw rate) at ``horizon`` / T samples ahead; the
   rise of the ground under each wheel in excess of the contacts' average plane (the plane that the
   paper's inverse velocity model already follows) is what the leg must add for the platform to
   stay level. The legs' relative motions (each wheel's excess less their mean, which the platform
   takes up by rising) are planned within each leg's speed along the normal that its hip and knee
   speed limits allow (:func:`tube_step`: the plan that stays closest to the required one, starting
   early where a leg would otherwise fall behind).
3. **Feed-forward and prioritised limits**: the first step of the plan is fed forward as each
   contact's normal speed (the n row of eq. 10) and the mean as the platform's vertical speed
   (eq. 20's v_z); the paper's feedback is added on top. Where the sum exceeds a servo's speed
   limit, the feedback is cut first (the feed-forward kept), and the change of the legs' commands
   from one tick to the next is bounded by what the servos' torque headroom can accelerate
   through their reflected inertia (the torque limits and armature of the compiled model).

Options (``[controller.options]``): the paper's keys (``levelling`` and the rest) and
:class:`PreviewOptions`' own, all checked when the scenario loads (:meth:`PreviewController.paper_config`).
Imports nothing from MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, field, load_config
from . import vec3
from .inverse_velocity import inverse_velocity
from .kinematics import decoupling_rows
from .paper import PAPER_KEYS, PaperController, PaperOutput
from .ports import CONTROLLERS, ControllerContext, HeightScan, Measurement
from .trajectory import wrap_angle


@dataclass
class PreviewOptions(Config):
    """The preview controller's own keys (``[controller.options]``)."""

    horizon: float = field(1.0, unit="s", doc="how far ahead the legs' motions are planned", gt=0.0, le=10.0)
    lead: float = field(0.04, unit="s", doc="how far ahead of the tick the next tick's motion starts: the servos' "
                        "lag (63 % of a step in 42 ms, models/README.md)", ge=0.0, le=1.0)
    map_time: float = field(3.0, unit="s", doc="age of the oldest scan kept in the ground map", gt=0.0, le=60.0)
    map_radius: float = field(0.08, unit="m", doc="the map's kernel: Gaussian of this std around a query point",
                              gt=0.0, le=1.0)
    speed_share: float = field(0.8, doc="share of the legs' speed limits the plan may use (the rest: the feedback)",
                               gt=0.0, le=1.0)
    feedforward: float = field(1.0, doc="gain on the planned feed-forward (0: the paper's controller, with the "
                               "prioritised limits)", ge=0.0, le=2.0)
    torque_headroom: bool = field(True, doc="bound the change of the legs' commands by the servos' torque headroom")


PREVIEW_KEYS = tuple(PreviewOptions.__dataclass_fields__)
MIN_WEIGHT = 2.0  # a map query with less kernel weight than this many points at its centre reads NaN
SLOPE_RIDGE = 0.05  # the map's local plane fit: ridge on its slopes (in units of the kernel's weight)


class GroundMap:
    """The height scans of the last ``map_time`` s as one cloud of points, queried by a local plane fit."""

    def __init__(self, map_time: float, radius: float):
        self.map_time, self.radius = map_time, radius
        self._scans: list[tuple[float, np.ndarray]] = []  # (time, finite points (k, 3))
        self.points = np.empty((0, 3))

    def add(self, scan: HeightScan | None, now: float) -> None:
        """Keep ``scan`` (once: a scan repeated between updates is not added again); forget scans
        older than ``map_time``."""
        if scan is not None and math.isfinite(scan.time) and (not self._scans or scan.time > self._scans[-1][0]):
            pts = np.asarray(scan.points, float)
            self._scans.append((scan.time, pts[np.isfinite(pts).all(axis=1)]))
        kept = [s for s in self._scans if s[0] >= now - self.map_time]
        if len(kept) != len(self._scans) or len(self.points) != sum(len(s[1]) for s in kept):
            self._scans = kept
            self.points = np.concatenate([s[1] for s in kept]) if kept else np.empty((0, 3))

    def heights(self, q: np.ndarray) -> np.ndarray:
        """Ground heights (Q,) at world points ``q`` (Q, 2): the value at q of the plane fitted to the
        map's points by least squares weighted by a Gaussian of std ``radius``; NaN where the map has
        too little there (less weight than MIN_WEIGHT points at the centre)."""
        pts = self.points
        if len(pts) == 0:
            return np.full(len(q), np.nan)
        dx = pts[None, :, 0] - q[:, None, 0]
        dy = pts[None, :, 1] - q[:, None, 1]
        w = np.exp(-(dx * dx + dy * dy) / (2.0 * self.radius**2))
        z = pts[None, :, 2]
        s0, sx, sy = w.sum(1), (w * dx).sum(1), (w * dy).sum(1)
        sxx, sxy, syy = (w * dx * dx).sum(1), (w * dx * dy).sum(1), (w * dy * dy).sum(1)
        sz, sxz, syz = (w * z).sum(1), (w * dx * z).sum(1), (w * dy * z).sum(1)
        ridge = SLOPE_RIDGE * self.radius**2 * np.maximum(s0, 1e-12)
        A = np.stack([np.stack([s0, sx, sy], -1), np.stack([sx, sxx + ridge, sxy], -1),
                      np.stack([sy, sxy, syy + ridge], -1)], -2)
        b = np.stack([sz, sxz, syz], -1)
        ok = s0 >= MIN_WEIGHT
        out = np.full(len(q), np.nan)
        if ok.any():
            out[ok] = np.linalg.solve(A[ok], b[ok][..., None])[:, 0, 0]
        return out


def tube_step(d: np.ndarray, rate: np.ndarray, dt: float, iterations: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """The first step of the rate-limited plan closest to a required profile.

    ``d`` (L, K + 1): each leg's required displacement at the horizon's samples, d[:, 0] = 0 (now);
    ``rate`` (L,): each leg's largest speed. Of the paths y with y_0 = 0 and |y_{k+1} - y_k| <=
    rate dt, the smallest tube |y - d| <= eps that holds one is found by bisection on eps, and of
    the first steps that stay in it the one nearest d_1 is taken. Returns (y_1 (L,), eps (L,)): eps
    0 where the required profile is within the limits (then y_1 = d_1), the planned deviation
    (the tilt, the twist or the height the limits cost) where it is not.
    """
    d = np.asarray(d, float)
    step = (rate * dt)[:, None]
    L, n = d.shape

    def back(eps):  # the sets of values from which the rest of the tube can be followed, last to first
        lo, hi = d[:, -1] - eps, d[:, -1] + eps
        ok = np.ones(L, bool)
        for k in range(n - 2, 0, -1):
            lo = np.maximum(lo - step[:, 0], d[:, k] - eps)
            hi = np.minimum(hi + step[:, 0], d[:, k] + eps)
            ok &= lo <= hi  # an empty set stays empty (widening it again would hide that)
        return lo, hi, ok  # at sample 1

    def feasible(eps):
        lo, hi, ok = back(eps)
        return ok & (lo <= step[:, 0]) & (hi >= -step[:, 0])

    a = np.zeros(L)
    b = np.abs(d).max(axis=1) + 1e-9  # y = 0 throughout is in the tube of the largest |d|
    ok0 = feasible(a)
    if ok0.all():  # the common case: every leg's required profile is within its limit
        return d[:, 1].copy(), np.zeros(L)
    for _ in range(iterations):
        mid = 0.5 * (a + b)
        f = feasible(mid)
        b = np.where(f, mid, b)
        a = np.where(f, a, mid)
    eps = np.where(ok0, 0.0, b)
    lo, hi, _ = back(eps)
    lo, hi = np.maximum(lo, -step[:, 0]), np.minimum(hi, step[:, 0])
    return np.clip(d[:, 1], lo, np.maximum(lo, hi)), eps


def normal_speed_capacity(legs, normals: np.ndarray, params, share: float) -> np.ndarray:
    """Each leg's largest contact speed along its normal (m/s) with its wheelbase held (the n row and
    the wheelbase row of eq. 12, as :func:`.inverse_velocity.inverse_velocity` solves them), within
    ``share`` of its hip and knee speed limits."""
    da, db = legs.dc_dalpha, legs.dc_dbeta  # wheel centre per unit joint rate (the contact's, n held)
    out = np.empty(len(normals))
    for i, n in enumerate(normals):
        a11, a12, a21, a22 = float(n @ da[i]), float(n @ db[i]), float(da[i, 0]), float(db[i, 0])
        det = a11 * a22 - a12 * a21
        if abs(det) < 1e-6:
            out[i] = 0.0
            continue
        ra, rb = a22 / det, -a21 / det  # (alpha_dot, beta_dot) for a unit normal speed, x_dot = 0
        out[i] = share / max(abs(ra) / params.speed_limit[i, 0], abs(rb) / params.speed_limit[i, 1])
    return out


@CONTROLLERS.register("preview")
class PreviewController(PaperController):
    """The paper's controller plus a feed-forward planned from the height scan (module docstring).

    Options: the paper's keys (:class:`.paper.PaperConfig`) and :class:`PreviewOptions`' keys.
    """

    @classmethod
    def split_options(cls, options) -> tuple[dict, dict]:
        """(its own keys, the paper's keys) of ``[controller.options]``."""
        opts = dict(options)
        own = {k: opts.pop(k) for k in list(opts) if k in PREVIEW_KEYS}
        return own, opts

    @classmethod
    def paper_config(cls, options, source: str = "controller options", prefix: str = ""):
        """Its own keys checked (:class:`PreviewOptions`), the rest as the paper's config (a key of
        neither is an error naming ``<prefix>.<key>``): checked when the scenario loads."""
        own, paper = cls.split_options(options)
        load_config(PreviewOptions, own, source, prefix)
        return super().paper_config(paper, source, prefix)

    def __init__(self, context: ControllerContext):
        own, opts = self.split_options(context.options)
        unknown = sorted(k for k in opts if k not in PAPER_KEYS)
        if unknown:
            raise ValueError(f"PreviewController: unknown option {unknown[0]!r} (its own: {', '.join(PREVIEW_KEYS)}; "
                             "and the paper's controller's keys)")
        self.opts = load_config(PreviewOptions, own, "controller options")
        super().__init__(ControllerContext(context.params, context.path, context.dt, opts))
        self.map = GroundMap(self.opts.map_time, self.opts.map_radius)
        self.samples = max(1, int(round(self.opts.horizon / self.ctrl_dt)))
        p = self.params
        limit = np.where(p.torque_limit > 0, p.torque_limit, np.inf) if p.torque_limit is not None else None
        self._accel = None if limit is None or p.armature is None else (limit, np.maximum(p.armature, 1e-9))
        self.prev_targets: np.ndarray | None = None

    # --- the plan ---------------------------------------------------------------------------

    def plan(self, meas: Measurement, points: np.ndarray, normals: np.ndarray, tilt, vt) -> dict:
        """The feed-forward for the coming tick: the contacts' normal speeds (4,) m/s and the platform's
        vertical speed (m/s, level frame), with the plan's deviation (4,) m and its horizon's heights."""
        self.map.add(meas.heightscan, meas.time)
        T, K = self.ctrl_dt, self.samples
        th = meas.theta
        c, s = math.cos(th), math.sin(th)
        vx, vy, w = (float(v) for v in vt)
        V = np.array([c * vx - s * vy, s * vx + c * vy])  # the commanded horizontal velocity, world
        level = np.array([vec3.matvec(tilt, tuple(pt)) for pt in points.tolist()])  # contacts, level heading frame
        tau = self.opts.lead + T * np.arange(K + 1)  # the horizon's samples
        ang = th + w * tau  # the heading along the horizon
        ca, sa = np.cos(ang), np.sin(ang)
        qx = meas.x + V[0] * tau[None, :] + ca[None, :] * level[:, 0:1] - sa[None, :] * level[:, 1:2]
        qy = meas.y + V[1] * tau[None, :] + sa[None, :] * level[:, 0:1] + ca[None, :] * level[:, 1:2]
        z = self.map.heights(np.c_[qx.ravel(), qy.ravel()]).reshape(4, K + 1)
        # the average plane's slope in the world (its normal, level heading frame, then turned by theta)
        n = np.array(vec3.matvec(tilt, tuple(normals[0].tolist())))
        nz = n[2]
        gx, gy = -n[0] / nz, -n[1] / nz
        slope = np.array([c * gx - s * gy, s * gx + c * gy])
        # each wheel's ground in excess of the plane it is following, from now (the plane: a point moving
        # with the contact rises at slope . displacement)
        moved_x, moved_y = qx - qx[:, :1], qy - qy[:, :1]
        excess = z - z[:, :1] - (slope[0] * moved_x + slope[1] * moved_y)
        good = np.isfinite(excess).all(axis=1)
        if not good.any():
            return {"normal_rate": np.zeros(4), "vz": 0.0, "deviation": np.zeros(4), "ok": 0.0}
        excess[~good] = 0.0  # a wheel the map does not cover: the paper's plane alone
        common = excess[good].mean(axis=0)
        relative = excess - common  # what each leg must add, the platform taking up the mean by rising
        capacity = normal_speed_capacity(self._legs, normals, self.params, self.opts.speed_share)
        y1, eps = tube_step(relative, capacity / max(nz, 1e-3), T)
        gain = self.opts.feedforward
        rel_rate = (y1 - relative[:, 0]) / T
        common_rate = (common[1] - common[0]) / T
        normal_rate = gain * nz * (rel_rate + common_rate)
        vz = gain * (common_rate + float(slope @ V))
        return {"normal_rate": normal_rate, "vz": vz, "deviation": eps, "ok": float(good.all())}

    # --- the tick ---------------------------------------------------------------------------

    def step(self, meas: Measurement) -> PaperOutput:
        p, cfg = self.params, self.cfg
        if meas.heightscan is None:
            raise ValueError("the preview controller needs the height scan: set sensors.heightscan.enabled = true")
        if not cfg.posture:  # the paper's baseline: legs held by their servo, no preview either
            return super().step(meas)
        legs, normals, posture, points, fn, desired, vt, err, u_d, tilt = self.estimate(meas)  # the paper's (eq. 5-8, 21-23)
        self._legs = legs
        vx, vy, theta_dot = vt.tolist()
        ff = self.plan(meas, points, normals, tilt, vt)

        # eq. 19: p_dot = Kp (p_d - p), p = (phi, psi, zg, x_1..x_4); the feed-forward beside it
        error = [desired.phi - posture.phi, desired.psi - posture.psi, desired.zg - posture.zg]
        error += (desired.x - posture.x).tolist()
        p_dot = [k * e for k, e in zip(self._kp, error)]
        level = self.levelling.rate(fn, points) if self.levelling is not None else None
        keep = self._contact_keeping(points, normals, meas.forces)
        feedback_rate = sum(r for r in (level, keep) if r is not None) if (level is not None or keep is not None) else None
        w_fb = vec3.matvec(decoupling_rows(meas.phi, meas.psi), (p_dot[0], p_dot[1], theta_dot))
        w_ff = vec3.matvec(decoupling_rows(meas.phi, meas.psi), (0.0, 0.0, theta_dot))
        v_full = vec3.tmatvec(tilt, (vx, vy, p_dot[2] + ff["vz"]))  # zg_dot ~ v_z (eq. 20)
        v_ff = vec3.tmatvec(tilt, (vx, vy, ff["vz"]))
        rate_full = ff["normal_rate"] + (feedback_rate if feedback_rate is not None else 0.0)
        full = inverse_velocity(p, legs, normals, v_full, w_fb, p_dot[3:], self.gamma_target, cfg.min_contact_speed,
                                None, rate_full)
        base = inverse_velocity(p, legs, normals, v_ff, w_ff, None, self.gamma_target, cfg.min_contact_speed,
                                None, ff["normal_rate"])
        self.gamma_target = full.gamma
        a_full = np.stack([full.alpha_dot, full.beta_dot, full.omega], -1)
        a_base = np.stack([base.alpha_dot, base.beta_dot, base.omega], -1)
        cmd, scale = self._within_limits(a_base, a_full)
        cmd = self._within_torque(cmd, meas)
        rows = []
        for (a, b, om), g, g_meas, lim in zip(cmd.tolist(), full.gamma.tolist(), meas.gamma.tolist(), self._steer_limit):
            g_dot = cfg.steer_gain * wrap_angle(g - g_meas)
            rows.append((a, b, lim if g_dot > lim else -lim if g_dot < -lim else g_dot, om))
        targets = np.array(rows)
        self.prev_targets = targets
        twist = self.levelling.force if self.levelling is not None else 0.0
        out = PaperOutput(targets, None, posture, desired, normals, points, full.gamma.copy(), err, u_d, scale, twist)
        out.diagnostics = {**out.diagnostics, "preview_normal_rate": ff["normal_rate"], "preview_vz": ff["vz"],
                           "preview_deviation": ff["deviation"], "preview_ok": ff["ok"]}
        return out

    def _within_limits(self, base: np.ndarray, full: np.ndarray) -> tuple[np.ndarray, float]:
        """(alpha_dot, beta_dot, omega) per leg within the speed limits, the feedback cut first: base +
        k (full - base) with the largest k in [0, 1] that fits; where the feed-forward alone does not
        fit, it is scaled as the paper scales its command (one common factor). Returns the command and
        the share of the full command kept (1: none cut)."""
        lim = np.asarray(self._limits)
        if np.all(np.abs(full) <= lim):
            return full, 1.0
        peak = float(np.max(np.abs(base) / lim))
        if peak > 1.0:
            return base / peak, 0.0
        delta = full - base
        k = 1.0
        for x, dx, m in zip(base.ravel().tolist(), delta.ravel().tolist(), lim.ravel().tolist()):
            if abs(x + dx) > m and dx != 0.0:
                k = min(k, ((m if dx > 0 else -m) - x) / dx)
        k = max(0.0, k)
        return base + k * delta, k

    def _within_torque(self, cmd: np.ndarray, meas: Measurement) -> np.ndarray:
        """The legs' (alpha_dot, beta_dot) changed from the last tick's command by at most what each
        servo's torque headroom (its limit less the torque it gives now) accelerates its reflected
        inertia (armature) to in one tick; one common factor on every leg's change, so that the legs
        stay consistent with one motion of the platform."""
        if not self.opts.torque_headroom or self._accel is None or self.prev_targets is None or meas.efforts is None:
            return cmd
        limit, inertia = self._accel
        effort = np.abs(np.asarray(meas.efforts, float)[:, :2])
        headroom = np.maximum(limit[:, :2] - effort, 0.2 * limit[:, :2])  # never none: the servo is holding a load
        step = headroom / inertia[:, :2] * self.ctrl_dt
        change = cmd[:, :2] - self.prev_targets[:, [0, 1]]
        big = np.abs(change) > step
        if not big.any():
            return cmd
        k = float(np.min(step[big] / np.abs(change[big])))
        out = cmd.copy()
        out[:, :2] = self.prev_targets[:, [0, 1]] + k * change
        return out
