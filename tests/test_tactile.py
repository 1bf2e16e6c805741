"""TactileSensorArray with FixValue on its inputs, from a real contact state."""

import numpy as np
import pytest
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from reference import contact_in_world

from drake_gait.hand import FINGERTIP_RADIUS, HandModel, add_hand
from drake_gait.scenario import load_scenario
from drake_gait.sim import tactile
from drake_gait.sim.tactile import TactileSensorArray
from drake_gait.sim.world import add_world, solid_hand


def _squeezed(flex: float, overrides=()):
    """World, contact results, body poses and plant context after 0.2 s of the hand held by
    Drake's PD ``flex`` rad past the grasp (J1 and J3 of each finger) on the cylinder."""
    builder = DiagramBuilder()
    world = add_world(builder, load_scenario(None, list(overrides)),
                      PdControllerGains(p=5.0, d=0.25))
    plant = world.plant
    q_squeeze = world.q0 + np.tile([flex, 0.0, flex], 4)  # flex inwards
    src = builder.AddSystem(ConstantVectorSource(np.r_[q_squeeze, np.zeros(12)]))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(world.hand))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(world.hand))
    sim = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    world.set_initial_state(plant_context)
    sim.AdvanceTo(0.2)
    results = plant.get_contact_results_output_port().Eval(plant_context)
    poses = plant.get_body_poses_output_port().Eval(plant_context)
    return world, results, poses, plant_context


@pytest.fixture(scope="module")
def squeezing():
    """Contact results and body poses after 0.2 s of the hand squeezing the cylinder."""
    return _squeezed(0.03)


def _read(world, results, poses, **kwargs):
    dut = TactileSensorArray(world.plant, world.fingertip_geometries, **kwargs)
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
    hand, total = _hand_and_total_force(world, results, plant_context)
    for k in range(4):
        p_WC, n_W = contact_in_world(hand.X_WT(k), p_TC[k])
        # The inferred normal points from the fingertip into the cylinder: radially inward.
        radial_in = -np.r_[p_WC[:2], 0.0] / np.linalg.norm(p_WC[:2])
        assert n_W @ radial_in > 0.98
        assert np.linalg.norm(p_WC[:2]) == pytest.approx(0.03, abs=0.002)
        assert f_n[k] == pytest.approx(-total[k] @ n_W, rel=1e-9)


def _hand_and_total_force(world, results, plant_context):
    """The hand at the plant's posture and each fingertip's total contact force (4, 3) in W."""
    hand = HandModel()
    hand.update(world.plant.GetPositions(plant_context, world.hand))
    total = np.zeros((4, 3))
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        for gid, sign in ((info.contact_surface().id_M(), 1), (info.contact_surface().id_N(), -1)):
            if gid in world.fingertip_geometries:
                total[world.fingertip_geometries.index(gid)] += sign * info.F_Ac_W().translational()
    return hand, total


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
        dut = TactileSensorArray(world.plant, world.fingertip_geometries, seed=3, **kwargs)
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


BIAS = 0.001
"""m: a 1 mm arc on the 10 mm fingertip."""


def _bias_angles(exact, biased):
    """Each sensor's bias direction φ_k: the angle of its reading's displacement from the
    across-the-finger tangent e1 towards e2 = u × e1 (TactileSensorArray's docstring)."""
    angles = []
    for p, q in zip(exact, biased):
        u = p / np.linalg.norm(p)
        e1 = np.array([0.0, 1.0, 0.0]) - u[1] * u
        e1 /= np.linalg.norm(e1)
        d = q - (q @ u) * u
        angles.append(np.arctan2(d @ np.cross(u, e1), d @ e1))
    return np.array(angles)


def _arc(p, q):
    """The arc length along the fingertip's surface between readings p and q (..., 3)."""
    cos = np.sum(p * q, axis=-1) / (np.linalg.norm(p, axis=-1) * np.linalg.norm(q, axis=-1))
    return FINGERTIP_RADIUS * np.arccos(np.clip(cos, -1.0, 1.0))


def test_bias_moves_each_reading_by_its_arc_along_the_fingertip(squeezing):
    world, results, poses, plant_context = squeezing
    _, _, exact = _read(world, results, poses)
    in_contact, f_n, biased = _read(world, results, poses, position_bias=BIAS)
    np.testing.assert_array_equal(in_contact, 1.0)
    np.testing.assert_allclose(np.linalg.norm(biased, axis=1), FINGERTIP_RADIUS, rtol=1e-12)
    np.testing.assert_allclose(_arc(exact, biased), BIAS, rtol=1e-9)
    # The normal force is taken along the biased normal, as the sensor infers it.
    hand, total = _hand_and_total_force(world, results, plant_context)
    for k in range(4):
        _, n_W = contact_in_world(hand.X_WT(k), biased[k])
        assert f_n[k] == pytest.approx(-total[k] @ n_W, rel=1e-9)


