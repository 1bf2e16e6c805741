"""ObjectTracker: the stand-in for the vision system of the paper's §6.1.

The paper reads the object's motion from the simulator and names feature tracking as the plan for
hardware. Here the tracker is the ONLY path from the simulation's truth about the object to the
controller (docs/design.md §2), and it is what a camera pipeline gives: the object's pose alone (no
velocity), in frames at ``tracker_rate``, each time-stamped with its capture time, noisy
(``tracker_position_noise``, ``tracker_angle_noise``) and late (``tracker_latency``). The
controller estimates the twist it needs from these frames (``TwistEstimator``).
"""

import contextlib
import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.framework import EventStatus, LeafSystem

from drake_gait.estimation import FRAME_SIZE
from drake_gait.scenario import SensorConfig
from drake_gait.systems.timing import TickTimer


def frame_of(X_WO: RigidTransform, stamp: float) -> np.ndarray:
    """A frame (FRAME_SIZE,) of the pose ``X_WO`` captured at ``stamp``."""
    return np.concatenate([X_WO.translation(), X_WO.rotation().ToQuaternion().wxyz(), [stamp]])


class ObjectTracker(LeafSystem):
    """The object's pose as a camera pipeline reports it: frames at a rate, noisy and late.

    At every ``1 / tracker_rate`` s (t_k = k / rate) a periodic update captures a frame of
    ``object_body``'s pose (from the plant's ``body_poses``), with Gaussian noise drawn for that
    frame from a numpy Generator seeded by ``seed``: a position offset with standard deviation
    ``tracker_position_noise`` (m) per axis, and an orientation error ``R_WO_meas = exp([θ]×)
    R_WO`` whose rotation vector θ (in W) has standard deviation ``tracker_angle_noise`` (rad) per
    axis, so :func:`drake_gait.impedance.pose_error` of the measured against the true pose is
    exactly ``[δp, θ]``. A frame captured at t_k is reported from ``t_k + tracker_latency`` on:
    the output ``pose`` at time t is the newest frame with ``stamp + latency <= t``. A control
    tick at the very instant of a capture sees the frame before (events at one instant all read
    the state before them), as a camera's frame reaches a controller only after it is taken.

    The state holds the last ``ceil(latency · rate) + 1`` frames, newest first. Its
    initialization event fills them all with the frame of t = 0, so at start-up the camera has
    already seen the object at rest; before that event (a context fresh from
    ``CreateDefaultContext``, or other systems' initialization events, which run on the same
    pre-initialization state) the output is the true pose at the context's time, without noise.

    .. pydrake_system::

        name: ObjectTracker
        input_ports:
        - body_poses
        output_ports:
        - pose
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        object_body: RigidBody,
        sensors: SensorConfig,
        seed: int = 0,
        timer: TickTimer | None = None,
    ):
        super().__init__()
        # A camera's frame costs the controller nothing: the run's TickTimer keeps the report,
        # which a tick pulls, out of the controller's tick (the captures run outside ticks).
        self._sensing = timer.sensing() if timer else contextlib.nullcontext()
        if not sensors.tracker_rate > 0:
            raise ValueError(f"sensors.tracker_rate must be > 0, got {sensors.tracker_rate}")
        for name in ("tracker_position_noise", "tracker_angle_noise", "tracker_latency"):
            if not getattr(sensors, name) >= 0:
                raise ValueError(f"sensors.{name} must be >= 0, got {getattr(sensors, name)}")
        self._body = int(object_body.index())
        self._period = 1.0 / float(sensors.tracker_rate)
        self._latency = float(sensors.tracker_latency)
        self._n_frames = math.ceil(self._latency / self._period - 1e-9) + 1
        self._sigma_p = float(sensors.tracker_position_noise)
        self._sigma_angle = float(sensors.tracker_angle_noise)
        # Draws happen only in the events below, one per frame, so a Generator held here (not in
        # the Context) still gives one draw per frame.
        self._rng = np.random.default_rng([seed, 2])  # a stream apart from the tactile array's

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        # [frames, newest first; filled (0/1)].
        self._state = self.DeclareDiscreteState(np.zeros(self._n_frames * FRAME_SIZE + 1))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._capture)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclareVectorOutputPort(
            "pose", FRAME_SIZE, self._calc_pose,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket(),
                                   self.all_input_ports_ticket()})

    def _measured_frame(self, context) -> np.ndarray:
        X_WO = self._poses.Eval(context)[self._body]
        if self._sigma_p > 0 or self._sigma_angle > 0:
            dp = self._rng.normal(0.0, self._sigma_p, 3) if self._sigma_p > 0 else np.zeros(3)
            R_WO = X_WO.rotation()
            if self._sigma_angle > 0:
                theta = self._rng.normal(0.0, self._sigma_angle, 3)
                angle = np.linalg.norm(theta)
                R_WO = RotationMatrix(AngleAxis(angle, theta / angle)).multiply(R_WO)
            X_WO = RigidTransform(R_WO, X_WO.translation() + dp)
        return frame_of(X_WO, context.get_time())

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([np.tile(self._measured_frame(context), self._n_frames), [1.0]]))
        return EventStatus.Succeeded()

    def _capture(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        if not x[-1]:
            return self._initialize(context, discrete_state)
        new = x.copy()
        new[FRAME_SIZE:-1] = x[:-1 - FRAME_SIZE]
        new[:FRAME_SIZE] = self._measured_frame(context)
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)
        return EventStatus.Succeeded()

    def _calc_pose(self, context, output):
        with self._sensing:
            x = context.get_discrete_state(self._state).value()
            if not x[-1]:
                X_WO = self._poses.Eval(context)[self._body]
                output.SetFromVector(frame_of(X_WO, context.get_time()))
                return
            # The newest frame already released; the oldest held if none is (start-up).
            release = context.get_time() - self._latency + 1e-9
            stamps = x[FRAME_SIZE - 1:-1:FRAME_SIZE].tolist()
            k = next((i for i, s in enumerate(stamps) if s <= release), self._n_frames - 1)
            output.SetFromVector(x[k * FRAME_SIZE:(k + 1) * FRAME_SIZE])
