"""Kinematics: Eqs. 1-5, quaternions, LOS angles and rates (independent checks)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from isp_core import kinematics as kin

RNG = np.random.default_rng(7)


def _quat_axis(axis: str, angle: float) -> np.ndarray:
    return Rotation.from_euler(axis, angle).as_quat()[None, :]  # scipy is x, y, z, w


def test_rotations_match_eqs_1_2() -> None:
    a = 0.37
    c, s = np.cos(a), np.sin(a)
    np.testing.assert_allclose(kin.rot_z([a])[0], [[c, s, 0], [-s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(kin.rot_x([a])[0], [[1, 0, 0], [0, c, s], [0, -s, c]])


def test_quaternion_matches_scipy_and_round_trips() -> None:
    quat = RNG.normal(size=(20, 4))
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    np.testing.assert_allclose(
        kin.quat_to_matrix(quat), Rotation.from_quat(quat).as_matrix(), atol=1e-12
    )
    back = kin.matrix_to_quat(kin.quat_to_matrix(quat))
    same = np.minimum(np.abs(back - quat).max(axis=1), np.abs(back + quat).max(axis=1))
    assert same.max() < 1e-12


def test_los_sanity_level_base() -> None:
    level = np.array([[0.0, 0.0, 0.0, 1.0]] * 3)
    q = np.array([[0.3, 0.0], [0.0, -0.8], [0.2, 2.0]])
    np.testing.assert_allclose(kin.los_angles(level, q), q, atol=1e-12)


def test_los_base_yaw_and_pitch() -> None:
    # base yawed by +0.5 about z_G: azimuth adds; base rolled about x (the elevation axis
    # at theta_a = 0) by +0.2: elevation adds.
    q = np.array([[0.1, 0.3]])
    np.testing.assert_allclose(kin.los_angles(_quat_axis("z", 0.5), q), [[0.1, 0.8]], atol=1e-12)
    np.testing.assert_allclose(
        kin.los_angles(_quat_axis("x", 0.2), np.array([[0.1, 0.0]])), [[0.3, 0.0]], atol=1e-12
    )


def test_joint_angles_for_los_inverts_los_angles() -> None:
    quat = Rotation.from_euler("xyz", RNG.uniform(-0.4, 0.4, size=(10, 3))).as_quat()
    los = np.column_stack([RNG.uniform(-1.0, 1.0, 10), RNG.uniform(-3.0, 3.0, 10)])
    q = kin.joint_angles_for_los(quat, los)
    np.testing.assert_allclose(kin.los_angles(quat, q), los, atol=1e-12)
    level = np.tile([0.0, 0.0, 0.0, 1.0], (10, 1))
    np.testing.assert_allclose(kin.joint_angles_for_los(level, los), los, atol=1e-12)


def _skew_rate(r_of_t, t: float, h: float = 1e-6) -> np.ndarray:
    """omega in body coordinates from R(t) (body -> world): skew(w) = R^T dR/dt."""
    r = r_of_t(t)
    rd = (r_of_t(t + h) - r_of_t(t - h)) / (2 * h)
    s = r.T @ rd
    return np.array([s[2, 1], s[0, 2], s[1, 0]])


def test_gimbal_rates_match_rotation_derivatives() -> None:
    # Base rotating at a constant body rate; joints moving linearly in time.
    w_b = np.array([0.3, -0.5, 0.7])
    q0, qd = np.array([0.4, -0.9]), np.array([1.1, -0.6])

    def r_bg(t: float) -> np.ndarray:
        return Rotation.from_rotvec(w_b * t).as_matrix()  # body rate w_b in B

    def r_ag(t: float) -> np.ndarray:
        q = q0 + qd * t
        return r_bg(t) @ kin.rot_z([q[1]])[0].T

    def r_pg(t: float) -> np.ndarray:
        q = q0 + qd * t
        return r_ag(t) @ kin.rot_x([q[0]])[0].T

    t = 0.3
    q = (q0 + qd * t)[None]
    w_a = kin.outer_gimbal_rate(w_b[None], q, qd[None])[0]
    w_p = kin.inner_gimbal_rate(w_b[None], q, qd[None])[0]
    np.testing.assert_allclose(w_a, _skew_rate(r_ag, t), atol=1e-8)
    np.testing.assert_allclose(w_p, _skew_rate(r_pg, t), atol=1e-8)
    w_az = kin.azimuth_rate_from_gyro(w_p[None], q[:, 0])
    np.testing.assert_allclose(w_az, [w_a[2]], atol=1e-12)


def test_los_rates_match_finite_difference() -> None:
    w_b = np.array([0.2, 0.4, -0.3])
    q0, qd = np.array([0.3, 0.5]), np.array([-0.7, 0.9])

    def los(t: float) -> np.ndarray:
        quat = Rotation.from_rotvec(w_b * t).as_quat()[None]
        return kin.los_angles(quat, (q0 + qd * t)[None])[0]

    t, h = 0.2, 1e-6
    quat = Rotation.from_rotvec(w_b * t).as_quat()[None]
    q = (q0 + qd * t)[None]
    w_p = kin.inner_gimbal_rate(w_b[None], q, qd[None])
    expected = (los(t + h) - los(t - h)) / (2 * h)
    np.testing.assert_allclose(kin.los_rates(quat, q, w_p)[0], expected, atol=1e-7)
    fast_angles, fast_rates = kin.los_state(quat, q, w_p)
    np.testing.assert_allclose(fast_angles, kin.los_angles(quat, q), atol=1e-12)
    np.testing.assert_allclose(fast_rates[0], expected, atol=1e-7)


def test_bad_shapes_and_quaternions_are_refused() -> None:
    with pytest.raises(ValueError, match="shape"):
        kin.rot_x(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="nonzero"):
        kin.quat_to_matrix(np.zeros((1, 4)))
    with pytest.raises(ValueError, match="batch"):
        kin.outer_gimbal_rate(np.zeros((2, 3)), np.zeros((1, 2)), np.zeros((1, 2)))
    assert kin.JOINT_NAMES == ("elevation_joint", "azimuth_joint")