def test_each_sensor_has_a_bias_direction_of_its_own_drawn_from_the_seed(squeezing):
    world, results, poses, _ = squeezing
    _, _, exact = _read(world, results, poses)
    phi = _bias_angles(exact, _read(world, results, poses, position_bias=BIAS, seed=0)[2])
    np.testing.assert_allclose(
        phi % (2 * np.pi), np.random.default_rng([0, 1]).uniform(0, 2 * np.pi, 4), atol=1e-9)
    gaps = np.abs(np.angle(np.exp(1j * (phi[:, None] - phi[None, :]))))
    assert np.min(gaps[np.triu_indices(4, 1)]) > 0.1  # the four differ
    again = _bias_angles(exact, _read(world, results, poses, position_bias=BIAS, seed=0)[2])
    np.testing.assert_array_equal(again, phi)
    other = _bias_angles(exact, _read(world, results, poses, position_bias=BIAS, seed=7)[2])
    assert np.all(np.abs(np.angle(np.exp(1j * (other - phi)))) > 1e-3)


def test_bias_stays_while_the_noise_is_drawn_afresh(squeezing):
    world, results, poses, _ = squeezing
    _, _, exact = _read(world, results, poses)
    _, _, biased = _read(world, results, poses, position_bias=BIAS, seed=3)
    dut = TactileSensorArray(world.plant, world.fingertip_geometries, position_noise=0.001,
                             position_bias=BIAS, seed=3)
    readings = []
    for i in range(200):
        context = dut.CreateDefaultContext()
        context.SetTime(0.002 * i)
        dut.GetInputPort("contact_results").FixValue(context, results)
        dut.GetInputPort("body_poses").FixValue(context, poses)
        readings.append(dut.GetOutputPort("p_TC").Eval(context).reshape(4, 3))
    mean = np.mean(readings, axis=0)
    assert np.all(_arc(mean, biased) < 0.2 * BIAS)  # the noise scatters about the biased point
    assert np.all(_arc(mean, exact) > 0.8 * BIAS)


def test_a_zero_bias_leaves_the_reading_as_it_was(squeezing, monkeypatch):
    # Bitwise: with no bias the reading never goes through the bias step (turning a point by
    # a zero angle in floats need not give back the same bits).
    world, results, poses, _ = squeezing
    noisy = {"force_noise": 0.1, "position_noise": 0.001, "seed": 3}
    before = _read(world, results, poses, **noisy)

    def untouchable(*args):
        raise AssertionError("the bias step ran")

    monkeypatch.setattr(tactile, "_moved_along_surface", untouchable)
    after = _read(world, results, poses, position_bias=0.0, **noisy)
    for a, b in zip(before, after):
        assert a.tobytes() == b.tobytes()
    with pytest.raises(AssertionError, match="the bias step ran"):
        _read(world, results, poses, position_bias=BIAS, **noisy)


def test_bias_next_to_the_fingertip_s_side_pole(squeezing):
    # A contact on the fingertip's y_T axis, where the across-the-finger tangent shrinks to
    # nothing: still an arc of BIAS.
    world, results, poses, _ = squeezing
    _, _, exact = _read(world, results, poses)
    tip = world.plant.GetFrameByName("finger0_tip")
    b = int(tip.body().index())
    X_BT = tip.GetFixedPoseInBodyFrame()
    # The fingertip turned about its centre until its y axis points at the contact.
    R_TS = RotationMatrix.MakeFromOneVector(exact[0], 1)
    turned = list(poses)
    turned[b] = poses[b] @ X_BT @ RigidTransform(R_TS, np.zeros(3)) @ X_BT.inverse()
    _, _, at_pole = _read(world, results, turned)
    np.testing.assert_allclose(at_pole[0], [0.0, FINGERTIP_RADIUS, 0.0], atol=1e-12)
    _, _, biased = _read(world, results, turned, position_bias=BIAS)
    assert np.all(np.isfinite(biased))
    assert _arc(at_pole[0], biased[0]) == pytest.approx(BIAS, rel=1e-9)
    np.testing.assert_allclose(_arc(at_pole[1:], biased[1:]), BIAS, rtol=1e-9)


def test_the_bias_leaves_the_noise_draws_alone(squeezing):
    # The bias directions come from a stream of their own: the force noise is the seed's
    # first draws with or without a bias.
    world, results, poses, _ = squeezing
    for bias in (0.0, BIAS):
        _, exact, _ = _read(world, results, poses, position_bias=bias, seed=3)
        _, noisy, _ = _read(world, results, poses, position_bias=bias, force_noise=0.1, seed=3)
        np.testing.assert_allclose(noisy - exact, np.random.default_rng(3).normal(0, 0.1, 4),
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_bias_on_the_fingertip_s_side_pole_turns_towards_x_T(side):
    # Exactly on the pole the across-the-finger tangent vanishes and x_T's stands in.
    r, alpha, phi = 0.0097, 0.1, 0.7
    p = tactile._moved_along_surface(0.0, side * r, 0.0, np.cos(alpha),
                                     np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi))
    # e1 = x_T, e2 = u × x_T = (0, 0, -side).
    np.testing.assert_allclose(p, r * np.array([np.sin(alpha) * np.cos(phi), side * np.cos(alpha),
                                                -side * np.sin(alpha) * np.sin(phi)]),
                               rtol=0, atol=1e-18)


