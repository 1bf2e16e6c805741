"""FingerGaitPlanner with FixValue on every input, stepped through its periodic update."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from reference import contact_in_world

from drake_gait import quality
from drake_gait.bench import BENCH_POSTURE
from drake_gait.gait_lp import GaitLpSolution
from drake_gait.hand import finger_slice
from drake_gait.scenario import ControllerConfig
from drake_gait.systems.gait_planner import FingerGaitPlanner

TOL = 1e-9
F_ACT = 0.3  # the gaiting fingertip's normal force: below f_des = 0.5 N


def _make(hand, p_TC, breaking_finger=0, v=None, X_WO=None, quality_config=(), lp_config=(),
          law_config=()):
    """The planner and its context, finger ``breaking_finger`` gaiting on the cylinder; the
    ``*_config`` mappings change the scenario's ``controller.quality``, ``gait_lp`` and
    ``gait_law``.

    Without the clearance rows unless asked: BENCH_POSTURE's fingertips sit 2 cm apart (a thin
    cylinder), inside any clearance, and the rows would stop the finger these tests watch."""
    c = ControllerConfig()
    cfg = dc.replace(c, quality=dc.replace(c.quality, **dict(quality_config)),
                     gait_lp=dc.replace(c.gait_lp, **{"finger_clearance": 0.0, **dict(lp_config)}),
                     gait_law=dc.replace(c.gait_law, **dict(law_config)))
    dut = FingerGaitPlanner(hand, cfg.quality, cfg.gait_lp, cfg.gait_law, cfg.period)
    context = dut.CreateDefaultContext()
    v = np.zeros(12) if v is None else v
    f_n = np.full(4, 1.5)
    f_n[max(breaking_finger, 0)] = F_ACT
    _set(
        dut,
        context,
        hand_state=np.concatenate([BENCH_POSTURE, v]),
        in_contact=np.ones(4),
        normal_force=f_n,
        p_TC=p_TC,
        breaking_finger=breaking_finger,
    )
    dut.GetInputPort("V_WOd").FixValue(context, SpatialVelocity.Zero())
    dut.GetInputPort("X_WO").FixValue(context, RigidTransform() if X_WO is None else X_WO)
    return dut, context, cfg


def _set(dut, context, **inputs):
    for name, value in inputs.items():
        dut.GetInputPort(name).FixValue(context, np.atleast_1d(np.asarray(value, dtype=float)))


def _tick(dut, context, period):
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    context.SetTime(context.get_time() + period)


def _out(dut, context, name):
    value = dut.GetOutputPort(name).Eval(context).copy()
    return value[0] if len(value) == 1 else value


def _finger_terms(hand, q, p_TC, k, cfg, in_contact=True, n_W=None, omega=(0.0, 0.0, 0.0)):
    """J, n, g of finger k, computed here from the pure modules; ``omega`` the desired angular
    velocity of the object."""
    hand.update(q)
    s = finger_slice(k)
    p_W = []
    for j in range(4):
        p, n = contact_in_world(hand.X_WT(j), p_TC[3 * j : 3 * j + 3])
        p_W.append(p if (in_contact or j != k) else hand.X_WT(j).translation())
        if j == k and in_contact:
            n_W = n
    p_W = np.array(p_W)
    J = hand.jacobian(k, p_TC[3 * k : 3 * k + 3] if in_contact else np.zeros(3))
    p_aim = quality.turned_back(
        np.delete(p_W, k, axis=0), p_W.mean(axis=0), omega, cfg.quality.turn_lead_time,
        cfg.quality.turn_lead_limit)
    g = quality.quality_rate_gradient(
        p_aim,
        p_W[k],
        J,
        q[s],
        hand.q_min[s],
        hand.q_max[s],
        quality.default_q_thres(hand.q_min[s], hand.q_max[s]),
        cfg.quality.w1,
        cfg.quality.w2,
    )
    return J, n_W, g


def test_idle_gives_zero_torque_and_nan_rate(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC, breaking_finger=-1)
    np.testing.assert_array_equal(_out(dut, context, "tau"), np.zeros(12))
    np.testing.assert_array_equal(_out(dut, context, "qdot_des"), np.zeros(3))
    assert np.isnan(_out(dut, context, "quality_rate"))
    _tick(dut, context, cfg.period)
    assert dut.memory(context)["finger"] == -1 and _out(dut, context, "lp_failures") == 0


def test_torque_is_the_velocity_force_law_with_gravity(hand, p_TC):
    v = np.linspace(-0.02, 0.03, 12)
    dut, context, cfg = _make(hand, p_TC, breaking_finger=1, v=v)
    for _ in range(5):  # away from rest, so that K_v acts on a nonzero q̇_des
        _tick(dut, context, cfg.period)
    qdot_des = _out(dut, context, "qdot_des")
    tau = _out(dut, context, "tau")

    J, n, _ = _finger_terms(hand, BENCH_POSTURE, p_TC, 1, cfg)
    s = finger_slice(1)
    expected = (
        np.multiply(cfg.gait_law.Kv, qdot_des - v[s])
        + np.multiply(cfg.gait_law.Kf, J.T @ n) * (cfg.gait_law.normal_force - F_ACT)
        + hand.gravity_compensation()[s]
    )
    np.testing.assert_allclose(tau[s], expected, rtol=1e-12, atol=1e-15)
    assert not np.delete(tau, np.arange(12)[s]).any()
    assert np.abs(qdot_des).max() > cfg.gait_lp.sigma  # the ticks moved it


@pytest.mark.parametrize("f_act", [5.0, 0.0], ids=["squeezed", "unloaded"])
def test_force_term_is_the_whole_force_error(hand, p_TC, f_act):
    """A fingertip the object presses on yields with the whole force error, not clamped (a
    clamp at -f_des let the object drag it along); an unloaded one pushes with f_des."""
    dut, context, cfg = _make(hand, p_TC, breaking_finger=1)
    _set(dut, context, normal_force=[1.5, f_act, 1.5, 1.5])
    tau = _out(dut, context, "tau")
    J, n, _ = _finger_terms(hand, BENCH_POSTURE, p_TC, 1, cfg)
    s = finger_slice(1)
    error = cfg.gait_law.normal_force - f_act
    expected = (
        np.multiply(cfg.gait_law.Kv, _out(dut, context, "qdot_des"))  # the finger is at rest
        + np.multiply(cfg.gait_law.Kf, J.T @ n) * error
        + hand.gravity_compensation()[s]
    )
    np.testing.assert_allclose(tau[s], expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("sigma_brake", [0.0, ControllerConfig().gait_lp.sigma_brake],
                         ids=["paper", "brake"])
def test_qdot_des_respects_8b_to_8d_across_updates(hand, p_TC, sigma_brake):
    # A small (8b) bound, so that both the box and the rate limit bind within a few ticks.
    dut, context, cfg = _make(hand, p_TC, lp_config=dict(
        qdot_max=0.007, keep_grasp_plane=False, sigma_brake=sigma_brake))
    rng = np.random.default_rng(1)
    reached_bound = False
    for _ in range(12):
        q = BENCH_POSTURE + rng.normal(0.0, 1e-3, 12)
        _set(dut, context, hand_state=np.concatenate([q, np.zeros(12)]))
        qdot_prev = dut.memory(context)["qdot_prev"]
        qdot_des = _out(dut, context, "qdot_des")
        J, n, _ = _finger_terms(hand, q, p_TC, 0, cfg)
        a = J.T @ n
        assert np.abs(qdot_des).max() <= cfg.gait_lp.qdot_max + TOL  # (8b)
        assert abs(a @ qdot_des) <= TOL * np.linalg.norm(a)  # (8c)
        # (8d), from the previous command projected onto this tick's plane (8c).
        qdot_prev = qdot_prev - a * (a @ qdot_prev) / (a @ a)
        # A joint slowing towards rest (same sign, smaller) may step by sigma_brake.
        slowing = (qdot_des * qdot_prev >= 0.0) & (np.abs(qdot_des) < np.abs(qdot_prev))
        sigma = cfg.gait_lp.sigma
        bound = np.where(slowing, max(sigma, cfg.gait_lp.sigma_brake), sigma)
        assert (np.abs(qdot_des - qdot_prev) <= bound + TOL).all()
        reached_bound |= np.abs(qdot_des).max() >= cfg.gait_lp.qdot_max - TOL
        _tick(dut, context, cfg.period)
        np.testing.assert_array_equal(dut.memory(context)["qdot_prev"], qdot_des)
    assert reached_bound and _out(dut, context, "lp_failures") == 0


def test_quality_rate_is_g_dot_qdot_des_and_positive(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC)
    for _ in range(3):
        _tick(dut, context, cfg.period)
    _, _, g = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg)
    assert np.linalg.norm(g) > 0.0
    rate = _out(dut, context, "quality_rate")
    assert rate == pytest.approx(g @ _out(dut, context, "qdot_des"), rel=1e-12)
    assert rate > 0.0


def test_turn_lead_aims_between_where_the_partners_were(hand, p_TC):
    """With a desired turn, g is eq. (7)'s gradient at the holding contacts turned back by
    min(ω · turn_lead_time, turn_lead_limit) about the contacts' centroid (0.2 rad/s for 3.5 s
    is past the limit); without one, at the contacts themselves."""
    omega = np.array([0.0, 0.0, 0.2])
    dut, context, cfg = _make(hand, p_TC)
    dut.GetInputPort("V_WOd").FixValue(context, SpatialVelocity(w=omega, v=np.zeros(3)))
    for _ in range(3):
        _tick(dut, context, cfg.period)
    _, _, g = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg, omega=omega)
    _, _, g_paper = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg)
    assert cfg.quality.turn_lead_time > 0.0
    cosine = g @ g_paper / (np.linalg.norm(g) * np.linalg.norm(g_paper))
    assert cosine < 0.99  # a different direction: the test tells the two apart
    rate = _out(dut, context, "quality_rate")
    assert rate == pytest.approx(g @ _out(dut, context, "qdot_des"), rel=1e-12)

    dut, context, cfg = _make(hand, p_TC, quality_config=dict(turn_lead_time=0.0))
    dut.GetInputPort("V_WOd").FixValue(context, SpatialVelocity(w=omega, v=np.zeros(3)))
    for _ in range(3):
        _tick(dut, context, cfg.period)
    rate = _out(dut, context, "quality_rate")
    assert rate == pytest.approx(g_paper @ _out(dut, context, "qdot_des"), rel=1e-12)


def test_normal_force_term_pushes_into_the_object(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC, law_config=dict(Kf=[1.0, 1.0, 1.0]))
    tau_light = _out(dut, context, "tau")[0:3]  # f_act = 0.3 N < f_des
    _set(dut, context, normal_force=[cfg.gait_law.normal_force, 1.5, 1.5, 1.5])
    tau_balanced = _out(dut, context, "tau")[0:3]
    J, n, _ = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg)
    # The fingertip force that the torque difference produces: J^T F = Δτ.
    F = np.linalg.solve(J.T, tau_light - tau_balanced)
    np.testing.assert_allclose(F, (cfg.gait_law.normal_force - F_ACT) * n, atol=1e-12)
    assert F @ n > 0.0


def test_a_turned_normal_does_not_make_the_lp_infeasible(hand, p_TC):
    """With the stored q̇_prev far off this tick's plane (8c), the raw (8d) box would miss it."""
    dut, context, cfg = _make(hand, p_TC)
    J, n, _ = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg)
    a = J.T @ n
    qdot_prev = 1.5 * cfg.gait_lp.sigma * a / np.linalg.norm(a)  # a · q̇_prev >> σ |a|_1
    assert a @ qdot_prev > cfg.gait_lp.sigma * np.abs(a).sum()
    dut.set_memory(context, qdot_prev=qdot_prev, finger=0)
    qdot_des = _out(dut, context, "qdot_des")
    assert abs(a @ qdot_des) <= TOL * np.linalg.norm(a)
    projected = qdot_prev - a * (a @ qdot_prev) / (a @ a)
    assert np.abs(qdot_des - projected).max() <= cfg.gait_lp.sigma + TOL
    _tick(dut, context, cfg.period)
    assert _out(dut, context, "lp_failures") == 0


