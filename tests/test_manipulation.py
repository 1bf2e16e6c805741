"""ManipulationController on a known grasp: four fingertips on a cylinder of radius 3 cm."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.systems.analysis import Simulator

from drake_gait.force_qp import grasp_map
from drake_gait.hand import FINGERTIP_RADIUS, HandModel, finger_slice
from drake_gait.scenario import ControllerConfig
from drake_gait.systems.manipulation import ManipulationController

MASS = 0.5
G = 9.81
Q_GRASP = np.tile(np.radians([81.0, 0.0, 65.0]), 4)
CONFIG = ControllerConfig()


@pytest.fixture(scope="module")
def hand():
    return HandModel()


@pytest.fixture(scope="module")
def p_TC(hand):
    """Each fingertip's contact location: from the sphere's centre towards the cylinder's axis."""
    hand.update(Q_GRASP)
    rows = []
    for k in range(4):
        X_WT = hand.X_WT(k)
        p_WT = X_WT.translation()
        towards_axis_W = -np.array([p_WT[0], p_WT[1], 0.0]) / np.linalg.norm(p_WT[:2])
        rows.append(FINGERTIP_RADIUS * (X_WT.rotation().inverse() @ towards_axis_W))
    return np.concatenate(rows)


def _controller(hand, config: ControllerConfig, mass: float) -> ManipulationController:
    return ManipulationController(hand, config.impedance, config.force_qp, mass, config.period,
                                  config.gait_law.normal_force)


def make(hand, p_TC, config=CONFIG, mass=MASS, breaking=-1.0, in_contact=(1, 1, 1, 1), X_WO=None):
    """The controller with every input fixed: object at rest at its desired pose (the origin)."""
    dut = _controller(hand, config, mass)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("hand_state").FixValue(context, np.r_[Q_GRASP, np.zeros(12)])
    dut.GetInputPort("in_contact").FixValue(context, np.array(in_contact, dtype=float))
    dut.GetInputPort("p_TC").FixValue(context, p_TC)
    dut.GetInputPort("breaking_finger").FixValue(context, [float(breaking)])
    dut.GetInputPort("X_WO").FixValue(context, RigidTransform() if X_WO is None else X_WO)
    dut.GetInputPort("X_WOd").FixValue(context, RigidTransform())
    dut.GetInputPort("V_WO").FixValue(context, np.zeros(6))
    dut.GetInputPort("V_WOd").FixValue(context, SpatialVelocity.Zero())
    dut.GetInputPort("A_WOd").FixValue(context, SpatialAcceleration.Zero())
    dut.GetInputPort("release").FixValue(context, [-1.0, 0.0])
    return dut, context


def outputs(dut, context):
    return {
        name: dut.GetOutputPort(name).Eval(context).copy()
        for name in ("tau", "F_des", "f", "qp_failures")
    }


def tick(dut, context):
    """One periodic update, as the simulator would run it at a control tick."""
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))


def contacts(p_TC):
    """p_WC and n_W from an independent HandModel at the grasp."""
    other = HandModel()
    other.update(Q_GRASP)
    return other, *(a.copy() for a in other.surface_points(p_TC))


def test_torque_is_jacobian_transpose_of_f_plus_gravity(hand, p_TC):
    dut, context = make(hand, p_TC)
    out = outputs(dut, context)
    f = out["f"].reshape(4, 3)
    assert np.all(np.linalg.norm(f, axis=1) > 0.5)  # every finger pushes
    other, _, _ = contacts(p_TC)
    N = other.gravity_compensation()
    expected = np.zeros(12)
    for k in range(4):
        J = other.jacobian(k, p_TC.reshape(4, 3)[k])
        expected[finger_slice(k)] = J.T @ f[k] + N[finger_slice(k)]
    np.testing.assert_allclose(out["tau"], expected, rtol=1e-10, atol=1e-12)
    assert np.abs(out["tau"] - N).max() > 1e-2  # the contact forces matter


