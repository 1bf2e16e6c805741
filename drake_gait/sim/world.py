"""The simulation side (docs/design.md §2): hand + free object + pedestal in a MultibodyPlant.

Only this module (with :mod:`drake_gait.sim.shapes`), the sensors and the metrics know the object's
true shape, mass and friction.
The object is a free body under gravity resting on a pedestal at t = 0, its frame O (its
centroid) at the grasp height z = 0 and its lowest point on the pedestal's top; the initial
grasp is computed for whatever object the scenario names: each fingertip is placed on the
object's surface straight in from its knuckle, and the joint angles come from inverse
kinematics within the joint limits.
"""

import dataclasses as dc

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    CollisionFilterDeclaration,
    GeometryId,
    GeometrySet,
    ProximityProperties,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    PdControllerGains,
    RigidBody,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder

from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS, HandModel, add_hand, finger_slice
from drake_gait.metrics import quat_to_rotation
from drake_gait.scenario import ObjectConfig, Scenario

FINGERTIP_FRICTION = 1.5
"""The fingertips' friction coefficient in hand.sdf; the object's is set so the pair has the
scenario's (Drake combines a pair as 2·μa·μb/(μa + μb))."""
OBJECT_RESOLUTION_HINT = 0.01
"""Mesh resolution (m) of the rigid object's hydroelastic representation."""
INITIAL_PENETRATION = 0.0003
"""How far (m) each fingertip starts inside the surface, so all four touch at t = 0."""
PEDESTAL_SIZE = (0.04, 0.04, 0.10)


@dc.dataclass
class World:
    """Handles into the simulation built by ``add_world``."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    hand: ModelInstanceIndex
    object_instance: ModelInstanceIndex
    object_body: RigidBody
    fingertip_geometries: list[GeometryId]
    q0: np.ndarray
    """The initial grasp: the hand's 12 joint angles."""
    X_WO0: RigidTransform
    """The object's pose at t = 0."""
    object_config: ObjectConfig
    """The object's true shape (and mass, friction), which only the sim side knows."""
    pedestal_top_z: float
    """Height (m) of the pedestal's top face in W, where the object's lowest point is at t = 0."""

    def pedestal_clearance(self, pose: np.ndarray) -> np.ndarray:
        """How high (m) the object's lowest point is above the pedestal's top, at poses (N, 7)
        [x, y, z, qw, qx, qy, qz] in W (a logged ``object_pose``): 0 where it sat at t = 0,
        negative below the top (pressed into it, or beside it and lower)."""
        pose = np.asarray(pose, dtype=float).reshape(-1, 7)
        depth = lowest_point_depth(self.object_config, quat_to_rotation(pose[:, 3:7]))
        return pose[:, 2] - depth - self.pedestal_top_z

    def set_initial_state(self, plant_context) -> None:
        self.plant.SetPositions(plant_context, self.hand, self.q0)
        self.plant.SetVelocities(plant_context, self.hand, np.zeros(len(self.q0)))
        self.plant.SetFreeBodyPose(plant_context, self.object_body, self.X_WO0)


def lowest_point_depth(obj: ObjectConfig, R_WO: np.ndarray) -> np.ndarray:
    """How far (m) below its origin the object reaches at orientations R_WO (N, 3, 3): its
    shape's support function h(u_O) = max over its points p_O of u_O · p_O, along
    u_O = R_WOᵀ (−z_W)."""
    u = -np.asarray(R_WO, dtype=float)[:, 2, :]  # row 2 of R_WO is z_W in O
    return obj.solid().support(u)


def object_inertia(obj: ObjectConfig) -> SpatialInertia:
    """The spatial inertia of the object B about the origin of its frame O (the geometry's
    centroid, the frame the tracker reports), expressed in O: the uniform solid's central
    inertia with the centre of mass at p_OBcm = ``obj.com_offset``."""
    G_BBcm = obj.solid().unit_inertia()
    p_OBcm = np.array(obj.com_offset, dtype=float)
    return SpatialInertia(obj.mass, p_OBcm, G_BBcm.ShiftFromCenterOfMass(-p_OBcm))


def pair_friction(mu_pair: float, mu_other: float = FINGERTIP_FRICTION) -> float:
    """The coefficient that, combined with ``mu_other`` by Drake's rule, gives ``mu_pair``."""
    if mu_pair >= 2 * mu_other:
        raise ValueError(f"friction {mu_pair} needs fingertips of friction > {mu_pair / 2}")
    return mu_pair * mu_other / (2 * mu_other - mu_pair)


def fingertip_targets(obj: ObjectConfig, X_WO: RigidTransform, hand: HandModel,
                      depth: float) -> np.ndarray:
    """Fingertip-sphere centres (4, 3) on the object's surface straight in from each knuckle,
    sunk ``depth`` into it along the surface normal."""
    hand.update(hand.q_mid)
    solid = obj.solid()
    targets = []
    for k in range(N_FINGERS):
        knuckle = hand.plant.GetFrameByName(f"finger{k}_knuckle").CalcPoseInWorld(hand.context)
        u_W = knuckle.translation() * np.array([1.0, 1.0, 0.0])
        u_O = X_WO.rotation().inverse() @ (u_W / np.linalg.norm(u_W))
        p_O, n_O = solid.surface_point(u_O)
        targets.append(X_WO @ (p_O + (FINGERTIP_RADIUS - depth) * n_O))
    return np.array(targets)