def test_failed_lp_counts_a_failure_and_ramps_towards_zero(hand, p_TC, monkeypatch):
    dut, context, cfg = _make(hand, p_TC, lp_config=dict(keep_grasp_plane=False))
    qdot_prev = cfg.gait_lp.sigma * np.array([4.0, 1.0, 3.5])  # two ticks from rest or more
    dut.set_memory(context, qdot_prev=qdot_prev, finger=0)
    # Fault injection: the solver fails on every tick.
    monkeypatch.setattr(dut._lp, "solve", lambda g, a, prev, *args: GaitLpSolution(
        False, prev.copy(), float(g @ prev)))
    J, n, _ = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg)
    a = J.T @ n
    previous = qdot_prev
    for failures in (1, 2):
        qdot_des = _out(dut, context, "qdot_des")
        # Each component of the (projected) previous command steps towards zero by σ.
        projected = previous - a * (a @ previous) / (a @ a)
        np.testing.assert_allclose(
            qdot_des, projected - np.clip(projected, -cfg.gait_lp.sigma, cfg.gait_lp.sigma),
            atol=1e-12)
        assert np.abs(qdot_des).max() < np.abs(projected).max()
        _tick(dut, context, cfg.period)
        assert _out(dut, context, "lp_failures") == failures
        previous = dut.memory(context)["qdot_prev"]
        np.testing.assert_allclose(previous, qdot_des, atol=1e-12)


