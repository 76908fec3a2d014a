"""Twist-mode force levelling: keep all four wheels loaded on twisted ground (docs/levelling.md).

The four contact heights have four modes. The average plane (zg, phi, psi) sees three; the
fourth, the twist, is what :func:`twist_vector` gives: the unit vector orthogonal to the plane
modes span{1, x_i, y_i} of the contacts. The same vector spans the null space of the quasi-static
force balance (sum f_i = W and the two moments about G): the internal force that statics leaves
undetermined. So a loop that moves the contacts along the twist vector in proportion to the
twist force t . f_n changes no posture variable and fixes the one force statics cannot.

Loop (per tick, period T): the contacts' normal speeds r = (K / (k T)) (t . f_n) t, positive
retracting. With the legs' stiffness k (the suspension, N/m) in parallel with a damping c, the
twist force read at a tick is F_n = k e_n - c u_{n-1} (the damper sees the retract speed still
held), e_{n+1} = e_n - T u_n, u_n = K F_n / (k T): the discrete loop of :func:`loop_matrix`, stable
for 0 < K < 2 / (1 + 2 c / (k T)) (:func:`gain_bound`).

Normal forces come from the wheel force sensors (``sensors``) or from the leg servos' torques
through the leg Jacobian and the links' gravity (``torques``, :func:`forces_from_efforts`).
"""

from __future__ import annotations

import math

import numpy as np

from .kinematics import GRAVITY, LegState, RobotParams  # noqa: F401 (GRAVITY: for callers)
from .posture import TWIST_MODE, normal_forces  # noqa: F401 (normal_forces: part of this module's interface)


def _area2(xa: float, ya: float, xb: float, yb: float, xc: float, yc: float) -> float:
    """Twice the signed area of a triangle: det [[1, xa, ya], [1, xb, yb], [1, xc, yc]]."""
    return (xb - xa) * (yc - ya) - (xc - xa) * (yb - ya)


def twist_vector(points: np.ndarray) -> np.ndarray:
    """Unit twist vector (4,) of four contacts (4, 3) in R: orthogonal to span{1, x_i, y_i}.

    Closed form: with A the 4 x 3 matrix of rows (1, x_i, y_i), t_i = (-1)^i det(A without row i)
    is orthogonal to A's columns (each A^T t entry is the determinant of a 4 x 4 matrix with a
    repeated column), and det(A without row i) is twice the signed area of the triangle of the
    other three contacts. Sign: positive on fl (so that it is +-1/2 like ``TWIST_MODE`` for a
    rectangle). Where the contacts' plan view is degenerate (three of them collinear and the
    fourth too: no plane, no twist) it is ``TWIST_MODE``.
    """
    (x0, y0, _), (x1, y1, _), (x2, y2, _), (x3, y3, _) = np.asarray(points, float).tolist()
    t = (_area2(x1, y1, x2, y2, x3, y3), -_area2(x0, y0, x2, y2, x3, y3),
         _area2(x0, y0, x1, y1, x3, y3), -_area2(x0, y0, x1, y1, x2, y2))
    norm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2] + t[3] * t[3])
    if not norm > 1e-12:
        return TWIST_MODE.copy()
    k = (1.0 if t[0] >= 0 else -1.0) / norm
    return np.array([t[0] * k, t[1] * k, t[2] * k, t[3] * k])


def twist_force(fn: np.ndarray, points: np.ndarray) -> float:
    """The twist (internal) force t . f_n, N: positive when the fl-rr diagonal carries more."""
    return float(twist_vector(points) @ fn)


def gain_bound(stiffness: float, damping: float, period: float) -> float:
    """Largest stable loop gain K of the discrete twist loop: 2 / (1 + 2 c / (k T))."""
    return 2.0 / (1.0 + 2.0 * damping / (stiffness * period))


def loop_matrix(gain: float, stiffness: float, damping: float, period: float) -> np.ndarray:
    """State matrix of the twist loop on x_n = (e_n, T u_{n-1}): e the legs' twist compression (m),
    u the commanded retract speed (m/s); the force read at tick n is k e_n - c u_{n-1}.

    T u_n = K (e_n - rho T u_{n-1}) with rho = c / (k T), e_{n+1} = e_n - T u_n:
    [[1 - K, K rho], [K, -K rho]]; characteristic polynomial z^2 - (1 - K - K rho) z - K rho,
    whose roots are inside the unit circle for 0 < K < 2 / (1 + 2 rho) (Jury).
    """
    rho = damping / (stiffness * period)
    return np.array([[1.0 - gain, gain * rho], [gain, -gain * rho]])


def simulate_loop(gain: float, stiffness: float, damping: float, period: float, force0: float, ticks: int) -> np.ndarray:
    """The twist force read at each tick of the discrete loop model, from F_0 = ``force0`` at rest."""
    a = loop_matrix(gain, stiffness, damping, period)
    x = np.array([force0 / stiffness, 0.0])
    out = []
    for _ in range(ticks):
        out.append(stiffness * x[0] - damping * x[1] / period)
        x = a @ x
    return np.array(out)


