"""DESIGN §1: the controller side reads the hand's encoders, the tactile readings, the tracker's
pose frames and its own systems — nothing else of the simulation, and no velocity of the object."""

import pytest

from drake_gait.bench import CYLINDER
from drake_gait.diagram import build_diagram
from drake_gait.scenario import load_scenario

CONTROLLER_SIDE = {"GraspQualityAnalyzer", "FingerGaitPlanner", "ManipulationController",
                   "TorqueCommandMux", "TwistEstimator", "DesiredObjectMotion"}


@pytest.fixture(scope="module")
def handles():
    return build_diagram(load_scenario(CYLINDER, ["controller.gaits=true"]))


def _sources(handles):
    """{(reading system's class, its input port): (source system, source output port name)}."""
    out = {}
    for (reader, i), (source, j) in handles.diagram.connection_map().items():
        out[(type(reader).__name__, reader.get_input_port(i).get_name())] = (
            source, source.get_output_port(j).get_name())
    return out


def test_the_controller_reads_only_encoders_tactile_frames_and_itself(handles):
    plant, hand = handles.world.plant, handles.world.hand
    hand_state = plant.get_state_output_port(hand).get_name()
    readers = set()
    for (reader, port), (source, name) in _sources(handles).items():
        if reader not in CONTROLLER_SIDE:
            continue
        readers.add(reader)
        kind = type(source).__name__
        allowed = (
            kind in CONTROLLER_SIDE
            or (source is plant and name == hand_state)
            or kind == "TactileSensorArray"
            or (kind == "ObjectTracker" and name == "pose")
        )
        assert allowed, f"{reader}.{port} reads {kind}.{name}"
    assert readers == CONTROLLER_SIDE


def test_the_tracker_sees_the_object_pose_only(handles):
    plant = handles.world.plant
    tracker = [(port, source, name) for (reader, port), (source, name)
               in _sources(handles).items() if reader == "ObjectTracker"]
    assert tracker == [("body_poses", plant, plant.get_body_poses_output_port().get_name())]
