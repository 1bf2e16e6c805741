import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from drake_gait.scenario import TaskConfig, Waypoint
from drake_gait.systems.desired_motion import (
    DesiredObjectMotion,
    approach_time,
    lift_profile,
    path_motion,
    rpy_rates_to_world,
    waypoint_path,
)

PERIOD = 0.002


def test_lift_profile_is_rest_to_rest():
    assert lift_profile(0.0, 0.011, 1.0) == (0.0, 0.0, 0.0)
    z, zd, zdd = lift_profile(1.0, 0.011, 1.0)
    assert z == pytest.approx(0.011) and zd == 0.0 and zdd == 0.0
    z, zd, _ = lift_profile(0.5, 0.011, 1.0)
    assert z == pytest.approx(0.0055) and zd == pytest.approx(0.011 * 1.875)
    h = 1e-6
    for t in (0.2, 0.7):
        z0, zd0, zdd0 = lift_profile(t, 0.011, 1.0)
        z1, zd1, _ = lift_profile(t + h, 0.011, 1.0)
        assert (z1 - z0) / h == pytest.approx(zd0, rel=1e-4)
        assert (zd1 - zd0) / h == pytest.approx(zdd0, rel=1e-4)


def _initialized(X_WO0, task=None):
    dut = DesiredObjectMotion(task or TaskConfig(lift=0.011, lift_duration=1.0, yaw_rate=0.2),
                              PERIOD)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("X_WO").FixValue(context, X_WO0)
    simulator = Simulator(dut, context)
    simulator.Initialize()  # runs the initialization event that latches X_WO
    return dut, simulator.get_mutable_context()


def test_starts_from_the_tracked_pose_latched_at_initialization():
    dut, context = _initialized(RigidTransform([0.01, 0.0, 0.0]))
    # Later tracker readings do not move the task's origin.
    dut.GetInputPort("X_WO").FixValue(context, RigidTransform([0.5, 0.5, 0.5]))
    context.SetTime(2.0)
    np.testing.assert_allclose(dut.GetOutputPort("X_WOd").Eval(context).translation(),
                               [0.01, 0.0, 0.011])
    pose = dut.GetOutputPort("pose").Eval(context)
    np.testing.assert_allclose(pose[:3], [0.01, 0.0, 0.011])
    np.testing.assert_allclose(pose[3:], [np.cos(0.2), 0, 0, np.sin(0.2)], atol=1e-12)


def test_system_outputs_at_chosen_times():
    dut, context = _initialized(RigidTransform([0.01, 0.0, 0.0]))
    context.SetTime(5.0)
    X = dut.GetOutputPort("X_WOd").Eval(context)
    np.testing.assert_allclose(X.translation(), [0.01, 0.0, 0.011])
    assert RollPitchYaw(X.rotation()).yaw_angle() == pytest.approx(1.0)
    V = dut.GetOutputPort("V_WOd").Eval(context)
    np.testing.assert_allclose(V.rotational(), [0, 0, 0.2])
    np.testing.assert_allclose(V.translational(), 0.0)
    context.SetTime(0.5)
    A = dut.GetOutputPort("A_WOd").Eval(context)
    assert A.translational()[2] == pytest.approx(0.0, abs=1e-12)  # inflection of the quintic


WAYPOINTS = TaskConfig(lift=0.011, lift_duration=1.0, waypoints=[
    Waypoint(time=4.0, yaw=1.0), Waypoint(time=6.0, yaw=1.2, position=[0.004, -0.002, 0.001]),
    Waypoint(time=9.0, yaw=0.5, roll=0.08, pitch=-0.05)])


def test_the_waypoint_path_passes_through_each_waypoint_from_rest_to_rest():
    path, path_dot, path_ddot = waypoint_path(WAYPOINTS)
    for w in WAYPOINTS.waypoints:
        np.testing.assert_allclose(path.value(w.time).ravel(),
                                   [*w.position, w.roll, w.pitch, w.yaw], atol=1e-12)
    np.testing.assert_allclose(path.value(0.0).ravel(), 0.0, atol=1e-15)
    for t in (0.0, 9.0):
        np.testing.assert_allclose(path_dot.value(t).ravel(), 0.0, atol=1e-12)
    # Continuous velocity and acceleration through the interior waypoints.
    for t in (4.0, 6.0):
        for derivative in (path_dot, path_ddot):
            before, after = (derivative.value(t + h).ravel() for h in (-1e-9, 1e-9))
            np.testing.assert_allclose(before, after, atol=1e-6)