def test_out_of_contact_slows_down_and_pushes_towards_the_holding_fingers(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC)
    _tick(dut, context, cfg.period)
    qdot_prev = np.array([0.004, -0.001, 0.003])
    dut.set_memory(context, qdot_prev=qdot_prev)
    _set(dut, context, in_contact=[0, 1, 1, 1], normal_force=[0.0, 1.5, 1.5, 1.5])
    qdot_des = _out(dut, context, "qdot_des")
    hand.update(BENCH_POSTURE)
    p_W = np.array([contact_in_world(hand.X_WT(j), p_TC[3 * j : 3 * j + 3])[0]
                    for j in range(1, 4)])
    toward = p_W.mean(axis=0) - hand.X_WT(0).translation()
    n = toward / np.linalg.norm(toward)
    J = hand.jacobian(0)  # at the sphere's centre: no contact location
    a = J.T @ n
    rows = np.vstack([a, J.T @ np.cross(p_W[1] - p_W[0], p_W[2] - p_W[0])])
    basis = np.linalg.qr(rows.T)[0].T  # (8c) and the grasp plane, as the planner projects
    projected = qdot_prev - basis.T @ (basis @ qdot_prev)
    sigma = cfg.gait_lp.sigma
    np.testing.assert_allclose(qdot_des, projected - np.clip(projected, -sigma, sigma),
                               atol=1e-15)
    expected = (np.asarray(cfg.gait_law.Kv) * qdot_des  # the finger is at rest
                + np.asarray(cfg.gait_law.Kf) * a * cfg.gait_law.normal_force
                + hand.gravity_compensation()[0:3])
    np.testing.assert_allclose(_out(dut, context, "tau")[0:3], expected, atol=1e-12)
    assert _out(dut, context, "lp_failures") == 0


