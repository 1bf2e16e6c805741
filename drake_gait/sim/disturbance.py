"""ObjectDisturbance: the scenario's external pushes on the object (sim side)."""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_gait.scenario import DisturbanceWindow


def disturbance_force(t: float, windows: list[DisturbanceWindow]) -> np.ndarray:
    """The total world-frame force (N) of every window active at t (start <= t < end)."""
    total = np.zeros(3)
    for w in windows:
        if w.start <= t < w.end:
            total += w.force
    return total


def ObjectDisturbance(  # noqa: N802 -- a factory of a Drake system, used like a class
    plant: MultibodyPlant, body: RigidBody, windows: list[DisturbanceWindow]
) -> TrajectorySource:
    """``disturbance_force`` at the object's origin, as the generalized forces of the plant's
    ``applied_generalized_force`` input: a Drake TrajectorySource, so no Python runs per step.

    The object is a free body whose generalized velocities are [ω_WO, v_WO], both in W, so a
    force f_W at its origin is the generalized force [0, f_W] on those six entries (and zero on
    the hand's). The force is piecewise constant, changing only at the windows' ends: a
    zero-order hold through the force at each window's start and end (held after the last).

    .. pydrake_system::

        name: ObjectDisturbance
        output_ports:
        - y0
    """
    times = sorted({0.0, *(w.start for w in windows), *(w.end for w in windows)})
    times.append(times[-1] + 1.0)  # the last segment holds the force after every window
    start = body.floating_velocities_start_in_v() + 3  # v_WO follows ω_WO
    samples = np.zeros((plant.num_velocities(), len(times)))
    for i, t in enumerate(times):
        samples[start : start + 3, i] = disturbance_force(t, windows)
    source = TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, samples))
    source.set_name("ObjectDisturbance")
    return source
