"""The measured grasp quality: Q recomputed from a log's state, and each gait's net ΔQ."""

import json

import numpy as np
import pytest

from drake_gait.bench import BENCH_POSTURE
from drake_gait.metrics import (
    compute_metrics,
    json_safe,
    measured_quality,
    quality_gains,
)
from drake_gait.scenario import ControllerConfig, QualityConfig
from drake_gait.systems.quality_analyzer import GAIT, GraspQualityAnalyzer

PERIOD = ControllerConfig().period


def _fix(dut, context, q, normal_force, p_TC):
    """The analyzer's inputs as the tactile array and the encoders would give them."""
    values = {"hand_state": np.concatenate([q, np.zeros(12)]),
              "in_contact": (normal_force > 0.05).astype(float), "normal_force": normal_force,
              "p_TC": p_TC, "quality_rate": [np.nan]}
    for name, value in values.items():
        dut.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))


def _tick(dut, context, period):
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    context.SetTime(context.get_time() + period)


def _one_sample(q, p_TC, normal_force, breaking_finger):
    return {"q": q[None], "p_TC": p_TC[None], "normal_force": normal_force[None],
            "breaking_finger": np.array([breaking_finger])}


def test_measured_quality_is_the_analyzers_on_the_same_state(hand, p_TC):
    """The GraspQualityAnalyzer, fed a four-finger hold, then gaiting with its free fingertip
    off the object, computes [Q_h, Q_o, Q]; measured_quality of a log of the same joint angles,
    tactile readings and breaking finger gives the same. A sample with a NaN gives NaN."""
    config = QualityConfig(threshold=1.0)  # any Q starts a gait
    dut = GraspQualityAnalyzer(hand, config, PERIOD, True)
    context = dut.CreateDefaultContext()
    force = np.full(4, 1.5)
    _fix(dut, context, BENCH_POSTURE, force, p_TC)
    _tick(dut, context, PERIOD)
    held = dut.GetOutputPort("quality").Eval(context).copy()
    assert np.isfinite(held).all()
    np.testing.assert_allclose(
        measured_quality(_one_sample(BENCH_POSTURE, p_TC, force, -1), hand, config)[0], held,
        rtol=1e-12, atol=1e-15)

    while dut.GetOutputPort("mode").Eval(context)[0] != GAIT:
        _tick(dut, context, PERIOD)
    k = int(dut.GetOutputPort("breaking_finger").Eval(context)[0])
    force[k] = 0.0  # lifted off: its sphere's centre stands in for its contact point
    _fix(dut, context, BENCH_POSTURE, force, p_TC)
    _tick(dut, context, PERIOD)
    gaiting = dut.GetOutputPort("quality").Eval(context).copy()
    assert not np.allclose(gaiting, held)
    np.testing.assert_allclose(
        measured_quality(_one_sample(BENCH_POSTURE, p_TC, force, k), hand, config)[0], gaiting,
        rtol=1e-12, atol=1e-15)

    p_TC = p_TC.copy()
    p_TC[0] = np.nan
    assert np.isnan(measured_quality(_one_sample(BENCH_POSTURE, p_TC, force, k), hand,
                                     config)).all()


def test_each_finished_gaits_net_quality_change_is_reported():
    """Finger 2 gaits over samples 1-3 (Q 1.0 before it → 1.5), finger 0 over 6-7 (2.0 → 1.8),
    finger 1 over 9-10 with a NaN at its end, finger 3 from 12 to the log's end (not finished):
    three gaits, one rose of the two measured, median ΔQ 0.15; metrics.json keeps each gait's
    ΔQ. Each is measured from the sample before the gait's first (the first's Q, 9.0, is what a
    fingertip whose force just fell below the threshold gives)."""
    b = np.array([-1, 2, 2, 2, -1, 0, 0, 0, -1, 1, 1, -1, 3, 3])
    Q = np.array([1.0, 9.0, 0.2, 1.5, 2.0, 9.0, 0.0, 1.8, 1.0, 9.0, np.nan, 9.0, 1.0, 5.0])
    np.testing.assert_allclose(quality_gains(Q, b), [0.5, -0.2, np.nan])
    n = len(b)
    pose = np.tile([0.0, 0.0, 0.011, 1.0, 0.0, 0.0, 0.0], (n, 1))
    log = {"t": 0.1 * np.arange(n), "object_pose": pose, "object_pose_desired": pose.copy(),
           "normal_force": np.ones((n, 4)), "breaking_finger": b,
           "quality_rate": np.full(n, 1e-3), "quality_measured": np.c_[Q, Q, Q]}
    m = compute_metrics(log, 0.0, lambda poses: poses[:, 2], 1.0, None, 0)
    gain = json.loads(json.dumps(json_safe(m["measured_quality_gain"]), allow_nan=False))
    assert gain == {"gaits": 3, "rose": 1, "fraction_rose": 0.5,
                    "median_delta": pytest.approx(0.15), "deltas": [pytest.approx(0.5),
                                                                    pytest.approx(-0.2), None]}
    assert m["gait_quality_rate_positive"] == 1.0  # the LP's planned Q̇, beside it, unchanged


def test_the_sample_before_a_gait_is_measured_with_the_finger_about_to_break(hand, p_TC):
    config = QualityConfig()
    force = np.full(4, 1.5)
    q = BENCH_POSTURE.copy()
    q[3 * 1 + 1] += 0.3  # finger 1 swung aside: the four contacts are no longer alike
    sample = _one_sample(q, p_TC, force, -1)
    held = measured_quality(sample, hand, config)[0]
    k = 3
    as_k = measured_quality(_one_sample(q, p_TC, force, k), hand, config)[0]
    assert not np.allclose(held, as_k)  # §3's choice is another finger here
    two = {name: np.concatenate([value, value]) for name, value in sample.items()}
    two["breaking_finger"] = np.array([-1, k])
    np.testing.assert_allclose(measured_quality(two, hand, config), [as_k, as_k])


def test_goals_are_reached_in_turn_when_held_for_the_dwell():
    from drake_gait.metrics import goal_metrics

    t = np.arange(0.0, 20.0, 0.01)
    # Yaw: to 1 rad by 4 s, held to 8 s; to -0.5 rad by 12 s but only briefly within 0.05 of
    # it (an overshoot), then held from 15 s.
    yaw = np.interp(t, [0, 4, 8, 12, 12.3, 12.6, 15, 20], [0, 1, 1, -0.5, -0.6, -0.6, -0.5, -0.5])
    pose = np.zeros((len(t), 7))
    pose[:, 3], pose[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    m = goal_metrics(t, pose, [1.0, -0.5, 2.0], tolerance=0.05, dwell=1.0)
    assert m["goals_reached"] == 2 and m["goals_total"] == 3
    # 1 rad: within 0.05 from 3.8 s, held 1 s at 4.8 s; -0.5 rad: from 13.8 s, at 14.8 s.
    np.testing.assert_allclose(m["goal_times_s"], [4.8, 14.8], atol=0.011)
    assert m["goals_per_minute"] == pytest.approx(60 * 2 / m["goal_times_s"][-1])
    assert m["median_goal_time_s"] == pytest.approx(np.median([4.8, 14.8 - 4.8]), abs=0.02)
    # The first goal counts before the second is sought: in reverse order, -0.5 comes first.
    assert goal_metrics(t, pose, [-0.5, 1.0], 0.05, 1.0)["goals_reached"] == 1