def test_angular_velocity_and_acceleration_from_roll_pitch_yaw_rates():
    rng = np.random.default_rng(3)
    rpy, rpy_dot, rpy_ddot = rng.uniform(-0.3, 0.3, (3, 3))
    w, alpha = rpy_rates_to_world(rpy, rpy_dot, rpy_ddot)
    np.testing.assert_allclose(
        w, RollPitchYaw(rpy).CalcAngularVelocityInParentFromRpyDt(rpy_dot), atol=1e-15)
    h = 1e-7
    w_next, _ = rpy_rates_to_world(rpy + h * rpy_dot, rpy_dot + h * rpy_ddot, rpy_ddot)
    np.testing.assert_allclose((w_next - w) / h, alpha, atol=1e-6)


def test_the_path_motion_s_twist_is_the_derivative_of_its_pose():
    X_WO0 = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.01, 0.0, 0.05])
    path = waypoint_path(WAYPOINTS)
    h = 1e-6
    for t in (0.5, 4.0, 7.3):
        X0, V0, A0 = path_motion(t, WAYPOINTS, X_WO0, path)
        X1, V1, _ = path_motion(t + h, WAYPOINTS, X_WO0, path)
        np.testing.assert_allclose((X1.translation() - X0.translation()) / h,
                                   V0.translational(), atol=1e-6)
        R_dot = (X1.rotation().matrix() - X0.rotation().matrix()) / h
        w_hat = R_dot @ X0.rotation().matrix().T
        np.testing.assert_allclose([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]], V0.rotational(),
                                   atol=1e-5)
        np.testing.assert_allclose((V1.get_coeffs() - V0.get_coeffs()) / h, A0.get_coeffs(),
                                   atol=1e-4)


def test_after_its_last_waypoint_the_path_rests_there():
    dut, context = _initialized(RigidTransform(), WAYPOINTS)
    context.SetTime(12.0)
    X = dut.GetOutputPort("X_WOd").Eval(context)
    np.testing.assert_allclose(X.translation(), [0.0, 0.0, 0.011], atol=1e-12)
    rpy = RollPitchYaw(X.rotation())
    np.testing.assert_allclose(rpy.vector(), [0.08, -0.05, 0.5], atol=1e-12)
    assert not np.any(dut.GetOutputPort("V_WOd").Eval(context).get_coeffs())
    assert not np.any(dut.GetOutputPort("A_WOd").Eval(context).get_coeffs())


GOALS = TaskConfig(lift=0.011, lift_duration=1.0, goals=[1.0, -0.5], goal_tolerance=0.05,
                   goal_dwell=0.5, max_yaw_rate=0.4)


def _goal_state(context):
    return context.get_discrete_state(0).value()


def test_a_goal_turn_is_rest_to_rest_and_peaks_at_the_rate_limit():
    dut, context = _initialized(RigidTransform(), GOALS)
    T = approach_time(1.0, GOALS.max_yaw_rate)
    context.SetTime(T / 2)
    assert dut.GetOutputPort("V_WOd").Eval(context).rotational()[2] == pytest.approx(0.4)
    context.SetTime(T)
    assert dut.GetOutputPort("V_WOd").Eval(context).rotational()[2] == 0.0
    X = dut.GetOutputPort("X_WOd").Eval(context)
    assert RollPitchYaw(X.rotation()).yaw_angle() == pytest.approx(1.0)


def _goal_states(yaw_error: float, times: list[float]) -> list:
    """The goal state at each of ``times``, the estimate fed back from the desired pose, off by
    ``yaw_error`` about z."""
    dut, context = _initialized(RigidTransform(), GOALS)
    simulator = Simulator(dut, context)
    t, states = 0.0, []
    for until in times:
        while t < until:
            X_WOd = dut.GetOutputPort("X_WOd").Eval(context)
            dut.GetInputPort("X_WO").FixValue(context, RigidTransform(
                RotationMatrix.MakeZRotation(yaw_error) @ X_WOd.rotation(),
                X_WOd.translation()))
            t += PERIOD
            simulator.AdvanceTo(t)
        states.append(_goal_state(context).copy())
    return states


def test_the_next_goal_starts_once_the_estimate_has_held_the_goal_for_the_dwell():
    T1 = approach_time(1.0, GOALS.max_yaw_rate)
    before, after = _goal_states(0.03, [T1 + 0.45, T1 + 0.52])
    assert before[0] == 0  # in tolerance, not yet for the dwell
    index, start_time, start_yaw, _ = after
    assert index == 1 and start_yaw == 1.0 and start_time == pytest.approx(T1 + 0.5, abs=0.003)


def test_a_goal_not_held_within_tolerance_is_not_left():
    T1 = approach_time(1.0, GOALS.max_yaw_rate)
    (state,) = _goal_states(0.08, [T1 + 2.0])
    assert state[0] == 0
