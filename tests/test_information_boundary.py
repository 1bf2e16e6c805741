"""docs/design.md §2: the controller side reads the hand's encoders, the tactile readings, the
tracker's pose frames and its own systems — nothing else of the simulation, and no velocity of
the object."""

import ast
from pathlib import Path

import pytest

from drake_gait import PACKAGE_DIR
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


def _source(module: str) -> Path | None:
    """The file of the drake_gait module ``module``, None if it is no module (a name in one)."""
    path = PACKAGE_DIR.parent.joinpath(*module.split("."))
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(module: str) -> set[str]:
    """The drake_gait modules ``module`` imports (``from drake_gait import quality`` too)."""
    found = set()
    for node in ast.walk(ast.parse(_source(module).read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
    return {m for m in found if m.split(".")[0] == "drake_gait" and _source(m)}


CONTROLLER_MODULES = ["drake_gait.hand", "drake_gait.quality", "drake_gait.gait_lp",
                      "drake_gait.force_qp", "drake_gait.impedance", "drake_gait.estimation"]
"""The controller's pure math; its LeafSystems are every module of drake_gait/systems/."""


def _controller_side_modules() -> set[str]:
    systems = PACKAGE_DIR / "systems"
    return set(CONTROLLER_MODULES) | {
        f"drake_gait.systems.{f.stem}" for f in systems.glob("*.py") if f.stem != "__init__"}


def _reached(modules: set[str]) -> set[str]:
    """``modules`` and what they import, and what those import, short of the schema
    (scenario.py holds both sides' sections)."""
    todo, seen = set(modules), set()
    while todo:
        module = todo.pop()
        seen.add(module)
        todo |= _imports(module) - seen - {"drake_gait.scenario"}
    return seen


def test_the_controller_s_code_imports_no_simulation_module(handles):
    # Every module the diagram's controller systems come from is on the controller side...
    used = {type(s).__module__ for s in handles.diagram.GetSystems()
            if type(s).__name__ in CONTROLLER_SIDE}
    assert used <= _controller_side_modules()
    # ...and none of the controller side's code reaches the sim side (nor the metrics, which
    # read the logged simulation).
    seen = _reached(_controller_side_modules())
    assert {"drake_gait.systems.manipulation", "drake_gait.force_qp", "drake_gait.quality",
            "drake_gait.hand"} <= seen
    assert not {m for m in seen if m.startswith("drake_gait.sim.") or m == "drake_gait.sim"
                or m == "drake_gait.metrics"}


def test_the_import_check_sees_a_simulation_import():
    # The walk above must be able to fail: the diagram's wiring module reaches the sim side.
    assert "drake_gait.sim.world" in _reached({"drake_gait.diagram"})