def test_the_diagram_gives_the_sensors_the_scenario_s_bias_and_seed():
    from drake_gait.diagram import build_diagram

    scenario = load_scenario(None, ["sensors.tactile_position_bias=0.001", "seed=5"])
    handles = build_diagram(scenario)
    simulator = Simulator(handles.diagram)
    context = simulator.get_mutable_context()
    plant = handles.world.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    handles.world.set_initial_state(plant_context)
    simulator.AdvanceTo(0.02)  # all four fingertips touch by then
    wired = handles.tactile.GetOutputPort("p_TC").Eval(
        handles.tactile.GetMyContextFromRoot(context))
    reference = TactileSensorArray(plant, handles.world.fingertip_geometries, position_bias=0.001,
                                   seed=5)
    reference_context = reference.CreateDefaultContext()
    for port in ("contact_results", "body_poses"):
        source = plant.GetOutputPort(port).Eval(plant_context)
        reference.GetInputPort(port).FixValue(reference_context, source)
    expected = reference.GetOutputPort("p_TC").Eval(reference_context)
    assert np.all(np.linalg.norm(expected.reshape(4, 3), axis=1) > 0)
    assert expected.tobytes() == wired.tobytes()


def test_a_contact_on_a_link_is_not_felt():
    """A fixed rigid ball pressed into finger 0's distal link (its cylinder, not the fingertip
    sphere) makes a point contact on the fingertip's body; the tactile sensor must not read it."""
    hand_model = HandModel()
    hand_model.update(np.zeros(12))
    X_WD = hand_model.X_WT(0) @ RigidTransform([0.06, 0.0, 0.0])  # the tip is at -0.06 on D
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=0.001, contact_model="hydroelastic_with_fallback",
                             discrete_contact_approximation="sap"), builder)
    hand = add_hand(plant)
    # Near the link's end, 14 mm off its axis: 2 mm into its 6 mm cylinder, 2.8 mm clear of
    # the fingertip sphere.
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(X_WD @ [-0.042, 0.0, 0.014]),
                                    Sphere(0.01), "ball", CoulombFriction(0.5, 0.5))
    plant.Finalize()
    tips = solid_hand(plant, scene_graph, hand)
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.001)  # a discrete plant reports the contacts of its last step
    results = plant.get_contact_results_output_port().Eval(plant_context)
    on_link = [results.point_pair_contact_info(i) for i in range(results.num_point_pair_contacts())]
    assert [{plant.get_body(info.bodyA_index()).name(), plant.get_body(info.bodyB_index()).name()}
            for info in on_link] == [{"finger0_distal", "world"}]
    assert np.linalg.norm(on_link[0].contact_force()) > 1.0
    dut = TactileSensorArray(plant, tips)
    dut_context = dut.CreateDefaultContext()
    dut.GetInputPort("contact_results").FixValue(dut_context, results)
    dut.GetInputPort("body_poses").FixValue(
        dut_context, plant.get_body_poses_output_port().Eval(plant_context))
    assert not dut.GetOutputPort("normal_force").Eval(dut_context).any()
    assert not dut.GetOutputPort("p_TC").Eval(dut_context).any()  # nor where it touches


def _light_touch_normal_errors(resolution):
    """The angle (deg) between each fingertip's tactile normal and the cylinder's radial one,
    the fingers closed 0.01 rad past the grasp for 0.2 s (0.02–0.3 N)."""
    world, results, poses, plant_context = _squeezed(
        0.01, [f"hand.fingertip_resolution={resolution}"])
    _, _, p_TC = _read(world, results, poses)
    hand = HandModel()
    hand.update(world.plant.GetPositions(plant_context, world.hand))
    errors = []
    for k in range(4):
        _, n_W = contact_in_world(hand.X_WT(k), p_TC[k])
        centre = hand.X_WT(k).translation()
        radial_in = -np.r_[centre[:2], 0.0] / np.linalg.norm(centre[:2])
        errors.append(np.degrees(np.arccos(min(1.0, n_W @ radial_in))))
    return errors


def test_a_finer_fingertip_mesh_senses_a_light_touch_s_normal_truer():
    # The 10 mm mesh makes the 10 mm fingertip a coarse polyhedron: a light touch's pressure
    # sits on one facet, off the true contact's direction (measured 9–12°).
    assert max(_light_touch_normal_errors(0.01)) > 8.0
    assert max(_light_touch_normal_errors(0.005)) < 5.0
