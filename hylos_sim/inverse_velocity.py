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

from .kinematics import LegState, RobotParams, contact_points, cross, wheel_axle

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


def solve_leg_rates(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the per-leg 2 x 2 systems A (4, 2, 2) x = b (4, 2); damped least squares near singular.

    Cramer's rule, vectorised over the legs; where |det A| < SINGULAR_DET the damped normal
    equations (A^T A + DAMPING^2 I) x = A^T b are solved instead.
    """
    a11, a12, a21, a22 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    det = a11 * a22 - a12 * a21
    ok = np.abs(det) > SINGULAR_DET
    safe = np.where(ok, det, 1.0)
    x = np.stack([(a22 * b[:, 0] - a12 * b[:, 1]) / safe, (a11 * b[:, 1] - a21 * b[:, 0]) / safe], axis=-1)
    if not ok.all():
        At = np.swapaxes(A, 1, 2)
        M = At @ A + DAMPING**2 * np.eye(2)
        damped = np.linalg.solve(M, (At @ b[:, :, None]))[:, :, 0]
        x = np.where(ok[:, None], x, damped)
    return x


def steering_angle(state: LegState, params: RobotParams, V: np.ndarray, gamma_prev: np.ndarray,
                   min_speed: float) -> np.ndarray:
    """Eq. 11 / 15: the steering angle that turns the axle perpendicular to V.

    Of the solutions gamma* + k pi, the one nearest the previous angle within the joint range
    (no 180 degree flips: the wheel rate changes sign instead). Where |V| < ``min_speed`` the
    previous angle is kept.
    """
    gamma_prev = np.asarray(gamma_prev, float)
    Vs = np.einsum("lji,lj->li", state.steer_rot, V)  # V in the steering body frame, before gamma
    h0, h1 = _heading_axes(params)
    vx, vy = np.einsum("li,li->l", Vs, h0), np.einsum("li,li->l", Vs, h1)
    base = np.arctan2(vy, vx)
    cands = base[:, None] + np.pi * np.arange(-3, 4)[None, :]
    lo, hi = params.joint_range[:, 2, :1], params.joint_range[:, 2, 1:]
    inside = (cands >= lo) & (cands <= hi)
    cands = np.where(inside.any(axis=1, keepdims=True), cands, np.clip(cands, lo, hi))
    cost = np.where(inside | ~inside.any(axis=1, keepdims=True), np.abs(cands - gamma_prev[:, None]), np.inf)
    best = cands[np.arange(4), np.argmin(cost, axis=1)]
    return np.where(np.hypot(vx, vy) < min_speed, gamma_prev, best)


_HEADING: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _heading_axes(params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """Heading directions at gamma = 0 and 90 deg in the steering frame (axle x axis, axis x that)."""
    hit = _HEADING.get(id(params))
    if hit is None:
        h0 = cross(params.wheel_axis, params.steer_axis)
        hit = _HEADING[id(params)] = (h0, cross(params.steer_axis, h0))
    return hit


def wheel_rate(state: LegState, params: RobotParams, gamma: np.ndarray, normals: np.ndarray,
               V: np.ndarray) -> np.ndarray:
    """omega_i from the t row of eq. 10: rw omega_i (sigma_i x n_i) cancels V along t."""
    sigma = wheel_axle(state, params, gamma)
    sxn = cross(sigma, normals)
    return np.einsum("li,li->l", sxn, V) / (params.rw * np.maximum(np.einsum("li,li->l", sxn, sxn), 1e-9))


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
    base = v[None, :] + cross(w[None, :], points)  # v + omega x r_i
    # eq. 8 columns for alpha and beta at the contact point: y x a_i, y x b_i; with P = C - rw n
    # they are the wheel centre's columns (which also give j_i) minus rw (axis x n)
    dc_da, dc_db = centre_jacobian(state)
    axn = params.rw[:, None] * cross(state.axis, n)
    Ja, Jb = dc_da - axn, dc_db - axn
    if leg_rates is None:
        jx = np.stack([dc_da[:, 0], dc_db[:, 0]], axis=-1)  # eq. 12: d(x_i)/d(alpha, beta)
        A = np.stack([np.stack([np.einsum("li,li->l", n, Ja), np.einsum("li,li->l", n, Jb)], -1), jx], 1)
        rhs_n = -np.einsum("li,li->l", n, base)
        if normal_rate is not None:
            rhs_n = rhs_n + np.asarray(normal_rate, float)
        b = np.stack([rhs_n, np.asarray(x_dot, float)], -1)
        ab = solve_leg_rates(A, b)
    else:
        ab = np.asarray(leg_rates, float)
    V = base + ab[:, 0, None] * Ja + ab[:, 1, None] * Jb
    V = V - np.einsum("li,li->l", V, n)[:, None] * n  # tangential part (zero normal part when solved)
    gamma = steering_angle(state, params, V, gamma_prev, min_speed)
    omega = wheel_rate(state, params, gamma, n, V)
    return LegRates(ab[:, 0], ab[:, 1], omega, gamma, V)

