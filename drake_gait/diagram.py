"""Wires the paper's Fig. 1 in one DiagramBuilder (docs/design.md §1).

Sim side: the plant with the hand, the free object and the pedestal; the tactile array, the
object tracker, the actuators, the disturbance. Controller side, at ``controller.period``:
GraspQualityAnalyzer → FingerGaitPlanner for the breaking finger and ManipulationController for
the others → TorqueCommandMux; then the TorquePid at its own, faster rate. The controller side sees
the hand's encoders, the tactile readings and the tracked pose only; its model of the hand is
its own HandModel.

``build_hold_diagram`` instead holds the hand with Drake's implicit joint PD fed by
a Drake TrajectorySource (no Python per plant step): the plant-only baseline of the benchmark.
"""

import dataclasses as dc

from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, VectorLogSink

from drake_gait.hand import HandModel
from drake_gait.scenario import Scenario
from drake_gait.sim.actuator import ActuatorModel
from drake_gait.sim.disturbance import ObjectDisturbance
from drake_gait.sim.grasp_hold import HOLD_SQUEEZE, HOLD_STIFFNESS, hold_reference
from drake_gait.sim.object_tracker import ObjectTracker
from drake_gait.sim.tactile import TactileSensorArray
from drake_gait.sim.world import World, add_world, fingertip_targets, solve_fingertip_ik
from drake_gait.systems.desired_motion import DesiredObjectMotion
from drake_gait.systems.gait_indicator import GaitIndicator
from drake_gait.systems.gait_planner import FingerGaitPlanner
from drake_gait.systems.manipulation import ManipulationController
from drake_gait.systems.quality_analyzer import GraspQualityAnalyzer
from drake_gait.systems.timing import TickTimer
from drake_gait.systems.torque_pid import TorqueCommandMux, TorquePid
from drake_gait.systems.twist_estimator import TwistEstimator

LOG_PERIOD = 0.01
"""Seconds between logged samples (100 Hz: the paper's figures need no more)."""


@dc.dataclass
class Handles:
    """The built diagram and the pieces a run reads after simulating."""

    diagram: Diagram
    world: World
    tactile: TactileSensorArray
    loggers: dict[str, VectorLogSink]
    visualizer: MeshcatVisualizer | None
    timer: TickTimer | None = None
    counters: dict[str, LeafSystem] = dc.field(default_factory=dict)
    """System → name of its output port that counts faults or solver failures."""


def build_diagram(scenario: Scenario, meshcat: Meshcat | None = None) -> Handles:
    """The paper's Fig. 1: the simulated hand and object, the sensors, and the dual-stage
    controller with its estimate of the object's motion, the torque loop and the actuators;
    live on ``meshcat`` if given."""
    builder = DiagramBuilder()
    world = add_world(builder, scenario)
    timer = TickTimer(scenario.controller.period)
    tactile, desired, logged = _add_sensors_and_task(builder, scenario, world, timer)
    counters = _wire_paper(builder, scenario, world, tactile, desired, logged, timer)
    return _finish(builder, world, tactile, logged, meshcat, timer, counters)


def build_hold_diagram(scenario: Scenario) -> Handles:
    """The same scene with the hand held by Drake's implicit joint PD (no Python in the loop):
    the plant-only baseline of ``drake-gait bench``."""
    builder = DiagramBuilder()
    world = add_world(builder, scenario,
                      hold_gains=PdControllerGains(p=HOLD_STIFFNESS, d=HOLD_STIFFNESS / 20))
    tactile, desired, logged = _add_sensors_and_task(builder, scenario, world, None)
    _wire_hold(builder, scenario, world, desired, logged)
    return _finish(builder, world, tactile, logged, None, None, {})


def _add_sensors_and_task(builder, scenario, world, timer):
    """The tactile array, the pushes and the task's desired motion, which both diagrams have,
    and the ports both log."""
    plant, s = world.plant, scenario.sensors
    tactile = builder.AddSystem(TactileSensorArray(
        plant, world.fingertip_geometries, s.tactile_force_noise, s.tactile_position_noise,
        s.tactile_position_bias, scenario.seed, timer))
    builder.Connect(plant.get_contact_results_output_port(),
                    tactile.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), tactile.GetInputPort("body_poses"))
    push = builder.AddSystem(ObjectDisturbance(plant, world.object_body, scenario.disturbance))
    builder.Connect(push.get_output_port(), plant.get_applied_generalized_force_input_port())
    desired = builder.AddSystem(DesiredObjectMotion(scenario.task, scenario.controller.period))
    logged = {
        "state": plant.get_state_output_port(),
        "normal_force": tactile.GetOutputPort("normal_force"),
        # Where each fingertip senses the object: with q, what Q is measured from afterwards.
        "p_TC": tactile.GetOutputPort("p_TC"),
        "object_pose_desired": desired.GetOutputPort("pose"),
    }
    return tactile, desired, logged


def _finish(builder, world, tactile, logged, meshcat, timer, counters) -> Handles:
    """The loggers and the visualizers; builds the diagram."""
    loggers = {}
    for name, port in logged.items():
        sink = builder.AddSystem(VectorLogSink(port.size(), LOG_PERIOD))
        sink.set_name(f"log_{name}")
        builder.Connect(port, sink.get_input_port())
        loggers[name] = sink

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, world.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
        ContactVisualizer.AddToBuilder(
            builder, world.plant, meshcat,
            ContactVisualizerParams(publish_period=1 / 30, newtons_per_meter=100.0))
        indicator = builder.AddSystem(GaitIndicator(meshcat))  # who is gaiting
        builder.Connect(logged["breaking_finger"], indicator.get_input_port())
    return Handles(builder.Build(), world, tactile, loggers, visualizer, timer, counters)


