"""The hand's motors and torque sensors (sim side): what the torque loop of §2 drives and reads.

``ActuatorModel`` is a function that builds and returns a named Drake Diagram of C++ primitives
(named like a class because that is how a caller uses it), so no Python runs per plant step but
the optional torque-sensor noise's draw.
"""

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import Adder, LinearSystem

from drake_gait.hand import N_FINGERS, N_JOINTS
from drake_gait.scenario import ActuatorConfig

N_Q = N_FINGERS * N_JOINTS


def first_order_lag_pole(time_constant: float, time_step: float) -> float:
    """``a = exp(-h / T)``: the exact zero-order-hold discretisation of ``T τ̇ + τ = u`` is
    ``τ[k+1] = a τ[k] + (1 - a) u[k]``, so a unit step reaches ``1 - a^k`` after k steps."""
    if not time_step > 0:
        raise ValueError(f"time_step must be > 0, got {time_step}")
    if not time_constant >= 0:
        raise ValueError(f"time_constant must be >= 0, got {time_constant}")
    return float(np.exp(-time_step / time_constant)) if time_constant > 0 else 0.0


class _GaussianNoise(LeafSystem):
    """A fresh N(0, σ²) sample per period in its discrete state, output through a state port.

    Numpy-seeded (Drake's RandomSource seeds per instance from a global counter, which pydrake
    cannot fix), so a run is reproducible from the scenario's seed. The output is the state
    itself (no Python on the output path); only the periodic draw runs in Python.
    """

    def __init__(self, n: int, sigma: float, period: float, seed: int):
        super().__init__()
        self._sigma = float(sigma)
        self._n = int(n)
        self._rng = np.random.default_rng(seed)
        state = self.DeclareDiscreteState(self._n)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._draw)
        self.DeclareInitializationDiscreteUpdateEvent(self._draw)
        self.DeclareStateOutputPort("noise", state)

    def _draw(self, context, discrete_state):
        discrete_state.get_mutable_vector(0).SetFromVector(
            self._rng.normal(0.0, self._sigma, self._n)
        )
        return EventStatus.Succeeded()


def ActuatorModel(  # noqa: N802 -- a factory of a named Diagram, used like a class
    config: ActuatorConfig,
    time_step: float,
    seed: int,
    n: int = N_Q,
) -> Diagram:
    """The hand's motors and their torque sensors (sim side): a Diagram named "ActuatorModel",
    as the scenario's ``actuator`` section (``config``) has them.

    ``tau`` is the torque the motors produce, a first-order lag of the command ``u`` with time
    constant ``config.time_constant``, discretised exactly (zero-order hold) at ``time_step``:
    ``tau[k+1] = a tau[k] + (1 - a) u[k]``, ``a = exp(-time_step / time_constant)``, with
    ``tau = 0`` initially. It has no direct feedthrough, so it closes a loop with the PID
    without an algebraic loop. ``tau_measured`` is ``tau`` plus, if
    ``config.torque_sensor_noise`` > 0, Gaussian noise of that standard deviation (N·m), drawn
    afresh every step from a numpy Generator seeded by ``seed``.

    .. pydrake_system::

        name: ActuatorModel
        input_ports:
        - u
        output_ports:
        - tau
        - tau_measured
    """
    torque_sensor_noise = config.torque_sensor_noise
    if not torque_sensor_noise >= 0:
        raise ValueError(f"torque_sensor_noise must be >= 0, got {torque_sensor_noise}")
    a = first_order_lag_pole(config.time_constant, time_step)
    eye = np.eye(n)
    builder = DiagramBuilder()
    lag = builder.AddNamedSystem(
        "motor_lag",
        LinearSystem(
            A=a * eye, B=(1.0 - a) * eye, C=eye, D=np.zeros((n, n)), time_period=time_step
        ),
    )
    builder.ExportInput(lag.get_input_port(), "u")
    builder.ExportOutput(lag.get_output_port(), "tau")
    if torque_sensor_noise > 0:
        noise = builder.AddNamedSystem(
            "torque_sensor_noise", _GaussianNoise(n, torque_sensor_noise, time_step, seed)
        )
        sensor = builder.AddNamedSystem("torque_sensor", Adder(2, n))
        builder.Connect(lag.get_output_port(), sensor.get_input_port(0))
        builder.Connect(noise.get_output_port(), sensor.get_input_port(1))
        builder.ExportOutput(sensor.get_output_port(), "tau_measured")
    else:
        builder.ExportOutput(lag.get_output_port(), "tau_measured")
    diagram = builder.Build()
    diagram.set_name("ActuatorModel")
    return diagram
