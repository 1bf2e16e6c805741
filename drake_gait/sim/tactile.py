"""TactileSensorArray: the 1-D distributive fingertip tactile sensors of the paper's §6.1.

Each fingertip reports a scalar normal force and *where on the fingertip* the pressure is, in
the fingertip's own frame T (origin at the sphere's centre). It cannot sense the object: the
surface normal is inferred from the fingertip's known shape — for a sphere, the line from its
centre through the contact point — by ``HandModel.surface_points``, on the controller side, with
the controller's own forward kinematics. That is what lets the controller work without 3-D/6-D
tactile sensing or the object's shape (docs/design.md §2).
"""

import contextlib
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import GeometryId
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_gait.hand import FINGERTIP_RADIUS, N_FINGERS
from drake_gait.systems.timing import TickTimer

CONTACT_THRESHOLD = 0.05
"""Normal force (N) above which a fingertip reports contact."""


def _moved_along_surface(tx: float, ty: float, tz: float, cos_a: float, sin_a_1: float,
                         sin_a_2: float) -> tuple[float, float, float]:
    """The point p_TC = (tx, ty, tz) turned about the sphere's centre T by an angle α towards
    the tangent direction cos φ e1 + sin φ e2 at it, its distance from T kept, where
    (cos_a, sin_a_1, sin_a_2) = (cos α, sin α cos φ, sin α sin φ): on the fingertip's
    surface, an arc of α · FINGERTIP_RADIUS.

    e1 is the tangent towards the fingertip's across-the-finger axis y_T (J3's axis) and
    e2 = u × e1, u the unit vector to the point; on the two poles on y_T, where that tangent
    vanishes, the tangent towards x_T stands in. In floats: the tactile array calls it for
    every fingertip it reads."""
    r = math.sqrt(tx * tx + ty * ty + tz * tz)
    ux, uy, uz = tx / r, ty / r, tz / r
    # |y_T - (y_T · u) u| = sqrt(1 - uy²), summed from the other two components: no
    # cancellation near the poles.
    n = math.sqrt(ux * ux + uz * uz)
    if n > 0.0:
        e1x, e1y, e1z = -uy * ux / n, n, -uy * uz / n
    else:
        n = math.sqrt(uy * uy + uz * uz)
        e1x, e1y, e1z = n, -ux * uy / n, -ux * uz / n
    e2x, e2y, e2z = uy * e1z - uz * e1y, uz * e1x - ux * e1z, ux * e1y - uy * e1x
    return (r * (cos_a * ux + sin_a_1 * e1x + sin_a_2 * e2x),
            r * (cos_a * uy + sin_a_1 * e1y + sin_a_2 * e2y),
            r * (cos_a * uz + sin_a_1 * e1z + sin_a_2 * e2z))


def _compose(X_AB: list, X_BC: list) -> list:
    """X_AC = X_AB X_BC for poses given as float rows [R | p] (3 x 4 nested lists)."""
    (b00, b01, b02, b03), (b10, b11, b12, b13), (b20, b21, b22, b23) = X_BC
    return [
        (a0 * b00 + a1 * b10 + a2 * b20, a0 * b01 + a1 * b11 + a2 * b21,
         a0 * b02 + a1 * b12 + a2 * b22, a0 * b03 + a1 * b13 + a2 * b23 + a3)
        for a0, a1, a2, a3 in X_AB
    ]


