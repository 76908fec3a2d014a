"""The inverse velocity model of Hylos (paper eq. 9-15), solved per leg without circularity.

Given the platform twist (v, omega) in R, each leg's wheelbase rate x_dot_i and the contact
normal n_i, find the joint rates (alpha_dot, beta_dot, omega_i) and steering angle gamma_i for
which the wheel rolls without slipping: the velocity of the wheel's material point at the
contact is zero (eq. 3-4).

Solve order (see shared/design/paper-notes.md):

1. The n row (contact kept) and the wheelbase row (eq. 12, x_dot_i = j_i . q_dot_i) involve only
   alpha_dot and beta_dot: a 2 x 2 system, damped near the stretched-leg singularity.
2. V = v + omega x r_i + alpha_dot (y x a_i) + beta_dot (y x b_i): the contact point's velocity
   that the wheel must cancel.
3. The steering turns the axle sigma_i perpendicular to V: the non-holonomic constraint (eq. 11),
   whose closed form is eq. 15 (tan gamma = V'_y / V'_x in the steering frame).
4. omega_i = (sigma_i x n_i) . V / (rw |sigma_i x n_i|^2): the t row (eq. 10).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import LegState, RobotParams, contact_points, cross, param_constant, wheel_axle

SINGULAR_DET = 1e-4  # m^2: |det| of the 2 x 2 leg system below which it is damped
DAMPING = 1e-2  # m: damping of the least-squares solve near the singularity


@dataclass
class LegRates:
    alpha_dot: np.ndarray  # (4,) rad/s
    beta_dot: np.ndarray  # (4,) rad/s
    omega: np.ndarray  # (4,) rad/s wheel rate
    gamma: np.ndarray  # (4,) rad steering angle to hold
    contact_velocity: np.ndarray  # (4, 3) V: contact velocity without wheel spin, tangential part


def centre_jacobian(state: LegState) -> tuple[np.ndarray, np.ndarray]:
    """d(C_i)/d(alpha) and d(C_i)/d(beta) in R: the wheel centre's velocity per unit joint rate, (4, 3) each."""
    return cross(state.axis, state.centre - state.hip), cross(state.axis, state.centre - state.knee)


def wheelbase_jacobian(state: LegState) -> np.ndarray:
    """j_i of eq. 12: d(x_i)/d(alpha, beta), the x rate in R of the wheel centre, shape (4, 2).

    The contact point is C_i - rw n_i with n_i held, so its x rate is the wheel centre's.
    (As printed, eq. 12 uses cosines: that measures alpha from the vertical.)
    """
    da, db = centre_jacobian(state)
    return np.stack([da[:, 0], db[:, 0]], axis=-1)


def solve_leg_rates(a11, a12, a21, a22, b1, b2) -> tuple[np.ndarray, np.ndarray]:
    """Solve the per-leg 2 x 2 systems [[a11, a12], [a21, a22]] x = (b1, b2), each argument (4,).

    Cramer's rule, vectorised over the legs; where |det A| < SINGULAR_DET the damped normal
    equations (A^T A + DAMPING^2 I) x = A^T b are solved instead.
    """
    det = a11 * a22 - a12 * a21
    ok = np.abs(det) > SINGULAR_DET
    if not ok.all():  # damping: det -> det(A^T A + d^2 I), rhs -> A^T b
        d2 = DAMPING**2
        m11, m12, m22 = a11 * a11 + a21 * a21 + d2, a11 * a12 + a21 * a22, a12 * a12 + a22 * a22 + d2
        r1, r2 = a11 * b1 + a21 * b2, a12 * b1 + a22 * b2
        det_m = m11 * m22 - m12 * m12
        x1 = np.where(ok, (a22 * b1 - a12 * b2) / np.where(ok, det, 1.0), (m22 * r1 - m12 * r2) / det_m)
        x2 = np.where(ok, (a11 * b2 - a21 * b1) / np.where(ok, det, 1.0), (m11 * r2 - m12 * r1) / det_m)
        return x1, x2
    inv = 1.0 / det
    return (a22 * b1 - a12 * b2) * inv, (a11 * b2 - a21 * b1) * inv


