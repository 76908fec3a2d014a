"""The hand-written rotation helpers equal scipy's Rotation on random inputs.

They are kept (not replaced by scipy) because a control tick calls them on single angles, where a
Rotation object costs several microseconds; these tests hold them to the same rotations.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hylos_sim.control.kinematics import attitude, axis_rotation, euler_from_matrix, rot_x, rot_y, rot_z
from hylos_sim.control.posture import tilt_matrix, tilt_rows
from hylos_sim.control.trajectory import heading_rotation
from hylos_sim.record.telemetry import matrix_to_xyzw

N = 200
TOL = 1e-12


@pytest.fixture
def rng():
    return np.random.default_rng(20251219)


def angles(rng, n=N, limit=np.pi):
    return rng.uniform(-limit, limit, n)


@pytest.mark.parametrize("fn, axis", [(rot_x, "x"), (rot_y, "y"), (rot_z, "z"), (heading_rotation, "z")])
def test_elementary_rotations(rng, fn, axis):
    for a in angles(rng):
        np.testing.assert_allclose(fn(a), Rotation.from_euler(axis, a).as_matrix(), atol=TOL)


def test_attitude_is_intrinsic_zyx(rng):
    """R = Rz(theta) Ry(psi) Rx(phi) is scipy's intrinsic 'ZYX' with (theta, psi, phi)."""
    for theta, psi, phi in zip(angles(rng), angles(rng, limit=np.pi / 2), angles(rng)):
        np.testing.assert_allclose(attitude(theta, psi, phi), Rotation.from_euler("ZYX", [theta, psi, phi]).as_matrix(),
                                   atol=TOL)


def test_euler_from_matrix_equals_scipy(rng):
    """Away from gimbal lock (|pitch| < 89 deg) the angles are scipy's, from scipy's random rotations."""
    mats = Rotation.random(N, random_state=np.random.RandomState(7)).as_matrix()
    for R in mats:
        want = Rotation.from_matrix(R).as_euler("ZYX")
        if abs(want[1]) > np.radians(89):
            continue
        np.testing.assert_allclose(euler_from_matrix(R), want, atol=1e-9)


def test_tilt_is_pitch_then_roll(rng):
    for phi, psi in zip(angles(rng), angles(rng)):
        want = Rotation.from_euler("YX", [psi, phi]).as_matrix()
        np.testing.assert_allclose(tilt_matrix(phi, psi), want, atol=TOL)
        np.testing.assert_allclose(np.array(tilt_rows(phi, psi)), want, atol=TOL)


def test_axis_rotation_is_rotvec(rng):
    k = rng.normal(size=(N, 3))
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    t = angles(rng)
    want = Rotation.from_rotvec(k * t[:, None]).as_matrix()
    np.testing.assert_allclose(axis_rotation(k, t), want, atol=TOL)  # broadcast over the batch
    np.testing.assert_allclose(axis_rotation(k[3], t[3]), want[3], atol=TOL)  # and one at a time


def test_matrix_to_xyzw_is_scipys_quaternion(rng):
    """Shepperd's method gives scipy's quaternion up to its sign, for every branch (w, x, y or z largest)."""
    rots = Rotation.random(4 * N, random_state=np.random.RandomState(11))
    # near-180 degree turns about each axis exercise the x, y, z branches
    rots = Rotation.concatenate([rots, Rotation.from_rotvec(np.eye(3).repeat(N // 3, 0) * (np.pi - 1e-3))])
    got = matrix_to_xyzw(rots.as_matrix().reshape(-1, 3, 3))
    want = rots.as_quat()  # scipy's order is (x, y, z, w) too
    sign = np.sign(np.sum(got * want, axis=1))
    np.testing.assert_allclose(got * sign[:, None], want, atol=1e-12)
    mats = rots.as_matrix()
    k = np.argmax(np.stack([np.trace(mats, axis1=1, axis2=2), mats[:, 0, 0], mats[:, 1, 1], mats[:, 2, 2]], 1), 1)
    assert set(k.tolist()) == {0, 1, 2, 3}  # every branch was exercised
    # batch shape is kept: (2, n, 3, 3) -> (2, n, 4)
    assert matrix_to_xyzw(mats[:10].reshape(2, 5, 3, 3)).shape == (2, 5, 4)
