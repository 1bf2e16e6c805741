"""TwistEstimator: the object's pose and twist at the control tick, from the tracker's frames
and the grasp (DESIGN §1: no velocity of the object crosses the information boundary).

A thin LeafSystem over :mod:`drake_gait.estimation`'s complementary filter.
"""

import contextlib
import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from drake_gait.estimation import (
    FRAME_SIZE,
    HISTORY,
    corrected,
    frame_residual,
    grasp_twist,
    propagate,
)
from drake_gait.hand import N_FINGERS, N_JOINTS, HandModel
from drake_gait.systems.timing import TickTimer

N_Q = N_FINGERS * N_JOINTS
_POSE = slice(0, 7)  # the estimate now: [p̂, q̂]
_STAMP = 7  # capture time of the last frame taken in
_FILLED = 8
_HISTORY = 9  # then the estimates of the ticks before, newest first, 7 each


class TwistEstimator(LeafSystem):
    """X_WO and V_WO for the controller: the grasp's twist, and a pose carried at it and pulled
    towards each camera frame (:mod:`drake_gait.estimation`).

    ``V_WO`` is the least-squares twist of the fingertips that hold (in contact and not the
    breaking finger) from the encoders and the tactile contact locations, through the
    controller's own HandModel; zero with fewer than three. ``X_WO`` is the estimate the state
    holds for the next tick. Every ``period`` the update takes in the tracker's frame if it is
    new (and finite: a frame that is not is skipped), by ``alpha`` of its residual against the
    estimate of the frame's capture time, then carries the estimate one period on at ``V_WO``.
    Before the first update ``X_WO`` passes the frame through, so that other systems'
    initialization events (which run before any update) see the pose.

    .. pydrake_system::

        name: TwistEstimator
        input_ports:
        - pose
        - hand_state
        - in_contact
        - p_TC
        - breaking_finger
        output_ports:
        - X_WO
        - V_WO
    """

    def __init__(self, hand: HandModel, period: float, alpha: float,
                 timer: TickTimer | None = None):
        super().__init__()
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        self._hand = hand
        self._period = float(period)
        self._alpha = float(alpha)
        self._n_history = math.ceil(HISTORY / self._period)
        self._measure = timer.measure if timer else lambda context: contextlib.nullcontext()
        self._frame = self.DeclareVectorInputPort("pose", FRAME_SIZE)
        self._hand_state = self.DeclareVectorInputPort("hand_state", 2 * N_Q)
        self._in_contact = self.DeclareVectorInputPort("in_contact", N_FINGERS)
        self._p_TC = self.DeclareVectorInputPort("p_TC", 3 * N_FINGERS)
        self._breaking = self.DeclareVectorInputPort("breaking_finger", 1)
        self._state = self.DeclareDiscreteState(_HISTORY + 7 * self._n_history)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareAbstractOutputPort(
            "X_WO", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
            prerequisites_of_calc={self.xd_ticket(), self._frame.ticket()})
        # [v_WO; ω_WO], read by the update and by the V_WO output.
        self._twist = self.DeclareCacheEntry(
            description="twist",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(np.zeros(6)).Clone,
                calc=lambda context, value: value.set_value(self._grasp_twist(context))),
            prerequisites_of_calc={self.xd_ticket(), self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort(
            "V_WO", lambda: AbstractValue.Make(SpatialVelocity()), self._calc_velocity,
            prerequisites_of_calc={self._twist.ticket()})

    def _p_WO(self, context) -> list:
        x = context.get_discrete_state(self._state).value()
        return (x if x[_FILLED] else self._frame.Eval(context))[:3].tolist()

    def _grasp_twist(self, context) -> np.ndarray:
        x = self._hand_state.Eval(context)
        p_TC = self._p_TC.Eval(context)
        holding = (self._in_contact.Eval(context) > 0.5).tolist()
        I_b = round(float(self._breaking.Eval(context)[0]))
        if 0 <= I_b < N_FINGERS:
            holding[I_b] = False
        if not (np.isfinite(x).all() and np.isfinite(p_TC).all()):
            return np.zeros(6)
        hand = self._hand
        hand.update(x[:N_Q])
        p_WC, _ = hand.surface_points(p_TC)
        J = hand.contact_jacobians(p_TC)
        return grasp_twist(J, x[N_Q:].reshape(N_FINGERS, N_JOINTS), p_WC, self._p_WO(context),
                           holding)

    def _calc_velocity(self, context, output):
        V = self._twist.Eval(context)
        output.set_value(SpatialVelocity(w=V[3:], v=V[:3]))

    def _calc_pose(self, context, output):
        x = context.get_discrete_state(self._state).value()
        pose = x if x[_FILLED] else self._frame.Eval(context)
        output.set_value(RigidTransform(RotationMatrix(Quaternion(pose[3:7])), pose[:3]))

    def _update(self, context, discrete_state):
        with self._measure(context):
            discrete_state.get_mutable_vector(self._state).SetFromVector(self._next(context))
        return EventStatus.Succeeded()

    def _next(self, context) -> np.ndarray:
        x = context.get_discrete_state(self._state).value()
        frame = self._frame.Eval(context)
        new = x.copy()
        if not x[_FILLED]:  # the first frame starts the estimate and its history
            x = new
            x[_POSE] = frame[:7]
            x[_STAMP] = frame[7]
            x[_FILLED] = 1.0
            x[_HISTORY:] = np.tile(frame[:7], self._n_history)
        # [the estimate for now; the history]: entry j is the estimate of j periods ago.
        poses = np.concatenate([x[:7], x[_HISTORY:]]).reshape(-1, 7)
        if frame[7] > x[_STAMP] + 1e-9 and np.isfinite(frame).all():
            age = round((context.get_time() - frame[7]) / self._period)
            j = min(max(age, 0), len(poses) - 1)
            r_p, r_theta = frame_residual(frame.tolist(), poses[j, :3], poses[j, 3:])
            a = self._alpha
            poses = corrected(poses, [a * r for r in r_p], [a * r for r in r_theta])
            new[_STAMP] = frame[7]
        p, q = propagate(poses[0, :3].tolist(), poses[0, 3:].tolist(),
                         self._twist.Eval(context).tolist(), self._period)
        new[_POSE] = p + q
        new[_HISTORY:] = poses[:-1].reshape(-1)
        return new
