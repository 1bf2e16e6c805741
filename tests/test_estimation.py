"""estimation: quaternion maps, the grasp twist, the pose carried at it and pulled to frames."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RotationMatrix

from drake_gait.estimation import (
    corrected,
    frame_residual,
    grasp_twist,
    propagate,
    quaternion_exp,
    quaternion_log,
    quaternion_multiply,
)

RNG = np.random.default_rng(0)


def _wxyz(R: RotationMatrix) -> list:
    return R.ToQuaternion().wxyz().tolist()


def test_quaternion_exp_is_drakes_angle_axis_and_log_inverts_it():
    for theta in RNG.normal(0.0, 1.0, (20, 3)):
        angle = np.linalg.norm(theta)
        expected = RotationMatrix(AngleAxis(angle, theta / angle))
        R = RotationMatrix(Quaternion(quaternion_exp(theta.tolist())))
        np.testing.assert_allclose(R.matrix(), expected.matrix(), atol=1e-12)
        if angle < np.pi:
            np.testing.assert_allclose(quaternion_log(quaternion_exp(theta.tolist())), theta,
                                       atol=1e-12)
    # q and −q are one rotation: the log takes the short way round.
    q = quaternion_exp([0.0, 0.0, 0.3])
    np.testing.assert_allclose(quaternion_log([-c for c in q]), [0.0, 0.0, 0.3], atol=1e-12)


def test_quaternion_multiply_composes_rotations():
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    Ra, Rb = (RotationMatrix(Quaternion(quaternion_exp(v.tolist()))) for v in (a, b))
    ab = quaternion_multiply(quaternion_exp(a.tolist()), quaternion_exp(b.tolist()))
    np.testing.assert_allclose(RotationMatrix(Quaternion(ab)).matrix(), (Ra @ Rb).matrix(),
                               atol=1e-12)


def _grasp(V, n=4):
    """Jacobians, joint rates and contact points of n fingertips moving with the twist V."""
    J = RNG.normal(size=(4, 3, 3)) + 3 * np.eye(3)
    p_WO = np.array([0.01, -0.02, 0.1])
    p_WC = p_WO + RNG.normal(0.0, 0.03, (4, 3))
    v_C = V[:3] + np.cross(V[3:], p_WC - p_WO)
    qdot = np.stack([np.linalg.solve(J[k], v_C[k]) for k in range(4)])
    return J, qdot, p_WC, p_WO


def test_grasp_twist_recovers_the_rigid_motion_of_the_contacts():
    V = np.array([0.01, -0.02, 0.005, 0.3, -0.1, 0.2])
    J, qdot, p_WC, p_WO = _grasp(V)
    np.testing.assert_allclose(grasp_twist(J, qdot, p_WC, p_WO, [True] * 4), V, atol=1e-12)
    # Three holding fingers suffice; the fourth's (gaiting) motion is not the object's.
    qdot[2] += 1.0
    np.testing.assert_allclose(
        grasp_twist(J, qdot, p_WC, p_WO, [True, True, False, True]), V, atol=1e-12)


def test_grasp_twist_is_zero_when_the_contacts_cannot_fix_it():
    V = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.2])
    J, qdot, p_WC, p_WO = _grasp(V)
    assert not any(grasp_twist(J, qdot, p_WC, p_WO, [True, True, False, False]))
    p_WC[:3] = p_WO + np.outer([1.0, 2.0, 3.0], [0.01, 0.0, 0.0])  # three on one line
    assert not any(grasp_twist(J, qdot, p_WC, p_WO, [True, True, True, False]))


def test_propagate_moves_at_the_twist():
    p, q = [0.1, 0.2, 0.3], _wxyz(RotationMatrix(AngleAxis(0.4, [0.0, 0.6, 0.8])))
    V = [0.01, 0.0, -0.02, 0.0, 0.0, 0.5]
    p1, q1 = propagate(p, q, V, 0.1)
    np.testing.assert_allclose(p1, [0.101, 0.2, 0.298])
    expected = RotationMatrix.MakeZRotation(0.05) @ RotationMatrix(Quaternion(q))
    np.testing.assert_allclose(RotationMatrix(Quaternion(q1)).matrix(), expected.matrix(),
                               atol=1e-12)


def test_frame_residual_and_correction_invert_each_other():
    poses = np.array([[0.1, 0.0, 0.2, *quaternion_exp([0.1, 0.2, 0.3])],
                      [0.0, 0.1, 0.0, *quaternion_exp([-0.4, 0.0, 0.1])]])
    dp, dtheta = [0.001, -0.002, 0.003], [0.01, 0.0, -0.02]
    moved = corrected(poses, dp, dtheta)
    for before, after in zip(poses, moved):
        r_p, r_theta = frame_residual([*after, 0.0], before[:3], before[3:])
        np.testing.assert_allclose(r_p, dp, atol=1e-15)
        np.testing.assert_allclose(r_theta, dtheta, atol=1e-12)
        assert np.linalg.norm(after[3:]) == pytest.approx(1.0)
