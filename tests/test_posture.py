"""Measured and desired posture, contact normals, the twist mode and the force-angle margin."""

import warnings

import numpy as np
import pytest

from hylos_sim.control.kinematics import average_plane_normal, centre_of_mass, leg_jacobian, leg_kinematics, wheel_axle
from hylos_sim.control.posture import (
    TWIST_MODE, com_shift, desired_posture, estimate_normals, force_angle_margin, force_angle_margins, measure_posture,
    normal_forces, plane_residual, tilt_matrix, twist_load,
)


def home(params):
    return leg_kinematics(params, params.home[:, 0], params.home[:, 1])


def test_home_posture_measures_the_keyframe_height(params):
    legs = home(params)
    n = estimate_normals(params, legs, 0.0, 0.0, "average_plane")
    p, points = measure_posture(params, legs, n, 0.0, 0.0)
    assert p.zg == pytest.approx(0.30176, abs=1e-5)
    np.testing.assert_allclose(p.x, legs.centre[:, 0])


def test_level_symmetric_robot_wants_its_nominal_wheelbases(params):
    legs = home(params)
    n = estimate_normals(params, legs, 0.0, 0.0, "average_plane")
    p, points = measure_posture(params, legs, n, 0.0, 0.0)
    d = desired_posture(params, legs, points, p, 0.3, legs.centre[:, 0], "paper")
    np.testing.assert_allclose(d.x, legs.centre[:, 0], atol=1e-9)
    assert (d.phi, d.psi, d.zg) == (0.0, 0.0, 0.3)


def _shift_wheels(params, alpha, beta, dx):
    """Leg angles that move every wheel centre by dx along x of R at its height (Newton on the
    wheel centres' x and z)."""
    target = leg_kinematics(params, alpha, beta).centre + np.array([dx, 0.0, 0.0])
    a, b = np.array(alpha, float), np.array(beta, float)
    for _ in range(30):
        legs = leg_kinematics(params, a, b)
        err = (target - legs.centre)[:, [0, 2]]
        if np.abs(err).max() < 1e-13:
            break
        jac = leg_jacobian(legs, params, wheel_axle(legs, params, np.zeros(4)), legs.centre)[:, [0, 2], :2]
        step = np.linalg.solve(jac, err[..., None])[..., 0]
        a, b = a + step[:, 0], b + step[:, 1]
    return a, b


def _horizontal_gap(params, legs, psi):
    """The centre of mass ahead of the contacts' centre, horizontally along the platform's x (m)."""
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    _, points = measure_posture(params, legs, n, 0.0, psi)
    tilt = tilt_matrix(0.0, psi)
    return (tilt @ (centre_of_mass(params, legs) - points.mean(axis=0)))[0], points


@pytest.mark.parametrize("psi_deg", [-10.0, -5.0, 5.0, 10.0])
def test_paper_rule_moves_the_contacts_under_the_projected_com(params, psi_deg):
    """Pitched nose down (psi > 0) the COM projects ahead of the contacts: the wheels move forward,
    and moving the legs by the shift (wheel centres at their heights, solved on the kinematics)
    brings the COM over the contacts' centre, to second order in the shift."""
    legs = home(params)
    psi = np.radians(psi_deg)
    gap, points = _horizontal_gap(params, legs, psi)
    shift = com_shift(params, legs, points, 0.0, psi)
    assert np.sign(shift) == np.sign(psi_deg) and abs(shift) > 0.005
    a, b = _shift_wheels(params, params.home[:, 0], params.home[:, 1], shift)
    after, _ = _horizontal_gap(params, leg_kinematics(params, a, b), psi)
    assert abs(gap) > 0.015 and abs(after) < 0.03 * abs(gap)


def test_plane_residual_is_the_twist_mode():
    pts = np.array([[0.3, 0.2, 0.01], [0.3, -0.2, -0.01], [-0.3, 0.2, -0.01], [-0.3, -0.2, 0.01]])
    n = np.tile(average_plane_normal(pts), (4, 1))
    r = plane_residual(pts, n)
    np.testing.assert_allclose(r / np.linalg.norm(r), TWIST_MODE, atol=1e-9)
    flat = pts.copy()
    flat[:, 2] = 0.1 * flat[:, 0] + 0.05 * flat[:, 1]  # any plane: no twist
    np.testing.assert_allclose(plane_residual(flat, np.tile(average_plane_normal(flat), (4, 1))), 0.0, atol=1e-12)


