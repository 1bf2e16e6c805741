"""Benchmarks of the real-time claim (``drake-gait bench``; ``python -m drake_gait.bench``).

The paper's claim is real time: the whole dual-stage controller well inside its 2 ms control
period (§6.3). Two kinds of measurement:

- **Micro-benchmarks** time the controller's pieces in isolation, from a realistic gaiting state:
  the hand at q = [81°, 0°, 65°] per finger, grasping a cylinder about the world z axis (3 cm in
  radius for the hand this posture was chosen with), each fingertip's tactile contact on the
  line from its sphere centre to that axis, finger 0 gaiting. The contact locations are derived
  from the hand's own kinematics, so the state stays consistent if the hand's geometry changes.
- **Closed loop**: the cylinder scenario simulated with the paper's controller, and in the same
  process and scene the plant alone (``build_hold_diagram``: the hand held by
  Drake's implicit joint PD, no Python in the loop), advanced in alternating chunks so that both
  see the same machine load. The ratio of their real-time factors is the controller's overhead.
  The controller's own tick (analyzer, LP, QP, impedance, desired motion and mux, for one
  control period) is timed in-process by the run's TickTimer, and apart from it the simulated
  sensors (tactile array, tracker) that the tick pulls. A third run, the plant alone on the
  scene the real-time targets were set on (REFERENCE_SCENE), gauges the machine: the targets
  are reported scaled to it.
"""

import argparse
import copy
import json
import sys
import time

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.systems.analysis import Simulator

from drake_gait import SCENARIOS_DIR, quality
from drake_gait.diagram import build_diagram, build_hold_diagram
from drake_gait.force_qp import ContactForceQp
from drake_gait.gait_lp import GaitLp
from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS, HandModel, finger_slice
from drake_gait.scenario import ControllerConfig, Scenario, load_scenario
from drake_gait.sim.tactile import CONTACT_THRESHOLD
from drake_gait.systems.gait_planner import FingerGaitPlanner
from drake_gait.systems.manipulation import ManipulationController
from drake_gait.systems.quality_analyzer import GraspQualityAnalyzer

BENCH_POSTURE = np.tile(np.radians([81.0, 0.0, 65.0]), N_FINGERS)
"""q (12,) of every micro-benchmark: the fingertips around a cylinder about the world z axis."""
CYLINDER = SCENARIOS_DIR / "cylinder.yaml"
DEFAULT_DURATION = 10.0
"""Simulated seconds of the closed-loop benchmark."""
CHUNK = 0.5
"""Simulated seconds each simulator advances before the next takes its turn."""
REFERENCE_SCENE = {"time_step": 0.001, "fingertip_resolution": 0.01}
"""The scene the real-time targets were set on: a 1 ms plant step and 10 mm fingertip meshes.
Its plant alone gauges the machine, whatever the scene's own step and mesh."""
REFERENCE_PLANT_FACTOR = 1.77
"""The plant alone on REFERENCE_SCENE ran at 1.77× real time where the targets were set."""
TARGETS = {"controller_tick_median_ms": 0.30, "controller_tick_p99_ms": 1.0,
           "demo_wall_s": 60.0}
"""The real-time targets' times on that machine: elsewhere they scale by
REFERENCE_PLANT_FACTOR ÷ the reference plant's factor measured in the same run."""
RATIO_TARGET = 0.7
"""The closed loop's real-time factor over the plant alone's: a ratio, the same anywhere."""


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
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(np.max(ms)), "n": len(ms)}


def _time_each(n: int, prepare, work) -> dict:
    """Times ``work()`` n times, each after an untimed ``prepare(i)``."""
    seconds = []
    for i in range(n):
        prepare(i)
        start = time.perf_counter()
        work()
        seconds.append(time.perf_counter() - start)
    return _stats(seconds)


def _hand_state_jitter(q: np.ndarray, rng) -> np.ndarray:
    """[q, v] a hair away from ``q``: each evaluation then misses every cache."""
    return np.concatenate([q + rng.normal(0.0, 1e-5, len(q)), rng.normal(0.0, 1e-3, len(q))])


def _fixed_context(system, q: np.ndarray, **inputs):
    """A context of ``system`` with ``hand_state`` fixed to [q, 0] and every other named input
    port to its value; returns it and the hand state's FixedInputPortValue."""
    context = system.CreateDefaultContext()
    state = system.GetInputPort("hand_state").FixValue(context, np.r_[q, np.zeros(len(q))])
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, value)
    return context, state


