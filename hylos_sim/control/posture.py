"""Posture p = (zg, phi, psi, x_1..x_4): its estimate from the sensors and its desired value.

Measured posture (paper Sec. II-A, III-D): roll phi and pitch psi from the inclinometer; contact
points from the leg encoders through the forward kinematics and a contact normal estimate;
zg = -mean(z_i) (the height of G above the contacts, in R); x_i the contact x in R.

Desired posture (Sec. IV): phi = psi = 0, a set height, and wheelbases that put the horizontal
projection of the robot's centre of mass (from the model's masses) on the centre of the
contacts (``paper``), or that maximise the smallest force-angle stability margin within leg
reach (``stability``, Papadopoulos and Rey 1996).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import vec3
from .kinematics import (LegState, RobotParams, centre_of_mass, com_floats, contact_points, cross, leg_jacobian,
                         leg_kinematics, param_constant, plane_normal, wheel_axle)

SHIFT_RANGE = 0.08  # m: largest common wheelbase shift the desired-posture rules may ask for
STABILITY_CANDIDATES = 17  # shifts tried by the stability rule


@dataclass
class Posture:
    """p of eq. 2 in the order of p_dot (eq. 19): phi, psi, zg, x1..x4."""

    phi: float
    psi: float
    zg: float
    x: np.ndarray  # (4,)

    def vector(self) -> np.ndarray:
        v = np.empty(3 + len(self.x))
        v[:3] = self.phi, self.psi, self.zg
        v[3:] = self.x
        return v


def tilt_rows(phi: float, psi: float) -> vec3.Mat:
    """Ry(psi) Rx(phi), the platform's attitude without its yaw, as row tuples of floats."""
    sf, cf, sp, cp = math.sin(phi), math.cos(phi), math.sin(psi), math.cos(psi)
    return ((cp, sp * sf, sp * cf), (0.0, cf, -sf), (-sp, cp * sf, cp * cf))


def tilt_matrix(phi: float, psi: float) -> np.ndarray:
    """Ry(psi) Rx(phi): the platform's attitude without its yaw."""
    return np.array(tilt_rows(phi, psi))


def estimate_normals(params: RobotParams, legs: LegState, phi: float, psi: float, mode: str,
                     forces: np.ndarray | None = None, sigma: np.ndarray | None = None) -> np.ndarray:
    """Contact normals in R, shape (4, 3).

    ``average_plane``: one normal for all contacts, of the least-squares plane through the contact
    points (the paper's experimental model, Fig. 2). With the spherical wheels the contacts are the
    wheel centres shifted by -rw n, so that plane is parallel to the one through the centres.
    The plane is oriented by the platform's own +z, not by the inclinometer, which reads nothing
    useful while the robot is in the air.
    ``per_wheel``: each wheel's measured ground force with its rolling component (traction, which
    the drive torque balances) removed. This is the force's direction, not the normal: where
    static friction holds the robot on a slope the force balances gravity and points up (measured
    13-15 deg from the normal on a 15 deg side slope, tests/test_options.py).
    """
    n = plane_normal(legs.centre.tolist())  # legs hang below: +z of R is up
    normals = np.array([n] * len(legs.centre))
    if mode == "per_wheel" and forces is not None and sigma is not None:
        t = cross(sigma, normals)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        f = forces - np.einsum("li,li->l", forces, t)[:, None] * t
        mag = np.linalg.norm(f, axis=1)
        ok = mag > 1.0  # newtons: a wheel off the ground keeps the plane's normal
        normals[ok] = f[ok] / mag[ok, None]
    return normals


def measure_posture(params: RobotParams, legs: LegState, normals: np.ndarray, phi: float, psi: float) -> tuple[Posture, np.ndarray]:
    points = contact_points(legs, params, normals)
    return Posture(phi, psi, -sum(points[:, 2].tolist()) / len(points), points[:, 0].copy()), points


