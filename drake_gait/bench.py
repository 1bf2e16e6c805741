"""Micro-benchmarks of the controller's per-tick work (``python -m drake_gait.bench``).

The paper's claim is real time: the whole dual-stage controller in under a millisecond per
2 ms control period (§6.3). These time its pieces in isolation, from a realistic gaiting state:
the hand at q = [81°, 0°, 65°] per finger, grasping a cylinder about the world z axis (3 cm in
radius for the hand this posture was chosen with), each fingertip's tactile contact on the line
from its sphere centre to that axis, finger 0 gaiting. The contact locations are derived from
the hand's own kinematics, so the state stays consistent if the hand's geometry changes.
"""

import time

import numpy as np

from drake_gait import quality
from drake_gait.gait_lp import GaitLp
from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS, HandModel, finger_slice
from drake_gait.scenario import ControllerConfig
from drake_gait.systems.gait_planner import FingerGaitPlanner
from drake_gait.systems.quality_analyzer import contact_points

BENCH_POSTURE = np.tile(np.radians([81.0, 0.0, 65.0]), N_FINGERS)
"""q (12,) of every benchmark: the fingertips around a cylinder about the world z axis."""


def tactile_toward_axis(hand: HandModel, q: np.ndarray) -> np.ndarray:
    """p_TC (12,) with each fingertip's contact where the line from its sphere centre to the
    world z axis (the cylinder's axis) leaves the sphere, as the tactile sensors would read."""
    hand.update(q)
    p_TC = []
    for k in range(N_FINGERS):
        X_WT = hand.X_WT(k)
        p_WT = X_WT.translation()
        to_axis_W = np.array([-p_WT[0], -p_WT[1], 0.0])
        u_T = X_WT.rotation().inverse() @ (to_axis_W / np.linalg.norm(to_axis_W))
        p_TC.append(FINGERTIP_RADIUS * u_T)
    return np.concatenate(p_TC)


def _stats(seconds) -> dict:
    ms = 1e3 * np.asarray(seconds)
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "n": len(ms)}


def micro_benchmarks(n: int = 2000) -> dict:
    """Times one FingerGaitPlanner tick and one GaitLp.solve, ``n`` times each.

    Returns ``{"planner_tick": {...}, "lp_solve": {...}}``, each {median, p99} in ms and n.

    A planner tick is one evaluation of its ``tau`` output (FK, Jacobian, eq. (7), LP (8),
    eq. (9), N(q)) after the hand state changed by a hair, so the cache always misses. The LP
    is solved with the coefficients of that state, qdot_prev moved by a hair each time.
    """
    config = ControllerConfig()
    hand = HandModel()
    planner = FingerGaitPlanner(hand, config)
    context = planner.CreateDefaultContext()
    q = BENCH_POSTURE
    p_TC = tactile_toward_axis(hand, q)
    planner.GetInputPort("in_contact").FixValue(context, np.ones(N_FINGERS))
    planner.GetInputPort("normal_force").FixValue(context, [0.4, 1.5, 1.5, 1.5])
    planner.GetInputPort("p_TC").FixValue(context, p_TC)
    planner.GetInputPort("breaking_finger").FixValue(context, [0.0])
    hand_state = planner.GetInputPort("hand_state").FixValue(
        context, np.concatenate([q, np.zeros(N_FINGERS * 3)])
    )
    tau = planner.GetOutputPort("tau")
    # Mid-gait: a few ticks of memory, so (8d)'s box is away from zero.
    for _ in range(10):
        context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))

    rng = np.random.default_rng(0)
    x = np.concatenate([q, np.zeros(N_FINGERS * 3)])
    planner_s = []
    for _ in range(n):
        x[: len(q)] = q + rng.normal(0.0, 1e-5, len(q))
        x[len(q) :] = rng.normal(0.0, 1e-3, len(q))
        hand_state.GetMutableData().set_value(x)
        start = time.perf_counter()
        tau.Eval(context)
        planner_s.append(time.perf_counter() - start)

    # The same LP the planner solved, from its own coefficients.
    hand.update(q)
    p_W, n_W = contact_points(hand, p_TC, np.ones(N_FINGERS))
    s = finger_slice(0)
    J = hand.jacobian(0, p_TC[:3])
    g = quality.quality_rate_gradient(
        p_W[1:],
        p_W[0],
        J,
        q[s],
        hand.q_min[s],
        hand.q_max[s],
        quality.default_q_thres(hand.q_min[s], hand.q_max[s]),
        config.w1,
        config.w2,
    )
    a = J.T @ n_W[0]
    qdot_prev = planner.memory(context)["qdot_prev"]
    lp = GaitLp()
    lp_s = []
    for _ in range(n):
        prev = qdot_prev + rng.normal(0.0, 1e-6, 3)
        start = time.perf_counter()
        lp.solve(g, a, prev, -config.qdot_max, config.qdot_max, config.sigma)
        lp_s.append(time.perf_counter() - start)

    return {"planner_tick": _stats(planner_s), "lp_solve": _stats(lp_s)}


def main() -> None:
    results = micro_benchmarks()
    print(f"{'benchmark':<16}{'median ms':>11}{'p99 ms':>10}{'n':>7}")
    for name, r in results.items():
        print(f"{name:<16}{r['median']:>11.4f}{r['p99']:>10.4f}{r['n']:>7d}")


if __name__ == "__main__":
    main()