def _time_jittered(n: int, state, q: np.ndarray, rng, work) -> dict:
    """Times ``work()`` n times, the hand ``state`` moved by a hair (untimed) before each."""
    return _time_each(n, lambda i: state.GetMutableData().set_value(_hand_state_jitter(q, rng)),
                      work)


def micro_benchmarks(n: int = 2000) -> dict:
    """Times the controller's pieces ``n`` times each; every result {median, p99, max} in ms.

    - ``planner_tick``: one FingerGaitPlanner evaluation for the gaiting finger (FK, Jacobian,
      eq. (7), LP (8), eq. (9), N(q)), the hand state moved by a hair each time;
    - ``lp_solve``: GaitLp.solve alone, with that state's coefficients;
    - ``analyzer_tick``: one GraspQualityAnalyzer update (eqs. (1)–(3), the choice of I_b);
    - ``manipulation_tick``: one ManipulationController evaluation (impedance (11), QP (12),
      τ = J_hᵀ f* + N(q)), all four fingers holding;
    - ``qp_solve``: ContactForceQp.solve alone, with that state's contacts and a wrench that
      holds the object against gravity while turning it.
    """
    config = ControllerConfig()
    hand = HandModel()
    q = BENCH_POSTURE
    p_TC = tactile_toward_axis(hand, q)
    rng = np.random.default_rng(0)
    results = {}

    # FingerGaitPlanner, finger 0 gaiting, mid-gait, while the object turns.
    omega = np.array([0.0, 0.0, 0.2])
    planner = FingerGaitPlanner(hand, config.quality, config.gait_lp, config.gait_law,
                                config.period)
    context, state = _fixed_context(planner, q, in_contact=np.ones(N_FINGERS),
                                    normal_force=[0.4, 1.5, 1.5, 1.5], p_TC=p_TC,
                                    breaking_finger=[0.0],
                                    V_WOd=SpatialVelocity(w=omega, v=np.zeros(3)),
                                    X_WO=RigidTransform())
    # A few ticks of memory, so that (8d)'s box is away from zero.
    for _ in range(10):
        context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    tau = planner.GetOutputPort("tau")
    results["planner_tick"] = _time_jittered(n, state, q, rng, lambda: tau.Eval(context))

    # The same LP the planner solved, from its own coefficients.
    hand.update(q)
    p_W, n_W = hand.contact_points(p_TC, np.ones(N_FINGERS))
    s = finger_slice(0)
    J = hand.jacobian(0, p_TC[:3])
    weights, bounds = config.quality, config.gait_lp
    p_aim = quality.turned_back(p_W[1:], p_W.mean(axis=0), omega, weights.turn_lead_time,
                                weights.turn_lead_limit)
    g = quality.quality_rate_gradient(
        p_aim, p_W[0], J, q[s], hand.q_min[s], hand.q_max[s],
        quality.default_q_thres(hand.q_min[s], hand.q_max[s]), weights.w1, weights.w2)
    a = J.T @ n_W[0]
    qdot_prev = planner.memory(context)["qdot_prev"]
    lp = GaitLp()
    prev = [qdot_prev]
    results["lp_solve"] = _time_each(
        n, lambda i: prev.__setitem__(0, qdot_prev + rng.normal(0.0, 1e-6, 3)),
        lambda: lp.solve(g, a, prev[0], -bounds.qdot_max, bounds.qdot_max, bounds.sigma,
                         bounds.sigma_brake))

    # GraspQualityAnalyzer, all four holding (the choice of I_b runs every tick).
    analyzer = GraspQualityAnalyzer(hand, config.quality, config.period, config.gaits)
    context, state = _fixed_context(analyzer, q, in_contact=np.ones(N_FINGERS),
                                    normal_force=np.full(N_FINGERS, 1.5), p_TC=p_TC,
                                    quality_rate=[np.nan])
    results["analyzer_tick"] = _time_jittered(
        n, state, q, rng, lambda: analyzer.EvalUniquePeriodicDiscreteUpdate(context))

    # ManipulationController, all four holding the object at its desired pose while it turns.
    mass = config.object_mass
    manipulation = ManipulationController(hand, config.impedance, config.force_qp, mass,
                                          config.period, config.gait_law.normal_force)
    context, state = _fixed_context(
        manipulation, q, in_contact=np.ones(N_FINGERS), p_TC=p_TC, breaking_finger=[-1.0],
        X_WO=RigidTransform(), X_WOd=RigidTransform(), V_WO=np.zeros(6),
        V_WOd=SpatialVelocity(w=omega, v=np.zeros(3)),
        A_WOd=SpatialAcceleration.Zero(), release=[-1.0, 0.0])
    for _ in range(10):
        context.SetDiscreteState(manipulation.EvalUniquePeriodicDiscreteUpdate(context))
    tau = manipulation.GetOutputPort("tau")
    results["manipulation_tick"] = _time_jittered(n, state, q, rng, lambda: tau.Eval(context))

    # The QP (12) of that tick alone, f_prev its previous solution.
    qp = ContactForceQp(config.force_qp, N_FINGERS)
    F_des = np.array([0.0, 0.0, mass * 9.81, 0.0, 0.0, -0.05])
    active = np.ones(N_FINGERS, dtype=bool)
    f_prev = manipulation.GetOutputPort("f").Eval(context).reshape(N_FINGERS, 3).copy()
    wrench = [F_des]
    results["qp_solve"] = _time_each(
        n, lambda i: wrench.__setitem__(0, F_des + rng.normal(0.0, 1e-3, 6)),
        lambda: qp.solve(wrench[0], p_W, n_W, np.zeros(3), config.force_qp.friction, active,
                         f_min=config.force_qp.min_normal_force, f_prev=f_prev))
    return results


