"""DesiredObjectMotion: the task — lift along +z, then the motion the user commands.

The lift follows a quintic (zero velocity and acceleration at both ends) over
``task.lift_duration``. On top of it, one of three motions, all from t = 0 (as in the paper,
where the rotation and the lift start together):

- the paper's §6.3: a constant turn about +z at ``task.yaw_rate`` (the default);
- ``task.waypoints``: a path through poses given at times (yaw, position offset, roll and
  pitch relative to the start), Drake's cubic spline with continuous velocity and
  acceleration through them, at rest at its start and its end (:func:`waypoint_path`);
- ``task.goals``: yaw goals reached in turn, each by a quintic rest-to-rest turn no faster than
  ``task.max_yaw_rate``; the next starts once the object's estimated yaw has stayed within
  ``task.goal_tolerance`` of the goal for ``task.goal_dwell``.

The motion starts from the object's pose as the controller estimates it at t = 0 (latched at
initialization), not from the simulator's truth; goals are judged on the same estimate. The
controller downstream gets the desired pose, twist and acceleration only, whatever the motion.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialAcceleration, SpatialVelocity
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.trajectories import PiecewisePolynomial

from drake_gait.scenario import TaskConfig

MAX_TILT = 0.2
"""rad: the most roll or pitch a waypoint path may ask for (the hand's grasp is about z)."""


QUINTIC = (10.0, -15.0, 6.0)
"""The rest-to-rest quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and acceleration at τ = 0
and 1): its coefficients of τ³, τ⁴, τ⁵."""
_QUINTIC_D = tuple(n * c for n, c in zip((3, 4, 5), QUINTIC))  # of s'(τ): τ², τ³, τ⁴
_QUINTIC_DD = tuple(n * c for n, c in zip((2, 3, 4), _QUINTIC_D))  # of s''(τ): τ, τ², τ³


def lift_profile(t: float, lift: float, duration: float) -> tuple[float, float, float]:
    """Height, vertical velocity and acceleration of a quintic rest-to-rest lift."""
    s = min(max(t / duration, 0.0), 1.0)  # a float: numpy scalar arithmetic costs ~10x more
    inside = 0.0 < t < duration
    (a3, a4, a5), (b2, b3, b4), (c1, c2, c3) = QUINTIC, _QUINTIC_D, _QUINTIC_DD
    z = lift * (a3 * s**3 + a4 * s**4 + a5 * s**5)
    zd = lift * (b2 * s**2 + b3 * s**3 + b4 * s**4) / duration if inside else 0.0
    zdd = lift * (c1 * s + c2 * s**2 + c3 * s**3) / duration**2 if inside else 0.0
    return z, zd, zdd


def _lifted_turn(t: float, task: TaskConfig, X_WO0: RigidTransform, yaw: float,
                 yaw_rate: float, yaw_accel: float):
    """X_WOd, V_WOd and A_WOd at time t of X_WO0 turned about world z by ``yaw`` (at that rate
    and acceleration) and lifted."""
    z, zd, zdd = lift_profile(t, task.lift, task.lift_duration)
    R_WOd = RotationMatrix.MakeZRotation(yaw) @ X_WO0.rotation()
    x0, y0, z0 = X_WO0.translation().tolist()
    X_WOd = RigidTransform(R_WOd, [x0, y0, z0 + z])
    V_WOd = SpatialVelocity(w=[0.0, 0.0, yaw_rate], v=[0.0, 0.0, zd])
    A_WOd = SpatialAcceleration(alpha=[0.0, 0.0, yaw_accel], a=[0.0, 0.0, zdd])
    return X_WOd, V_WOd, A_WOd


def desired_object_motion(t: float, task: TaskConfig, X_WO0: RigidTransform):
    """X_WOd, V_WOd and A_WOd at time t of the paper's constant turn, from the object's initial
    pose X_WO0."""
    return _lifted_turn(t, task, X_WO0, task.yaw_rate * t, task.yaw_rate, 0.0)


def waypoint_path(task: TaskConfig) -> tuple[PiecewisePolynomial, ...]:
    """[x, y, z offset (m), roll, pitch, yaw (rad)] against time through the start (t = 0, all
    zero) and each of ``task.waypoints``: Drake's cubic spline with continuous first and second
    derivatives through them, with zero velocity at both ends; with its first and second
    derivatives (built once: ``derivative()`` makes a new trajectory at every call)."""
    times = [0.0] + [w.time for w in task.waypoints]
    knots = [[0.0] * 6] + [[*w.position, w.roll, w.pitch, w.yaw] for w in task.waypoints]
    path = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, np.array(knots).T, np.zeros(6), np.zeros(6))
    return path, path.derivative(1), path.derivative(2)


