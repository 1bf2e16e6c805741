"""Wires the simulation and the controller in one DiagramBuilder (DESIGN §1).

Today the hand is driven by the interim grasp-and-hold controller (``systems/grasp_hold.py``);
the paper's dual-stage controller replaces it as its stages land.
"""

import dataclasses as dc

from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from drake_gait.hand import HandModel
from drake_gait.scenario import Scenario
from drake_gait.systems.disturbance import ObjectDisturbance
from drake_gait.systems.grasp_hold import GraspHoldReference
from drake_gait.systems.tactile import TactileSensorArray
from drake_gait.world import World, add_world, fingertip_targets, solve_fingertip_ik

LOG_PERIOD = 0.01
"""Seconds between logged samples (100 Hz: the paper's figures need no more)."""


@dc.dataclass
class Handles:
    """The built diagram and the pieces a run reads after simulating."""

    diagram: Diagram
    world: World
    tactile: TactileSensorArray
    loggers: dict[str, VectorLogSink]
    visualizer: object | None


def build_diagram(scenario: Scenario, meshcat: Meshcat | None = None) -> Handles:
    builder = DiagramBuilder()
    c = scenario.controller
    gains = PdControllerGains(p=c.hold_stiffness, d=c.hold_stiffness / 20)
    world = add_world(builder, scenario, hold_gains=gains)
    plant = world.plant

    hand = HandModel()
    X_WO1 = RigidTransform([0.0, 0.0, scenario.task.lift]) @ world.X_WO0
    q_rest, q_lifted = (
        solve_fingertip_ik(hand, fingertip_targets(scenario.object, X, hand, c.hold_squeeze),
                           world.q0)
        for X in (world.X_WO0, X_WO1)
    )
    hold = builder.AddSystem(GraspHoldReference(q_rest, q_lifted, scenario.task.lift_duration))
    builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(world.hand))
    zero = builder.AddSystem(ConstantVectorSource([0.0] * plant.num_actuators(world.hand)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(world.hand))

    s = scenario.sensors
    tactile = builder.AddSystem(TactileSensorArray(
        plant, s.tactile_force_noise, s.tactile_position_noise, scenario.seed))
    builder.Connect(plant.get_contact_results_output_port(),
                    tactile.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), tactile.GetInputPort("body_poses"))

    push = builder.AddSystem(ObjectDisturbance(world.object_body.index(), scenario.disturbance))
    builder.Connect(push.get_output_port(), plant.get_applied_spatial_force_input_port())

    loggers = {
        "state": plant.get_state_output_port(),
        "tau": plant.get_net_actuation_output_port(world.hand),
        "normal_force": tactile.GetOutputPort("normal_force"),
    }
    for name, port in list(loggers.items()):
        sink = builder.AddSystem(VectorLogSink(port.size(), LOG_PERIOD))
        sink.set_name(f"log_{name}")
        builder.Connect(port, sink.get_input_port())
        loggers[name] = sink

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, world.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
        ContactVisualizer.AddToBuilder(
            builder, plant, meshcat,
            ContactVisualizerParams(publish_period=1 / 30, newtons_per_meter=100.0))
    return Handles(builder.Build(), world, tactile, loggers, visualizer)