def _build(scenario: Scenario, build=build_diagram):
    """A Simulator of the diagram ``build`` makes of ``scenario``, initialized; and its
    Handles."""
    handles = build(scenario)
    simulator = Simulator(handles.diagram)
    root = simulator.get_mutable_context()
    handles.world.set_initial_state(handles.world.plant.GetMyMutableContextFromRoot(root))
    simulator.Initialize()
    return simulator, handles


def _held(handles, root) -> bool:
    """The object is still in the hand: not fallen, and some fingertip touches it."""
    plant, world = handles.world.plant, handles.world
    z = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(root),
                                  world.object_body).translation()[2]
    force = handles.tactile.GetOutputPort("normal_force").Eval(
        handles.tactile.GetMyContextFromRoot(root))
    return bool(z > world.X_WO0.translation()[2] - 0.02 and np.any(force > CONTACT_THRESHOLD))


def reference_scene(scenario: Scenario) -> Scenario:
    """``scenario`` on REFERENCE_SCENE's plant step and fingertip mesh (a copy)."""
    reference = copy.deepcopy(scenario)
    reference.plant.time_step = REFERENCE_SCENE["time_step"]
    reference.hand.fingertip_resolution = REFERENCE_SCENE["fingertip_resolution"]
    return reference


def closed_loop_benchmark(scenario: Scenario, duration: float = DEFAULT_DURATION,
                          chunk: float = CHUNK) -> dict:
    """The closed loop and the plant alone on ``scenario``, and the plant alone on
    REFERENCE_SCENE, ``duration`` simulated seconds each, advanced in turn in chunks of
    ``chunk`` s; wall times count AdvanceTo only.

    Returns ``controller_tick_ms`` {median, p99, max, ticks} (the controller side alone),
    ``sensing_tick_ms`` (the simulated sensors the ticks pulled), ``realtime_factor`` (closed
    loop), ``plant_only_realtime_factor``, their ``ratio``, the build times (s) and, so that a
    number is never read off a run that failed, ``held`` and ``gait_count`` of the closed loop;
    and the machine's gauge: ``reference_plant_realtime_factor``, the ``target_scale`` it gives
    and the ``targets`` (TARGETS, scaled) on this machine.
    """
    runs = {}
    for name, build, scene in (("closed_loop", build_diagram, scenario),
                               ("plant_only", build_hold_diagram, scenario),
                               ("reference_plant", build_hold_diagram, reference_scene(scenario))):
        start = time.perf_counter()
        simulator, handles = _build(scene, build)
        runs[name] = {"simulator": simulator, "handles": handles, "wall": 0.0,
                      "build_s": time.perf_counter() - start}
    t = 0.0
    while t < duration - 1e-9:
        t = min(t + chunk, duration)
        for run in runs.values():
            start = time.perf_counter()
            run["simulator"].AdvanceTo(t)
            run["wall"] += time.perf_counter() - start
    closed, plant = runs["closed_loop"], runs["plant_only"]
    root = closed["simulator"].get_context()
    breaking = closed["handles"].loggers["breaking_finger"].FindLog(root).data()[0]
    rtf = duration / closed["wall"]
    plant_rtf = duration / plant["wall"]
    reference_rtf = duration / runs["reference_plant"]["wall"]
    scale = REFERENCE_PLANT_FACTOR / reference_rtf
    return {
        "duration_s": duration,
        "time_step_s": scenario.plant.time_step,
        "control_period_s": scenario.controller.period,
        "controller_tick_ms": closed["handles"].timer.summary(),
        "sensing_tick_ms": closed["handles"].timer.sensing_summary(),
        "realtime_factor": rtf,
        "plant_only_realtime_factor": plant_rtf,
        "ratio": rtf / plant_rtf,
        "closed_loop_wall_s": closed["wall"],
        "plant_only_wall_s": plant["wall"],
        "closed_loop_build_s": closed["build_s"],
        "plant_only_build_s": plant["build_s"],
        "reference_plant_realtime_factor": reference_rtf,
        "target_scale": scale,
        "targets": {**{name: scale * value for name, value in TARGETS.items()},
                    "ratio": RATIO_TARGET},
        "held": _held(closed["handles"], root),
        "gait_count": int(np.sum((breaking[:-1] >= 0) & (breaking[1:] != breaking[:-1]))),
    }