class TactileSensorArray(LeafSystem):
    """Per fingertip: in contact (0/1), the normal force (N) and the contact location p_TC (m)
    in the fingertip frame, from the simulation's contact results.

    The normal force of finger k is the total contact force on its fingertip along the direction
    from the contact centroid to the sphere's centre; Gaussian noise of ``force_noise`` (N) and
    ``position_noise`` (m, then projected back onto the sphere) models a real sensor. So does a
    constant ``position_bias`` (m): each sensor's location reading is displaced by that arc
    length along the fingertip's surface, in a tangent direction of its own, at an angle φ_k
    from the across-the-finger tangent (``_moved_along_surface``) drawn once per sensor,
    uniform, from ``seed``: a miscalibrated sensor, which a campaign over seeds draws afresh. It
    acts before the noise, and the normal force is taken along the biased normal, as the
    sensor's own inference would be.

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

    def __init__(self, plant: MultibodyPlant, fingertip_geometries: list[GeometryId],
                 force_noise: float = 0.0,
                 position_noise: float = 0.0, position_bias: float = 0.0, seed: int = 0,
                 timer: TickTimer | None = None):
        super().__init__()
        # A reading costs the controller nothing on hardware: the run's TickTimer keeps its
        # computation out of the controller's tick.
        self._sensing = timer.sensing() if timer else contextlib.nullcontext()
        tips = [plant.GetFrameByName(f"finger{k}_tip") for k in range(N_FINGERS)]
        self._body_index = [int(f.body().index()) for f in tips]
        # X_BT of each fingertip frame as float rows [R | p] (3 x 4): composing it with the body
        # pose in floats avoids RigidTransform's @, whose pydrake shape wrapper costs ~10 µs.
        self._X_BT = [f.GetFixedPoseInBodyFrame().GetAsMatrix34().tolist() for f in tips]
        # Only the fingertip spheres sense: a contact on a link is felt through the joints.
        # Keyed by the ids' integer values: hashing a GeometryId goes through its Python
        # binding (~1 µs a lookup), an int does not.
        self._finger_of_geometry = {g.get_value(): k for k, g in enumerate(fingertip_geometries)}
        self._force_noise = force_noise
        self._position_noise = position_noise
        self._rng = np.random.default_rng(seed)
        self._position_bias = position_bias
        # The bias directions come from a stream of their own, so that the noise draws are
        # those of the same sensor without a bias.
        phi = np.random.default_rng([seed, 1]).uniform(0.0, 2 * math.pi, N_FINGERS).tolist()
        alpha = position_bias / FINGERTIP_RADIUS  # the arc's angle about the sphere's centre
        self._bias = [(math.cos(alpha), math.sin(alpha) * math.cos(p),
                       math.sin(alpha) * math.sin(p)) for p in phi]
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        # One evaluation of the contact results serves all three outputs, each kept as its
        # port's vector: the ports copy it out, with no slicing or comparison of their own.
        self._reading = self.DeclareCacheEntry(
            description="reading",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make((np.zeros(N_FINGERS), np.zeros(N_FINGERS),
                                             np.zeros(3 * N_FINGERS))).Clone,
                calc=self._calc_reading,
            ),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclareVectorOutputPort("in_contact", N_FINGERS, self._calc_in_contact)
        self.DeclareVectorOutputPort("normal_force", N_FINGERS, self._calc_normal_force)
        self.DeclareVectorOutputPort("p_TC", 3 * N_FINGERS, self._calc_p_TC)

    def _calc_reading(self, context, value):
        with self._sensing:
            value.set_value(self._read(context))

    def _read(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """in_contact (4), f_n (4) and p_TC (12): the three outputs.

        The controller pulls this every tick, so it is written in plain floats: a numpy call or
        a RigidTransform operation on a 3-vector costs 0.5–5 µs, a float operation ~0.05 µs,
        and this sensor needs a few hundred of them (measured: ~250 µs with numpy per
        3-vector, ~40 µs in floats).
        """
        # Each hydroelastic_contact_info(i) and contact_surface() returns a copy of the contact
        # surface's mesh (pydrake): the loop reads each contact once.
        results: ContactResults = self._contact_results.Eval(context)
        # Per finger: [force on the fingertip (W), force-weighted contact point, weight].
        sums = [[0.0] * 7 for _ in range(N_FINGERS)]

        def add(k, sign, f_W, p_WC):
            fx, fy, fz = f_W
            w = math.sqrt(fx * fx + fy * fy + fz * fz)
            row = sums[k]
            row[0] += sign * fx
            row[1] += sign * fy
            row[2] += sign * fz
            row[3] += w * p_WC[0]
            row[4] += w * p_WC[1]
            row[5] += w * p_WC[2]
            row[6] += w

        fingers = self._finger_of_geometry
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            k_M = fingers.get(surface.id_M().get_value())
            k_N = fingers.get(surface.id_N().get_value())
            if k_M is None and k_N is None:
                continue
            F = info.F_Ac_W().translational().tolist()  # on the body of geometry M
            p = surface.centroid().tolist()
            if k_M is not None:
                add(k_M, 1.0, F, p)
            if k_N is not None:
                add(k_N, -1.0, F, p)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            # By geometry, not body: a link's cylinder shares its body with the fingertip.
            pair = info.point_pair()
            k_A = fingers.get(pair.id_A.get_value())
            k_B = fingers.get(pair.id_B.get_value())
            if k_A is None and k_B is None:
                continue
            F = info.contact_force().tolist()  # on body B
            p = info.contact_point().tolist()
            if k_A is not None:
                add(k_A, -1.0, F, p)
            if k_B is not None:
                add(k_B, 1.0, F, p)

        forces = [0.0] * N_FINGERS
        locations = [0.0] * (3 * N_FINGERS)
        poses = None
        for k, (fx, fy, fz, mx, my, mz, w) in enumerate(sums):
            if w <= 0.0:
                continue
            if poses is None:
                poses = self._body_poses.Eval(context)
            (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz) = _compose(
                poses[self._body_index[k]].GetAsMatrix34().tolist(), self._X_BT[k])
            # p_TC = R_TW (p_WC - p_WT), p_WC the force-weighted centroid of the contacts.
            dx, dy, dz = mx / w - px, my / w - py, mz / w - pz
            tx = r00 * dx + r10 * dy + r20 * dz
            ty = r01 * dx + r11 * dy + r21 * dz
            tz = r02 * dx + r12 * dy + r22 * dz
            if self._position_bias > 0:
                tx, ty, tz = _moved_along_surface(tx, ty, tz, *self._bias[k])
            if self._position_noise > 0:
                nx, ny, nz = self._rng.normal(0.0, self._position_noise, 3).tolist()
                tx, ty, tz = tx + nx, ty + ny, tz + nz
            scale = 1.0 / max(math.sqrt(tx * tx + ty * ty + tz * tz), 1e-12)
            ux, uy, uz = tx * scale, ty * scale, tz * scale
            # The object pushes the fingertip towards the sphere's centre: f_n = -f · (R_WT u_T).
            f_n = -(fx * (r00 * ux + r01 * uy + r02 * uz)
                    + fy * (r10 * ux + r11 * uy + r12 * uz)
                    + fz * (r20 * ux + r21 * uy + r22 * uz))
            if self._force_noise > 0:
                f_n += self._rng.normal(0.0, self._force_noise)
            forces[k] = max(f_n, 0.0)
            locations[3 * k:3 * k + 3] = (FINGERTIP_RADIUS * ux, FINGERTIP_RADIUS * uy,
                                          FINGERTIP_RADIUS * uz)
        in_contact = [1.0 if f > CONTACT_THRESHOLD else 0.0 for f in forces]
        return np.array(in_contact), np.array(forces), np.array(locations)

    def _eval(self, context):
        return self._reading.Eval(context)

    def _calc_in_contact(self, context, output):
        output.SetFromVector(self._eval(context)[0])

    def _calc_normal_force(self, context, output):
        output.SetFromVector(self._eval(context)[1])

    def _calc_p_TC(self, context, output):
        output.SetFromVector(self._eval(context)[2])

