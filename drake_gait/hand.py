"""The controller's own model of the hand: kinematics and gravity from ``models/hand.sdf`` alone.

This is a hand-only ``MultibodyPlant`` — never the simulation plant — so everything the controller
computes from it uses only joint encoders and the hand's own geometry (DESIGN §1). It serves the
fingertip positions p_WT and translational Jacobians J(q_Ib) of eqs. (6)–(9), the hand Jacobian
J_h of τ = J_hᵀ f* + N(q) (§5) and the gravity torques N(q).

Joint order: q has 12 entries, finger k's joints J1, J2, J3 at 3k, 3k+1, 3k+2 (the SDF's order,
checked at construction). ``update(q)`` sets the context once per tick; every query reads it.
"""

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
    """Fingertip kinematics and gravity torques of the hand, from its own hand-only plant."""

    def __init__(self):
        self.plant = MultibodyPlant(time_step=0.0)
        self.model_instance = add_hand(self.plant)
        self.plant.Finalize()
        self.context: Context = self.plant.CreateDefaultContext()
        self.tip_frames = [self.plant.GetFrameByName(f"finger{k}_tip") for k in range(N_FINGERS)]
        self.tip_bodies = [f.body() for f in self.tip_frames]
        joints = [
            self.plant.GetJointByName(f"finger{k}_j{i + 1}")
            for k in range(N_FINGERS)
            for i in range(N_JOINTS)
        ]
        assert [j.position_start() for j in joints] == list(range(N_FINGERS * N_JOINTS))
        self.q_min = np.array([j.position_lower_limits()[0] for j in joints])
        self.q_max = np.array([j.position_upper_limits()[0] for j in joints])
        self.q_mid = 0.5 * (self.q_min + self.q_max)
        self._world = self.plant.world_frame()
        self._q = np.full(N_FINGERS * N_JOINTS, np.nan)

    def update(self, q: np.ndarray) -> None:
        """Sets the joint angles every later query of this tick reads. The controller's systems
        share one HandModel, so repeating the same q in a tick costs nothing."""
        if not np.array_equal(q, self._q):
            self._q = np.array(q, dtype=float)
            self.plant.SetPositions(self.context, self._q)

    def X_WT(self, k: int):
        """Pose of finger k's fingertip frame (at the centre of its sphere) in the world."""
        return self.tip_frames[k].CalcPoseInWorld(self.context)

    def fingertip_positions(self) -> np.ndarray:
        """p_WT of the four fingertip-sphere centres, shape (4, 3)."""
        return np.array([self.X_WT(k).translation() for k in range(N_FINGERS)])

    def jacobian(self, k: int, p_TQ: np.ndarray | None = None) -> np.ndarray:
        """J(q_k): d p_WQ / d q_k for a point Q fixed in finger k's fingertip frame, (3, 3)."""
        p_TQ = np.zeros(3) if p_TQ is None else p_TQ
        J = self.plant.CalcJacobianTranslationalVelocity(
            self.context, JacobianWrtVariable.kV, self.tip_frames[k], p_TQ, self._world, self._world
        )
        return J[:, finger_slice(k)]

    def gravity_compensation(self) -> np.ndarray:
        """N(q): the joint torques that hold the hand against gravity, (12,)."""
        return -self.plant.CalcGravityGeneralizedForces(self.context)