def _wire_paper(builder, scenario, world, tactile, desired, logged, timer):
    """The camera, the dual-stage controller of the paper with its estimate of the object's
    motion, the torque loop and the actuators."""
    plant, c = world.plant, scenario.controller
    tracker = builder.AddSystem(
        ObjectTracker(plant, world.object_body, scenario.sensors, scenario.seed, timer))
    builder.Connect(plant.get_body_poses_output_port(), tracker.GetInputPort("body_poses"))
    hand = HandModel()  # the controller's own model, shared by its systems
    # The controller side's own estimate of the object's pose and twist, from the frames and
    # the grasp.
    estimator = builder.AddSystem(TwistEstimator(hand, c.period, c.pose_filter_gain, timer))
    builder.Connect(tracker.GetOutputPort("pose"), estimator.GetInputPort("pose"))
    builder.Connect(estimator.GetOutputPort("X_WO"), desired.GetInputPort("X_WO"))
    analyzer = builder.AddSystem(
        GraspQualityAnalyzer(hand, c.quality, c.period, c.gaits, timer))
    planner = builder.AddSystem(
        FingerGaitPlanner(hand, c.quality, c.gait_lp, c.gait_law, c.period, timer))
    manipulation = builder.AddSystem(ManipulationController(
        hand, c.impedance, c.force_qp, c.object_mass, c.period, c.gait_law.normal_force, timer))
    mux = builder.AddSystem(TorqueCommandMux(c.period, timer))
    h = c.torque_loop.period  # the motors are simulated at the loop's rate, not the plant's
    pid = builder.AddSystem(TorquePid(c.torque_loop, h))
    actuator = builder.AddSystem(ActuatorModel(scenario.actuator, h, scenario.seed))

    hand_state = plant.get_state_output_port(world.hand)
    for system in (analyzer, planner, manipulation, estimator):
        builder.Connect(hand_state, system.GetInputPort("hand_state"))
        builder.Connect(tactile.GetOutputPort("in_contact"), system.GetInputPort("in_contact"))
        builder.Connect(tactile.GetOutputPort("p_TC"), system.GetInputPort("p_TC"))
    for system in (analyzer, planner):
        builder.Connect(tactile.GetOutputPort("normal_force"),
                        system.GetInputPort("normal_force"))
    breaking = analyzer.GetOutputPort("breaking_finger")
    for system in (planner, manipulation, mux, estimator):
        builder.Connect(breaking, system.GetInputPort("breaking_finger"))
    builder.Connect(planner.GetOutputPort("quality_rate"), analyzer.GetInputPort("quality_rate"))
    builder.Connect(analyzer.GetOutputPort("release"), manipulation.GetInputPort("release"))
    for name in ("X_WO", "V_WO"):
        builder.Connect(estimator.GetOutputPort(name), manipulation.GetInputPort(name))
    for name in ("X_WOd", "V_WOd", "A_WOd"):
        builder.Connect(desired.GetOutputPort(name), manipulation.GetInputPort(name))
    builder.Connect(desired.GetOutputPort("V_WOd"), planner.GetInputPort("V_WOd"))
    builder.Connect(estimator.GetOutputPort("X_WO"), planner.GetInputPort("X_WO"))
    builder.Connect(planner.GetOutputPort("tau"), mux.GetInputPort("planner_tau"))
    builder.Connect(manipulation.GetOutputPort("tau"), mux.GetInputPort("manipulation_tau"))
    builder.Connect(mux.GetOutputPort("tau_cmd"), pid.GetInputPort("tau_cmd"))
    builder.Connect(actuator.GetOutputPort("tau_measured"), pid.GetInputPort("tau_measured"))
    builder.Connect(pid.GetOutputPort("u"), actuator.GetInputPort("u"))
    builder.Connect(actuator.GetOutputPort("tau"), plant.get_actuation_input_port(world.hand))

    logged.update({
        "tau": actuator.GetOutputPort("tau"),
        "breaking_finger": breaking,
        "quality": analyzer.GetOutputPort("quality"),
        # The Q̇ of the last tick, from the planner's state: logging the feedthrough port
        # would solve LP (8) again at every log sample, for a value nothing acted on.
        "quality_rate": planner.GetOutputPort("last_quality_rate"),
    })
    counters = {"lp_failures": (planner, "lp_failures"),
                "qp_failures": (manipulation, "qp_failures"),
                "analyzer_faults": (analyzer, "faults")}
    return counters


def _wire_hold(builder, scenario, world, desired, logged):
    """The interim grasp-and-hold: implicit PD towards a squeeze posture lifted on the task's
    profile. Its postures and the desired motion's start come from the sim side, so it is a
    baseline only, with no Python in the loop (the benchmark's plant alone)."""
    plant = world.plant
    start = builder.AddSystem(ConstantValueSource(AbstractValue.Make(world.X_WO0)))
    builder.Connect(start.get_output_port(), desired.GetInputPort("X_WO"))
    hand = HandModel()
    X_WO1 = RigidTransform([0.0, 0.0, scenario.task.lift]) @ world.X_WO0
    q_rest, q_lifted = (
        solve_fingertip_ik(hand, fingertip_targets(scenario.object, X, hand, HOLD_SQUEEZE),
                           world.q0)
        for X in (world.X_WO0, X_WO1)
    )
    hold = builder.AddSystem(hold_reference(q_rest, q_lifted, scenario.task.lift_duration))
    builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(world.hand))
    zero = builder.AddSystem(ConstantVectorSource([0.0] * plant.num_actuators(world.hand)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(world.hand))
    logged["tau"] = plant.get_net_actuation_output_port(world.hand)