def test_changing_breaking_finger_resets_qdot_prev(hand, p_TC):
    dut, context, cfg = _make(hand, p_TC)
    for _ in range(10):
        _tick(dut, context, cfg.period)
    qdot_prev = dut.memory(context)["qdot_prev"]
    assert np.abs(qdot_prev).max() > 5 * cfg.gait_lp.sigma  # the premise: far from rest
    _set(dut, context, breaking_finger=2)
    qdot_des = _out(dut, context, "qdot_des")
    # One (8d) step from zero, not from prev.
    assert np.abs(qdot_des).max() <= cfg.gait_lp.sigma + TOL
    _tick(dut, context, cfg.period)
    assert dut.memory(context)["finger"] == 2
    np.testing.assert_array_equal(dut.memory(context)["qdot_prev"], qdot_des)


def test_grasp_plane_keeps_the_fingertip_parallel_to_the_objects_xy_plane(hand, p_TC):
    """The LP's grasp-plane row: the fingertip moves square to the tracked object's z axis
    (tilted here, so that neither the world's z nor the holding contacts' plane would do)."""
    X_WO = RigidTransform(RollPitchYaw(0.1, -0.05, 0.3), [0.0, 0.0, 0.01])
    dut, context, cfg = _make(hand, p_TC, X_WO=X_WO)
    assert cfg.gait_lp.keep_grasp_plane
    for _ in range(20):
        _tick(dut, context, cfg.period)
    qdot_des = _out(dut, context, "qdot_des")
    assert np.abs(qdot_des).max() > 0.01  # it moves
    J, n, _ = _finger_terms(hand, BENCH_POSTURE, p_TC, 0, cfg)
    v = J @ qdot_des
    assert abs(n @ v) <= 1e-9 * np.linalg.norm(v)  # (8c)
    assert abs(X_WO.rotation().matrix()[:, 2] @ v) <= 1e-9 * np.linalg.norm(v)


def _opened(hand, opened):
    """q with the J1 of each finger in ``opened`` opened by 0.15 rad (its fingertip drops),
    its p_TC, finger 0's fingertip Jacobian and the four contact points in W."""
    from drake_gait.bench import tactile_toward_axis

    q = BENCH_POSTURE.copy()
    q[[3 * k for k in opened]] -= 0.15
    p_TC = tactile_toward_axis(hand, q)
    hand.update(q)
    p_W, _ = hand.contact_points(p_TC, np.ones(4))
    return q, p_TC, hand.jacobian(0, p_TC[:3]), p_W


def _spring_torque(hand, p_TC, inputs, ticks=0):
    """The grasp-plane spring's torque on finger 0 (tau at stiffness 150 less tau at 0),
    after ``ticks`` ticks at BENCH_POSTURE and then the ``inputs`` fixed."""
    tau = []
    for k in (150.0, 0.0):
        dut, context, cfg = _make(hand, p_TC, law_config=dict(grasp_plane_stiffness=k))
        for _ in range(ticks):
            _tick(dut, context, cfg.period)
        for name, value in inputs.items():
            dut.GetInputPort(name).FixValue(context, value)
        tau.append(_out(dut, context, "tau"))
    spring = tau[0] - tau[1]
    assert not spring[3:].any()
    return spring[:3]


