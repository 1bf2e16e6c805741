import ast
import dataclasses as dc
import fnmatch
import inspect
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed

from drake_gait import PACKAGE_DIR, SCENARIOS_DIR, scenario
from drake_gait.scenario import (
    ControllerConfig,
    Scenario,
    ScenarioError,
    builtin_names,
    load_scenario,
    preset_scenario,
)

SCENARIOS = ["cylinder", "ellipsoid", "cylinder_no_gaits"]


def test_defaults_are_the_papers_cylinder_task():
    s = load_scenario()
    assert s.object.shape == "cylinder" and s.object.size == [0.03, 0.10]
    assert s.object.mass == 0.5
    assert s.task.lift == 0.011 and s.task.yaw_rate == 0.2 and s.task.duration >= 66
    assert s.controller.gaits is True
    assert s.controller.object_mass == 0.5
    assert s.plant.time_step == 0.002
    assert s.plant.discrete_contact_approximation == "sap"
    assert s.plant.contact_model == "hydroelastic_with_fallback"


def test_partial_file_keeps_other_defaults(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("object:\n  mass: 0.7\ncontroller:\n  object_mass: 0.5\n")
    s = load_scenario(path)
    assert s.object.mass == 0.7 and s.object.shape == "cylinder"
    assert s.controller.object_mass == 0.5
    assert s.task == Scenario().task


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenarios_load(name):
    s = load_scenario(SCENARIOS_DIR / f"{name}.yaml")
    assert s.task.lift == 0.011 and s.task.yaw_rate == 0.2
    assert s.task.duration * s.task.yaw_rate >= 4 * 3.14159  # two full turns of command
    assert s.controller.gaits == (name != "cylinder_no_gaits")


def test_a_built_in_scenario_is_named_by_its_name_and_a_file_by_its_path(tmp_path, monkeypatch):
    s = load_scenario("ellipsoid")
    assert s.object == load_scenario(SCENARIOS_DIR / "ellipsoid.yaml").object != Scenario().object
    with pytest.raises(ScenarioError) as e:
        load_scenario("ellipsoyd")
    assert str(e.value) == ("ellipsoyd: no such scenario file, nor a built-in scenario (one of "
                            f"{', '.join(builtin_names(SCENARIOS_DIR))})")
    assert "cylinder, cylinder_large" in str(e.value)
    monkeypatch.chdir(tmp_path)
    Path("ellipsoyd").write_text("object:\n  mass: 0.7\n")  # a file needs no suffix...
    assert load_scenario("ellipsoyd").object.mass == 0.7
    Path("cylinder.yaml").write_text("object:\n  mass: 0.6\n")  # ...and with one it is a file
    assert load_scenario("cylinder.yaml").object.mass == 0.6
    Path("cylinder").mkdir()  # a bare built-in name is the built-in one
    assert load_scenario("cylinder").object.mass == 0.5
    with pytest.raises(ScenarioError, match="absent.yaml: cannot read"):
        load_scenario("absent.yaml")


def test_every_data_file_of_the_package_is_package_data():
    # A file the code reads from the package that pyproject.toml does not declare is missing
    # from every non-editable install.
    tomllib = pytest.importorskip("tomllib")
    path = PACKAGE_DIR.parent / "pyproject.toml"
    if not path.is_file():
        pytest.skip("an installed package: its pyproject.toml is not beside it")
    pyproject = tomllib.loads(path.read_text())
    patterns = pyproject["tool"]["setuptools"]["package-data"]["drake_gait"]
    data = [p.relative_to(PACKAGE_DIR).as_posix() for p in PACKAGE_DIR.rglob("*")
            if p.is_file() and p.suffix not in (".py", ".pyc")]
    assert {"models/hand.sdf", "scenarios/cylinder.yaml", "sweeps/smoke.yaml"} <= set(data)
    assert [f for f in data if not any(fnmatch.fnmatch(f, p) for p in patterns)] == []


def test_the_believed_mass_is_a_nominal_not_the_true_mass(tmp_path):
    # docs/design.md §2: the controller's belief never reads object.mass, from a file or a --set.
    path = tmp_path / "s.yaml"
    path.write_text("object:\n  mass: 0.8\n")
    s = load_scenario(path)
    assert s.object.mass == 0.8
    assert s.controller.object_mass == 0.5
    s = load_scenario(path, ["controller.object_mass=0.6", "object.mass=0.3"])
    assert s.controller.object_mass == 0.6


def test_com_offset_defaults_to_the_tracked_frame_and_takes_a_point_inside():
    assert load_scenario().object.com_offset == [0.0, 0.0, 0.0]
    s = load_scenario(None, ["object.com_offset=[0.01, -0.005, 0.04]"])
    assert s.object.com_offset == [0.01, -0.005, 0.04]


def test_set_overrides_are_layered_on_the_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("object:\n  mass: 0.7\n")
    s = load_scenario(path, ["object.mass=0.6", "task.duration=5", "object.size=[0.04, 0.12]",
                             "disturbance=[{start: 1, end: 2, force: [2, 0, 0]}]"])
    assert s.object.mass == 0.6 and s.task.duration == 5 and s.object.size == [0.04, 0.12]
    assert s.disturbance[0].force == [2.0, 0.0, 0.0]


@pytest.mark.parametrize("overrides, field", [
    (["object.bogus=1"], "bogus"),
    (["object.mass=heavy"], "object.mass"),
    (["controller.gaits=[1]"], "controller.gaits"),
    (["object.mass=-1"], "object.mass"),
    (["object.shape=cone"], "object.shape"),
    (["object.size=[0.03]"], "object.size"),
    (["object.size=[0.2, 0.1]"], "object.size"),
    (["task.duration=.nan"], "task.duration"),
    (["disturbance=[{start: 2, end: 1}]"], "disturbance[0]"),
    (["nokey"], "nokey"),
    (["object.mass=2"], "object.mass"),
    (["object.friction=3"], "object.friction"),
    (["plant.discrete_contact_approximation=fast"], "plant.discrete_contact_approximation"),
    (["controller.gait_law.Kv=[1, 1]"], "controller.gait_law.Kv"),
    (["controller.force_qp.pyramid_edges=2"], "controller.force_qp.pyramid_edges"),
    (["controller.gait_lp.sigma_brake=0.001"], "controller.gait_lp.sigma_brake"),
    (["controller.quality.rate_stop_fraction=1"],
     "controller.quality.rate_stop_fraction"),
    (["object.com_offset=[0.01, 0]"], "object.com_offset"),
    (["object.com_offset=[0, 0, 0.051]"], "object.com_offset"),  # above the 10 cm cylinder
    (["object.com_offset=[0.025, 0.02, 0]"], "object.com_offset"),  # beside it (r 3 cm)
    (["object.com_offset=[0, .nan, 0]"], r"object.com_offset[1]"),
    (["sensors.tactile_position_bias=-0.001"], "sensors.tactile_position_bias"),
    (["sensors.tactile_position_bias=0.016"], "sensors.tactile_position_bias"),  # > π/2 · 1 cm
    (["controller.object_mass=0"], "controller.object_mass"),
    (["controller.object_mass=-0.5"], "controller.object_mass"),
    (["controller.object_mass=.inf"], "controller.object_mass"),
    (["controller.object_mass="], "controller.object_mass"),
    (["actuator.time_constant=-1"], "actuator.time_constant"),
    (["hand.fingertip_resolution=0"], "hand.fingertip_resolution"),
    (["task.lift=-0.01"], "task.lift"),
    (["controller.torque_loop.ki=-1"], "controller.torque_loop.ki"),
    (["controller.torque_loop.period=0"], "controller.torque_loop.period"),
    (["controller.torque_loop.period=0.003"], "controller.torque_loop.period"),  # > T_s
    (["controller.quality.gait_rest=4"], "controller.quality.gait_rest"),
    (["controller.pose_filter_gain=0"], "controller.pose_filter_gain"),
    (["controller.impedance.error_limit=[1, 1, 1, 1, 1, -1]"], "controller.impedance.error_limit"),
    (["controller.quality.w1=true"], "controller.quality.w1"),
    (["preset=bogus"], "preset"),
    (["preset=[paper]"], "preset"),
    (["seed=-1"], "seed"),
])
def test_bad_input_names_the_field(overrides, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_scenario(None, overrides)


def test_unknown_key_in_file_is_named(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("object:\n  colour: red\n")
    with pytest.raises(ScenarioError, match="colour"):
        load_scenario(path)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "absent.yaml")


def test_unknown_and_mistyped_keys_are_named_by_their_full_path(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("controller:\n  Kp: 3\n")
    with pytest.raises(ScenarioError, match=r"^controller\.Kp: unknown key"):
        load_scenario(path)
    path.write_text("disturbance:\n  - {start: 1, end: two}\n")
    with pytest.raises(ScenarioError, match=r"^disturbance\[0\]\.end: expected a number"):
        load_scenario(path)


def test_yaml_that_does_not_parse_names_the_line(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("object:\n  size: [0.03, 0.10\ntask: {}\n")
    with pytest.raises(ScenarioError, match="does not parse.*line 3"):
        load_scenario(path)


def test_a_file_that_is_not_text(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n")
    with pytest.raises(ScenarioError, match="not a UTF-8 text file"):
        load_scenario(path)


def test_an_empty_file_is_the_defaults(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("# nothing differs\n")
    s, defaults = load_scenario(path), Scenario()
    for section in ("object", "task", "controller", "sensors", "actuator", "disturbance", "seed"):
        assert getattr(s, section) == getattr(defaults, section), section
    assert repr(s.plant) == repr(defaults.plant)  # a Drake struct: equality is identity


def test_set_values_are_one_yaml_value_each():
    # The value cannot smuggle in a second key, and an empty value is YAML's null.
    with pytest.raises(ScenarioError, match="object.mass"):
        load_scenario(None, ["object.mass=0.6, shape: box"])
    with pytest.raises(ScenarioError, match="controller.object_mass: expected a number, got "
                                            r"nothing \(null\)"):
        load_scenario(None, ["controller.object_mass=0.4", "controller.object_mass="])
    s = load_scenario(None, ["plant.time_step=5e-4", "controller.gaits=false"])
    assert s.plant.time_step == 0.0005 and s.controller.gaits is False


def test_a_name_from_before_the_sections_points_to_its_section():
    with pytest.raises(ScenarioError, match=r"^controller\.sigma: unknown key; .*did you mean "
                                            r"controller\.gait_lp\.sigma\?"):
        load_scenario(None, ["controller.sigma=0.003"])


def test_every_check_is_declared_beside_its_field():
    """validate() walks the checks the fields declare: a bad value of any of them is named by
    its full path, whatever section it is in."""
    controller = ControllerConfig()
    checked = 0
    for section in dc.fields(controller):
        value = getattr(controller, section.name)
        for f in dc.fields(value) if dc.is_dataclass(value) else ():
            if not f.metadata.get("checks"):
                continue
            bad = getattr(value, f.name)
            bad = [-1.0] * len(bad) if isinstance(bad, list) else -1
            s = Scenario()
            setattr(getattr(s.controller, section.name), f.name, bad)
            with pytest.raises(ScenarioError, match=rf"^controller\.{section.name}\.{f.name}: "):
                scenario.validate(s)
            checked += 1
    assert checked >= 25


# --- the paper preset -------------------------------------------------------------------------

def _paper_values_in_docstrings():
    """(section, field, value) of every controller field whose docstring names the paper's
    value: "0 is the paper's ..." or "false is the paper's ...". """
    sections = {getattr(f.type, "__name__", None): f.name for f in dc.fields(ControllerConfig)}
    tree = ast.parse(inspect.getsource(scenario))
    named = []
    for node in tree.body:
        if not (isinstance(node, ast.ClassDef) and node.name in sections):
            continue
        for field, doc in zip(node.body, node.body[1:]):
            if not (isinstance(field, ast.AnnAssign) and isinstance(doc, ast.Expr)
                    and isinstance(doc.value, ast.Constant)):
                continue
            text = " ".join(doc.value.value.split())
            for word, value in (("0", 0), ("false", False)):
                if f"{word} is the paper's" in text:
                    named.append((sections[node.name], field.target.id, value))
    return named


def test_the_paper_preset_is_section_6_2_with_every_extension_off():
    c = preset_scenario("paper").controller
    assert (c.quality.w1, c.quality.w2, c.quality.rate_stop) == (0.99, 0.01, 1e-5)
    assert (c.gait_lp.qdot_max, c.gait_lp.sigma) == (1.0, 0.002)
    assert (c.gait_law.Kv, c.gait_law.Kf) == ([0.1] * 3, [1.0] * 3)
    assert c.force_qp.alpha == [0.01, 0.01, 1000.0]
    np.testing.assert_allclose(c.impedance.K, 50 * np.array([1, 1, 1, 0.2, 0.2, 0.05]))
    np.testing.assert_allclose(c.impedance.B, 5 * np.array([1, 1, 1, 0.02, 0.02, 0.005]))
    np.testing.assert_allclose(c.impedance.I, 50 * np.array([1, 1, 1, 0.02, 0.02, 0.005]))
    off = _paper_values_in_docstrings()
    assert len(off) >= 12
    for section, name, value in off:
        assert getattr(getattr(c, section), name) == value, f"{section}.{name}"
    # It is the controller's alone.
    for section in ("object", "task", "sensors", "actuator", "disturbance", "seed"):
        assert getattr(preset_scenario("paper"), section) == getattr(Scenario(), section)


def test_a_preset_lies_under_the_files_values_and_the_overrides(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("preset: paper\ncontroller:\n  gait_lp: {sigma: 0.003}\n")
    paper, defaults = preset_scenario("paper").controller, ControllerConfig()
    s = load_scenario(path, ["controller.impedance.K=[1, 1, 1, 1, 1, 1]"])
    assert s.preset == "paper"
    assert s.controller.gait_lp.sigma == 0.003  # the file's
    assert s.controller.gait_lp.qdot_max == paper.gait_lp.qdot_max != defaults.gait_lp.qdot_max
    assert s.controller.impedance.K == [1.0] * 6  # the override's
    assert s.controller.impedance.B == paper.impedance.B
    # The command line's preset (--preset is an override) wins over the file's; "" is none.
    s = load_scenario(path, ["preset=''"])
    assert s.preset == "" and s.controller.gait_lp.sigma == 0.003
    assert s.controller.quality == defaults.quality
    s = load_scenario(None, ["preset=paper"])
    assert s.preset == "paper" and s.controller == paper


def test_cylinder_paper_is_the_cylinder_with_the_paper_preset():
    paper = load_scenario(SCENARIOS_DIR / "cylinder_paper.yaml")
    tuned = load_scenario(SCENARIOS_DIR / "cylinder.yaml", ["preset=paper"])
    assert paper.preset == "paper"
    for section in ("object", "task", "controller", "sensors", "actuator", "disturbance"):
        assert getattr(paper, section) == getattr(tuned, section), section


@pytest.mark.parametrize("overrides, field", [
    (["task.waypoints=[{time: 2.0, yaw: 3.0}]"], "task.waypoints[0].yaw: the path turns at"),
    (["task.waypoints=[{time: 5.0, yaw: 1.0}, {time: 4.0}]"], "task.waypoints[1].time: 4.0 s"),
    (["task.waypoints=[{time: 0.0}]"], "task.waypoints[0].time"),
    (["task.waypoints=[{time: 5.0, roll: 0.3}]"], "task.waypoints[0].roll: the path tilts"),
    (["task.waypoints=[{time: 5.0, pitch: 0.15}, {time: 6.0, pitch: -0.15}]"],
     "task.waypoints[0].pitch"),  # the knots are within 0.2 rad, the spline before is not
    (["task.waypoints=[{time: 5.0}]", "task.goals=[1.0]"], "task.goals: give waypoints or"),
    (["task.waypoints=[{time: 5.0, position: [0.0, 0.0]}]"], "task.waypoints[0].position"),
    (["task.max_yaw_rate=0.0"], "task.max_yaw_rate"),
    (["task.goal_tolerance=-0.1"], "task.goal_tolerance"),
])
def test_a_bad_commanded_motion_is_refused_naming_its_field(overrides, field):
    with pytest.raises(ScenarioError) as e:
        load_scenario("cylinder", overrides)
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


def test_the_issue_s_waypoint_example_loads():
    s = load_scenario("cylinder", [
        "task.waypoints=[{time: 10.0, yaw: 2.0}, {time: 14.0, yaw: 2.0}, {time: 30.0, yaw: -1.5,"
        " position: [0.004, 0.0, 0.0]}, {time: 40.0, yaw: 0.0, roll: 0.08, pitch: 0.0}]"])
    assert [w.time for w in s.task.waypoints] == [10.0, 14.0, 30.0, 40.0]
    assert s.task.waypoints[2].position == [0.004, 0.0, 0.0]


BOTTLE = PACKAGE_DIR / "objects" / "bottle.obj"
MESH = ["object.shape=mesh", "object.size=[]"]


@pytest.mark.parametrize("overrides, message", [
    (["object.shape=box", "object.size=[0.06, 0.06, 0.1]", "object.edge_radius=-0.001"],
     "object.edge_radius: must be >= 0"),
    (["object.shape=box", "object.size=[0.06, 0.06, 0.1]", "object.edge_radius=0.03"],
     r"object.edge_radius: must be less than half the box's shortest edge \(0.03 m\)"),
    (["object.shape=prism", "object.size=[0.035, 0.1]"], "object.sides: a prism has at least 3"),
    (["object.shape=prism", "object.size=[0.035, 0.1]", "object.sides=2"],
     "object.sides: a prism has at least 3 sides, got 2"),
    (["object.shape=prism", "object.size=[0.05, 0.1]", "object.sides=6"],
     "object.size: half-widths 0.0433, 0.0500 m"),
    (["object.edge_radius=0.005"], "object.edge_radius: only a box takes it, not a cylinder"),
    (["object.sides=6"], "object.sides: only a prism takes it"),
    (["object.mesh=x.obj"], "object.mesh: only a mesh takes it"),
    (["object.shape=mesh"], r"object.size: a mesh takes 0 numbers \[\], got 2"),
    ([*MESH], "object.mesh: a mesh shape needs the path of an OBJ file"),
    ([*MESH, f"object.mesh={BOTTLE}", "object.scale=0"], "object.scale: must be > 0"),
    ([*MESH, f"object.mesh={BOTTLE}", "object.scale=2"],
     "object.mesh: bounding box's half-widths 0.0640, 0.0640 m are outside the hand's range"),
    ([*MESH, f"object.mesh={BOTTLE}", "object.scale=1.2"],
     "object.mesh: height 0.1440 m is outside the hand's range"),
    ([*MESH, f"object.mesh={BOTTLE}", "object.com_offset=[0.025, 0, 0.05]"],
     "object.com_offset: .* is outside the mesh"),  # beside the neck, in the bounding box
])
def test_a_bad_shape_option_is_refused_naming_its_field(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(None, overrides)


def _mesh_file(tmp_path, text: str) -> list[str]:
    path = tmp_path / "object.obj"
    path.write_text(text)
    return [*MESH, f"object.mesh={path}"]


# A tetrahedron 10 cm on a side, its triangles counter-clockwise from outside.
TETRAHEDRON = ("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
               "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")


@pytest.mark.parametrize("text, message", [
    ("not an obj file\n", "does not parse as an OBJ mesh"),
    (TETRAHEDRON.rsplit("f", 1)[0], r"is not a closed surface \(3 edges without a matching"),
    ("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n", "is not a closed surface"),
    (TETRAHEDRON.replace("f 1 3 2", "f 1 2 3"), "is not a closed surface"),  # one face flipped
    ("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"  # all flipped: closed, but inside out
     "f 1 2 3\nf 1 4 2\nf 2 4 3\nf 1 3 4\n", "triangles face inwards"),
])
def test_a_mesh_that_does_not_bound_a_solid_is_refused(tmp_path, text, message):
    with pytest.raises(ScenarioError, match=f"^object.mesh: .*{message}"):
        load_scenario(None, _mesh_file(tmp_path, text))


def test_a_mesh_that_does_not_exist_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="^object.mesh: no such file .*absent.obj"):
        load_scenario(None, [*MESH, f"object.mesh={tmp_path / 'absent.obj'}"])


def test_a_mesh_path_is_relative_to_the_file_that_names_it(tmp_path, monkeypatch):
    (tmp_path / "objects").mkdir()
    (tmp_path / "objects" / "bottle.obj").write_bytes(BOTTLE.read_bytes())
    (tmp_path / "scenarios").mkdir()
    path = tmp_path / "scenarios" / "s.yaml"
    path.write_text("object: {shape: mesh, size: [], mesh: ../objects/bottle.obj}\n")
    monkeypatch.chdir(tmp_path / "scenarios")  # ...wherever it is run from
    s = load_scenario(path)
    assert s.object.mesh == str(tmp_path / "objects" / "bottle.obj")
    # The resolved scenario a run writes names the same file from anywhere...
    resolved = tmp_path / "resolved.yaml"
    resolved.write_text(yaml_dump_typed(s))
    monkeypatch.chdir(tmp_path / "objects")
    assert load_scenario(resolved).object.mesh == s.object.mesh
    # ...and a --set one is relative to the working directory.
    assert load_scenario(path, ["object.mesh=bottle.obj"]).object.mesh == str(
        tmp_path / "objects" / "bottle.obj")


@pytest.mark.parametrize("name, shape", [("box_rounded", "box"), ("box_sharp", "box"),
                                         ("prism_hex", "prism"), ("bottle", "mesh"),
                                         ("egg", "mesh")])
def test_the_objects_with_edges_and_from_meshes_load(name, shape):
    s = load_scenario(name)
    assert s.object.shape == shape
    if shape == "mesh":
        assert Path(s.object.mesh).is_file() and Path(s.object.mesh).parent == BOTTLE.parent


@pytest.mark.parametrize("overrides, expected", [
    # The paper's cylinder, r 3 cm, 10 cm tall: its radius may shrink to 2.5 cm (x 0.833),
    # its height to 8 cm (x 0.8); its radius may grow to 4.5 cm (x 1.5), its height to 14 cm
    # (x 1.4).
    ([], (0.025 / 0.03, 0.14 / 0.10)),
    # A sphere's height is its width, which is what is checked: r 4.5 cm is already the largest.
    (["object.shape=sphere", "object.size=[0.045]"], (0.025 / 0.045, 1.0)),
    # A box's narrow side sets the low end, its wide side the high end.
    (["object.shape=box", "object.size=[0.055, 0.065, 0.1]"],
     (0.025 / 0.0275, min(0.045 / 0.0325, 1.4))),
])
def test_scale_range_is_the_factors_the_hand_s_range_takes(overrides, expected):
    o = load_scenario(None, overrides).object
    lo, hi = scenario.scale_range(o)
    assert (lo, hi) == pytest.approx(expected)
    for factor, ok in ((lo, True), (hi, True), (0.99 * lo, False), (1.01 * hi, False)):
        try:
            load_scenario(None, [*overrides, f"object.size={[factor * x for x in o.size]}"])
            assert ok
        except ScenarioError:
            assert not ok
