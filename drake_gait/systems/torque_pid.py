"""The joint torque loop of the paper's §2: commanded torques → PID → the motors and torque
sensors (the sim side's ``drake_gait.sim.actuator``).

The paper closes a PID loop on the joint torque "at a higher frequency" than the 500 Hz
planner and manipulation controller. Here it runs at ``controller.torque_loop.period`` (1 kHz),
faster than the controller and than the plant's step (2 ms by default), so it must cost next
to nothing: the PID is Drake's C++ ``LinearSystem`` (no Python runs per step).

``TorquePid`` is a function that builds and returns a named Drake Diagram (named like a class
because that is how a caller uses it: ``builder.AddSystem(TorquePid(...))`` then
``GetInputPort("tau_cmd")``); composing C++ primitives in a Diagram is what keeps it off the
Python per-step path, which a LeafSystem subclass could not do. ``TorqueCommandMux`` is a
LeafSystem: it runs at the control period, where a Python callback costs nothing that matters.
"""

import contextlib
import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import LinearSystem, Multiplexer

from drake_gait.hand import N_FINGERS, N_JOINTS, finger_slice
from drake_gait.scenario import TorqueLoopConfig
from drake_gait.systems.timing import TickTimer

N_Q = N_FINGERS * N_JOINTS


def TorquePid(  # noqa: N802 -- a factory of a named Diagram, used like a class
    config: TorqueLoopConfig,
    time_step: float,
    n: int = N_Q,
) -> Diagram:
    """The joint torque tracking loop of §2: a discrete PID at ``time_step``, a Diagram named
    "TorquePid" (one C++ LinearSystem behind a Multiplexer).

    ``u = tau_cmd + kp e + ki Σ e h + kd (e - e_prev) / h`` with ``e = tau_cmd - tau_measured``:
    the command is fed forward (with a perfect motor the loop has nothing to do), and the
    integral removes the steady-state error the motor lag and any disturbance torque leave.
    The integral sums the errors of the previous steps (forward Euler) and ``e_prev`` starts at
    0, so a nonzero ``kd`` kicks on the first step (the scenario's ``kd`` is 0). The gains
    ``kp``, ``ki``, ``kd`` are ``config``'s, the scenario's ``controller.torque_loop``
    (dimensionless, 1/s, s).

    .. pydrake_system::

        name: TorquePid
        input_ports:
        - tau_cmd
        - tau_measured
        output_ports:
        - u
    """
    if not time_step > 0:
        raise ValueError(f"time_step must be > 0, got {time_step}")
    h = float(time_step)
    kp, ki, kd = config.kp, config.ki, config.kd
    eye, zero = np.eye(n), np.zeros((n, n))
    # State x = [Σ e h, e_prev], input w = [tau_cmd, tau_measured], e = [I, -I] w.
    A = np.block([[eye, zero], [zero, zero]])
    B = np.block([[h * eye, -h * eye], [eye, -eye]])
    C = np.hstack([ki * eye, -(kd / h) * eye])
    gain = kp + kd / h
    D = np.hstack([(1.0 + gain) * eye, -gain * eye])
    builder = DiagramBuilder()
    inputs = builder.AddNamedSystem("pid_inputs", Multiplexer([n, n]))
    pid = builder.AddNamedSystem("pid", LinearSystem(A=A, B=B, C=C, D=D, time_period=h))
    builder.Connect(inputs.get_output_port(), pid.get_input_port())
    builder.ExportInput(inputs.get_input_port(0), "tau_cmd")
    builder.ExportInput(inputs.get_input_port(1), "tau_measured")
    builder.ExportOutput(pid.get_output_port(), "u")
    diagram = builder.Build()
    diagram.set_name("TorquePid")
    return diagram


class TorqueCommandMux(LeafSystem):
    """τ_cmd of the paper's Fig. 1: the gait planner's torques for the breaking finger I_b and
    the manipulation controller's for the others (all of them when I_b = −1).

    The command is sampled every ``period`` (offset 0) into the discrete state and held: the
    output is the state. This update is the one place that pulls the whole controller chain
    (analyzer, planner, manipulation controller) each tick, so with a ``timer`` it is also
    where a tick's cost is measured.

    .. pydrake_system::

        name: TorqueCommandMux
        input_ports:
        - breaking_finger
        - planner_tau
        - manipulation_tau
        output_ports:
        - tau_cmd
    """

    def __init__(self, period: float, timer: TickTimer | None = None):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be > 0, got {period}")
        self._timer = timer
        self._breaking = self.DeclareVectorInputPort("breaking_finger", 1)
        self._planner = self.DeclareVectorInputPort("planner_tau", N_Q)
        self._manipulation = self.DeclareVectorInputPort("manipulation_tau", N_Q)
        state = self.DeclareDiscreteState(N_Q)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort("tau_cmd", state)

    def _measure(self, context):
        return self._timer.measure(context) if self._timer else contextlib.nullcontext()

    def _sample(self, context, discrete_state):
        # In floats: inside the loop each numpy call costs several µs.
        with self._measure(context):
            tau = self._manipulation.Eval(context).tolist()
            (breaking,) = self._breaking.Eval(context).tolist()
            # A non-finite I_b (no analyzer output yet) means all fingers hold.
            I_b = round(breaking) if math.isfinite(breaking) else -1
            if 0 <= I_b < N_FINGERS:
                s = finger_slice(I_b)
                tau[s] = self._planner.Eval(context)[s].tolist()
            # Last line of defence: a non-finite command never reaches the motors; those
            # joints keep the previous command.
            if not all(map(math.isfinite, tau)):
                previous = context.get_discrete_state(0).get_value().tolist()
                tau = [t if math.isfinite(t) else p for t, p in zip(tau, previous)]
            discrete_state.get_mutable_vector(0).SetFromVector(tau)
        return EventStatus.Succeeded()