def plane_residual(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Signed distance (m) of each contact from the plane through their centre, along its normal.

    For four contacts and the least-squares plane this is the twist mode (+d, -d, -d, +d for
    fl, fr, rl, rr): the one combination of contact heights that zg, phi and psi do not see.
    """
    return np.einsum("li,li->l", points - points.mean(axis=0), normals)


TWIST_MODE = np.array([1.0, -1.0, -1.0, 1.0]) / 2.0  # fl, fr, rl, rr: the diagonal twist, unit length


def normal_forces(forces: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The wheels' normal forces (k,), N, from their 3-axis forces (k, 3) in R, clipped at 0.

    In floats: ``np.einsum`` sets up its machinery at every call, 1.4 us repeated but about 64 us
    as the default scenario's one einsum a tick, on the caches the physics leaves
    (``benchmarks/bench_cold.py``). Each f . n is summed (f_x n_x + f_z n_z) + f_y n_y, the order
    in which numpy's einsum (its two-lane loop) summed the contiguous (k, 3) arrays the controller
    passes when this was computed with it, so that the forces are bit for bit those of the recorded
    results (``tests/test_posture.py`` holds it against einsum).
    """
    f, n = np.asarray(forces, float), np.asarray(normals, float)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape != n.shape:
        raise ValueError(f"normal_forces: forces {f.shape} and normals {n.shape} must both be (k, 3)")
    out = []
    for (fx, fy, fz), (nx, ny, nz) in zip(f.tolist(), n.tolist()):
        fn = (fx * nx + fz * nz) + fy * ny
        out.append(0.0 if fn <= 0.0 else fn)  # a NaN stays NaN
    return np.array(out)


def twist_load(forces: np.ndarray, normals: np.ndarray) -> float:
    """Load imbalance between the two diagonals (fl + rr minus fr + rl) over the total normal load.

    Positive: the fl-rr diagonal carries more. Zero when the four wheels share the load evenly
    in the twist mode (rigid-body load transfer in pitch and roll does not show here).
    """
    fn = normal_forces(forces, normals)
    total = fn.sum()
    return float(TWIST_MODE @ fn * 2.0 / total) if total > 1e-6 else 0.0


def _moving_fraction(params: RobotParams) -> float:
    """How far the centre of mass moves along x of R per unit of a common wheelbase shift: every
    wheel centre moved by s along x at its height, at the home posture (to first order in s).

    Each leg's (alpha, beta) rates for a unit x rate of its wheel centre and none in z come from
    the wheel centre's columns of eq. 8 (axis x (C - hip), axis x (C - knee)); the centre of mass
    is differentiated along them (a central difference of :func:`centre_of_mass`). The links move
    by less than the wheels (the thigh turns about the hip), so the share is well below the links'
    share of the mass.
    """
    def make(p: RobotParams) -> float:
        a0, b0 = p.home[:, 0], p.home[:, 1]
        legs = leg_kinematics(p, a0, b0)
        jac = leg_jacobian(legs, p, wheel_axle(legs, p, np.zeros(len(a0))), legs.centre)[:, [0, 2], :2]  # x, z by alpha, beta
        rates = np.linalg.solve(jac, np.tile([1.0, 0.0], (len(a0), 1))[..., None])[..., 0]
        h = 1e-5
        ahead = centre_of_mass(p, leg_kinematics(p, a0 + h * rates[:, 0], b0 + h * rates[:, 1]))
        behind = centre_of_mass(p, leg_kinematics(p, a0 - h * rates[:, 0], b0 - h * rates[:, 1]))
        return float((ahead[0] - behind[0]) / (2.0 * h))

    return param_constant(params, "moving_fraction", make)


def com_shift(params: RobotParams, legs: LegState, points: np.ndarray, phi: float, psi: float) -> float:
    """Common wheelbase shift (m, along x of R) that puts the projected COM on the contact centre.

    With the tilt T = Ry(psi) Rx(phi), the horizontal projection of a vector r of R is (T r)[:2];
    the platform's x axis projects to e = T[:2, 0].
    """
    (t0, t1, _) = tilt_rows(phi, psi)
    com, k = com_floats(params, legs), 1.0 / len(points)
    sx, sy, sz = map(sum, zip(*points.tolist()))
    r = (com[0] - sx * k, com[1] - sy * k, com[2] - sz * k)
    gx, gy = vec3.dot(t0, r), vec3.dot(t1, r)  # the gap projected on the horizontal
    ex, ey = t0[0], t1[0]
    gap = (gx * ex + gy * ey) / max(ex * ex + ey * ey, 1e-9)
    return gap / (1.0 - _moving_fraction(params))


def force_angle_margin(points: np.ndarray, com: np.ndarray, force: np.ndarray) -> float:
    """Smallest force-angle stability margin (Papadopoulos and Rey 1996), in N m; see force_angle_margins."""
    return float(np.min(force_angle_margins(points, com, force)))


def force_angle_margins(points: np.ndarray, com: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Force-angle stability margin about each tipover axis (Papadopoulos and Rey 1996), in N m.

    ``points`` (..., k, 3) contacts and ``com`` (..., 3) in a world-aligned frame (z up), ``force``
    (3,) the net force on the COM (gravity plus inertia); leading axes are samples. For each
    tipover axis a_i (an edge of the support polygon, counter-clockwise seen from above), l_i is
    the perpendicular from the COM to the axis and f_i the part of the force normal to the axis;
    theta_i is the angle from l_i to f_i about a_i, positive while f_i points inside the polygon,
    and beta_i = theta_i |l_i| |f_i|. Negative: the robot tips over about that axis. Returns
    (..., k), edge i running from the i-th to the next contact in counter-clockwise order; 0 about
    an edge of no length (two contacts at one point) and where l or f vanishes.
    """
    pts = np.asarray(points, float)
    com = np.asarray(com, float)
    centre = pts[..., :2].mean(axis=-2, keepdims=True)
    order = np.argsort(np.arctan2(pts[..., 1] - centre[..., 1], pts[..., 0] - centre[..., 0]), axis=-1)
    p = np.take_along_axis(pts, order[..., None], axis=-2)
    a = np.roll(p, -1, axis=-2) - p
    length = np.linalg.norm(a, axis=-1, keepdims=True)
    edge = length > 0.0  # two contacts at one point: no axis
    a = np.divide(a, length, out=np.zeros_like(a), where=edge)
    l = p - com[..., None, :]
    l = l - np.sum(l * a, axis=-1, keepdims=True) * a
    f = force - np.sum(force * a, axis=-1, keepdims=True) * a
    ln, fn = np.linalg.norm(l, axis=-1), np.linalg.norm(f, axis=-1)
    ok = (ln > 1e-9) & (fn > 1e-9) & edge[..., 0]
    cos = np.sum(f * l, axis=-1) / np.where(ok, ln * fn, 1.0)
    theta = np.arccos(np.clip(cos, -1.0, 1.0))
    theta = np.where(np.sum(cross(l, f) * a, axis=-1) < 0, -theta, theta)
    return np.where(ok, theta * ln * fn, 0.0)


def pressure_shift(params: RobotParams, points: np.ndarray, fn: np.ndarray, phi: float, psi: float) -> float:
    """Common wheelbase shift (m, along x of R) that puts the measured centre of pressure on the
    contacts' centre: the paper's force-balance criterion (Sec. IV), from the normal forces ``fn`` (4,).

    The centre of pressure sum f_i P_i / sum f_i is where the weight's line of action meets the
    contacts (quasi-statically the projected centre of mass, measured with what the model's masses
    miss: payload, inertia); its gap to the contacts' centre, projected on the horizontal along
    the platform's x axis, is closed by the shift as in :func:`com_shift`.
    """
    total = float(np.sum(fn))
    if total <= 1e-6:
        return 0.0
    (t0, t1, _) = tilt_rows(phi, psi)
    r = (fn @ points / total - points.mean(axis=0)).tolist()
    gx, gy = vec3.dot(t0, r), vec3.dot(t1, r)
    ex, ey = t0[0], t1[0]
    gap = (gx * ex + gy * ey) / max(ex * ex + ey * ey, 1e-9)
    # a shift s moves the contacts by s and the centre of mass (so the pressure's) by (moving fraction) s
    return gap / (1.0 - _moving_fraction(params))


def desired_posture(params: RobotParams, legs: LegState, points: np.ndarray, posture: Posture,
                    height: float, x_nominal: np.ndarray, mode: str, fn: np.ndarray | None = None) -> Posture:
    """p_d: level platform, the set height, wheelbases from the ``paper``, ``stability`` or
    ``force_balance`` rule (the last needs the normal forces ``fn``; without them, the paper's)."""
    current = (sum(posture.x.tolist()) - sum(x_nominal.tolist())) / len(x_nominal)
    if mode == "force_balance" and fn is not None:
        shift = current + pressure_shift(params, points, fn, posture.phi, posture.psi)
    elif mode in ("paper", "force_balance"):
        shift = current + com_shift(params, legs, points, posture.phi, posture.psi)
    else:
        shift = stability_shift(params, legs, points, posture, current)
    shift = min(SHIFT_RANGE, max(-SHIFT_RANGE, float(shift)))
    return Posture(0.0, 0.0, height, x_nominal + shift)


def stability_shift(params: RobotParams, legs: LegState, points: np.ndarray, posture: Posture, current: float) -> float:
    """The common wheelbase shift within reach that maximises the smallest force-angle margin.

    Margins are compared sorted, smallest first: where the side edges limit the smallest margin
    whatever the shift, the next smallest (front or rear) decides.
    """
    tilt = tilt_matrix(posture.phi, posture.psi)
    com = centre_of_mass(params, legs)
    frac = _moving_fraction(params)
    gravity = np.array([0.0, 0.0, -9.81 * params.total_mass])
    best, best_shift = None, current
    for s in np.linspace(-SHIFT_RANGE, SHIFT_RANGE, STABILITY_CANDIDATES):
        dx = np.array([s - current, 0.0, 0.0])
        margins = np.sort(force_angle_margins((points + dx) @ tilt.T, (com + frac * dx) @ tilt.T, gravity))
        key = tuple(np.round(margins, 9))
        if best is None or key > best:
            best, best_shift = key, s
    return best_shift
