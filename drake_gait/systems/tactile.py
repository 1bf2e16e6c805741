"""TactileSensorArray: the 1-D distributive fingertip tactile sensors of the paper's §6.1.

Each fingertip reports a scalar normal force and *where on the fingertip* the pressure is, in
the fingertip's own frame T (origin at the sphere's centre). It cannot sense the object: the
surface normal is inferred from the fingertip's known shape — for a sphere, the line from its
centre through the contact point — by ``contact_in_world``, on the controller side, with the
controller's own forward kinematics. That is what lets the controller work without 3-D/6-D
tactile sensing or the object's shape (DESIGN §1).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS

CONTACT_THRESHOLD = 0.05
"""Normal force (N) above which a fingertip reports contact."""


def contact_in_world(X_WT: RigidTransform, p_TC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The contact point p_WC and the unit normal n_W pointing from the fingertip into the
    object, inferred from a tactile reading p_TC and the fingertip's spherical shape."""
    norm = np.linalg.norm(p_TC)
    u_T = p_TC / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    p_WC = X_WT @ (FINGERTIP_RADIUS * u_T)
    return p_WC, X_WT.rotation() @ u_T


class TactileSensorArray(LeafSystem):
    """Per fingertip: in contact (0/1), the normal force (N) and the contact location p_TC (m)
    in the fingertip frame, from the simulation's contact results.

    The normal force of finger k is the total contact force on its fingertip along the direction
    from the contact centroid to the sphere's centre; Gaussian noise of ``force_noise`` (N) and
    ``position_noise`` (m, then projected back onto the sphere) models a real sensor.

    .. pydrake_system::

        name: TactileSensorArray
        input_ports:
        - contact_results
        - body_poses
        output_ports:
        - in_contact
        - normal_force
        - p_TC
    """

    def __init__(self, plant: MultibodyPlant, force_noise: float = 0.0,
                 position_noise: float = 0.0, seed: int = 0):
        super().__init__()
        tips = [plant.GetFrameByName(f"finger{k}_tip") for k in range(N_FINGERS)]
        self._body_index = [f.body().index() for f in tips]
        self._X_BT = [f.GetFixedPoseInBodyFrame() for f in tips]
        inspector_ids = [plant.GetCollisionGeometriesForBody(f.body()) for f in tips]
        self._finger_of_geometry = {g: k for k, ids in enumerate(inspector_ids) for g in ids}
        self._finger_of_body = {b: k for k, b in enumerate(self._body_index)}
        self._force_noise = force_noise
        self._position_noise = position_noise
        self._rng = np.random.default_rng(seed)
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        # One evaluation of the contact results serves all three outputs.
        self._reading = self.DeclareCacheEntry(
            description="reading",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(np.zeros((N_FINGERS, 4))).Clone,
                calc=self._calc_reading,
            ),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclareVectorOutputPort("in_contact", N_FINGERS, self._calc_in_contact)
        self.DeclareVectorOutputPort("normal_force", N_FINGERS, self._calc_normal_force)
        self.DeclareVectorOutputPort("p_TC", 3 * N_FINGERS, self._calc_p_TC)

    def _calc_reading(self, context, value):
        """Rows [f_n, p_TC] per finger."""
        results: ContactResults = self.get_input_port(0).Eval(context)
        poses = self.get_input_port(1).Eval(context)
        X_WT = [poses[int(b)] @ X_BT for b, X_BT in zip(self._body_index, self._X_BT)]
        force = np.zeros((N_FINGERS, 3))  # on the fingertip, world frame
        moment = np.zeros((N_FINGERS, 3))  # force-weighted contact points, for the centroid
        weight = np.zeros(N_FINGERS)

        def add(k, f_W, p_WC):
            force[k] += f_W
            w = np.linalg.norm(f_W)
            moment[k] += w * p_WC
            weight[k] += w

        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            F = info.F_Ac_W().translational()  # on the body of geometry M
            for gid, sign in ((surface.id_M(), 1.0), (surface.id_N(), -1.0)):
                k = self._finger_of_geometry.get(gid)
                if k is not None:
                    add(k, sign * F, surface.centroid())
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            F = info.contact_force()  # on body B
            for b, sign in ((info.bodyA_index(), -1.0), (info.bodyB_index(), 1.0)):
                k = self._finger_of_body.get(b)
                if k is not None:
                    add(k, sign * F, info.contact_point())

        reading = np.zeros((N_FINGERS, 4))
        for k in range(N_FINGERS):
            if weight[k] <= 0.0:
                continue
            p_WC = moment[k] / weight[k]
            p_TC = X_WT[k].inverse() @ p_WC
            if self._position_noise > 0:
                p_TC = p_TC + self._rng.normal(0.0, self._position_noise, 3)
            u_T = p_TC / max(np.linalg.norm(p_TC), 1e-12)
            # The object pushes the fingertip towards the sphere's centre.
            f_n = -force[k] @ (X_WT[k].rotation() @ u_T)
            if self._force_noise > 0:
                f_n += self._rng.normal(0.0, self._force_noise)
            reading[k, 0] = max(f_n, 0.0)
            reading[k, 1:] = FINGERTIP_RADIUS * u_T
        value.set_value(reading)

    def _eval(self, context):
        return self._reading.Eval(context)

    def _calc_in_contact(self, context, output):
        output.SetFromVector((self._eval(context)[:, 0] > CONTACT_THRESHOLD).astype(float))

    def _calc_normal_force(self, context, output):
        output.SetFromVector(self._eval(context)[:, 0])

    def _calc_p_TC(self, context, output):
        output.SetFromVector(self._eval(context)[:, 1:].ravel())


def contacts_in_world(hand, p_TC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``contact_in_world`` for all four fingertips of an updated ``HandModel``: p_WC and n_W,
    each (4, 3), from the tactile readings p_TC (12,)."""
    readings = np.asarray(p_TC).reshape(N_FINGERS, 3)
    pairs = [contact_in_world(hand.X_WT(k), readings[k]) for k in range(N_FINGERS)]
    return np.array([p for p, _ in pairs]), np.array([n for _, n in pairs])