def test_contact_damping_brakes_a_fingertip_sliding_on_the_object(hand, p_TC):
    """With the object turning about z and the hand at rest, each holding fingertip feels
    D (ω × (p_C − p_O)) on top of f*: τ − (J_hᵀ f* + N) is exactly that force through Jᵀ."""
    w = np.array([0.0, 0.0, 0.2])
    damped = dc.replace(CONFIG, force_qp=dc.replace(CONFIG.force_qp, contact_damping=40.0))
    out = {}
    for name, config in (("plain", CONFIG), ("damped", damped)):
        dut, context = make(hand, p_TC, config=config)
        dut.GetInputPort("V_WO").FixValue(context, np.r_[np.zeros(3), w])
        out[name] = outputs(dut, context)
    np.testing.assert_allclose(out["damped"]["f"], out["plain"]["f"], atol=1e-12)
    other, p_WC, _ = contacts(p_TC)
    f = out["plain"]["f"].reshape(4, 3)
    for k in range(4):
        J = other.jacobian(k, p_TC.reshape(4, 3)[k])
        s = finger_slice(k)
        extra = J.T @ (40.0 * np.cross(w, p_WC[k]))  # the object's origin is at W's
        np.testing.assert_allclose(out["damped"]["tau"][s] - out["plain"]["tau"][s], extra,
                                   rtol=1e-9, atol=1e-12)
        assert np.abs(extra).max() > 1e-3
        assert np.allclose(out["plain"]["tau"][s], J.T @ f[k] + other.gravity_compensation()[s])


def test_forces_balance_the_believed_weight_inside_the_cones(hand, p_TC):
    dut, context = make(hand, p_TC)
    out = outputs(dut, context)
    np.testing.assert_allclose(out["F_des"], [0, 0, MASS * G, 0, 0, 0], atol=1e-12)
    _, p_WC, n_W = contacts(p_TC)
    f = out["f"].reshape(4, 3)
    wrench = grasp_map(p_WC, np.zeros(3)) @ out["f"]
    # The paper's α3 = 1000 against α1 = α2 = 0.01 leaves a slack of ~1e-5 relative.
    np.testing.assert_allclose(wrench, out["F_des"], atol=1e-3 * MASS * G)
    normal = np.einsum("ij,ij->i", f, n_W)
    assert np.all(normal >= CONFIG.force_qp.min_normal_force - 1e-6)
    tangential = np.linalg.norm(f - normal[:, None] * n_W, axis=1)
    assert np.all(tangential <= CONFIG.force_qp.friction * normal + 1e-9)
    assert out["qp_failures"][0] == 0


def test_breaking_finger_gets_zero_torque_and_force(hand, p_TC):
    dut, context = make(hand, p_TC, breaking=2)
    out = outputs(dut, context)
    f = out["f"].reshape(4, 3)
    np.testing.assert_array_equal(out["tau"][finger_slice(2)], 0.0)
    np.testing.assert_array_equal(f[2], 0.0)
    # The other three still carry the weight and still get their torques.
    assert np.sum(f[:, 2]) == pytest.approx(MASS * G, rel=1e-3)
    for k in (0, 1, 3):
        assert np.abs(out["tau"][finger_slice(k)]).max() > 1e-2


def test_a_finger_under_release_is_capped_at_its_share_of_its_first_load(hand, p_TC):
    """During the analyzer's RELEASE of finger 2 its normal force may be at most the share
    times what it carried when the release began; the others carry the rest, and the finger
    keeps its holding torque J_2ᵀ f*_2 + N_2 (the planner takes it over only at the gait)."""
    dut, context = make(hand, p_TC)
    tick(dut, context)
    _, _, n_W = contacts(p_TC)
    load = outputs(dut, context)["f"].reshape(4, 3)[2] @ n_W[2]
    assert load > 1.0
    for share in (1.0, 0.5, 0.2):
        dut.GetInputPort("release").FixValue(context, [2.0, share])
        out = outputs(dut, context)
        f = out["f"].reshape(4, 3)
        assert f[2] @ n_W[2] <= share * load + 1e-6
        assert np.sum(f[:, 2]) == pytest.approx(MASS * G, rel=1e-3)
        tick(dut, context)
    assert f[2] @ n_W[2] < 0.5 * load  # the cap bound: the test tells it apart
    other, _, _ = contacts(p_TC)
    J = other.jacobian(2, p_TC.reshape(4, 3)[2])
    np.testing.assert_allclose(out["tau"][finger_slice(2)],
                               J.T @ f[2] + other.gravity_compensation()[finger_slice(2)],
                               rtol=1e-10, atol=1e-12)
    # Once the release is over the next one measures its load afresh.
    dut.GetInputPort("release").FixValue(context, [-1.0, 0.0])
    tick(dut, context)
    dut.GetInputPort("release").FixValue(context, [2.0, 1.0])
    assert outputs(dut, context)["f"].reshape(4, 3)[2] @ n_W[2] > 0.5 * load