def test_normal_forces_are_the_forces_along_the_normals_clipped_at_zero():
    rng = np.random.default_rng(3)
    for _ in range(200):
        f = rng.normal(0.0, 100.0, (4, 3))
        n = rng.normal(size=(4, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        fn = normal_forces(f, n)
        want = np.sum(f * n, axis=1)
        assert fn.shape == (4,)
        np.testing.assert_allclose(fn, np.maximum(want, 0.0), rtol=1e-14, atol=1e-12)
        assert np.all(fn[want < -1e-9] == 0.0) and np.all(fn >= 0.0)
    f = np.array([[0.0, 0.0, np.nan], [0.0, 5.0, -30.0], [0.0, 0.0, 0.0], [3.0, 0.0, 40.0]])
    fn = normal_forces(f, np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert np.isnan(fn[0]) and fn[1] == 0.0 and fn[2] == 0.0 and fn[3] == 40.0  # a NaN reading is not hidden
    for f, n in ((np.zeros((4, 3)), np.zeros((3, 3))), (np.zeros((1, 3)), np.zeros((4, 3))), (np.zeros(3), np.zeros(3))):
        with pytest.raises(ValueError, match="must both be"):
            normal_forces(f, n)


def test_normal_forces_are_bit_for_bit_those_of_the_einsum_they_replaced():
    """The recorded results (docs, scenario bounds) were computed with np.maximum(np.einsum(...), 0):
    the float sum follows einsum's order, so they stay reproducible. With the pinned numpy
    (constraints.txt) einsum pairs x with z; a numpy that sums otherwise fails here, and the recorded
    figures then move in the last bit (scripts/trace_digest.py shows where)."""
    rng = np.random.default_rng(11)
    for _ in range(2000):
        k = int(rng.integers(1, 9))
        f = rng.normal(0.0, 100.0, (k, 3)) * rng.choice([1e-3, 1.0, 1e3])
        n = rng.normal(size=(k, 3))
        want = np.maximum(np.einsum("li,li->l", f, n), 0.0)
        assert normal_forces(f, n).tobytes() == want.tobytes()


def test_twist_load_sign():
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    f = np.array([[0, 0, 40.0], [0, 0, 20.0], [0, 0, 20.0], [0, 0, 40.0]])
    assert twist_load(f, n) == pytest.approx((80 - 40) / 120)
    assert twist_load(f[[1, 0, 3, 2]], n) == pytest.approx(-(80 - 40) / 120)
    assert twist_load(np.zeros((4, 3)), n) == 0.0


def test_per_wheel_normals_from_the_measured_forces(params):
    legs = home(params)
    sigma = np.tile([0.0, 1.0, 0.0], (4, 1))
    tilt = np.array([0.0, -np.sin(0.2), np.cos(0.2)])  # a 0.2 rad side slope normal
    forces = 30.0 * np.tile(tilt, (4, 1)) + np.array([5.0, 0.0, 0.0])  # plus traction along t
    n = estimate_normals(params, legs, 0.0, 0.0, "per_wheel", forces, sigma)
    np.testing.assert_allclose(n, np.tile(tilt, (4, 1)), atol=1e-12)
    n_air = estimate_normals(params, legs, 0.0, 0.0, "per_wheel", np.zeros((4, 3)), sigma)
    np.testing.assert_allclose(n_air, estimate_normals(params, legs, 0.0, 0.0, "average_plane"))


def test_force_angle_margin():
    pts = np.array([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0.0]])
    g = np.array([0.0, 0.0, -1.0])
    assert force_angle_margin(pts, np.array([0, 0, 1.0]), g) == pytest.approx(np.pi / 4 * np.sqrt(2))
    assert force_angle_margin(pts, np.array([0.9, 0, 1.0]), g) > 0
    assert force_angle_margin(pts, np.array([1.1, 0, 1.0]), g) < 0  # COM past the edge: tips over
    assert force_angle_margin(pts[::-1], np.array([0, 0, 1.0]), g) == pytest.approx(np.pi / 4 * np.sqrt(2))


def test_force_angle_margins_of_coincident_contacts_are_zero_without_warnings():
    """A log never sampled holds zeros: four contacts at one point have no tipover axis."""
    g = np.array([0.0, 0.0, -1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (0 / 0) fails the test
        m = force_angle_margins(np.zeros((2, 4, 3)), np.zeros((2, 3)), g)
        assert m.shape == (2, 4) and np.all(m == 0.0)
        pts = np.array([[1, 1, 0], [1, 1, 0], [-1, -1, 0], [1, -1, 0.0]])  # two at one point, a triangle left
        m = force_angle_margins(pts, np.array([0.5, -0.2, 1.0]), g)
    assert np.isfinite(m).all() and np.count_nonzero(m == 0.0) == 1 and np.all(m[m != 0.0] > 0)


def test_stability_rule_picks_the_shift_with_the_largest_margin(params):
    legs = home(params)
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    psi = np.radians(12.0)
    p, points = measure_posture(params, legs, n, 0.0, psi)
    d = desired_posture(params, legs, points, p, 0.3, legs.centre[:, 0], "stability")
    assert np.mean(d.x - legs.centre[:, 0]) > 0  # like the paper's rule: forward, under the COM
