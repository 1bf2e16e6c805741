"""The sim side: a free object, a computed initial grasp, a pedestal under the object."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder

from drake_gait import PACKAGE_DIR
from drake_gait.scenario import ObjectConfig, load_scenario
from drake_gait.sim.world import add_world, lowest_point_depth, object_inertia

# Objects across docs/design.md §5's range; the grasp must be computed for each, not tabled.
OBJECTS = [
    [],
    ["object.shape=ellipsoid", "object.size=[0.035, 0.03, 0.05]"],
    ["object.size=[0.025, 0.08]"],
    ["object.size=[0.045, 0.14]"],
    ["object.shape=sphere", "object.size=[0.045]"],
    ["object.shape=capsule", "object.size=[0.03, 0.06]"],
    ["object.shape=box", "object.size=[0.09, 0.06, 0.12]"],
    ["object.shape=ellipsoid", "object.size=[0.045, 0.025, 0.07]"],
    ["object.shape=box", "object.size=[0.06, 0.06, 0.10]", "object.edge_radius=0.005"],
    ["object.shape=prism", "object.size=[0.035, 0.10]", "object.sides=6"],  # two on corners
    ["object.shape=prism", "object.size=[0.04, 0.09]", "object.sides=3"],
    ["object.shape=mesh", "object.size=[]", f"object.mesh={PACKAGE_DIR / 'objects/bottle.obj'}"],
    ["object.shape=mesh", "object.size=[]", f"object.mesh={PACKAGE_DIR / 'objects/egg.obj'}"],
]
HYDROELASTIC_LAYER = 0.001  # m: the deepest the compliant fingertips may start inside


def _built(overrides):
    builder = DiagramBuilder()
    world = add_world(builder, load_scenario(None, overrides))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = world.plant.GetMyMutableContextFromRoot(context)
    world.set_initial_state(plant_context)
    return world, plant_context


def test_object_is_a_free_body(cylinder_world):
    plant, body = cylinder_world.plant, cylinder_world.object_body
    assert body.is_floating_base_body()
    assert plant.num_positions(cylinder_world.object_instance) == 7
    assert plant.num_velocities(cylinder_world.object_instance) == 6
    assert body.default_mass() == pytest.approx(0.5)


@pytest.mark.parametrize("overrides", OBJECTS,
                         ids=lambda o: " ".join(x.rsplit("/", 1)[-1] for x in o) or "cylinder")
def test_initial_grasp_touches_every_object_and_it_rests_on_the_pedestal(overrides):
    world, plant_context = _built(overrides)
    plant = world.plant
    query = plant.get_geometry_query_input_port().Eval(plant_context)
    inspector = query.inspector()
    (object_geometry,) = plant.GetCollisionGeometriesForBody(world.object_body)
    for tip in world.fingertip_geometries:
        try:
            d = query.ComputeSignedDistancePairClosestPoints(tip, object_geometry).distance
        except RuntimeError:
            # FCL's GJK fails on some sphere–ellipsoid pairs in contact; the exact distance of
            # the sphere's centre to the ellipsoid along its normal stands in.
            d = _ellipsoid_gap(world, plant_context, tip, inspector)
        assert -HYDROELASTIC_LAYER <= d <= 0.001, inspector.GetName(tip)
    pedestal = next(g for g in inspector.GetAllGeometryIds()
                    if inspector.GetName(g) == "pedestal")
    d = query.ComputeSignedDistancePairClosestPoints(object_geometry, pedestal).distance
    assert abs(d) < 1e-6
    # Its lowest point is on the pedestal's top, by the metrics' account too.
    X_WO0 = world.X_WO0
    pose = np.r_[X_WO0.translation(), X_WO0.rotation().ToQuaternion().wxyz()]
    assert world.pedestal_clearance(pose) == pytest.approx([0.0], abs=1e-12)
    q = world.q0
    hand = plant.GetJointIndices(world.hand)
    lo = np.concatenate([plant.get_joint(j).position_lower_limits() for j in hand])
    hi = np.concatenate([plant.get_joint(j).position_upper_limits() for j in hand])
    assert np.all(q >= lo) and np.all(q <= hi)


def _ellipsoid_gap(world, plant_context, tip, inspector):
    """Signed gap between a fingertip sphere and the ellipsoid object along the ray from the
    ellipsoid's centre through the sphere's centre (exact on the principal axes, where the
    world places the fingertips)."""
    plant = world.plant
    body = plant.GetBodyFromFrameId(inspector.GetFrameId(tip))
    p_WT = plant.EvalBodyPoseInWorld(plant_context, body) @ inspector.GetPoseInFrame(tip)
    X_WO = plant.EvalBodyPoseInWorld(plant_context, world.object_body)
    p_OT = X_WO.inverse() @ p_WT.translation()
    (object_geometry,) = plant.GetCollisionGeometriesForBody(world.object_body)
    e = inspector.GetShape(object_geometry)
    on_surface = np.sqrt((p_OT[0] / e.a()) ** 2 + (p_OT[1] / e.b()) ** 2 + (p_OT[2] / e.c()) ** 2)
    return np.linalg.norm(p_OT) * (1 - 1 / on_surface) - inspector.GetShape(tip).radius()


def _tilted(roll: float) -> np.ndarray:
    """R_WO (1, 3, 3) of an object turned by ``roll`` about x."""
    return RollPitchYaw(roll, 0.0, 0.0).ToRotationMatrix().matrix()[None]


def test_lowest_point_depth_of_each_shape_upright_on_its_side_and_tilted():
    cylinder = ObjectConfig(shape="cylinder", size=[0.03, 0.10])
    capsule = ObjectConfig(shape="capsule", size=[0.03, 0.06])
    sphere = ObjectConfig(shape="sphere", size=[0.04])
    ellipsoid = ObjectConfig(shape="ellipsoid", size=[0.04, 0.03, 0.05])
    box = ObjectConfig(shape="box", size=[0.08, 0.06, 0.1])
    for obj in (cylinder, capsule, sphere, ellipsoid, box):
        _, hy, hz = obj.solid().half_extents()
        assert lowest_point_depth(obj, _tilted(0.0)) == pytest.approx([hz])
        assert lowest_point_depth(obj, _tilted(np.pi / 2)) == pytest.approx([hy])
    theta = 0.3
    assert lowest_point_depth(cylinder, _tilted(theta)) == pytest.approx(
        [0.05 * np.cos(theta) + 0.03 * np.sin(theta)])  # the rim
    assert lowest_point_depth(capsule, _tilted(theta)) == pytest.approx(
        [0.03 * np.cos(theta) + 0.03])  # a cap's sphere
    assert lowest_point_depth(sphere, RollPitchYaw(0.3, -1.2, 2.0).ToRotationMatrix().matrix()[
        None]) == pytest.approx([0.04])
    assert lowest_point_depth(ellipsoid, _tilted(theta)) == pytest.approx(
        [np.hypot(0.03 * np.sin(theta), 0.05 * np.cos(theta))])
    assert lowest_point_depth(box, _tilted(np.pi / 4)) == pytest.approx(
        [(0.03 + 0.05) / np.sqrt(2)])  # an edge
    assert lowest_point_depth(box, _tilted(np.pi)) == pytest.approx([0.05])  # upside down


def test_pair_friction_combines_to_the_scenarios():
    from drake_gait.sim.world import FINGERTIP_FRICTION, pair_friction

    for mu in (0.6, 1.0, 1.2):
        m = pair_friction(mu)
        assert 2 * m * FINGERTIP_FRICTION / (m + FINGERTIP_FRICTION) == pytest.approx(mu)


def test_com_offset_moves_the_centre_of_mass_not_the_tracked_frame():
    p_OBcm = [0.01, -0.005, 0.02]
    world, plant_context = _built([f"object.com_offset={p_OBcm}"])
    body = world.object_body
    np.testing.assert_allclose(body.CalcCenterOfMassInBodyFrame(plant_context), p_OBcm,
                               rtol=0, atol=1e-15)
    assert body.get_mass(plant_context) == 0.5
    # The inertia about the COM is the uniform cylinder's, as without an offset.
    M_BBcm = body.CalcSpatialInertiaInBodyFrame(plant_context).Shift(p_OBcm)
    M_BBcm_centred = object_inertia(ObjectConfig())
    np.testing.assert_allclose(M_BBcm.CopyToFullMatrix6(), M_BBcm_centred.CopyToFullMatrix6(),
                               rtol=0, atol=1e-18)
    # Geometry and body frame stay put: the tracked pose is the body frame, not the COM.
    plant = world.plant
    inspector = plant.get_geometry_query_input_port().Eval(plant_context).inspector()
    for g in plant.GetCollisionGeometriesForBody(body):
        assert inspector.GetPoseInFrame(g).IsExactlyIdentity()
    assert plant.EvalBodyPoseInWorld(plant_context, body).IsExactlyEqualTo(world.X_WO0)


@pytest.mark.parametrize("shape, size", [("cylinder", [0.03, 0.10]), ("capsule", [0.03, 0.06]),
                                         ("sphere", [0.045]),
                                         ("ellipsoid", [0.035, 0.03, 0.05]),
                                         ("box", [0.09, 0.06, 0.12])])
def test_a_zero_com_offset_builds_the_centred_inertia_bitwise(shape, size):
    unit = {"cylinder": lambda: UnitInertia.SolidCylinder(*size, [0, 0, 1]),
            "capsule": lambda: UnitInertia.SolidCapsule(*size, [0, 0, 1]),
            "sphere": lambda: UnitInertia.SolidSphere(*size),
            "ellipsoid": lambda: UnitInertia.SolidEllipsoid(*size),
            "box": lambda: UnitInertia.SolidBox(*size)}[shape]()
    for mass in (0.5, 0.625, 0.3):
        centred = SpatialInertia(mass, np.zeros(3), unit)  # what the world built before
        built = object_inertia(ObjectConfig(shape=shape, size=size, mass=mass))
        assert built.CopyToFullMatrix6().tobytes() == centred.CopyToFullMatrix6().tobytes()


def test_only_the_sim_side_reads_the_com_offset():
    # docs/design.md §2: the controller is not told where the centre of mass is. (A sweep
    # draws it as one of its trials' scenario fields, the physics of each run.)
    readers = {p.relative_to(PACKAGE_DIR).as_posix() for p in PACKAGE_DIR.rglob("*.py")
               if "com_offset" in p.read_text()}
    assert readers == {"scenario.py", "sim/world.py", "sweep/spec.py"}


def _pushed_up(overrides):
    """The paper's cylinder in the plant-only hold, pushed up with 30 N from 0.1 s to 1.2 s:
    the object's height and the hand bodies it touches (point contact) at the end."""
    from pydrake.systems.analysis import Simulator

    from drake_gait.diagram import build_hold_diagram

    scenario = load_scenario(None, [
        "task.lift=0.0", "disturbance=[{start: 0.1, end: 1.2, force: [0.0, 0.0, 30.0]}]",
        *overrides])
    handles = build_hold_diagram(scenario)
    simulator = Simulator(handles.diagram)
    context = simulator.get_mutable_context()
    plant = handles.world.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    handles.world.set_initial_state(plant_context)
    simulator.AdvanceTo(1.2)
    z = plant.EvalBodyPoseInWorld(plant_context, handles.world.object_body).translation()[2]
    results = plant.get_contact_results_output_port().Eval(plant_context)
    touched = set()
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        for index in (info.bodyA_index(), info.bodyB_index()):
            if plant.get_body(index).model_instance() == handles.world.hand:
                touched.add(plant.get_body(index).name())
    return z, touched


