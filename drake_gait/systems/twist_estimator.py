"""TwistEstimator: the object's pose and twist at the control tick, from the tracker's frames
and the grasp (docs/design.md §2: no velocity of the object crosses the information boundary).

A thin LeafSystem over :mod:`drake_gait.estimation`'s complementary filter.
"""

import contextlib
import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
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
_POSE = slice(0, 7)  # the estimate for the next tick: [p̂, q̂]
_STAMP = 7  # capture time of the last frame taken in
_FILLED = 8
_HEAD = 9  # the ring's slot of the newest past estimate
_RING = 10  # then a ring of the estimates of the ticks before, 7 each


class TwistEstimator(LeafSystem):
    """X_WO and V_WO for the controller: the grasp's twist, and a pose carried at it and pulled
    towards each camera frame (:mod:`drake_gait.estimation`).

    ``V_WO`` (6, [v_WO; ω_WO], the paper's order) is the least-squares twist of the fingertips
    that hold (in contact and not the breaking finger) from the encoders and the tactile
    contact locations, through the controller's own HandModel; zero with fewer than three.
    ``X_WO`` is the estimate the state holds for the next tick. Every ``period`` the update
    takes in the tracker's frame if it is new (and finite: a frame that is not is skipped), by
    ``alpha`` of its residual against the estimate of the frame's capture time, then carries
    the estimate one period on at ``V_WO``. Before the first update ``X_WO`` passes the frame
    through, so that other systems' initialization events (which run before any update) see
    the pose.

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
        self._state = self.DeclareDiscreteState(_RING + 7 * self._n_history)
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
        # A vector port in the twist's own order: a SpatialVelocity built for the port and
        # taken apart again by its reader cost ~30 µs a tick in the loop.
        self.DeclareVectorOutputPort("V_WO", 6, self._calc_velocity,
                                     prerequisites_of_calc={self._twist.ticket()})

    def _p_WO(self, context) -> list:
        x = context.get_discrete_state(self._state).value()
        return (x if x[_FILLED] else self._frame.Eval(context))[:3].tolist()

    def _grasp_twist(self, context) -> list:
        x = self._hand_state.Eval(context)
        p_TC = self._p_TC.Eval(context)
        holding = [c > 0.5 for c in self._in_contact.Eval(context).tolist()]
        (b,) = self._breaking.Eval(context).tolist()  # a float: np.float64's round is slow
        I_b = round(b)
        if 0 <= I_b < N_FINGERS:
            holding[I_b] = False
        if sum(holding) < 3 or not all(map(math.isfinite, x.tolist() + p_TC.tolist())):
            return [0.0] * 6
        hand = self._hand
        hand.update(x[:N_Q])
        p_WC, _ = hand.surface_points(p_TC)
        J = hand.contact_jacobians(p_TC)
        return grasp_twist(J, x[N_Q:], p_WC, self._p_WO(context), holding)

    def _calc_velocity(self, context, output):
        output.SetFromVector(self._twist.Eval(context))

    def _calc_pose(self, context, output):
        x = context.get_discrete_state(self._state).value()
        pose = (x if x[_FILLED] else self._frame.Eval(context))[:7]
        output.set_value(RigidTransform(RotationMatrix(Quaternion(pose[3:7])), pose[:3]))

    def _update(self, context, discrete_state):
        with self._measure(context):
            # Drake hands the update the current state: only what changes is written.
            self._advance(context, discrete_state.get_mutable_vector(self._state)
                          .get_mutable_value())
        return EventStatus.Succeeded()

    def _advance(self, context, x: np.ndarray) -> None:
        frame = self._frame.Eval(context)
        n = self._n_history
        if not x[_FILLED]:  # the first frame starts the estimate and its history
            x[_POSE] = frame[:7]
            x[_STAMP] = frame[7]
            x[_FILLED] = 1.0
            x[_RING:] = np.tile(frame[:7], n)
        # The header and the frame read once as floats: in the loop each numpy scalar read or
        # comparison costs ~1 µs.
        *pose, stamp, _, head = x[:_RING].tolist()
        head = int(head)
        frame = frame.tolist()
        if frame[7] > stamp + 1e-9 and all(map(math.isfinite, frame)):
            # [the estimate for now; the ring from the newest]: entry j is of j periods ago.
            ring = x[_RING:].reshape(n, 7)
            order = [(head - j) % n for j in range(n)]
            poses = np.vstack([pose, ring[order]])
            age = round((context.get_time() - frame[7]) / self._period)
            j = min(max(age, 0), n)
            r_p, r_theta = frame_residual(frame, poses[j, :3], poses[j, 3:])
            a = self._alpha
            poses = corrected(poses, [a * r for r in r_p], [a * r for r in r_theta])
            pose = poses[0].tolist()
            ring[order] = poses[1:]
            x[_STAMP] = frame[7]
        head = (head + 1) % n
        x[_RING + 7 * head:_RING + 7 * head + 7] = pose
        x[_HEAD] = head
        p, q = propagate(pose[:3], pose[3:], self._twist.Eval(context), self._period)
        x[_POSE] = p + q
