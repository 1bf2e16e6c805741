"""ObjectDisturbance: the scenario's pushes, as generalized forces on the free object."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator

from drake_gait.scenario import DisturbanceWindow
from drake_gait.sim.disturbance import ObjectDisturbance

WINDOWS = [DisturbanceWindow(start=1.0, end=2.0, force=[1.0, 2.0, 3.0]),
           DisturbanceWindow(start=1.5, end=3.0, force=[0.5, 0.0, 0.0])]


@pytest.mark.parametrize("t, force", [(0.0, [0, 0, 0]), (1.0, [1, 2, 3]), (1.7, [1.5, 2, 3]),
                                      (2.0, [0.5, 0, 0]), (3.0, [0, 0, 0]), (50.0, [0, 0, 0])])
def test_the_force_of_the_windows_active_at_t(t, force):
    plant = MultibodyPlant(0.001)
    body = plant.AddRigidBody("object", SpatialInertia.SolidSphereWithMass(0.5, 0.03))
    plant.Finalize()
    dut = ObjectDisturbance(plant, body, WINDOWS)
    context = dut.CreateDefaultContext()
    context.SetTime(t)
    np.testing.assert_array_equal(dut.get_output_port().Eval(context), [0, 0, 0, *force])


def test_a_push_is_a_force_at_the_objects_origin():
    """One plant step under the generalized force equals one under the same force applied as a
    spatial force at the origin of the (turning, tilted) object."""
    plant = MultibodyPlant(0.001)
    plant.AddRigidBody("other", SpatialInertia.SolidBoxWithMass(0.2, 0.1, 0.1, 0.1))
    axis = np.array([0.0, 0.3, 1.0]) / np.linalg.norm([0.0, 0.3, 1.0])
    body = plant.AddRigidBody("object", SpatialInertia.SolidCylinderWithMass(0.5, 0.03, 0.1, axis))
    plant.Finalize()
    window = [DisturbanceWindow(start=0.0, end=1.0, force=[2.0, -1.0, 0.5])]
    steps = []
    for applied in ("generalized", "spatial"):
        context = plant.CreateDefaultContext()
        X_WO = RigidTransform(RollPitchYaw(0.3, -0.2, 1.1), [0.01, 0.0, 0.0])
        plant.SetFreeBodyPose(context, body, X_WO)
        if applied == "generalized":
            source = ObjectDisturbance(plant, body, window)
            plant.get_applied_generalized_force_input_port().FixValue(
                context, source.get_output_port().Eval(source.CreateDefaultContext()))
        else:
            push = ExternallyAppliedSpatialForce()
            push.body_index = body.index()
            push.p_BoBq_B = np.zeros(3)
            push.F_Bq_W = SpatialForce(tau=np.zeros(3), f=window[0].force)
            plant.get_applied_spatial_force_input_port().FixValue(context, [push])
        Simulator(plant, context).AdvanceTo(0.001)
        steps.append(plant.GetPositionsAndVelocities(context))
    np.testing.assert_allclose(steps[0], steps[1], rtol=0, atol=1e-15)
    assert np.abs(steps[0]).max() > 0