def test_the_hand_is_solid_an_object_pushed_into_it_stops_there():
    # On a slippery cylinder (10 cm tall) 30 N up overcomes the fingertips' grip: it slides up
    # between them until it meets the palm's underside (z 0.091), and stays there.
    # At the 1 ms step this bound was set at: at the default 2 ms, SAP stiffens a rigid point
    # contact only as far as the step resolves and the 30 N press the object 4.4 mm into the
    # palm, past the bound (a known limit, docs/performance.md).
    z, touched = _pushed_up(["object.friction=0.1", "plant.time_step=0.001"])
    assert touched == {"palm"}
    assert 0.091 - 0.05 < z < 0.091 + 0.003 - 0.05  # its top at the palm, 3 mm in at most


def test_an_object_with_edges_is_held_with_two_fingertips_on_its_corners(tmp_path):
    # The hexagonal prism's corners face fingers 1 and 3 at the start: they hold on an edge
    # while the object turns 0.4 rad (23°) under them, the others on faces.
    from drake_gait.hand import HandModel
    from drake_gait.run import run_scenario

    scenario = load_scenario("prism_hex", ["task.duration=2.0"])
    metrics, code = run_scenario(scenario, tmp_path, record=False, progress=None)
    assert code == 0 and not metrics["dropped"]
    assert metrics["max_position_error_m"] < 0.005
    assert metrics["max_orientation_error_rad"] < 0.02
    log = np.load(tmp_path / "log.npz")
    assert np.all(log["normal_force"][-10:] > 0.5)
    # Fingers 1 and 3 held on the corners at ±90° (within the 1 cm fingertip's contact
    # patch) as the object turned.
    from drake_gait.metrics import quat_to_rotation

    hand = HandModel()
    for i in (np.searchsorted(log["t"], 0.5), len(log["t"]) - 1):
        hand.update(log["q"][i])
        p_WC, _ = hand.surface_points(log["p_TC"][i].reshape(4, 3))
        R_WO = quat_to_rotation(log["object_pose"][i:i + 1, 3:7])[0]
        p_OC = (p_WC - log["object_pose"][i, :3]) @ R_WO
        corners = np.array([[0.0, 0.035], [0.0, -0.035]])
        assert np.all(np.linalg.norm(p_OC[[1, 3], :2] - corners, axis=1) < 0.003), p_OC


def _resolution_hints(world):
    inspector = world.scene_graph.model_inspector()
    hints = {}
    for geometry in inspector.GetAllGeometryIds():
        props = inspector.GetProximityProperties(geometry)
        if props is not None and props.HasProperty("hydroelastic", "resolution_hint"):
            hints[geometry] = props.GetProperty("hydroelastic", "resolution_hint")
    return hints


def test_the_fingertips_take_the_scenario_s_mesh_resolution_and_nothing_else_does():
    default, _ = _built([])
    finer, _ = _built(["hand.fingertip_resolution=0.003"])
    # The default is the SDF's own hint, untouched.
    assert [_resolution_hints(default)[g] for g in default.fingertip_geometries] == [0.005] * 4
    assert [_resolution_hints(finer)[g] for g in finer.fingertip_geometries] == [0.003] * 4
    others = [h for g, h in _resolution_hints(finer).items() if g not in finer.fingertip_geometries]
    assert others == [h for g, h in _resolution_hints(default).items()
                      if g not in default.fingertip_geometries]