def test_integral_grows_with_a_height_error_and_saturates(hand, p_TC):
    limit = 0.5  # N, small so that the clamp is reached in a few hundred ticks
    config = dc.replace(CONFIG, impedance=dc.replace(
        CONFIG.impedance, integral_limit=[3.0, 3.0, limit, 0.05, 0.05, 0.05]))
    e_z = -0.01  # the object sits 1 cm below where it should be
    dut, context = make(hand, p_TC, config=config, X_WO=RigidTransform([0.0, 0.0, e_z]))
    K, I, T = config.impedance.K[2], config.impedance.I[2], config.period  # noqa: E741 -- the paper's I^d
    simulator = Simulator(dut, context)
    previous = -np.inf
    for k in (0, 1, 2, 10, 100, 200, 300, 600):
        if k > 0:
            simulator.AdvanceTo(k * T)  # the updates at 0, T, ..., (k - 1) T have run
        F_z = dut.GetOutputPort("F_des").Eval(context)[2]
        # This tick's ∫e includes its own e T: (k + 1) e T before the clamp.
        integral_wrench = min(-I * (k + 1) * e_z * T, limit)
        assert F_z == pytest.approx(MASS * G - K * e_z + integral_wrench, rel=1e-9)
        assert F_z >= previous
        previous = F_z
    # 0.5 N / (50 · 0.01 m · 0.002 s) = 500 ticks: saturated at 600, and it stays there.
    assert previous == pytest.approx(MASS * G - K * e_z + limit, rel=1e-12)
    simulator.AdvanceTo(700 * T)
    assert dut.GetOutputPort("F_des").Eval(context)[2] == pytest.approx(previous, rel=1e-12)


def test_evaluating_twice_does_not_integrate_twice(hand, p_TC):
    dut, context = make(hand, p_TC, X_WO=RigidTransform([0.0, 0.0, -0.01]))
    first = outputs(dut, context)
    context.SetTime(0.5)  # outputs depend on inputs and state, not on how often they are read
    np.testing.assert_array_equal(outputs(dut, context)["F_des"], first["F_des"])
    tick(dut, context)
    second = dut.GetOutputPort("F_des").Eval(context)
    I_z = CONFIG.impedance.I[2]
    assert second[2] - first["F_des"][2] == pytest.approx(-I_z * -0.01 * CONFIG.period)


def test_an_object_lagging_its_turn_by_more_than_pi_is_still_turned_forward(hand, p_TC):
    """The desired yaw runs ahead of an object that stalls; past a lag of π the log map sees a
    lead, and only the unwrapped yaw error keeps the torque forward (+z)."""
    dut, context = make(hand, p_TC)
    K_z = CONFIG.impedance.K[5]
    for yaw_d in np.arange(0.25, 4.0, 0.25):  # the object stays at yaw 0
        dut.GetInputPort("X_WOd").FixValue(context, RigidTransform(RotationMatrix.MakeZRotation(
            yaw_d), [0.0, 0.0, 0.0]))
        tau_z = dut.GetOutputPort("F_des").Eval(context)[5]
        assert tau_z >= K_z * CONFIG.impedance.error_limit[5] - 1e-9, yaw_d
        tick(dut, context)
    fresh, fresh_context = make(hand, p_TC)
    fresh.GetInputPort("X_WOd").FixValue(fresh_context, RigidTransform(
        RotationMatrix.MakeZRotation(3.75), [0.0, 0.0, 0.0]))
    assert fresh.GetOutputPort("F_des").Eval(fresh_context)[5] < 0  # nearest: a lead of 2.53


@pytest.mark.parametrize("mass", [0.3, 0.6])
def test_believed_mass_scales_the_gravity_feedforward(hand, p_TC, mass):
    dut, context = make(hand, p_TC, mass=mass)
    out = outputs(dut, context)
    np.testing.assert_allclose(out["F_des"], [0, 0, mass * G, 0, 0, 0], atol=1e-12)
    f = out["f"].reshape(4, 3)
    assert np.sum(f[:, 2]) == pytest.approx(mass * G, rel=1e-4)
    # The joint torques are the believed weight's share, not the true mass's.
    reference, ref_context = make(hand, p_TC, mass=MASS)
    f_ref = reference.GetOutputPort("f").Eval(ref_context).reshape(4, 3)
    np.testing.assert_allclose(f[:, 2], f_ref[:, 2] * mass / MASS, rtol=1e-4)


