"""drake_gait/models/hand.sdf is the paper's Fig. 4 hand."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JointIndex
from reference import contact_in_world

from drake_gait import PACKAGE_DIR
from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS, HandModel
from drake_gait.quality import hand_manipulability
from drake_gait.scenario import ObjectConfig
from drake_gait.sim.world import fingertip_targets, initial_grasp, solve_fingertip_ik

OBJECTS_DIR = PACKAGE_DIR / "objects"
PAPER_LIMITS_DEG = [(-10, 135), (-45, 45), (-10, 170)]


@pytest.fixture(scope="module")
def hand():
    return HandModel()


def test_twelve_revolute_joints_with_the_papers_limits(hand):
    plant = hand.plant
    joints = [plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())]
    revolute = [j for j in joints if j.type_name() == "revolute"]
    assert len(revolute) == 12
    assert plant.num_positions() == 12
    for k in range(N_FINGERS):
        for i, (lo, hi) in enumerate(PAPER_LIMITS_DEG):
            j = plant.GetJointByName(f"finger{k}_j{i + 1}")
            assert np.degrees(j.position_lower_limits()[0]) == pytest.approx(lo, abs=1e-6)
            assert np.degrees(j.position_upper_limits()[0]) == pytest.approx(hi, abs=1e-6)
            assert j.default_damping() > 0


def test_twelve_actuators_with_effort_limits(hand):
    plant = hand.plant
    assert plant.num_actuators() == 12
    for a in plant.GetJointActuatorIndices():
        assert 0 < plant.get_joint_actuator(a).effort_limit() < np.inf


def test_palm_is_welded(hand):
    assert hand.plant.GetJointByName("palm_weld").type_name() == "weld"


def test_fingertips_are_compliant_hydroelastic_spheres(cylinder_world):
    inspector = cylinder_world.scene_graph.model_inspector()
    for gid in cylinder_world.fingertip_geometries:
        props = inspector.GetProximityProperties(gid)
        assert props.GetProperty("hydroelastic", "hydroelastic_modulus") > 0
        assert inspector.GetShape(gid).__class__.__name__ == "Sphere"
    (object_geometry,) = cylinder_world.plant.GetCollisionGeometriesForBody(
        cylinder_world.object_body)
    assert not inspector.GetProximityProperties(object_geometry).HasProperty(
        "hydroelastic", "hydroelastic_modulus")  # the object is rigid


def test_abduction_moves_the_fingertip_tangentially(hand):
    """J2 must turn the fingertip around a vertical object, not only flex it radially."""
    q = np.radians([63.0, 0.0, 74.0] * 4)  # about the grasp of the paper's lifted cylinder
    hand.update(q)
    for k in range(N_FINGERS):
        p = hand.fingertip_positions()[k]
        radial = np.array([p[0], p[1], 0.0]) / np.linalg.norm(p[:2])
        tangential = np.cross([0, 0, 1], radial)
        J2 = hand.jacobian(k)[:, 1]
        assert abs(J2 @ tangential) > 0.05  # m/rad: most of the finger's lever
        assert abs(J2 @ radial) < 1e-6


@pytest.mark.parametrize("obj, field", [
    (ObjectConfig(shape="sphere", size=[0.12]), "object.size"),
    (ObjectConfig(shape="mesh", size=[], mesh=str(OBJECTS_DIR / "bottle.obj"), scale=5.0),
     "object.mesh"),
])
def test_an_object_out_of_reach_names_the_field_that_sizes_it(hand, obj, field):
    with pytest.raises(ValueError, match=f"^{field}: the hand cannot reach this object"):
        initial_grasp(obj, RigidTransform([0.0, 0.0, 0.011]), hand)


def test_a_turn_without_gaits_runs_out_of_reach_short_of_a_quarter_turn(hand):
    """The paper's Fig. 5a stalls short of 90°, and so must this hand, from a mid-range grasp.
    The fingertips of the lifted cylinder's grasp ride a circle round it until IK along that
    circle fails (the fingers straight); the rolling object turns (R + ρ)/R as far. A closed-loop
    turn runs ~4° past this static reach (cylinder_no_gaits.yaml), hence the 85°."""
    r = 0.03
    obj = ObjectConfig(shape="cylinder", size=[r, 0.10])
    X_WO = RigidTransform([0.0, 0.0, 0.011])
    q = initial_grasp(obj, X_WO, hand)
    assert hand_manipulability(q, hand.q_min, hand.q_max) > -0.01
    p_OT = [X_WO.inverse() @ p for p in fingertip_targets(obj, X_WO, hand, 0.0)]
    reach = 0
    for deg in range(1, 181):
        R = RotationMatrix.MakeZRotation(np.radians(deg))
        try:
            q = solve_fingertip_ik(hand, np.array([X_WO @ (R @ p) for p in p_OT]), q, tol=1e-6)
        except ValueError:
            break
        reach = deg
    turn = reach * (r + FINGERTIP_RADIUS) / r
    assert 60 < turn < 85


def test_jacobian_matches_finite_differences(hand):
    rng = np.random.default_rng(1)
    q = hand.q_mid + rng.uniform(-0.3, 0.3, 12)
    hand.update(q)
    J = [hand.jacobian(k) for k in range(N_FINGERS)]
    p0 = hand.fingertip_positions()
    h = 1e-6
    for i in range(12):
        dq = np.zeros(12)
        dq[i] = h
        hand.update(q + dq)
        dp = (hand.fingertip_positions() - p0) / h
        k = i // 3
        np.testing.assert_allclose(dp[k], J[k][:, i % 3], atol=1e-5)
        for other in set(range(N_FINGERS)) - {k}:
            np.testing.assert_allclose(dp[other], 0.0, atol=1e-9)


def test_surface_points_are_the_tactile_inference_from_each_fingertip_frame(hand):
    rng = np.random.default_rng(2)
    hand.update(hand.q_mid + rng.uniform(-0.3, 0.3, 12))
    p_TC = rng.normal(0.0, 0.01, (N_FINGERS, 3))
    p_TC[3] = 0.0  # no reading: the frame's +x stands in
    p_WC, n_W = hand.surface_points(p_TC)
    for k in range(N_FINGERS):
        expected_p, expected_n = contact_in_world(hand.X_WT(k), p_TC[k])
        np.testing.assert_allclose(p_WC[k], expected_p, atol=1e-15)
        np.testing.assert_allclose(n_W[k], expected_n, atol=1e-15)


def test_gravity_compensation_holds_a_free_hand(hand):
    """N(q) balances gravity: the hand's generalized accelerations vanish with τ = N(q)."""
    q = hand.q_mid
    hand.update(q)
    tau = hand.gravity_compensation()
    assert np.linalg.norm(tau) > 1e-3
    M = hand.plant.CalcMassMatrix(hand.context)
    Cv = hand.plant.CalcBiasTerm(hand.context)
    tau_g = hand.plant.CalcGravityGeneralizedForces(hand.context)
    np.testing.assert_allclose(np.linalg.solve(M, tau + tau_g - Cv), 0.0, atol=1e-9)
