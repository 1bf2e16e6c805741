"""TwistEstimator: the grasp's twist from the encoders and the tactile contacts; the pose carried
at it, pulled towards each new camera frame by the estimate of the frame's own time."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_gait.bench import BENCH_POSTURE, tactile_toward_axis
from drake_gait.estimation import quaternion_exp
from drake_gait.hand import N_FINGERS, HandModel
from drake_gait.systems.twist_estimator import TwistEstimator

PERIOD = 0.002
HAND = HandModel()
P_TC = tactile_toward_axis(HAND, BENCH_POSTURE)
P_WO = np.array([0.0, 0.0, 0.08])
Q_WO = quaternion_exp([0.0, 0.0, 0.3])


def _qdot_of(V: np.ndarray) -> np.ndarray:
    """Joint rates that move every fingertip's contact point with the object's twist V."""
    HAND.update(BENCH_POSTURE)
    p_WC, _ = HAND.surface_points(P_TC)
    J = HAND.contact_jacobians(P_TC)
    V = np.asarray(V)
    v_C = V[:3] + np.cross(V[3:], p_WC - P_WO)
    return np.concatenate([np.linalg.solve(J[k], v_C[k]) for k in range(N_FINGERS)])


def _estimator(V=(0.0,) * 6, breaking=-1.0, alpha=0.5):
    dut = TwistEstimator(HandModel(), PERIOD, alpha)
    context = dut.CreateDefaultContext()
    frame = dut.GetInputPort("pose").FixValue(context, np.r_[P_WO, Q_WO, 0.0])
    dut.GetInputPort("hand_state").FixValue(context, np.r_[BENCH_POSTURE, _qdot_of(V)])
    dut.GetInputPort("in_contact").FixValue(context, np.ones(N_FINGERS))
    dut.GetInputPort("p_TC").FixValue(context, P_TC)
    dut.GetInputPort("breaking_finger").FixValue(context, [breaking])
    return dut, context, frame


def _position(dut, context):
    return dut.GetOutputPort("X_WO").Eval(context).translation()


@pytest.mark.parametrize("V", [[0.01, -0.005, 0.02, 0.0, 0.0, 0.0],
                               [0.0, 0.0, 0.0, 0.0, 0.0, 0.2]])
def test_the_twist_is_the_grasps_and_the_pose_moves_at_it(V):
    V = np.array(V)
    dut, context, _ = _estimator(V)
    np.testing.assert_allclose(dut.GetOutputPort("V_WO").Eval(context), V, atol=1e-9)
    np.testing.assert_allclose(_position(dut, context), P_WO)  # before any update: the frame
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(10 * PERIOD + 1e-6)  # updates at 0, ..., 10 T: the estimate for 11 T
    np.testing.assert_allclose(_position(dut, context), P_WO + 11 * PERIOD * V[:3], atol=1e-9)
    yaw = dut.GetOutputPort("X_WO").Eval(context).rotation().ToRollPitchYaw().yaw_angle()
    assert yaw == pytest.approx(0.3 + 11 * PERIOD * V[5], abs=1e-9)


def test_a_gaiting_finger_does_not_count():
    V = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2])
    dut, context, _ = _estimator(V, breaking=1.0)
    x = dut.GetInputPort("hand_state").Eval(context).copy()
    x[12 + 3:12 + 6] += 1.0  # finger 1 slides on its own
    dut.GetInputPort("hand_state").FixValue(context, x)
    np.testing.assert_allclose(dut.GetOutputPort("V_WO").Eval(context), V, atol=1e-9)


def test_a_new_frame_pulls_the_estimate_by_alpha_of_its_residual():
    dut, context, frame = _estimator(alpha=0.25)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(5 * PERIOD + 1e-6)
    frame.GetMutableData().set_value(np.r_[P_WO + [0.004, 0.0, 0.0], Q_WO, 4 * PERIOD])
    simulator.AdvanceTo(6 * PERIOD + 1e-6)
    np.testing.assert_allclose(_position(dut, context), P_WO + [0.001, 0.0, 0.0], atol=1e-12)
    simulator.AdvanceTo(9 * PERIOD + 1e-6)  # the same frame again: taken in once only
    np.testing.assert_allclose(_position(dut, context), P_WO + [0.001, 0.0, 0.0], atol=1e-12)


def test_a_late_frame_is_compared_with_the_estimate_of_its_capture_time():
    V = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    dut, context, frame = _estimator(V, alpha=1.0)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(20 * PERIOD + 1e-6)
    # A frame 10 periods old that saw the object exactly where the estimate had it then.
    t_z = 10 * PERIOD
    frame.GetMutableData().set_value(np.r_[P_WO + t_z * V[:3], Q_WO, t_z])
    simulator.AdvanceTo(21 * PERIOD + 1e-6)
    np.testing.assert_allclose(_position(dut, context), P_WO + 22 * PERIOD * V[:3], atol=1e-9)


def test_a_frame_that_is_not_finite_is_skipped():
    dut, context, frame = _estimator(alpha=1.0)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(3 * PERIOD + 1e-6)
    frame.GetMutableData().set_value(np.r_[np.nan, 0.0, 0.0, Q_WO, 2 * PERIOD])
    simulator.AdvanceTo(6 * PERIOD + 1e-6)
    np.testing.assert_allclose(_position(dut, context), P_WO)


def test_rejects_a_gain_outside_0_1():
    with pytest.raises(ValueError, match="alpha"):
        TwistEstimator(HandModel(), PERIOD, 1.5)