def run_benchmarks(duration: float = DEFAULT_DURATION, samples: int = 2000,
                   scenario: Scenario | None = None) -> dict:
    """Everything ``drake-gait bench`` reports: ``micro`` (:func:`micro_benchmarks`) and
    ``closed_loop`` (:func:`closed_loop_benchmark` on cylinder.yaml by default)."""
    scenario = load_scenario(CYLINDER) if scenario is None else scenario
    return {"micro": micro_benchmarks(samples),
            "closed_loop": closed_loop_benchmark(scenario, duration)}


def format_report(results: dict) -> str:
    """The human-readable table of :func:`run_benchmarks`' results."""
    lines = [f"{'controller piece':<20}{'median ms':>11}{'p99 ms':>10}{'max ms':>10}"]
    for name, r in results["micro"].items():
        lines.append(f"{name:<20}{r['median']:>11.4f}{r['p99']:>10.4f}{r['max']:>10.4f}")
    c = results["closed_loop"]
    tick, sensing, t = c["controller_tick_ms"], c["sensing_tick_ms"], c["targets"]
    lines += [
        "",
        f"closed loop, {c['duration_s']:g} s simulated at a {1e3 * c['time_step_s']:g} ms plant "
        f"step, control every {1e3 * c['control_period_s']:g} ms "
        f"({'held' if c['held'] else 'NOT held'}, {c['gait_count']} gaits):",
        f"  controller tick     median {tick['median']:.4f} ms   p99 {tick['p99']:.4f} ms   "
        f"max {tick['max']:.4f} ms   ({tick['ticks']} ticks)",
        f"  simulated sensors   median {sensing['median']:.4f} ms   p99 {sensing['p99']:.4f} ms "
        "  inside each tick (not the controller's)",
        f"  real-time factor    closed loop {c['realtime_factor']:.2f}   plant only "
        f"{c['plant_only_realtime_factor']:.2f}   ratio {c['ratio']:.2f}",
        f"  start-up            closed loop {c['closed_loop_build_s']:.2f} s   plant only "
        f"{c['plant_only_build_s']:.2f} s",
        f"  this machine        the plant alone at a 1 ms step on 10 mm fingertips "
        f"{c['reference_plant_realtime_factor']:.2f}× (the targets' machine "
        f"{REFERENCE_PLANT_FACTOR}×): targets × {c['target_scale']:.2f}",
        f"  targets here        tick median {t['controller_tick_median_ms']:.2f} ms   p99 "
        f"{t['controller_tick_p99_ms']:.2f} ms   ratio {t['ratio']:.2f}   demo "
        f"{t['demo_wall_s']:.0f} s",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    """``drake-gait bench [--json] [--duration S] [--samples N] [--scenario YAML]``."""
    parser = argparse.ArgumentParser(prog="drake-gait bench", description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                        help=f"simulated seconds of the closed loop (default {DEFAULT_DURATION:g})")
    parser.add_argument("--samples", type=int, default=2000,
                        help="repetitions of each micro-benchmark (default 2000)")
    parser.add_argument("--scenario", default=str(CYLINDER),
                        help="scenario YAML file or built-in scenario's name (default: cylinder)")
    args = parser.parse_args(argv)
    if not args.duration > 0 or args.samples < 1:
        parser.error("--duration must be > 0 and --samples >= 1")
    results = run_benchmarks(args.duration, args.samples, load_scenario(args.scenario))
    print(json.dumps(results, indent=2) if args.json else format_report(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
