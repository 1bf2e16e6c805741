"""ObjectTracker: exact without noise, noise of the configured size, the configured latency."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_gait.impedance import pose_error
from drake_gait.scenario import SensorConfig
from drake_gait.systems.object_tracker import ObjectTracker

TIME_STEP = 0.001
X_TRUE = RigidTransform(RollPitchYaw(0.2, -0.1, 0.7), [0.01, -0.02, 0.011])
V_TRUE = SpatialVelocity(w=[0.0, 0.1, 0.2], v=[0.003, 0.0, -0.01])


@pytest.fixture(scope="module")
def plant_and_body():
    """A discrete plant with the world and one free 'object' body (index 1)."""
    plant = MultibodyPlant(TIME_STEP)
    body = plant.AddRigidBody("object", SpatialInertia.SolidSphereWithMass(0.5, 0.03))
    plant.Finalize()
    return plant, body


def _fixed(plant, body, sensors, seed=0):
    dut = ObjectTracker(plant, body, sensors, seed)
    context = dut.CreateDefaultContext()
    poses = [RigidTransform()] * plant.num_bodies()
    velocities = [SpatialVelocity.Zero()] * plant.num_bodies()
    poses[int(body.index())] = X_TRUE
    velocities[int(body.index())] = V_TRUE
    dut.GetInputPort("body_poses").FixValue(context, poses)
    dut.GetInputPort("body_spatial_velocities").FixValue(context, velocities)
    return dut, context


def _assert_reports_truth(dut, context):
    X = dut.GetOutputPort("X_WO").Eval(context)
    V = dut.GetOutputPort("V_WO").Eval(context)
    np.testing.assert_allclose(X.GetAsMatrix4(), X_TRUE.GetAsMatrix4(), atol=1e-12)
    np.testing.assert_allclose(V.get_coeffs(), V_TRUE.get_coeffs(), atol=1e-15)


@pytest.mark.parametrize("latency", [0.0, 0.005])
def test_without_noise_reports_the_true_pose_and_twist(plant_and_body, latency):
    plant, body = plant_and_body
    dut, context = _fixed(plant, body, SensorConfig(tracker_latency=latency))
    # At t = 0, before any periodic update, the initialization event has filled the history.
    simulator = Simulator(dut, context)
    simulator.Initialize()
    _assert_reports_truth(dut, context)
    simulator.AdvanceTo(0.02)
    _assert_reports_truth(dut, context)


def test_reports_the_truth_before_any_event(plant_and_body):
    # Other systems' initialization events (e.g. one latching the initial pose) read the tracker
    # in the same pass as its own: before its history exists, it must pass the truth through.
    plant, body = plant_and_body
    sensors = SensorConfig(tracker_latency=0.01, tracker_position_noise=0.01)
    dut, context = _fixed(plant, body, sensors)
    _assert_reports_truth(dut, context)


def test_noise_has_the_configured_standard_deviations(plant_and_body):
    plant, body = plant_and_body
    sigma_p, sigma_angle = 0.002, 0.01
    sensors = SensorConfig(tracker_position_noise=sigma_p, tracker_angle_noise=sigma_angle)
    dut, context = _fixed(plant, body, sensors, seed=7)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    errors = []
    for k in range(1, 3001):
        simulator.AdvanceTo(k * TIME_STEP)  # the state after the update at (k - 1) h
        errors.append(pose_error(dut.GetOutputPort("X_WO").Eval(context), X_TRUE))
    errors = np.array(errors)
    # A fresh draw per sample: consecutive samples differ.
    assert np.all(np.abs(np.diff(errors[:, 0])) > 0)
    sigma = np.r_[3 * [sigma_p], 3 * [sigma_angle]]
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * sigma / np.sqrt(len(errors)))
    np.testing.assert_allclose(errors[:, :3].std(axis=0), sigma_p, rtol=0.06)
    np.testing.assert_allclose(errors[:, 3:].std(axis=0), sigma_angle, rtol=0.06)
    # The twist carries no noise.
    np.testing.assert_allclose(
        dut.GetOutputPort("V_WO").Eval(context).get_coeffs(), V_TRUE.get_coeffs()
    )


def test_the_same_seed_gives_the_same_noise(plant_and_body):
    plant, body = plant_and_body
    sensors = SensorConfig(tracker_position_noise=0.002, tracker_angle_noise=0.01)

    def run(seed):
        dut, context = _fixed(plant, body, sensors, seed)
        simulator = Simulator(dut, context)
        simulator.AdvanceTo(0.01)
        return dut.GetOutputPort("X_WO").Eval(context).GetAsMatrix4()

    np.testing.assert_array_equal(run(3), run(3))
    assert np.abs(run(3) - run(4)).max() > 0


class _MovingObject(LeafSystem):
    """Body poses and velocities of a world with the object moving at v along x, yawing at w."""

    V, W = 0.1, 0.5

    def __init__(self, num_bodies, body_index):
        super().__init__()
        self._n, self._i = num_bodies, body_index
        self.DeclareAbstractOutputPort(
            "body_poses", lambda: AbstractValue.Make([RigidTransform()]), self._poses
        )
        self.DeclareAbstractOutputPort(
            "body_spatial_velocities",
            lambda: AbstractValue.Make([SpatialVelocity()]),
            self._velocities,
        )

    @classmethod
    def pose(cls, t):
        return RigidTransform(RollPitchYaw(0, 0, cls.W * t), [cls.V * t, 0.0, 0.0])

    @classmethod
    def velocity(cls, t):
        return SpatialVelocity(w=[0, 0, cls.W], v=[cls.V * (1 + t), 0, 0])  # t-dependent

    def _poses(self, context, output):
        poses = [RigidTransform()] * self._n
        poses[self._i] = self.pose(context.get_time())
        output.set_value(poses)

    def _velocities(self, context, output):
        velocities = [SpatialVelocity.Zero()] * self._n
        velocities[self._i] = self.velocity(context.get_time())
        output.set_value(velocities)


@pytest.mark.parametrize("latency, steps", [(0.0, 0), (0.02, 20), (0.0104, 10)])
def test_latency_delays_by_the_configured_time(plant_and_body, latency, steps):
    plant, body = plant_and_body
    builder = DiagramBuilder()
    source = builder.AddSystem(_MovingObject(plant.num_bodies(), int(body.index())))
    dut = builder.AddSystem(ObjectTracker(plant, body, SensorConfig(tracker_latency=latency)))
    assert dut.delay_steps == steps
    builder.Connect(source.GetOutputPort("body_poses"), dut.GetInputPort("body_poses"))
    builder.Connect(
        source.GetOutputPort("body_spatial_velocities"), dut.GetInputPort("body_spatial_velocities")
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = dut.GetMyContextFromRoot(simulator.get_context())
    for k in range(60):
        t = k * TIME_STEP
        simulator.AdvanceTo(t)
        t_seen = max(t - steps * TIME_STEP, 0.0)  # before the history fills: the initial state
        X = dut.GetOutputPort("X_WO").Eval(context)
        V = dut.GetOutputPort("V_WO").Eval(context)
        np.testing.assert_allclose(
            X.GetAsMatrix4(), _MovingObject.pose(t_seen).GetAsMatrix4(), atol=1e-12
        )
        np.testing.assert_allclose(
            V.get_coeffs(), _MovingObject.velocity(t_seen).get_coeffs(), atol=1e-12
        )


def test_rejects_a_continuous_plant():
    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody("object", SpatialInertia.SolidSphereWithMass(0.5, 0.03))
    plant.Finalize()
    with pytest.raises(ValueError):
        ObjectTracker(plant, body, SensorConfig())
