"""The controller's own model of the hand: kinematics and gravity from ``models/hand.sdf`` alone.

This is a hand-only ``MultibodyPlant`` — never the simulation plant — so everything the controller
computes from it uses only joint encoders and the hand's own geometry (docs/design.md §2). It
serves the fingertip positions p_WT and translational Jacobians J(q_Ib) of eqs. (6)–(9), the hand
Jacobian J_h of τ = J_hᵀ f* + N(q) (§5) and the gravity torques N(q).

Joint order: q has 12 entries, finger k's joints J1, J2, J3 at 3k, 3k+1, 3k+2 (the SDF's order,
checked at construction). ``update(q)`` sets the context once per tick; every query reads it,
and what several systems ask for in one tick (fingertip poses, N(q)) is computed once.
"""

import math

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context

from drake_gait import MODELS_DIR

N_FINGERS = 4
N_JOINTS = 3
HAND_SDF = MODELS_DIR / "hand.sdf"
FINGERTIP_RADIUS = 0.01
"""Radius of the spherical fingertips (m), as in the SDF; the tactile normal is inferred from it."""
_ORIGIN = np.zeros(3)
_ORIGIN.flags.writeable = False


def finger_slice(k: int) -> slice:
    """Finger k's entries in a 12-vector of joint quantities."""
    return slice(N_JOINTS * k, N_JOINTS * (k + 1))


def add_hand(plant: MultibodyPlant):
    """Parses the hand into ``plant`` (before Finalize) and returns its model instance."""
    parser = Parser(plant)
    parser.package_map().Add("drake_gait", str(MODELS_DIR))
    (hand,) = parser.AddModels(str(HAND_SDF))
    return hand