def test_grasp_plane_spring_pulls_the_fingertip_back_to_the_grasps_height(hand):
    """Finger 0 below the other three contacts: the extension of (9) adds −k d Jᵀ z_O, d the
    fingertip's height above the grasp plane (the three holding contacts' centroid height, at a
    gait's first tick), a fingertip force back towards it."""
    q, p_TC, J, p_W = _opened(hand, [0])
    d = p_W[0, 2] - p_W[1:, 2].mean()
    assert d < -0.003  # the premise: several millimetres below
    spring = _spring_torque(hand, p_TC, {"hand_state": np.concatenate([q, np.zeros(12)])})
    np.testing.assert_allclose(spring, -150.0 * d * J.T[:, 2], rtol=1e-9, atol=1e-15)
    force = np.linalg.solve(J.T, spring)  # the fingertip force the torque makes
    assert force[2] > 0.0  # up, towards the plane


def test_grasp_plane_is_kept_in_the_objects_frame_from_the_first_gait_tick(hand, p_TC):
    """The plane's height is set at the gait's first tick and then moves with the tracked
    object only: a holding contact that moves later does not move it (when the plane ran
    through the holding contacts, it rose gait by gait and the grasp climbed the object)."""
    hand.update(BENCH_POSTURE)
    h_first = hand.contact_points(p_TC, np.ones(4))[0][1:, 2].mean()
    q, p_TC_now, J, p_W = _opened(hand, [0, 1])  # finger 1 holds, lower than at the tick
    assert p_W[1:, 2].mean() - h_first < -1e-3  # the premise
    lift = 0.004  # and the object is 4 mm higher
    spring = _spring_torque(hand, p_TC, {
        "hand_state": np.concatenate([q, np.zeros(12)]), "p_TC": p_TC_now,
        "X_WO": RigidTransform([0.0, 0.0, lift])}, ticks=1)
    d = p_W[0, 2] - (h_first + lift)
    np.testing.assert_allclose(spring, -150.0 * d * J.T[:, 2], rtol=1e-9, atol=1e-15)


def test_finger_clearance_keeps_the_fingertip_from_closing_on_the_others(hand, p_TC):
    # A clearance wider than the grasp's fingertip spacing (~5.7 cm between neighbours) makes
    # every other fingertip "too close": the fingertip may then not approach any of them.
    closing = {}
    for clearance in (0.0, 0.08):
        dut, context, cfg = _make(hand, p_TC, lp_config=dict(finger_clearance=clearance))
        for _ in range(20):
            _tick(dut, context, cfg.period)
        hand.update(BENCH_POSTURE)
        p_WT = hand.fingertip_frames()[0]
        v_tip = hand.jacobian(0) @ _out(dut, context, "qdot_des")
        approach = [-(p_WT[0] - p_WT[j]) @ v_tip / np.linalg.norm(p_WT[0] - p_WT[j])
                    for j in (1, 2, 3)]
        closing[clearance] = max(approach)
        assert _out(dut, context, "lp_failures") == 0
    assert closing[0.08] <= 1e-9
    assert closing[0.0] > 1e-4  # without the rows the relocation closes on a neighbour


@pytest.mark.parametrize("braking", [0.05, 0.6])
def test_the_clearance_rows_let_a_fingertip_close_only_as_fast_as_it_can_still_brake(
        hand, p_TC, braking):
    # Each row bounds the closing speed on fingertip j by sqrt(2 b (d - d_min)) (j at rest here),
    # d_min = 2 fingertip radii + the clearance, 2.5 cm: the fingertips sit 3.3 and 4.7 cm away.
    dut, _, _ = _make(hand, p_TC, lp_config=dict(finger_clearance=0.005,
                                                 clearance_braking=braking))
    hand.update(BENCH_POSTURE)
    C, c = dut._clearance(0, np.zeros(12))
    p_WT = hand.fingertip_frames()[0]
    offset = p_WT[0] - p_WT[[1, 2, 3]]
    d = np.linalg.norm(offset, axis=1)
    assert (d > 0.025).all()
    np.testing.assert_allclose(c, -np.sqrt(2.0 * braking * (d - 0.025)), rtol=1e-12)
    np.testing.assert_allclose(C, (offset / d[:, None]) @ hand.jacobian_at_tips()[0],
                               rtol=1e-12, atol=1e-15)