def link_gravity_torques(params: RobotParams, legs: LegState, gravity: np.ndarray) -> np.ndarray:
    """(4, 2) torques about the hip and knee axes from the links' weights (``gravity`` in R, m/s^2).

    Thigh about the hip; shank and the steering + wheel assembly about hip and knee. Their
    centres of mass: link frame origin + rotation x local com (the steering assembly's with the
    steering angle left out: its com sits on the steering axis).
    """
    m = params.link_mass
    thigh = legs.hip + np.einsum("lij,lj->li", legs.thigh_rot, params.link_com[:, 0])
    shank = legs.knee + np.einsum("lij,lj->li", legs.shank_rot, params.link_com[:, 1])
    wheel = legs.centre + np.einsum("lij,lj->li", legs.steer_rot, params.link_com[:, 2])
    w = [m[:, k, None] * gravity[None, :] for k in range(3)]
    ax = legs.axis

    def about(origin, com, f):
        return np.einsum("li,li->l", ax, np.cross(com - origin, f))

    hip = about(legs.hip, thigh, w[0]) + about(legs.hip, shank, w[1]) + about(legs.hip, wheel, w[2])
    knee = about(legs.knee, shank, w[1]) + about(legs.knee, wheel, w[2])
    return np.stack([hip, knee], axis=-1)


MIN_SINE = 0.3  # legs whose hip-contact and knee-contact lines are closer than asin(0.3) are not read
LIMIT_MARGIN = 0.03  # rad: legs with a hip or knee this close to its range's end are not read


def forces_from_efforts(params: RobotParams, legs: LegState, normals: np.ndarray, efforts: np.ndarray,
                        phi: float, psi: float, alpha: np.ndarray | None = None,
                        beta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Ground forces on the wheels (4, 3) in R estimated from the hip and knee servos' torques.

    Quasi-static balance of each leg about its hip and knee: tau_act + tau_gravity +
    axis . ((P - joint) x f) = 0, P = C - rw n the contact. The hip and knee axes are the
    platform's +-y, so the two torques fix f's x and z components in R; its y component (side
    friction) is not observed and left 0. Inertial torques of the servos (the reflected rotor
    inertia) are not modelled: read at the tick, when the previous command has settled.

    Returns the forces and a (4,) mask of the legs read: a leg near its stretched singularity
    (the hip and knee lines to the contact nearly parallel, their 2 x 2 ill-conditioned) or with
    a joint at the end of its range (``alpha``, ``beta`` given: the joint stop, not the contact,
    then takes the servo's torque) is not, and its row is left 0.
    """
    from .posture import tilt_matrix  # noqa: PLC0415 (posture imports this module's peers)

    g = tilt_matrix(phi, psi).T @ np.array([0.0, 0.0, -GRAVITY])  # gravity in R
    tau = np.asarray(efforts, float)[:, :2] + link_gravity_torques(params, legs, g)
    p = legs.centre - params.rw[:, None] * normals
    out = np.zeros((4, 3))
    ok = np.ones(4, bool)
    if alpha is not None and beta is not None:
        q = np.stack([alpha, beta], -1)
        lo, hi = params.joint_range[:, :2, 0], params.joint_range[:, :2, 1]
        ok &= ~np.any((q < lo + LIMIT_MARGIN) | (q > hi - LIMIT_MARGIN), axis=1)
    for i in range(4):
        ay = legs.axis[i, 1]  # +-1: the axis is +-y
        rows = []
        for joint in (legs.hip[i], legs.knee[i]):
            r = p[i] - joint
            # axis . (r x f) with axis = ay e_y: ay (r_z f_x - r_x f_z)
            rows.append((ay * r[2], -ay * r[0]))
        a = np.array(rows)
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        if not ok[i] or abs(det) < MIN_SINE * np.linalg.norm(a[0]) * np.linalg.norm(a[1]):
            ok[i] = False
            continue
        fx, fz = np.linalg.solve(a, -tau[i])
        out[i] = fx, 0.0, fz
    return out, ok


def fill_unread(fn: np.ndarray, ok: np.ndarray, weight: float) -> np.ndarray | None:
    """Normal forces (4,) with one unread leg's taken from the total (``weight``, the weight's
    component along the normal); None where more than one is unread (no twist to read then)."""
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        return fn
    if len(bad) > 1:
        return None
    out = fn.copy()
    out[bad[0]] = max(weight - float(fn[ok].sum()), 0.0)
    return out


class TwistLevelling:
    """The twist-mode admittance: contact normal speeds (4,) from the wheels' normal forces."""

    def __init__(self, gain: float, stiffness: float, damping: float, period: float):
        self.gain, self.stiffness, self.damping, self.period = gain, stiffness, damping, period
        self.bound = gain_bound(stiffness, damping, period)
        self.force = 0.0  # the last twist force read, N (a diagnostic)

    def rate(self, fn: np.ndarray | None, points: np.ndarray) -> np.ndarray | None:
        if fn is None:
            self.force = 0.0
            return None
        t = twist_vector(points)
        self.force = float(t @ fn)
        return (self.gain * self.force / (self.stiffness * self.period)) * t
