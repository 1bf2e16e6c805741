"""ObjectTracker: the stand-in for the vision system of the paper's §6.1.

The paper reads the object's motion from the simulator and names feature tracking as the plan for
hardware. Here the tracker is the ONLY path from the simulation's truth about the object to the
controller (DESIGN §1): it samples the object body's pose and spatial velocity once per plant
step and hands the controller a copy that may be late (``tracker_latency``) and noisy
(``tracker_position_noise``, ``tracker_angle_noise``), as a camera pipeline would be.
"""

import contextlib

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from drake_gait.scenario import SensorConfig
from drake_gait.systems.timing import TickTimer

_SAMPLE_SIZE = 13
"""One sample of the history: [p_WO (3), quaternion of R_WO as wxyz (4), w_WO (3), v_WO (3)]."""
_NOISE_SIZE = 6
"""The noise of the next output: [position (3, m), rotation vector in W (3, rad)]."""


def _encode(X_WO: RigidTransform, V_WO: SpatialVelocity) -> np.ndarray:
    return np.concatenate(
        [
            X_WO.translation(),
            X_WO.rotation().ToQuaternion().wxyz(),
            V_WO.rotational(),
            V_WO.translational(),
        ]
    )


class ObjectTracker(LeafSystem):
    """The object's pose X_WO and spatial velocity V_WO as a vision system would report them.

    A discrete system at the plant's step h. Each update samples the true pose and twist of
    ``object_body`` (from the plant's ``body_poses`` and ``body_spatial_velocities`` outputs) into
    a history of ``n = round(tracker_latency / h)`` samples, so the outputs at time t are the
    object's state at ``t - n h`` (latency rounded to whole plant steps). With ``n = 0`` the
    outputs pass the current inputs through, and without noise as well the system declares no
    per-step update at all (there would be nothing to store).

    The pose output carries Gaussian noise drawn once per sample (in the update, from a numpy
    Generator seeded by ``seed``): a position offset with standard deviation
    ``tracker_position_noise`` (m) per axis, and an orientation error ``R_WO_meas = exp([θ]×) R_WO``
    whose rotation vector θ (in W) has standard deviation ``tracker_angle_noise`` (rad) per axis,
    so :func:`drake_gait.impedance.pose_error` of the measured against the true pose is exactly
    ``[δp, θ]``. The twist is reported delayed but without noise.

    Until the history has been filled the outputs pass the current inputs through (without
    noise), so a context fresh from ``CreateDefaultContext`` already reports the true pose, and
    so does the initialization pass, in which other systems' initialization events (e.g. one that
    latches the initial pose) run on the same pre-initialization state as this one. This
    system's own initialization event then fills the history with the object's state in the
    context being simulated (the world sets it after the context is created); the first periodic
    update does the same if no initialization event ran.

    .. pydrake_system::

        name: ObjectTracker
        input_ports:
        - body_poses
        - body_spatial_velocities
        output_ports:
        - X_WO
        - V_WO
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
        # A camera's pose costs the controller nothing: the run's TickTimer keeps this system's
        # computation out of the controller's tick.
        self._sensing = timer.sensing() if timer else contextlib.nullcontext()
        time_step = plant.time_step()
        if not time_step > 0:
            raise ValueError("ObjectTracker samples at the plant's step: use a discrete plant")
        for name in ("tracker_position_noise", "tracker_angle_noise", "tracker_latency"):
            if not getattr(sensors, name) >= 0:
                raise ValueError(f"sensors.{name} must be >= 0, got {getattr(sensors, name)}")
        self._body = int(object_body.index())
        self._time_step = float(time_step)
        self._n_delay = int(round(sensors.tracker_latency / time_step))
        self._sigma_p = float(sensors.tracker_position_noise)
        self._sigma_angle = float(sensors.tracker_angle_noise)
        # Draws happen only in the events below, which run once per step, so a Generator held
        # here (not in the Context) still gives one draw per sample.
        self._rng = np.random.default_rng(seed)

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        # [history, newest first (n samples); noise of the current output; filled (0/1)].
        initial = np.zeros(self._n_delay * _SAMPLE_SIZE + _NOISE_SIZE + 1)
        initial[3 : self._n_delay * _SAMPLE_SIZE : _SAMPLE_SIZE] = 1.0  # identity quaternions
        self._state = self.DeclareDiscreteState(initial)
        if self._n_delay > 0 or self._sigma_p > 0 or self._sigma_angle > 0:
            # Without latency or noise there is nothing to sample: the outputs pass the inputs
            # through, and an update per plant step (a Python call, ~10 µs) would change nothing.
            self.DeclarePeriodicDiscreteUpdateEvent(self._time_step, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        # Not time: the outputs change only with the state or (unfilled, or n = 0) the inputs.
        depends_on = {self.xd_ticket(), self.all_input_ports_ticket()}
        # Both outputs read one evaluation of the report (the inputs are whole-plant lists, ~7 µs
        # each to fetch).
        self._report = self.DeclareCacheEntry(
            description="report",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make((RigidTransform(), SpatialVelocity())).Clone,
                calc=self._calc_report,
            ),
            prerequisites_of_calc=depends_on,
        )
        self.DeclareAbstractOutputPort(
            "X_WO",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose,
            prerequisites_of_calc={self._report.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "V_WO",
            lambda: AbstractValue.Make(SpatialVelocity()),
            self._calc_velocity,
            prerequisites_of_calc={self._report.ticket()},
        )

    @property
    def delay_steps(self) -> int:
        """The latency in plant steps, ``round(tracker_latency / h)``."""
        return self._n_delay

    def _true_sample(self, context) -> np.ndarray:
        X_WO = self._poses.Eval(context)[self._body]
        V_WO = self._velocities.Eval(context)[self._body]
        return _encode(X_WO, V_WO)

    def _draw_noise(self) -> np.ndarray:
        noise = np.zeros(_NOISE_SIZE)
        if self._sigma_p > 0:
            noise[:3] = self._rng.normal(0.0, self._sigma_p, 3)
        if self._sigma_angle > 0:
            noise[3:] = self._rng.normal(0.0, self._sigma_angle, 3)
        return noise

    def _initialize(self, context, discrete_state):
        sample = self._true_sample(context)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([np.tile(sample, self._n_delay), self._draw_noise(), [1.0]])
        )
        return EventStatus.Succeeded()

    def _sample(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        if not x[-1]:
            return self._initialize(context, discrete_state)
        n = self._n_delay * _SAMPLE_SIZE
        new = np.empty_like(x)
        if n > 0:
            new[:_SAMPLE_SIZE] = self._true_sample(context)
            new[_SAMPLE_SIZE:n] = x[: n - _SAMPLE_SIZE]
        new[n:-1] = self._draw_noise()
        new[-1] = 1.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)
        return EventStatus.Succeeded()

    def _calc_report(self, context, value):
        with self._sensing:
            value.set_value(self._report_now(context))

    def _report_now(self, context) -> tuple[RigidTransform, SpatialVelocity]:
        """X_WO and V_WO as reported now: the (delayed) true sample, the pose with its noise."""
        x = context.get_discrete_state(self._state).value()
        n = self._n_delay * _SAMPLE_SIZE
        if not x[-1] or n == 0:
            # The current truth, exactly as the plant reports it.
            X_WO = self._poses.Eval(context)[self._body]
            V_WO = self._velocities.Eval(context)[self._body]
        else:
            sample = x[n - _SAMPLE_SIZE : n]
            quaternion = sample[3:7]
            X_WO = RigidTransform(
                RotationMatrix(Quaternion(quaternion / np.linalg.norm(quaternion))), sample[:3]
            )
            V_WO = SpatialVelocity(w=sample[7:10], v=sample[10:13])
        noise = x[n:-1] if x[-1] else None
        if noise is not None and noise.any():
            R_WO = X_WO.rotation()
            theta = noise[3:]
            angle = np.linalg.norm(theta)
            if angle > 0:
                R_WO = RotationMatrix(AngleAxis(angle, theta / angle)).multiply(R_WO)
            X_WO = RigidTransform(R_WO, X_WO.translation() + noise[:3])
        return X_WO, V_WO

    def _calc_pose(self, context, output):
        output.set_value(self._report.Eval(context)[0])

    def _calc_velocity(self, context, output):
        output.set_value(self._report.Eval(context)[1])
