"""The controller as robot software: fed synthetic measurements, no simulator involved."""

import numpy as np
import pytest

from hylos_sim.control.paper import PaperController
from hylos_sim.control.kinematics import leg_kinematics
from hylos_sim.world.paths import LinePath, WaypointsPath, build_path
from hylos_sim.control.ports import ControllerContext, Measurement
from hylos_sim.control.trajectory import tracking_error, wrap_angle


def controller(params, path=None, **cfg):
    path = path or build_path(LinePath(length=2.0, start_delay=0.0), (0.0, 0.0, 0.0))
    return PaperController(ControllerContext(params, path, 0.1, cfg))


def measure(params, t=0.0, phi=0.0, psi=0.0, x=0.0, y=0.0, theta=0.0, alpha=None, beta=None, gamma=None):
    a = params.home[:, 0] if alpha is None else alpha
    b = params.home[:, 1] if beta is None else beta
    return Measurement(t, phi, psi, np.asarray(a, float), np.asarray(b, float),
                       np.zeros(4) if gamma is None else np.asarray(gamma, float), x, y, theta)


def test_at_the_desired_posture_on_the_path_only_the_wheels_turn(params):
    c = controller(params, kt=[1.0, 1.0, 1.0])
    out = c.step(measure(params, t=1.0, x=0.15 - 0.1))  # 0.1 m behind the reference
    t = out.targets
    np.testing.assert_allclose(t[:, :2], 0.0, atol=1e-9)  # legs still
    np.testing.assert_allclose(t[:, 3], 0.1 / params.rw, rtol=1e-6)  # wheels: Kx * error / rw
    np.testing.assert_allclose(out.gamma_target, 0.0, atol=1e-9)


def _contact_height_rates(params, targets):
    """dz/dt of each wheel centre in R from the commanded alpha_dot, beta_dot."""
    legs = leg_kinematics(params, params.home[:, 0], params.home[:, 1])
    da = np.cross(legs.axis, legs.centre - legs.hip)[:, 2]
    db = np.cross(legs.axis, legs.centre - legs.knee)[:, 2]
    return da * targets[:, 0] + db * targets[:, 1]


def test_a_nose_down_platform_is_levelled_by_the_legs(params):
    out = controller(params).step(measure(params, psi=np.radians(5.0)))
    assert out.posture.psi == pytest.approx(np.radians(5.0))
    dz = _contact_height_rates(params, out.targets)
    # levelling a nose-down platform: front wheels go down relative to it, rear wheels up
    assert dz[0] < 0 and dz[1] < 0 and dz[2] > 0 and dz[3] > 0
    assert dz[0] == pytest.approx(dz[1]) and dz[2] == pytest.approx(dz[3])


def test_saturation_scales_every_leg_together_keeping_directions(params):
    import dataclasses

    cfg = dict(kp=[50.0, 50.0, 50.0, 0.0, 0.0, 0.0, 0.0])
    m = measure(params, phi=np.radians(8.0), psi=np.radians(-6.0))
    out = controller(params, **cfg).step(m)
    unlimited = dataclasses.replace(params, speed_limit=params.speed_limit * 1e6)
    raw = controller(unlimited, **cfg).step(m)
    assert out.scale < 1.0 and raw.scale == 1.0
    cols = [0, 1, 3]  # alpha_dot, beta_dot, omega
    lim = params.speed_limit[:, cols]
    assert np.all(np.abs(out.targets[:, cols]) <= lim + 1e-12)
    assert np.max(np.abs(out.targets[:, cols]) / lim) == pytest.approx(1.0)  # the busiest joint at its limit
    np.testing.assert_allclose(out.targets[:, cols], out.scale * raw.targets[:, cols], rtol=1e-12, atol=1e-15)


def test_posture_off_holds_the_nominal_angles(params):
    c = controller(params, posture=False, hold_gain=5.0)
    a = params.home[:, 0] + np.array([0.1, -0.1, 0.0, 0.05])
    out = c.step(measure(params, psi=np.radians(10.0), alpha=a))
    np.testing.assert_allclose(out.targets[:, 0], 5.0 * (params.home[:, 0] - a), atol=1e-12)
    np.testing.assert_allclose(out.targets[:, 1], 0.0, atol=1e-12)


def test_steering_is_held_when_the_contacts_barely_move(params):
    c = controller(params, min_contact_speed=0.02)
    gamma = np.array([0.3, -0.2, 0.1, 0.0])
    out = c.step(measure(params, t=0.0, gamma=gamma))  # on the reference, at rest: V = 0
    np.testing.assert_allclose(out.gamma_target, gamma)
    np.testing.assert_allclose(out.targets[:, 2], 0.0, atol=1e-12)


def test_sideways_motion_steers_every_wheel_to_90_degrees(params):
    path = build_path(WaypointsPath(points=[[0.0, 1.0, 0.0]], start_delay=0.0), (0.0, 0.0, 0.0))
    c = controller(params, path=path, kt=[1.0, 1.0, 1.0])
    out = c.step(measure(params, t=2.0))
    np.testing.assert_allclose(np.abs(out.gamma_target), np.pi / 2, atol=1e-6)


