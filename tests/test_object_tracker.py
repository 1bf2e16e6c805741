"""ObjectTracker: pose-only frames at the camera's rate, time-stamped, noisy and late."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_gait.impedance import pose_error
from drake_gait.scenario import SensorConfig
from drake_gait.sim.object_tracker import ObjectTracker

X_TRUE = RigidTransform(RollPitchYaw(0.2, -0.1, 0.7), [0.01, -0.02, 0.011])


@pytest.fixture(scope="module")
def plant_and_body():
    """A discrete plant with the world and one free 'object' body (index 1)."""
    plant = MultibodyPlant(0.001)
    body = plant.AddRigidBody("object", SpatialInertia.SolidSphereWithMass(0.5, 0.03))
    plant.Finalize()
    return plant, body


def _pose(frame) -> RigidTransform:
    return RigidTransform(RotationMatrix(Quaternion(frame[3:7])), frame[:3])


def _fixed(plant, body, sensors, seed=0):
    dut = ObjectTracker(plant, body, sensors, seed)
    context = dut.CreateDefaultContext()
    poses = [RigidTransform()] * plant.num_bodies()
    poses[int(body.index())] = X_TRUE
    dut.GetInputPort("body_poses").FixValue(context, poses)
    return dut, context


def test_reports_a_pose_and_no_velocity(plant_and_body):
    plant, body = plant_and_body
    dut = ObjectTracker(plant, body, SensorConfig())
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "body_poses"]
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == ["pose"]
    assert dut.GetOutputPort("pose").size() == 8  # [p, q, stamp]: nothing of a twist


def test_without_noise_reports_the_true_pose_stamped(plant_and_body):
    plant, body = plant_and_body
    dut, context = _fixed(plant, body, SensorConfig(tracker_rate=50.0))
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)  # captures at 0, 0.02, 0.04
    frame = dut.GetOutputPort("pose").Eval(context)
    assert frame[7] == pytest.approx(0.04)
    np.testing.assert_allclose(_pose(frame).GetAsMatrix4(), X_TRUE.GetAsMatrix4(), atol=1e-12)


def test_reports_the_truth_before_any_event(plant_and_body):
    # Other systems' initialization events (e.g. one latching the initial pose) read the tracker
    # in the same pass as its own: before its frames exist, it must pass the truth through.
    plant, body = plant_and_body
    dut, context = _fixed(plant, body, SensorConfig(tracker_latency=0.01,
                                                    tracker_position_noise=0.01))
    frame = dut.GetOutputPort("pose").Eval(context)
    np.testing.assert_allclose(_pose(frame).GetAsMatrix4(), X_TRUE.GetAsMatrix4(), atol=1e-12)


def test_noise_has_the_configured_standard_deviations_one_draw_per_frame(plant_and_body):
    plant, body = plant_and_body
    sigma_p, sigma_angle, rate = 0.002, 0.01, 100.0
    sensors = SensorConfig(tracker_rate=rate, tracker_position_noise=sigma_p,
                           tracker_angle_noise=sigma_angle)
    dut, context = _fixed(plant, body, sensors, seed=7)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    errors, stamps = [], []
    for k in range(1, 3001):
        simulator.AdvanceTo((k + 0.5) / rate)
        frame = dut.GetOutputPort("pose").Eval(context)
        stamps.append(frame[7])
        errors.append(pose_error(_pose(frame), X_TRUE))
    np.testing.assert_allclose(np.diff(stamps), 1 / rate, atol=1e-9)  # one frame each period
    errors = np.array(errors)
    assert np.all(np.abs(np.diff(errors[:, 0])) > 0)  # a fresh draw per frame
    sigma = np.r_[3 * [sigma_p], 3 * [sigma_angle]]
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * sigma / np.sqrt(len(errors)))
    np.testing.assert_allclose(errors[:, :3].std(axis=0), sigma_p, rtol=0.06)
    np.testing.assert_allclose(errors[:, 3:].std(axis=0), sigma_angle, rtol=0.06)


def test_the_same_seed_gives_the_same_noise(plant_and_body):
    plant, body = plant_and_body
    sensors = SensorConfig(tracker_position_noise=0.002, tracker_angle_noise=0.01)

    def run(seed):
        dut, context = _fixed(plant, body, sensors, seed)
        Simulator(dut, context).AdvanceTo(0.1)
        return dut.GetOutputPort("pose").Eval(context)

    np.testing.assert_array_equal(run(3), run(3))
    assert np.abs(run(3) - run(4)).max() > 0


class _MovingObject(LeafSystem):
    """Body poses of a world with the object moving at V along x."""

    V = 0.1

    def __init__(self, num_bodies, body_index):
        super().__init__()
        self._n, self._i = num_bodies, body_index
        self.DeclareAbstractOutputPort(
            "body_poses", lambda: AbstractValue.Make([RigidTransform()]), self._poses)

    def _poses(self, context, output):
        poses = [RigidTransform()] * self._n
        poses[self._i] = RigidTransform([self.V * context.get_time(), 0.0, 0.0])
        output.set_value(poses)


@pytest.mark.parametrize("rate, latency", [(60.0, 0.0), (60.0, 0.02), (60.0, 0.05),
                                           (100.0, 0.01)])
def test_a_frame_is_reported_from_its_capture_plus_the_latency(plant_and_body, rate, latency):
    plant, body = plant_and_body
    builder = DiagramBuilder()
    source = builder.AddSystem(_MovingObject(plant.num_bodies(), int(body.index())))
    sensors = SensorConfig(tracker_rate=rate, tracker_latency=latency)
    dut = builder.AddSystem(ObjectTracker(plant, body, sensors))
    builder.Connect(source.GetOutputPort("body_poses"), dut.GetInputPort("body_poses"))
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_context())
    for t in np.arange(0.0005, 0.3, 0.001):
        simulator.AdvanceTo(t)
        frame = dut.GetOutputPort("pose").Eval(context)
        # The newest capture k / rate with k / rate + latency <= t (the first one until then).
        expected = max(np.floor((t - latency) * rate + 1e-9), 0.0) / rate
        assert frame[7] == pytest.approx(expected, abs=1e-9), t
        assert frame[0] == pytest.approx(_MovingObject.V * expected, abs=1e-12)


def test_rejects_a_rate_that_is_not_positive(plant_and_body):
    plant, body = plant_and_body
    with pytest.raises(ValueError, match="tracker_rate"):
        ObjectTracker(plant, body, SensorConfig(tracker_rate=0.0))
