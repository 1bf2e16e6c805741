"""TactileSensorArray with FixValue on its inputs, from a real contact state."""

import numpy as np
import pytest
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_gait.hand import FINGERTIP_RADIUS, HandModel
from drake_gait.scenario import load_scenario
from drake_gait.systems.tactile import TactileSensorArray, contact_in_world
from drake_gait.world import add_world


@pytest.fixture(scope="module")
def squeezing():
    """Contact results and body poses after 0.2 s of the hand squeezing the cylinder."""
    builder = DiagramBuilder()
    world = add_world(builder, load_scenario(), PdControllerGains(p=5.0, d=0.25))
    plant = world.plant
    hand = HandModel()
    hand.update(world.q0)
    q_squeeze = world.q0 + np.tile([0.03, 0.0, 0.03], 4)  # flex inwards
    src = builder.AddSystem(ConstantVectorSource(np.r_[q_squeeze, np.zeros(12)]))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(world.hand))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(world.hand))
    diagram = builder.Build()
    sim = Simulator(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    world.set_initial_state(plant_context)
    sim.AdvanceTo(0.2)
    results = plant.get_contact_results_output_port().Eval(plant_context)
    poses = plant.get_body_poses_output_port().Eval(plant_context)
    return world, results, poses, plant_context


def _read(world, results, poses, **kwargs):
    dut = TactileSensorArray(world.plant, **kwargs)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("contact_results").FixValue(context, results)
    dut.GetInputPort("body_poses").FixValue(context, poses)
    return (dut.GetOutputPort("in_contact").Eval(context),
            dut.GetOutputPort("normal_force").Eval(context),
            dut.GetOutputPort("p_TC").Eval(context).reshape(4, 3))


def test_reads_force_and_location_on_the_fingertip(squeezing):
    world, results, poses, plant_context = squeezing
    in_contact, f_n, p_TC = _read(world, results, poses)
    np.testing.assert_array_equal(in_contact, 1.0)
    assert np.all(f_n > 0.5)
    np.testing.assert_allclose(np.linalg.norm(p_TC, axis=1), FINGERTIP_RADIUS)
    # Each total contact force on the fingertip, projected on the inferred normal, is f_n.
    plant = world.plant
    hand = HandModel()
    hand.update(plant.GetPositions(plant_context, world.hand))
    total = np.zeros((4, 3))
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        for gid, sign in ((info.contact_surface().id_M(), 1), (info.contact_surface().id_N(), -1)):
            if gid in world.fingertip_geometries:
                total[world.fingertip_geometries.index(gid)] += sign * info.F_Ac_W().translational()
    for k in range(4):
        p_WC, n_W = contact_in_world(hand.X_WT(k), p_TC[k])
        # The inferred normal points from the fingertip into the cylinder: radially inward.
        radial_in = -np.r_[p_WC[:2], 0.0] / np.linalg.norm(p_WC[:2])
        assert n_W @ radial_in > 0.98
        assert np.linalg.norm(p_WC[:2]) == pytest.approx(0.03, abs=0.002)
        assert f_n[k] == pytest.approx(-total[k] @ n_W, rel=1e-9)


def test_no_contact_reads_zero(squeezing):
    world, _, poses, _ = squeezing
    from pydrake.multibody.plant import ContactResults

    in_contact, f_n, p_TC = _read(world, ContactResults(), poses)
    assert not in_contact.any() and not f_n.any() and not p_TC.any()


def test_noise_has_the_configured_spread(squeezing):
    world, results, poses, _ = squeezing
    _, exact, _ = _read(world, results, poses)
    _, _, exact_p = _read(world, results, poses)
    forces, points = [], []
    for kwargs in ({"force_noise": 0.1}, {"position_noise": 0.001}):
        dut = TactileSensorArray(world.plant, seed=3, **kwargs)
        for _ in range(400):
            context = dut.CreateDefaultContext()
            dut.GetInputPort("contact_results").FixValue(context, results)
            dut.GetInputPort("body_poses").FixValue(context, poses)
            if "force_noise" in kwargs:
                forces.append(dut.GetOutputPort("normal_force").Eval(context) - exact)
            else:
                p = dut.GetOutputPort("p_TC").Eval(context).reshape(4, 3)
                np.testing.assert_allclose(np.linalg.norm(p, axis=1), FINGERTIP_RADIUS)
                points.append(p - exact_p)
    forces = np.array(forces)
    assert np.std(forces) == pytest.approx(0.1, rel=0.15)
    assert abs(np.mean(forces)) < 0.02
    # Noise on a sphere of 1 cm: the tangential spread stays about the configured 1 mm.
    spread = np.sqrt(np.mean(np.sum(np.array(points) ** 2, axis=2)))
    assert 0.001 < spread < 0.002