def test_turning_on_the_spot_steers_the_wheels_tangentially(params):
    path = build_path(WaypointsPath(points=[[0.0, 0.0, 90.0]], start_delay=0.0), (0.0, 0.0, 0.0))
    c = controller(params, path=path)
    out = c.step(measure(params, t=2.0))
    legs = leg_kinematics(params, params.home[:, 0], params.home[:, 1])
    tangent = np.arctan2(legs.centre[:, 0], -legs.centre[:, 1])  # direction of z x r
    err = wrap_angle(out.gamma_target - tangent)
    assert np.all(np.minimum(np.abs(err), np.pi - np.abs(err)) < 1e-6)


def test_tracking_error_is_eq22():
    u = np.array([1.0, 2.0, np.pi / 2])
    err = tracking_error(u, np.array([1.0, 3.0, np.pi / 2 + 0.1]))
    np.testing.assert_allclose(err, [1.0, 0.0, 0.1], atol=1e-12)  # 1 m ahead in the vehicle frame
    assert tracking_error(np.array([0, 0, 3.1]), np.array([0, 0, -3.1]))[2] == pytest.approx(2 * np.pi - 6.2)


def test_a_tick_delivers_its_posture_and_heading_rates_through_mujocos_kinematics(params):
    """The whole tick against MuJoCo: with the wheels at the steering angles the tick solved for and
    the joints at its rates, the platform twist that keeps every contact point still (mj_jac, least
    squares over the 12 rows) turns roll, pitch and yaw at the commanded phi_dot, psi_dot (eq. 19)
    and theta_dot (eq. 23), and moves G in the heading frame at the tracking velocity and zg_dot
    (eq. 20): the tilt and decoupling matrices' frames, held against the simulator (scaled by the
    tick's saturation scale)."""
    import mujoco

    from conftest import set_configuration
    from hylos_sim.control.kinematics import LEGS, attitude, euler_from_matrix
    from hylos_sim.plant.model import Indices, build_model

    m = build_model(None, 0.001)
    d = mujoco.MjData(m)
    idx = Indices(m)
    rng = np.random.default_rng(21)
    col = {j: [m.joint(f"{leg}_{j}").dofadr[0] for leg in LEGS] for j in ("alpha", "beta", "omega")}
    root = np.arange(idx.root_qvel, idx.root_qvel + 6)
    jac = np.zeros((3, m.nv))
    for _ in range(6):
        phi, psi, theta = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-1.0, 1.0)
        a = params.home[:, 0] + rng.uniform(-0.1, 0.1, 4)
        b = params.home[:, 1] + rng.uniform(-0.1, 0.1, 4)
        c = controller(params, min_contact_speed=0.0)
        out = c.step(measure(params, 1.0, phi, psi, x=rng.uniform(-0.05, 0.05), y=rng.uniform(-0.05, 0.05),
                             theta=theta, alpha=a, beta=b))
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, attitude(theta, psi, phi).ravel())
        set_configuration(m, d, a, b, out.gamma_target, quat=quat)
        R = d.xmat[idx.platform].reshape(3, 3)
        qdot = np.zeros(m.nv)
        for k, j in enumerate(("alpha", "beta", None, "omega")):
            if j is not None:
                qdot[col[j]] = out.targets[:, k]
        rows = []
        for i in range(4):
            point = d.xpos[idx.platform] + R @ out.contacts[i]
            mujoco.mj_jac(m, d, jac, None, point, idx.wheel_bodies[i])
            rows.append(jac.copy())
        J = np.vstack(rows)
        twist, *_ = np.linalg.lstsq(J[:, root], -J @ qdot, rcond=None)
        qdot[root] = twist
        assert np.abs(J @ qdot).max() < 1e-9  # the 12 rows agree: the contacts can stay still
        h = 1e-6
        angles = []
        for sign in (1.0, -1.0):
            q = d.qpos.copy()
            mujoco.mj_integratePos(m, q, np.where(np.isin(np.arange(m.nv), root), qdot, 0.0), sign * h)
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, q[idx.root_qpos + 3:idx.root_qpos + 7])
            angles.append(np.array(euler_from_matrix(mat.reshape(3, 3))))
        theta_dot, psi_dot, phi_dot = (angles[0] - angles[1]) / (2 * h)
        kp, kt = c.kp, c.kt
        p_dot = kp[:3] * (np.array([out.desired.phi, out.desired.psi, out.desired.zg])
                          - np.array([out.posture.phi, out.posture.psi, out.posture.zg]))
        vt = kt * out.tracking_error
        s = out.scale
        np.testing.assert_allclose([phi_dot, psi_dot, theta_dot], s * np.array([p_dot[0], p_dot[1], vt[2]]), atol=1e-7)
        heading = attitude(theta, 0.0, 0.0)
        np.testing.assert_allclose(heading.T @ twist[:3], s * np.array([vt[0], vt[1], p_dot[2]]), atol=1e-9)
        assert abs(p_dot[0]) + abs(p_dot[1]) > 0.05 and abs(vt[0]) + abs(vt[1]) > 0.01