def test_non_finite_object_pose_keeps_previous_forces_and_counts_a_fault(hand, p_TC):
    dut, context = make(hand, p_TC)
    good = outputs(dut, context)
    tick(dut, context)
    dut.GetInputPort("X_WO").FixValue(context, RigidTransform([np.nan, 0.0, 0.0]))
    bad = outputs(dut, context)
    np.testing.assert_array_equal(bad["f"], good["f"])
    np.testing.assert_allclose(bad["tau"], good["tau"], atol=1e-12)
    np.testing.assert_array_equal(bad["F_des"], good["F_des"])
    assert np.all(np.isfinite(bad["tau"]))
    assert bad["qp_failures"][0] == 0  # counted by the update, from the state
    tick(dut, context)
    tick(dut, context)
    assert dut.GetOutputPort("qp_failures").Eval(context)[0] == 2
    # The fault did not poison the memory: good inputs give the answer of a controller that
    # never saw the fault (the same f_prev, so the same QP).
    dut.GetInputPort("X_WO").FixValue(context, RigidTransform())
    again = outputs(dut, context)
    reference, ref_context = make(hand, p_TC)
    tick(reference, ref_context)
    expected = outputs(reference, ref_context)
    for name in ("f", "tau", "F_des"):
        np.testing.assert_allclose(again[name], expected[name], atol=1e-9)
    tick(dut, context)
    assert dut.GetOutputPort("qp_failures").Eval(context)[0] == 2


def test_non_finite_encoders_hold_the_previous_torque(hand, p_TC):
    dut, context = make(hand, p_TC)
    good = outputs(dut, context)
    tick(dut, context)
    q = Q_GRASP.copy()
    q[4] = np.nan
    dut.GetInputPort("hand_state").FixValue(context, np.r_[q, np.zeros(12)])
    bad = outputs(dut, context)
    np.testing.assert_array_equal(bad["tau"], good["tau"])
    np.testing.assert_array_equal(bad["f"], good["f"])
    tick(dut, context)
    assert dut.GetOutputPort("qp_failures").Eval(context)[0] == 1


def test_holding_finger_out_of_contact_closes_towards_the_object(hand, p_TC):
    push = CONFIG.gait_law.normal_force
    other, p_WC, n_W = contacts(p_TC)
    N = other.gravity_compensation()
    s = finger_slice(1)

    def expected_tau(n):
        p_TQ = FINGERTIP_RADIUS * (other.X_WT(1).rotation().inverse() @ n)
        return other.jacobian(1, p_TQ).T @ (push * n) + N[s]

    # Never touched: towards the tracked object origin (the origin, from the fingertip centre).
    dut, context = make(hand, p_TC, in_contact=(1, 0, 1, 1))
    out = outputs(dut, context)
    np.testing.assert_array_equal(out["f"].reshape(4, 3)[1], 0.0)
    towards_origin = -other.X_WT(1).translation() / np.linalg.norm(other.X_WT(1).translation())
    np.testing.assert_allclose(out["tau"][s], expected_tau(towards_origin), atol=1e-12)

    # Touched once, then lost: along the last inward normal it sensed, even if the object's
    # tracked origin has moved since.
    dut, context = make(hand, p_TC)
    tick(dut, context)
    dut.GetInputPort("in_contact").FixValue(context, np.array([1.0, 0.0, 1.0, 1.0]))
    dut.GetInputPort("X_WO").FixValue(context, RigidTransform([0.0, 0.0, 0.02]))
    dut.GetInputPort("X_WOd").FixValue(context, RigidTransform([0.0, 0.0, 0.02]))
    out = outputs(dut, context)
    np.testing.assert_allclose(out["tau"][s], expected_tau(n_W[1]), atol=1e-12)
    assert np.linalg.norm(out["tau"][s] - expected_tau(towards_origin)) > 1e-6


def test_rejects_a_bad_mass(hand):
    with pytest.raises(ValueError):
        _controller(hand, CONFIG, 0.0)