class HandModel:
    """Fingertip kinematics and gravity torques of the hand, from its own hand-only plant.

    ``update(q)`` sets the joint angles once per control tick. The controller's three systems
    share one HandModel and ask for the same quantities in one tick, so each is computed once
    per q, all four fingers at a time: the fingertip frames and the spatial Jacobians of their
    origins (one pass: four pydrake calls each), from which the Jacobian of any point fixed in a
    fingertip is a shift (:meth:`jacobian`, :meth:`contact_jacobians`), and N(q).
    """

    def __init__(self):
        self.plant = MultibodyPlant(time_step=0.0)
        self.model_instance = add_hand(self.plant)
        self.plant.Finalize()
        self.context: Context = self.plant.CreateDefaultContext()
        self.tip_frames = [self.plant.GetFrameByName(f"finger{k}_tip") for k in range(N_FINGERS)]
        joints = [
            self.plant.GetJointByName(f"finger{k}_j{i + 1}")
            for k in range(N_FINGERS)
            for i in range(N_JOINTS)
        ]
        assert [j.position_start() for j in joints] == list(range(N_FINGERS * N_JOINTS))
        self.q_min = np.array([j.position_lower_limits()[0] for j in joints])
        self.q_max = np.array([j.position_upper_limits()[0] for j in joints])
        self.q_mid = 0.5 * (self.q_min + self.q_max)
        for limits in (self.q_min, self.q_max, self.q_mid):
            limits.flags.writeable = False  # shared by every system of the controller
        self._world = self.plant.world_frame()
        self._q_key = None
        self._forget()

    def _forget(self) -> None:
        self._frames = None
        self._spatial = None
        self._gravity = None
        self._surface = (None, None)
        self._contact_J = (None, None)

    def update(self, q: np.ndarray) -> None:
        """Sets the joint angles every later query reads. The controller's systems share one
        HandModel, so repeating the same q in a tick costs next to nothing (one bytes compare,
        ~0.1 µs, where np.array_equal takes ~2 µs)."""
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        if key != self._q_key:
            self.plant.SetPositions(self.context, q)
            self._q_key = key
            self._forget()

    def X_WT(self, k: int):
        """Pose of finger k's fingertip frame (at the centre of its sphere) in the world."""
        return self.tip_frames[k].CalcPoseInWorld(self.context)

    def fingertip_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """p_WT (4, 3) and R_WT (4, 3, 3) of the four fingertip frames, as arrays (read-only):
        what vectorised per-tick code needs, without a RigidTransform per operation."""
        return self._tips()[:2]

    def _tips(self) -> tuple[np.ndarray, np.ndarray, list]:
        """p_WT, R_WT and the same poses as float rows [R | p] (4 x 3 x 4 nested lists)."""
        if self._frames is None:
            M = np.array([f.CalcPoseInWorld(self.context).GetAsMatrix34()
                          for f in self.tip_frames])
            p_WT, R_WT = M[:, :, 3], M[:, :, :3]
            p_WT.flags.writeable = R_WT.flags.writeable = False
            self._frames = (p_WT, R_WT, M.tolist())
        return self._frames

    def fingertip_positions(self) -> np.ndarray:
        """p_WT of the four fingertip-sphere centres, shape (4, 3)."""
        return self.fingertip_frames()[0].copy()

    def fingertip_positions_at(self, q: np.ndarray) -> np.ndarray:
        """fingertip_positions() with the joints at q (a logged sample, say)."""
        self.update(q)
        return self.fingertip_positions()

    def surface_points(self, p_TC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For the four fingertip spheres, the point p_WC in the direction of each p_TC (a point
        in that fingertip's frame, any length; ~0 means +x of the frame) and the sphere's
        outward unit normal n_W there, each (4, 3) in W (read-only, memoised per p_TC)."""
        p_TC = np.asarray(p_TC, dtype=float).reshape(N_FINGERS, 3)
        key, value = self._surface
        p_key = p_TC.tobytes()
        if key == p_key:
            return value
        # In floats: it runs every tick on 3-vectors, where each numpy call costs about as much
        # as the whole per-finger arithmetic.
        points, normals = [], []
        for (x, y, z), ((r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz)) in zip(
                p_TC.tolist(), self._tips()[2]):
            norm = math.sqrt(x * x + y * y + z * z)
            ux, uy, uz = (x / norm, y / norm, z / norm) if norm > 1e-9 else (1.0, 0.0, 0.0)
            nx = r00 * ux + r01 * uy + r02 * uz
            ny = r10 * ux + r11 * uy + r12 * uz
            nz = r20 * ux + r21 * uy + r22 * uz
            normals.append((nx, ny, nz))
            points.append((px + FINGERTIP_RADIUS * nx, py + FINGERTIP_RADIUS * ny,
                           pz + FINGERTIP_RADIUS * nz))
        p_WC, n_W = np.array(points), np.array(normals)
        p_WC.flags.writeable = n_W.flags.writeable = False
        self._surface = (p_key, (p_WC, n_W))
        return p_WC, n_W

    def contact_points(self, p_TC: np.ndarray, in_contact: np.ndarray):
        """p_W (4, 3) and n_W (4, 3): the tactile contact point and inward normal of each
        fingertip in contact, the fingertip-sphere centre (and the tactile guess of the normal)
        of one that is not (fresh arrays, the caller's to change). Without a reading there is no
        contact point; the sphere's centre is where the fingertip is, within its radius."""
        p_W, n_W = self.contact_rows(p_TC, np.asarray(in_contact).tolist())
        return np.array(p_W), np.array(n_W)

    def contact_rows(self, p_TC: np.ndarray, in_contact: list) -> tuple[list, list]:
        """contact_points as float lists (rows [x, y, z]), ``in_contact`` a list of floats."""
        p_WC, n_W = self.surface_points(p_TC)  # read-only
        p_W = p_WC.tolist()
        free = [k for k, c in enumerate(in_contact) if c <= 0.5]
        if free:
            centres = self.fingertip_frames()[0].tolist()
            for k in free:
                p_W[k] = centres[k]
        return p_W, n_W.tolist()

    def _spatial_jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """Jw, Jv (4, 3, 3): finger k's block of the angular and translational velocity
        Jacobians of its fingertip frame's origin, in W."""
        if self._spatial is None:
            J = np.array([
                self.plant.CalcJacobianSpatialVelocity(
                    self.context, JacobianWrtVariable.kV, frame, _ORIGIN, self._world,
                    self._world)[:, N_JOINTS * k : N_JOINTS * (k + 1)]
                for k, frame in enumerate(self.tip_frames)
            ])
            J.flags.writeable = False
            self._spatial = (J[:, :3], J[:, 3:])
        return self._spatial

    def jacobian(self, k: int, p_TQ: np.ndarray | None = None) -> np.ndarray:
        """J(q_k): d p_WQ / d q_k for a point Q fixed in finger k's fingertip frame, (3, 3)."""
        Jw, Jv = self._spatial_jacobians()
        if p_TQ is None:
            return Jv[k].copy()
        p_TQ = np.asarray(p_TQ, dtype=float).reshape(1, 3)
        r_W = _matvec(self.fingertip_frames()[1][k : k + 1], p_TQ)
        return _shifted(Jw[k : k + 1], Jv[k : k + 1], r_W)[0]

    def jacobian_at_tips(self) -> np.ndarray:
        """J (4, 3, 3): each finger's ``jacobian(k)``, at its fingertip-sphere centre
        (read-only)."""
        return self._spatial_jacobians()[1]

    def contact_jacobians(self, p_TC: np.ndarray) -> np.ndarray:
        """J (4, 3, 3): each finger's ``jacobian(k, p_TC[k])`` at once, for the tactile contact
        locations p_TC (12,) (read-only, memoised per p_TC)."""
        p_TC = np.asarray(p_TC, dtype=float).reshape(N_FINGERS, 3)
        key, value = self._contact_J
        p_key = p_TC.tobytes()
        if key == p_key:
            return value
        Jw, Jv = self._spatial_jacobians()
        J = _shifted(Jw, Jv, _matvec(self.fingertip_frames()[1], p_TC))
        J.flags.writeable = False
        self._contact_J = (p_key, J)
        return J

    def gravity_compensation(self) -> np.ndarray:
        """N(q): the joint torques that hold the hand against gravity, (12,) (read-only)."""
        if self._gravity is None:
            self._gravity = -self.plant.CalcGravityGeneralizedForces(self.context)
            self._gravity.flags.writeable = False
        return self._gravity


# [r]× as a linear map of r: (r @ _SKEW).reshape(3, 3) is the cross-product matrix of r.
_SKEW = np.zeros((3, 9))
for (_i, _j), (_c, _sign) in {(0, 1): (2, -1.0), (0, 2): (1, 1.0), (1, 0): (2, 1.0),
                              (1, 2): (0, -1.0), (2, 0): (1, -1.0), (2, 1): (0, 1.0)}.items():
    _SKEW[_c, 3 * _i + _j] = _sign
_SKEW.flags.writeable = False


def _matvec(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """R[k] @ p[k] for stacks R (n, 3, 3), p (n, 3)."""
    return (R @ p[:, :, None])[:, :, 0]


def _shifted(Jw: np.ndarray, Jv: np.ndarray, r_W: np.ndarray) -> np.ndarray:
    """The translational Jacobians (n, 3, 3) of the points r_W (n, 3) away from the frame
    origins whose angular and translational Jacobians are Jw, Jv: v_Q = v_T + ω × r, so
    J_Q = J_v − [r]× J_ω."""
    return Jv - (r_W @ _SKEW).reshape(-1, 3, 3) @ Jw