def initial_grasp(obj: ObjectConfig, X_WO: RigidTransform, hand: HandModel) -> np.ndarray:
    """Joint angles that put every fingertip sphere on the object's surface (within the joint
    limits). Raises ValueError, naming the object's size field, if the hand cannot reach."""
    targets = fingertip_targets(obj, X_WO, hand, INITIAL_PENETRATION)
    try:
        return solve_fingertip_ik(hand, targets, hand.q_mid)
    except ValueError as e:
        raise ValueError(f"object.{obj.solid().size_field}: {e}") from None


def solve_fingertip_ik(hand: HandModel, p_WT_target: np.ndarray, q_start: np.ndarray,
                       tol: float = 1e-7) -> np.ndarray:
    """Damped Newton steps on each finger's 3×3 kinematics, clipped to the joint limits. Raises
    ValueError when they do not reach the targets."""
    q = q_start.copy()
    for _ in range(200):
        hand.update(q)
        err = p_WT_target - hand.fingertip_positions()
        if np.max(np.linalg.norm(err, axis=1)) < tol:
            return q
        for k in range(N_FINGERS):
            J = hand.jacobian(k)
            dq = np.linalg.solve(J.T @ J + 1e-8 * np.eye(3), J.T @ err[k])
            s = finger_slice(k)
            q[s] = np.clip(q[s] + dq, hand.q_min[s], hand.q_max[s])
    worst = np.max(np.linalg.norm(err, axis=1))
    raise ValueError(f"the hand cannot reach this object (fingertip error {worst:.4f} m)")


def solid_hand(plant: MultibodyPlant, scene_graph: SceneGraph, hand: ModelInstanceIndex
               ) -> list[GeometryId]:
    """Makes the finalized ``plant``'s hand solid to everything else but not to itself (except
    fingertip with fingertip: neighbouring links overlap at their joints by design), and
    returns the four fingertip spheres' collision geometries in finger order."""
    inspector = scene_graph.model_inspector()
    ids = [g for b in plant.GetBodyIndices(hand)
           for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    by_name = {inspector.GetName(g).split("::")[-1]: g for g in ids}
    tips = [by_name[f"finger{k}_tip_collision"] for k in range(N_FINGERS)]
    links = [g for g in ids if g not in tips]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(GeometrySet(links))
        .ExcludeBetween(GeometrySet(links), GeometrySet(tips)))
    return tips


def _set_fingertip_resolution(plant: MultibodyPlant, scene_graph: SceneGraph,
                              tips: list[GeometryId], resolution: float) -> None:
    """Gives the fingertip spheres' hydroelastic meshes ``resolution`` (m) in place of the
    SDF's hint (the scenario's ``hand.fingertip_resolution``)."""
    inspector = scene_graph.model_inspector()
    for tip in tips:
        props = ProximityProperties(inspector.GetProximityProperties(tip))
        if props.GetProperty("hydroelastic", "resolution_hint") != resolution:  # else the SDF's
            props.UpdateProperty("hydroelastic", "resolution_hint", resolution)
            scene_graph.AssignRole(plant.get_source_id(), tip, props, RoleAssign.kReplace)


def add_world(builder: DiagramBuilder, scenario: Scenario,
              hold_gains: PdControllerGains | None = None) -> World:
    """Adds plant and scene graph for ``scenario``; with ``hold_gains`` the hand's actuators get
    implicit PD control (SAP), driven through the plant's desired-state port."""
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    hand = add_hand(plant)
    obj = scenario.object
    object_instance = plant.AddModelInstance("object")
    body = plant.AddRigidBody("object", object_instance, object_inertia(obj))
    solid = obj.solid()
    shape = solid.drake_shape()
    props = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(*(2 * [pair_friction(obj.friction)])),
                       properties=props)
    AddRigidHydroelasticProperties(OBJECT_RESOLUTION_HINT, props)
    plant.RegisterCollisionGeometry(body, RigidTransform(), shape, "object_collision", props)
    plant.RegisterVisualGeometry(body, RigidTransform(), shape, "object_visual",
                                 [0.85, 0.85, 0.8, 0.9])
    # A stripe across the object's top so its rotation reads in the recording.
    hx = solid.half_extents()[0]
    top, bottom = solid.support(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    plant.RegisterVisualGeometry(body, RigidTransform([hx * 0.45, 0, top]),
                                 Box(hx * 0.9, 0.005, 0.002), "object_marker", [0.8, 0.1, 0.1, 1])

    w, d, h = PEDESTAL_SIZE
    X_WP = RigidTransform([0, 0, -bottom - h / 2])
    pedestal = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=pedestal)
    AddRigidHydroelasticProperties(pedestal)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WP, Box(w, d, h), "pedestal", pedestal)
    plant.RegisterVisualGeometry(plant.world_body(), X_WP, Box(w, d, h), "pedestal_visual",
                                 [0.45, 0.35, 0.25, 1])
    plant.Finalize()
    if hold_gains is not None:
        # Set after Finalize: gains set before it did not reach the SAP driver (measured).
        for index in plant.GetJointActuatorIndices(hand):
            plant.get_mutable_joint_actuator(index).set_controller_gains(hold_gains)

    X_WO0 = RigidTransform([0.0, 0.0, 0.0])
    q0 = initial_grasp(obj, X_WO0, HandModel())
    tips = solid_hand(plant, scene_graph, hand)
    _set_fingertip_resolution(plant, scene_graph, tips, scenario.hand.fingertip_resolution)
    return World(plant, scene_graph, hand, object_instance, body, tips, q0, X_WO0, obj,
                 X_WP.translation()[2] + h / 2)

