import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from drake_gait.scenario import TaskConfig
from drake_gait.systems.desired_motion import DesiredObjectMotion, lift_profile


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


def _initialized(X_WO0):
    dut = DesiredObjectMotion(TaskConfig(lift=0.011, lift_duration=1.0, yaw_rate=0.2))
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
