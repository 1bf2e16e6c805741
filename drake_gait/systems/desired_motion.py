"""DesiredObjectMotion: the task of the paper's §6.3 — lift along +z, turn about +z.

The lift follows a quintic (zero velocity and acceleration at both ends) over
``task.lift_duration``; the yaw turns at ``task.yaw_rate`` from t = 0, as in the paper, where the
rotation and the lift start together. The motion starts from the object's pose as the tracker
reports it at t = 0 (latched at initialization), not from the simulator's truth.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_gait.scenario import TaskConfig


def lift_profile(t: float, lift: float, duration: float) -> tuple[float, float, float]:
    """Height, vertical velocity and acceleration of a quintic rest-to-rest lift."""
    s = min(max(t / duration, 0.0), 1.0)  # a float: numpy scalar arithmetic costs ~10x more
    inside = 0.0 < t < duration
    z = lift * (10 * s**3 - 15 * s**4 + 6 * s**5)
    zd = lift * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration if inside else 0.0
    zdd = lift * (60 * s - 180 * s**2 + 120 * s**3) / duration**2 if inside else 0.0
    return z, zd, zdd


def desired_object_motion(t: float, task: TaskConfig, X_WO0: RigidTransform):
    """X_WOd, V_WOd and A_WOd at time t, starting from the object's initial pose X_WO0."""
    z, zd, zdd = lift_profile(t, task.lift, task.lift_duration)
    yaw = task.yaw_rate * t
    R_WOd = RotationMatrix.MakeZRotation(yaw) @ X_WO0.rotation()
    x0, y0, z0 = X_WO0.translation().tolist()
    X_WOd = RigidTransform(R_WOd, [x0, y0, z0 + z])
    V_WOd = SpatialVelocity(w=[0.0, 0.0, task.yaw_rate], v=[0.0, 0.0, zd])
    A_WOd = SpatialAcceleration(alpha=[0.0, 0.0, 0.0], a=[0.0, 0.0, zdd])
    return X_WOd, V_WOd, A_WOd


def pose_vector(X: RigidTransform) -> np.ndarray:
    """[x, y, z, qw, qx, qy, qz] of a pose, the layout of the run's log."""
    q = X.rotation().ToQuaternion()
    return np.array([*X.translation(), q.w(), q.x(), q.y(), q.z()])


class DesiredObjectMotion(LeafSystem):
    """The desired object pose, spatial velocity and acceleration in the world frame, and the
    pose as a 7-vector for logging.

    .. pydrake_system::

        name: DesiredObjectMotion
        input_ports:
        - X_WO
        output_ports:
        - X_WOd
        - V_WOd
        - A_WOd
        - pose
    """

    def __init__(self, task: TaskConfig):
        super().__init__()
        self._task = task
        self._X_WO = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))
        self._X_WO0 = self.DeclareAbstractState(AbstractValue.Make(RigidTransform()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._latch)
        # The motion is a function of time and the latched start only (not of the X_WO input,
        # which changes every plant step): one evaluation per time serves all four outputs.
        self._motion_entry = self.DeclareCacheEntry(
            description="motion",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(
                    (RigidTransform(), SpatialVelocity(), SpatialAcceleration())
                ).Clone,
                calc=lambda context, value: value.set_value(self._motion(context)),
            ),
            prerequisites_of_calc={self.time_ticket(), self.xa_ticket()},
        )
        from_motion = {self._motion_entry.ticket()}
        self.DeclareAbstractOutputPort(
            "X_WOd", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
            prerequisites_of_calc=from_motion,
        )
        self.DeclareAbstractOutputPort(
            "V_WOd", lambda: AbstractValue.Make(SpatialVelocity()), self._calc_velocity,
            prerequisites_of_calc=from_motion,
        )
        self.DeclareAbstractOutputPort(
            "A_WOd", lambda: AbstractValue.Make(SpatialAcceleration()), self._calc_acceleration,
            prerequisites_of_calc=from_motion,
        )

        self.DeclareVectorOutputPort(
            "pose", 7, self._calc_pose_vector, prerequisites_of_calc=from_motion
        )

    def _latch(self, context, state):
        state.get_mutable_abstract_state(self._X_WO0).set_value(self._X_WO.Eval(context))

    def _motion(self, context):
        X_WO0 = context.get_abstract_state(self._X_WO0).get_value()
        return desired_object_motion(context.get_time(), self._task, X_WO0)

    def _calc_pose_vector(self, context, output):
        output.SetFromVector(pose_vector(self._motion_entry.Eval(context)[0]))

    def _calc_pose(self, context, output):
        output.set_value(self._motion_entry.Eval(context)[0])

    def _calc_velocity(self, context, output):
        output.set_value(self._motion_entry.Eval(context)[1])

    def _calc_acceleration(self, context, output):
        output.set_value(self._motion_entry.Eval(context)[2])