def rpy_rates_to_world(rpy: np.ndarray, rpy_dot: np.ndarray, rpy_ddot: np.ndarray):
    """ω and α in the parent frame of R = Rz(yaw) Ry(pitch) Rx(roll) (Drake's RollPitchYaw):
    ω = E(rpy) ṙpy, α = E(rpy) r̈py + Ė(rpy, ṙpy) ṙpy, E's columns the world directions of the
    roll, pitch and yaw axes."""
    _, p, y = rpy
    rd, pd, yd = rpy_dot
    cp, sp, cy, sy = math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    E = np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])
    E_dot = np.array([[-sy * cp * yd - cy * sp * pd, -cy * yd, 0.0],
                      [cy * cp * yd - sy * sp * pd, -sy * yd, 0.0],
                      [-cp * pd, 0.0, 0.0]])
    rates = np.array([rd, pd, yd])
    return E @ rates, E @ np.asarray(rpy_ddot) + E_dot @ rates


def path_motion(t: float, task: TaskConfig, X_WO0: RigidTransform,
                path: tuple[PiecewisePolynomial, ...]):
    """X_WOd, V_WOd and A_WOd at time t along a :func:`waypoint_path` from X_WO0, lifted."""
    end = path[0].end_time()
    if t < end:
        s, s_dot, s_ddot = (p.value(t).ravel() for p in path)
    else:  # at rest at the last waypoint (the spline's own derivatives do not stop there)
        s, s_dot, s_ddot = path[0].value(end).ravel(), np.zeros(6), np.zeros(6)
    z, zd, zdd = lift_profile(t, task.lift, task.lift_duration)
    rpy = s[3:]
    w, alpha = rpy_rates_to_world(rpy, s_dot[3:], s_ddot[3:])
    R_WOd = RollPitchYaw(rpy).ToRotationMatrix() @ X_WO0.rotation()
    lifted = np.array([0.0, 0.0, z])
    X_WOd = RigidTransform(R_WOd, X_WO0.translation() + s[:3] + lifted)
    V_WOd = SpatialVelocity(w=w, v=s_dot[:3] + [0.0, 0.0, zd])
    A_WOd = SpatialAcceleration(alpha=alpha, a=s_ddot[:3] + [0.0, 0.0, zdd])
    return X_WOd, V_WOd, A_WOd


def approach_time(turn: float, max_yaw_rate: float) -> float:
    """Duration (s) of a quintic rest-to-rest turn of ``turn`` rad whose peak rate, 15/8 of the
    mean, is ``max_yaw_rate``."""
    return max(1.875 * abs(turn) / max_yaw_rate, 1e-3)


def goal_motion(t: float, task: TaskConfig, X_WO0: RigidTransform, goal: float,
                start_time: float, start_yaw: float):
    """X_WOd, V_WOd and A_WOd at time t of the turn from ``start_yaw`` (begun at ``start_time``)
    to the yaw ``goal``, lifted: the lift's quintic, scaled, in time and angle."""
    turn = goal - start_yaw
    yaw, yaw_d, yaw_dd = lift_profile(t - start_time, turn, approach_time(turn,
                                                                         task.max_yaw_rate))
    return _lifted_turn(t, task, X_WO0, start_yaw + yaw, yaw_d, yaw_dd)


