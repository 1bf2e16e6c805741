"""DesiredObjectMotion: the task of the paper's §6.3 — lift along +z, turn about +z.

The lift follows a quintic (zero velocity and acceleration at both ends) over
``task.lift_duration``; the yaw turns at ``task.yaw_rate`` from t = 0, as in the paper, where the
rotation and the lift start together.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.systems.framework import LeafSystem

from drake_gait.scenario import TaskConfig


def lift_profile(t: float, lift: float, duration: float) -> tuple[float, float, float]:
    """Height, vertical velocity and acceleration of a quintic rest-to-rest lift."""
    s = np.clip(t / duration, 0.0, 1.0)
    inside = 0.0 < t < duration
    z = lift * (10 * s**3 - 15 * s**4 + 6 * s**5)
    zd = lift * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration if inside else 0.0
    zdd = lift * (60 * s - 180 * s**2 + 120 * s**3) / duration**2 if inside else 0.0
    return z, zd, zdd


def desired_object_motion(t: float, task: TaskConfig, X_WO0: RigidTransform):
    """X_WOd, V_WOd and A_WOd at time t, starting from the object's initial pose X_WO0."""
    z, zd, zdd = lift_profile(t, task.lift, task.lift_duration)
    yaw = task.yaw_rate * t
    R_WOd = RollPitchYaw(0.0, 0.0, yaw).ToRotationMatrix() @ X_WO0.rotation()
    X_WOd = RigidTransform(R_WOd, X_WO0.translation() + [0.0, 0.0, z])
    V_WOd = SpatialVelocity(w=[0.0, 0.0, task.yaw_rate], v=[0.0, 0.0, zd])
    A_WOd = SpatialAcceleration(alpha=np.zeros(3), a=[0.0, 0.0, zdd])
    return X_WOd, V_WOd, A_WOd


class DesiredObjectMotion(LeafSystem):
    """The desired object pose, spatial velocity and acceleration in the world frame.

    .. pydrake_system::

        name: DesiredObjectMotion
        output_ports:
        - X_WOd
        - V_WOd
        - A_WOd
    """

    def __init__(self, task: TaskConfig, X_WO0: RigidTransform):
        super().__init__()
        self._task = task
        self._X_WO0 = X_WO0
        self.DeclareAbstractOutputPort(
            "X_WOd", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose
        )
        self.DeclareAbstractOutputPort(
            "V_WOd", lambda: AbstractValue.Make(SpatialVelocity()), self._calc_velocity
        )
        self.DeclareAbstractOutputPort(
            "A_WOd", lambda: AbstractValue.Make(SpatialAcceleration()), self._calc_acceleration
        )

    def _motion(self, context):
        return desired_object_motion(context.get_time(), self._task, self._X_WO0)

    def _calc_pose(self, context, output):
        output.set_value(self._motion(context)[0])

    def _calc_velocity(self, context, output):
        output.set_value(self._motion(context)[1])

    def _calc_acceleration(self, context, output):
        output.set_value(self._motion(context)[2])