def steering_angle(state: LegState, params: RobotParams, V: np.ndarray, gamma_prev: np.ndarray,
                   min_speed: float) -> np.ndarray:
    """Eq. 11 / 15: the steering angle that turns the axle perpendicular to V.

    Of the solutions gamma* + k pi, the one nearest the previous angle within the joint range
    (no 180 degree flips: the wheel rate changes sign instead); where none is within the range
    (a range narrower than pi), the range end nearer the previous angle. Where |V| < ``min_speed``
    the previous angle is kept.
    """
    gamma_prev = np.asarray(gamma_prev, float)
    heading = param_constant(params, "heading", _heading_axes)  # (4, 3, 2): at gamma = 0 and 90 deg
    vx, vy = (V[:, None, :] @ state.steer_rot @ heading)[:, 0].T  # V along them, in the steering body frame
    base = np.arctan2(vy, vx)
    near = base + np.pi * np.rint((gamma_prev - base) * (1.0 / np.pi))  # nearest solution to the previous angle
    lo, hi = params.joint_range[:, 2, 0], params.joint_range[:, 2, 1]
    if ((near < lo) | (near > hi)).any():  # the next one back toward the range, else the nearer range end
        back = np.where(near > hi, near - np.pi, near + np.pi)
        end = np.where(np.abs(lo - gamma_prev) <= np.abs(hi - gamma_prev), lo, hi)
        inside = lambda g: (g >= lo) & (g <= hi)  # noqa: E731
        near = np.where(inside(near), near, np.where(inside(back), back, end))
    return np.where(np.hypot(vx, vy) < min_speed, gamma_prev, near)


def _heading_axes(params: RobotParams) -> np.ndarray:
    """Heading directions at gamma = 0 and 90 deg in the steering frame (axle x axis, axis x that), as
    the columns of (4, 3, 2)."""
    h0 = cross(params.wheel_axis, params.steer_axis)
    return np.stack([h0, cross(params.steer_axis, h0)], axis=-1)


def wheel_rate(state: LegState, params: RobotParams, gamma: np.ndarray, normals: np.ndarray,
               V: np.ndarray) -> np.ndarray:
    """omega_i from the t row of eq. 10: rw omega_i (sigma_i x n_i) cancels V along t."""
    sxn = cross(wheel_axle(state, params, gamma), normals)
    return (sxn * V).sum(-1) / (params.rw * np.maximum((sxn * sxn).sum(-1), 1e-9))


def inverse_velocity(params: RobotParams, state: LegState, normals: np.ndarray, v: np.ndarray,
                     w: np.ndarray, x_dot: np.ndarray | None, gamma_prev: np.ndarray,
                     min_speed: float = 1e-3, leg_rates: np.ndarray | None = None,
                     normal_rate: np.ndarray | None = None) -> LegRates:
    """Joint rates for platform twist (v, w) in R and wheelbase rates ``x_dot`` (eq. 12-15).

    ``leg_rates`` (4, 2), when given, fixes (alpha_dot, beta_dot) instead of solving for them (the
    legs held by their own servo, posture control off); the wheels and steering then cancel the
    tangential part of the resulting contact velocity. ``normal_rate`` (4,), when given, asks each
    contact point to move along its normal at that speed (m/s) instead of zero: the n row of
    eq. 10 with a right-hand side, used to bring the contacts back onto one plane.
    """
    n = np.asarray(normals, float)
    points = contact_points(state, params, n)
    base = v + cross(w, points)  # v + omega x r_i
    # eq. 8 columns for alpha and beta at the contact point: y x a_i, y x b_i; with P = C - rw n
    # they are the wheel centre's columns (which also give j_i) minus rw (axis x n)
    dc_da, dc_db = centre_jacobian(state)
    axn = params.rw[:, None] * cross(state.axis, n)
    Ja, Jb = dc_da - axn, dc_db - axn
    if leg_rates is None:
        # the n row (contact kept, or moving at normal_rate) and the wheelbase row (eq. 12: x_dot = j_i . q_dot)
        rhs_n = -(n * base).sum(-1)
        if normal_rate is not None:
            rhs_n = rhs_n + np.asarray(normal_rate, float)
        a_dot, b_dot = solve_leg_rates((n * Ja).sum(-1), (n * Jb).sum(-1), dc_da[:, 0], dc_db[:, 0],
                                       rhs_n, np.asarray(x_dot, float))
    else:
        a_dot, b_dot = np.asarray(leg_rates, float).T
    V = base + a_dot[:, None] * Ja + b_dot[:, None] * Jb
    V = V - (V * n).sum(-1)[:, None] * n  # tangential part (zero normal part when solved)
    gamma = steering_angle(state, params, V, gamma_prev, min_speed)
    omega = wheel_rate(state, params, gamma, n, V)
    return LegRates(a_dot, b_dot, omega, gamma, V)