def yaw_offset(R_WO: RotationMatrix, R_WOd: RotationMatrix) -> float:
    """The yaw (rad, in (-π, π]) of R_WO beyond R_WOd about world z."""
    R = (R_WO @ R_WOd.inverse()).matrix()
    return math.atan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])


def pose_vector(X: RigidTransform) -> np.ndarray:
    """[x, y, z, qw, qx, qy, qz] of a pose, the layout of the run's log."""
    q = X.rotation().ToQuaternion()
    return np.array([*X.translation(), q.w(), q.x(), q.y(), q.z()])


class DesiredObjectMotion(LeafSystem):
    """The desired object pose, spatial velocity and acceleration in the world frame, and the
    pose as a 7-vector for logging.

    With ``task.goals``, a periodic update every ``period`` reads the estimated pose ``X_WO``
    and moves on to the next goal once the current one is held (its discrete state: the goal's
    index, when and from which yaw its turn began, and since when the estimate has been within
    the tolerance, NaN while it is not).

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

    def __init__(self, task: TaskConfig, period: float):
        super().__init__()
        self._task = task
        self._path = waypoint_path(task) if task.waypoints else None
        self._goals = list(task.goals)
        self._X_WO = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))
        self._X_WO0 = self.DeclareAbstractState(AbstractValue.Make(RigidTransform()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._latch)
        # [goal index, its turn's start time, its start yaw, in tolerance since (NaN: not)]
        self._goal = self.DeclareDiscreteState(BasicVector([0.0, 0.0, 0.0, math.nan]))
        if self._goals:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._next_goal)
        # The motion is a function of time and the state only (not of the X_WO input, which
        # changes every plant step): one evaluation per time serves all four outputs.
        self._motion_entry = self.DeclareCacheEntry(
            description="motion",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(
                    (RigidTransform(), SpatialVelocity(), SpatialAcceleration())
                ).Clone,
                calc=lambda context, value: value.set_value(self._motion(context)),
            ),
            prerequisites_of_calc={self.time_ticket(), self.xa_ticket(), self.xd_ticket()},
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
        t = context.get_time()
        if self._path is not None:
            return path_motion(t, self._task, X_WO0, self._path)
        if self._goals:
            index, start_time, start_yaw, _ = context.get_discrete_state(self._goal).value()
            goal = self._goals[min(int(index), len(self._goals) - 1)]
            if index >= len(self._goals):  # every goal held: stay at the last
                start_yaw = goal
            return goal_motion(t, self._task, X_WO0, goal, start_time, start_yaw)
        return desired_object_motion(t, self._task, X_WO0)

    def _next_goal(self, context, discrete_state):
        index, start_time, start_yaw, since = context.get_discrete_state(self._goal).value()
        if index >= len(self._goals):
            return
        t, goal = context.get_time(), self._goals[int(index)]
        if t < start_time + approach_time(goal - start_yaw, self._task.max_yaw_rate):
            return  # still turning towards it
        # At rest at the goal: the estimate's yaw about it, judged over the dwell.
        X_WOd = self._motion_entry.Eval(context)[0]
        off = yaw_offset(self._X_WO.Eval(context).rotation(), X_WOd.rotation())
        if abs(off) > self._task.goal_tolerance:
            since = math.nan
        elif math.isnan(since):
            since = t
        if not math.isnan(since) and t - since >= self._task.goal_dwell:
            index, start_time, start_yaw, since = index + 1, t, goal, math.nan
        discrete_state.get_mutable_vector(self._goal).SetFromVector(
            [index, start_time, start_yaw, since])

    def _calc_pose_vector(self, context, output):
        output.SetFromVector(pose_vector(self._motion_entry.Eval(context)[0]))

    def _calc_pose(self, context, output):
        output.set_value(self._motion_entry.Eval(context)[0])

    def _calc_velocity(self, context, output):
        output.set_value(self._motion_entry.Eval(context)[1])

    def _calc_acceleration(self, context, output):
        output.set_value(self._motion_entry.Eval(context)[2])
